"""The pipeline: stage structure, on-device depth input, colour frames, the unsure (covered lens) case."""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hil_recording import write_person_passing_recording

from bench.accuracy import match
from camera.frames import Mount, StereoFrame
from camera.replay import ReplaySource
from camera.synthetic import Box, Scene, oakd_calibration, render
from mowerd.config import Config
from mowerd.errors import ConfigError
from perception.noise import noise_sigma
from perception.pedestrians.stage import PedestrianStages
from perception.pipeline import FrameContext, Perception
from perception.result import FrameResult, Obstacle

MOUNT = Mount(0.35, 8.0, 0.0)
BOX = Box.at_distance(3.17, 0.3, 0.589, 0.4, 0.558, texture="cardboard")


@pytest.fixture(scope="module")
def frame() -> StereoFrame:
    return render(Scene((BOX,), seed=21, color=True), oakd_calibration(mount=MOUNT))


def test_colour_stereo_pair_gives_the_box_and_a_depth_map(frame: StereoFrame) -> None:
    assert frame.left.ndim == 3
    res = Perception(Config(), frame.calibration).process(frame)
    assert res.depth_m is not None and res.depth_m.dtype == np.float32
    assert res.depth_m.shape == (frame.calibration.height, frame.calibration.width)
    assert res.confident
    assert {"depth", "ground", "obstacles"} <= set(res.stage_ms)
    assert res.latency_ms >= sum(res.stage_ms[k] for k in ("depth", "ground", "obstacles"))
    assert frame.truth is not None
    ob = match(res.obstacles, frame.truth.obstacles[0])
    assert ob is not None and ob.id >= 1
    assert ob.distance_m == pytest.approx(frame.truth.obstacles[0].distance_m, rel=0.03)
    js = res.to_json()
    assert js["nearest_m"] == pytest.approx(min(o.distance_m for o in res.obstacles), abs=1e-3)


def test_on_device_depth_skips_sgbm(frame: StereoFrame) -> None:
    assert frame.truth is not None and frame.truth.depth_m is not None
    device = StereoFrame(frame.index, frame.timestamp_ns, frame.left, None, frame.calibration,
                         depth_m=frame.truth.depth_m.copy())
    res = Perception(Config(), frame.calibration).process(device)
    ob = match(res.obstacles, frame.truth.obstacles[0])
    assert ob is not None
    t = frame.truth.obstacles[0]
    assert ob.distance_m == pytest.approx(t.distance_m, rel=0.02)
    assert ob.height_m == pytest.approx(t.height_m, abs=0.06)
    z = frame.truth.depth_m
    in_range = (z > 0) & (z <= Config().depth.max_range_m)
    assert res.depth_m is not None and np.array_equal(res.depth_m > 0, in_range)  # no SGBM holes or inventions


def test_covered_lens_is_unsure() -> None:
    calib = oakd_calibration(mount=MOUNT)
    rng = np.random.default_rng(0)
    dark = np.clip(rng.normal(8, 2, (2, calib.height, calib.width)), 0, 255).astype(np.uint8)
    res = Perception(Config(), calib).process(StereoFrame(0, 0, dark[0], dark[1], calib))
    assert not res.confident
    assert res.obstacles == []


def test_a_stage_can_be_inserted(frame: StereoFrame) -> None:
    p = Perception(Config(), frame.calibration)
    seen: list[int] = []

    def count(ctx: FrameContext) -> None:
        seen.append(len(ctx.obstacles))

    p.insert_stage("count", count, after="obstacles")
    names = [n for n, _ in p.stages]
    assert names.index("count") == names.index("obstacles") + 1
    res = p.process(frame)
    assert seen == [len(res.obstacles)] and "count" in res.stage_ms
    with pytest.raises(ValueError):
        p.insert_stage("x", count, after="nope")


def test_config_mount_override_is_applied(frame: StereoFrame) -> None:
    cfg = Config()
    cfg.camera.mount_pitch_deg = 2.0
    p = Perception(cfg, frame.calibration)
    assert p.calibration.mount == Mount(MOUNT.height_m, 2.0, 0.0)


