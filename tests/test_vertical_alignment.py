"""A rig whose rectification has drifted: its vertical offset measured on real frames and undone
(perception/vertical_alignment.py).

The frames are the independent renderer's (tests/data/foreign_renders) and the bundled Middlebury
photographs (tests/data/real_stereo), provenance there; their right views are moved as a misaligned
camera sees them (tests/misaligned_rig.py).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from misaligned_rig import moved, moved_recording

from bench.foreign import BUNDLED, evaluate
from bench.real import bundled_pairs, mowerd_disparity, scores
from camera.replay import ReplaySource
from mowerd.config import Config, DepthConfig
from mowerd.config_loader import load_config
from mowerd.errors import ConfigError
from perception.pipeline import Perception
from perception.vertical_alignment import VerticalAlignment, measure_vertical_offset

LADDER = BUNDLED / "ladder"
#: the OAK's disparity search at 640x400 (depth.min_range_m 0.5 m)
MAX_DISPARITY_PX = 80
DEFAULTS = DepthConfig()


def _view(recording: Path, side: str, frame: int) -> np.ndarray:
    img = cv2.imread(str(recording / side / f"{frame:06d}.png"), cv2.IMREAD_GRAYSCALE)
    assert img is not None
    return img


def _measure(left: np.ndarray, right: np.ndarray, max_disparity_px: int = MAX_DISPARITY_PX):
    return measure_vertical_offset(left, right, max_disparity_px, DEFAULTS.vertical_search_px)


@pytest.mark.parametrize("offset_px", [0.5, -1.3, 2.6])
def test_a_right_view_off_the_left_views_rows_is_measured(offset_px: float) -> None:
    left, right = _view(LADDER, "left", 3), _view(LADDER, "right", 3)
    found = _measure(left, moved(right, offset_px))
    assert found is not None and found.tracks >= 100
    assert found.offset_px == pytest.approx(offset_px, abs=0.05)
    assert abs(found.x_slope_px) < 0.1


def test_a_roll_between_the_cameras_is_measured_as_a_slope_across_the_frame() -> None:
    left, right = _view(LADDER, "left", 1), _view(LADDER, "right", 1)
    found = _measure(left, moved(right, 0.0, x_slope_px=1.6))
    assert found is not None
    assert found.x_slope_px == pytest.approx(1.6, abs=0.15)
    assert abs(found.offset_px) < 0.1


@pytest.mark.parametrize("name", ["cones", "cloth3", "wood2"])
def test_a_rectified_photograph_is_used_as_it_comes(name: str) -> None:
    # real photographs (Middlebury 2003, 2006) off by a few hundredths of a pixel at most: nothing to undo
    pair = next(p for p in bundled_pairs() if p.name == name)
    left, right = (cv2.cvtColor(i, cv2.COLOR_BGR2GRAY) if i.ndim == 3 else i for i in (pair.left, pair.right))
    found = _measure(left, right, pair.num_disparities)
    assert found is not None and found.rms_px() < DEFAULTS.vertical_min_rms_px
    alignment = VerticalAlignment(DEFAULTS.vertical_check_frames, DEFAULTS.vertical_min_rms_px,
                                  DEFAULTS.vertical_search_px, pair.num_disparities)
    assert alignment.right_view(left, right) is right and alignment.applied is None


@pytest.mark.parametrize("recording", ["ladder", "lawn", "terrain"])
def test_the_independent_renderers_rectified_frames_are_used_as_they_come(recording: str) -> None:
    for frame in (0, 2):
        found = _measure(_view(BUNDLED / recording, "left", frame), _view(BUNDLED / recording, "right", frame))
        assert found is not None and found.rms_px() < DEFAULTS.vertical_min_rms_px, (recording, frame, found)


def test_a_covered_lens_says_nothing_about_the_rig() -> None:
    # each camera sees its own sensor noise on a flat field: no corner is found again
    rng = np.random.default_rng(3)
    left, right = (np.clip(128 + rng.normal(0, 2, (400, 640)), 0, 255).astype(np.uint8) for _ in range(2))
    assert _measure(left, right) is None
    alignment = VerticalAlignment(1, DEFAULTS.vertical_min_rms_px, DEFAULTS.vertical_search_px, MAX_DISPARITY_PX)
    assert alignment.right_view(left, right) is right and alignment.measured is None


def test_an_offset_that_appears_mid_run_is_undone_from_the_end_of_the_cycle_that_sees_it() -> None:
    # after the first frame (measured whole) each frame measures one strip of the rows, and a cycle's strips
    # (2 here) are fitted at its last frame: the knock at frame 3 is seen by the cycle of frames 3 and 4
    left, right = _view(LADDER, "left", 2), _view(LADDER, "right", 2)
    low = moved(right, 1.4)
    alignment = VerticalAlignment(2, DEFAULTS.vertical_min_rms_px, DEFAULTS.vertical_search_px, MAX_DISPARITY_PX)
    seen = [alignment.right_view(left, r) for r in (right, right, right, low, low, low, low)]
    assert all(view is raw for view, raw in zip(seen[:4], (right, right, right, low), strict=True))
    assert alignment.applied is not None and alignment.applied.offset_px == pytest.approx(1.4, abs=0.05)
    for view in seen[4:]:
        # back on the left view's rows: the rectified view's pixels, within the resampling's error
        err = np.abs(view.astype(np.int16) - right.astype(np.int16))[8:-8, 8:-8]
        raw = np.abs(low.astype(np.int16) - right.astype(np.int16))[8:-8, 8:-8]
        assert np.median(err) <= 1 and err.mean() < 0.25 * raw.mean()
    # and back again: a cycle on aligned views ends the resampling
    for _ in range(2):
        view = alignment.right_view(left, right)
    assert alignment.applied is None and view is right


def test_a_misaligned_rig_still_sees_the_far_boxes(tmp_path: Path) -> None:
    # the paper's box at 2.6-10.2 m (production defaults, `mowerd replay`'s path) with the right camera 2 px
    # low: every box is found where the aligned rig finds it; with the measurement off (to show what it
    # does) the boxes beyond 6 m are lost
    truth = json.loads((LADDER / "truth.json").read_text())
    low = moved_recording(LADDER, tmp_path / "low", 2.0)
    aligned, moved_run = evaluate(LADDER), evaluate(low)
    assert moved_run.false == []
    for a, m in zip(aligned.matches, moved_run.matches, strict=True):
        assert a.found is not None and m.found is not None, (m.truth, m.found)
        assert m.found.distance_m == pytest.approx(a.found.distance_m, rel=0.01)
        assert m.found.width_m == pytest.approx(a.found.width_m, abs=0.03)
    off = Config()
    off.depth.vertical_check_frames = 0
    lost = [m for m in evaluate(low, off).matches if m.found is None]
    assert {m.truth["distance_m"] for m in lost} >= {t[0]["distance_m"] for t in truth if t[0]["distance_m"] > 8.0}


@pytest.mark.parametrize("text", ["vertical_check_frames = -1", "vertical_min_rms_px = -0.1", "vertical_search_px = 0"])
def test_a_bad_setting_is_refused_in_one_line_naming_file_and_key(tmp_path: Path, text: str) -> None:
    path = tmp_path / "mowerd.toml"
    path.write_text(f"[depth]\n{text}\n")
    with pytest.raises(ConfigError) as info:
        load_config(str(path), environ={})
    key = text.split(" ")[0]
    assert str(info.value).startswith(f"{path}: [depth] {key}: must be") and "\n" not in str(info.value)


def test_the_replays_stream_resamples_the_same_frames_as_frame_by_frame(tmp_path: Path) -> None:
    # the ladder with the right camera knocked 2 px low from frame 3 on; cycles of 2 strips (instead of 20,
    # so a cycle after the knock ends within these 6 frames): frame 0 measured whole, then the cycles of
    # frames 1-2 and 3-4, so frame 4 is the first one resampled, in the stream (each frame's depth begun
    # one ahead) as frame by frame
    recording = moved_recording(LADDER, tmp_path / "knocked", 2.0, first_frame=3)
    config = Config()
    config.depth.vertical_check_frames = 2
    source = ReplaySource(str(recording))
    frames = list(source)
    by_frame = Perception(config, source.calibration)
    expected = [by_frame.process(f) for f in frames]
    by_frame.close()
    streamed = Perception(config, source.calibration)
    got = list(streamed.process_stream(iter(frames)))
    streamed.close()
    assert [r.vertical_offset_px for r in got] == [r.vertical_offset_px for r in expected]
    assert [r.vertical_offset_px > 0 for r in got] == [False] * 4 + [True, True]
    assert got[4].vertical_offset_px == pytest.approx(2.0, abs=0.05)
    for a, b in zip(got, expected, strict=True):
        assert a.depth_m is not None and b.depth_m is not None and np.array_equal(a.depth_m, b.depth_m)
    truth = json.loads((LADDER / "truth.json").read_text())[5][0]
    assert [round(o.bearing_deg) for o in got[5].obstacles] == [round(truth["bearing_deg"])]
    assert got[5].obstacles[0].distance_m == pytest.approx(truth["distance_m"], rel=0.03)


@pytest.mark.parametrize("name", ["cones", "wood2"])
def test_a_real_photograph_1_px_off_its_rows_gets_the_aligned_pairs_depth(name: str) -> None:
    # Middlebury's ground truth (tests/data/real_stereo): the right view 1 px low costs the depth a third more
    # bad pixels (and wood2 its density) with the measurement off (to show what it does); resampled, the
    # pair's depth is within a few hundredths of a percent of the aligned pair's
    pair = next(p for p in bundled_pairs() if p.name == name)
    low = dataclasses.replace(pair, right=moved(pair.right, 1.0))
    off = Config()
    off.depth.vertical_check_frames = 0
    aligned = scores(mowerd_disparity(pair), pair.truth_px)
    unaided = scores(mowerd_disparity(low, off), pair.truth_px)
    resampled = scores(mowerd_disparity(low), pair.truth_px)
    assert unaided.bad_given > aligned.bad_given + 0.005
    assert resampled.bad_given < aligned.bad_given + 0.001
    assert resampled.density > aligned.density - 0.002


def test_a_rig_off_its_rows_beyond_the_search_is_unsure_until_its_views_match_again(tmp_path: Path) -> None:
    # the right view 6 px low, beyond the 4 rows searched: next to no corner is found again within them, so
    # the views are off their rows and every frame is unsure (the daemon stops the mower on it; SGBM's depth
    # is too sparse there as well); the aligned rig's frames are sure
    low = moved_recording(LADDER, tmp_path / "low", 6.0)
    source = ReplaySource(str(low))
    perception = Perception(Config(), source.calibration)
    results = [perception.process(f) for f in source]
    perception.close()
    assert results and not any(r.confident for r in results)
    assert perception.alignment.off_rows
    aligned_source = ReplaySource(str(LADDER))
    perception = Perception(Config(), aligned_source.calibration)
    assert all(perception.process(f).confident for f in aligned_source)
    perception.close()
    # and when a cycle of strips sees the views on their rows again, the frames are sure again
    left, right = _view(LADDER, "left", 1), _view(LADDER, "right", 1)
    alignment = VerticalAlignment(2, DEFAULTS.vertical_min_rms_px, DEFAULTS.vertical_search_px, MAX_DISPARITY_PX)
    alignment.right_view(left, moved(right, 6.0))
    assert alignment.off_rows
    for _ in range(2):
        alignment.right_view(left, right)
    assert not alignment.off_rows and alignment.applied is None


def test_a_rig_3_5_px_off_mows_on_where_it_used_to_stop(tmp_path: Path) -> None:
    # 3.5 px off: with the measurement off (to show what it does) SGBM's left-right check leaves too little
    # depth and every frame is unsure (the mower would stand still); resampled, every frame is sure and the
    # box at 9.3 m is found where the aligned rig finds it
    low = moved_recording(LADDER, tmp_path / "low", 3.5)
    off = Config()
    off.depth.vertical_check_frames = 0
    for config, sure in ((off, False), (Config(), True)):
        source = ReplaySource(str(low))
        perception = Perception(config, source.calibration)
        results = [perception.process(f) for f in source]
        perception.close()
        assert [r.confident for r in results] == [sure] * len(results)
    truth = json.loads((LADDER / "truth.json").read_text())[4][0]
    found = [o for o in results[4].obstacles if abs(o.bearing_deg - truth["bearing_deg"]) < 6.0]
    assert len(found) == 1 and found[0].distance_m == pytest.approx(truth["distance_m"], rel=0.06)
