"""The pipeline: stage structure, on-device depth input, colour frames, the unsure (covered lens) case."""

from __future__ import annotations

import numpy as np
import pytest

from bench.accuracy import match
from camera.frames import Mount, StereoFrame
from camera.synthetic import Box, Scene, oakd_calibration, render
from mowerd.config import Config
from perception.pipeline import FrameContext, Perception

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
    assert banded.worker._max_workers == 2  # the other band, and the detector's windows
    whole_cfg = Config()
    whole_cfg.depth.bands = 1
    whole_cfg.pedestrians.concurrent = False
    whole = Perception(whole_cfg, frame.calibration)
    assert "pedestrians_start" not in [n for n, _ in whole.stages]
    more_cfg = Config()
    more_cfg.depth.bands = 4
    more_cfg.depth.first_band_share = 0.4
    more = Perception(more_cfg, frame.calibration)
    assert more.first_band_share == 0.4 and more.worker._max_workers == 4
    more.close()
    a, b = banded.process(frame), whole.process(frame)
    banded.close()
    assert len(a.obstacles) == len(b.obstacles) == 1
    assert a.obstacles[0].distance_m == pytest.approx(b.obstacles[0].distance_m, rel=0.005)
    assert a.obstacles[0].height_m == pytest.approx(b.obstacles[0].height_m, abs=0.01)
    with pytest.raises(RuntimeError):  # closed: the worker takes no more frames
        banded.process(frame)