def test_the_person_detector_runs_beside_the_stereo_bands_and_both_branches_agree(frame: StereoFrame) -> None:
    banded = Perception(Config(), frame.calibration)
    # the workers match the lower band and run the whole-frame SSD's windows: the perception thread
    # waits for the band after its own and for the SSD only after the obstacles
    assert [n for n, _ in banded.stages][:3] == ["depth_start", "pedestrians_start", "depth"]
    assert banded.first_band_share is None  # auto: an even split
    assert banded.worker._max_workers == 1  # the other band (the detector's windows have a thread of their own)
    whole_cfg = Config()
    whole_cfg.depth.bands = 1
    whole_cfg.pedestrians.concurrent = False
    whole = Perception(whole_cfg, frame.calibration)
    assert "pedestrians_start" not in [n for n, _ in whole.stages]
    more_cfg = Config()
    more_cfg.depth.bands = 4
    more_cfg.depth.first_band_share = 0.4
    more = Perception(more_cfg, frame.calibration)
    assert more.first_band_share == 0.4 and more.worker._max_workers == 3
    more.close()
    a, b = banded.process(frame), whole.process(frame)
    banded.close()
    assert len(a.obstacles) == len(b.obstacles) == 1
    assert a.obstacles[0].distance_m == pytest.approx(b.obstacles[0].distance_m, rel=0.005)
    assert a.obstacles[0].height_m == pytest.approx(b.obstacles[0].height_m, abs=0.01)
    with pytest.raises(RuntimeError):  # closed: the worker takes no more frames
        banded.process(frame)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread nice values are Linux's")
def test_the_person_detector_runs_below_the_stereo_priority(frame: StereoFrame) -> None:
    # the SSD's windows (the production default, concurrent) run on a thread of their own, worker_nice
    # levels below the thread that processes the frames; the stereo's band worker stays at its level
    before = set(threading.enumerate())
    perception = Perception(Config(), frame.calibration)
    try:
        result = perception.process(frame)
        started = [t for t in threading.enumerate() if t not in before]
        nice = {t.name: os.getpriority(os.PRIO_PROCESS, t.native_id or 0) for t in started}
    finally:
        perception.close()
    assert len(result.obstacles) == 1
    mine = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    assert nice == {"perception-worker_0": mine,
                    "perception-people_0": min(19, mine + Config().pedestrians.worker_nice)}
    assert not [t for t in started if t.is_alive()]  # closed with the perception


def test_the_reported_obstacles_are_handed_out_before_the_person_detector_and_match_the_result(
    tmp_path: Path,
) -> None:
    """``process(frame, on_obstacles)``: on a pedestrian passing (the real SSD), every frame hands out its
    obstacles before the "pedestrians" stage, and they are the ones the complete frame reports."""
    recording = tmp_path / "passing"
    write_person_passing_recording(recording, clear=3, person=7)
    source = ReplaySource(str(recording))
    perception = Perception(Config(), source.calibration)
    early_frames, pedestrian_frames = 0, 0
    for frame in source:
        told: list[FrameResult] = []
        result = perception.process(frame, told.append)
        assert len(told) <= 1
        pedestrian_frames += any(o.pedestrian for o in result.obstacles)
        if not told:
            continue
        early_frames += 1
        partial = told[0]
        assert "obstacles_ready" not in partial.stage_ms and "pedestrians" not in partial.stage_ms
        assert {"depth", "obstacles", "tracking"} <= set(partial.stage_ms)
        assert partial.latency_ms <= result.latency_ms and not partial.stop
        assert (partial.frame, partial.timestamp_ns, partial.confident, partial.range_m) == (
            result.frame, result.timestamp_ns, result.confident, result.range_m)
        assert [(o.id, o.distance_m, o.bearing_min_deg, o.bearing_max_deg) for o in partial.obstacles] == [
            (o.id, o.distance_m, o.bearing_min_deg, o.bearing_max_deg) for o in result.obstacles]
        assert not any(o.pedestrian for o in partial.obstacles)  # copies, taken before the labels
    perception.close()
    assert pedestrian_frames >= 4 and early_frames >= len(source) - 1


def _outcome(result: FrameResult) -> tuple[object, ...]:
    """What a frame's result says (all but its timings)."""
    return (result.frame, result.timestamp_ns, result.stop, result.confident, result.range_m,
            [(o.id, o.distance_m, o.bearing_deg, o.width_m, o.height_m, o.bbox, o.confidence, o.pedestrian)
             for o in result.obstacles],
            None if result.near_unknown is None else result.near_unknown.tolist())


def test_the_stream_begins_each_frame_ahead_and_gives_what_frame_by_frame_gives(tmp_path: Path) -> None:
    """``process_stream`` (the replay's loop) begins the next frame's bands and SSD windows before this
    frame's obstacles and detection: on a pedestrian passing (the real SSD, production defaults) the
    results are those of ``process`` frame by frame, depth maps and all."""
    recording = tmp_path / "passing"
    write_person_passing_recording(recording, clear=2, person=5)
    source = ReplaySource(str(recording))
    frames = list(source)
    by_frame = Perception(Config(), source.calibration)
    expected = [by_frame.process(f) for f in frames]
    by_frame.close()
    streamed = Perception(Config(), source.calibration)
    taken: list[StereoFrame] = []
    begun: list[int] = []  # the frames whose depth had begun when each frame's obstacle stage ran
    streamed.insert_stage("watch", lambda ctx: begun.append(len(taken)), after="obstacles")

    def take() -> Iterator[StereoFrame]:
        for f in frames:
            taken.append(f)
            yield f

    got = list(streamed.process_stream(take()))
    streamed.close()
    assert [_outcome(r) for r in got] == [_outcome(r) for r in expected]
    assert any(o.pedestrian for r in got for o in r.obstacles) and any(r.stop for r in got)
    for a, b in zip(got, expected, strict=True):
        assert a.depth_m is not None and b.depth_m is not None and np.array_equal(a.depth_m, b.depth_m)
    # the frame after this one was taken (and begun) before this one's obstacles: all but the last
    assert begun == [min(i + 2, len(frames)) for i in range(len(frames))]


def test_a_frame_that_fails_in_the_stream_fails_after_the_frame_before_it_is_given(frame: StereoFrame) -> None:
    """Beginning a frame ahead must lose nothing: the frame before it still gets its result, then the
    bad frame's error is raised in its own turn."""
    wrong = StereoFrame(1, 100_000_000, frame.left, frame.right[:-8], frame.calibration)  # right view cut short
    perception = Perception(Config(), frame.calibration)
    stream = perception.process_stream([frame, wrong])
    first = next(stream)
    assert first.frame == frame.index and len(first.obstacles) == 1
    with pytest.raises(ConfigError, match="differ"):
        next(stream)
    perception.close()


def obstacle(distance_m: float, confidence: float, pedestrian: bool = False) -> Obstacle:
    return Obstacle(id=0, distance_m=distance_m, bearing_deg=0.0, width_m=0.5, height_m=0.5, bbox=(300, 150, 40, 60),
                    confidence=confidence, pedestrian=pedestrian)


@pytest.mark.parametrize("detector", ["ssd", "none"])
def test_a_weak_first_sighting_waits_for_the_detector_only_when_there_is_one(detector: str) -> None:
    """A blob too weak to be reported on its own is reported when the detector labels it a pedestrian:
    with a detector its frame's obstacles are not known before the detection; without one they are."""
    cfg = Config()
    cfg.pedestrians.detector = detector
    stages = PedestrianStages(cfg, oakd_calibration())
    strong, weak = obstacle(4.0, 1.0), obstacle(6.0, 0.4)
    stages.tracker.associate([strong, weak], 0)
    reported = stages.reported_before_detection([strong, weak])
    assert reported == (None if detector == "ssd" else [strong])
    stages.tracker.label([strong, weak])
    # the next frame: the weak blob's track has gathered the evidence (0.8 >= 0.75)
    strong2, weak2 = obstacle(4.0, 1.0), obstacle(6.0, 0.4)
    stages.tracker.associate([strong2, weak2], 100_000_000)
    assert stages.reported_before_detection([strong2, weak2]) == [strong2, weak2]


def test_a_confirmed_pedestrian_track_is_reported_before_the_detection() -> None:
    stages = PedestrianStages(Config(), oakd_calibration())
    for i in range(2):  # two frames with the label: a confirmed pedestrian track (confirm_frames 2)
        stages.tracker.update([obstacle(3.0, 0.2, pedestrian=True)], i * 100_000_000)
    legs = obstacle(3.0, 0.2)  # legs only: weak, the detector may not fire
    stages.tracker.associate([legs], 200_000_000)
    assert stages.tracker.evidence(legs.id) < Config().obstacles.min_evidence
    assert stages.reported_before_detection([legs]) == [legs]


def test_no_blas_worker_spins_beside_the_perception_after_its_linear_algebra(frame: StereoFrame) -> None:
    """After the frame's noise covariance (a BLAS product), SGBM runs on this thread alone: no other
    thread of the process burns CPU meanwhile.  (OpenBLAS's workers busy-wait ~0.1 s after each call:
    before ``perception.blas_threads`` one of them took as much CPU as SGBM itself, a whole second core.)
    CPU time, not wall time: a loaded machine slows both threads alike."""
    perception = Perception(Config(), frame.calibration)  # sets the process's BLAS threads
    try:
        matcher = perception.stereo.matcher()
        assert frame.right_gray is not None
        noise_sigma(frame.left_gray)
        matcher.compute(frame.left_gray, frame.right_gray)  # warm-up
        own = other = 0.0
        for _ in range(5):
            p0, t0 = time.process_time(), time.thread_time()
            noise_sigma(frame.left_gray)
            matcher.compute(frame.left_gray, frame.right_gray)
            p1, t1 = time.process_time(), time.thread_time()
            own += t1 - t0
            other += (p1 - p0) - (t1 - t0)
    finally:
        perception.close()
    assert other < 0.2 * own, (other, own)
