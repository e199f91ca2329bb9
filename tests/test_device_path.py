"""The perception on the OAK's own depth (emulated StereoDepth): sizes without host-SGBM corrections,
and the zone nearer than the minimum range reported as unknown."""

from __future__ import annotations

import dataclasses

import pytest

from camera.device_depth import DEVICE_MASK_FAT_PX, DeviceDepthEmulator, StereoDepthSettings
from camera.frames import Mount, StereoFrame
from camera.synthetic import Box, Scene, oakd_calibration, render
from mowerd.config import Config
from perception.pipeline import Perception
from perception.result import FrameResult
from protocol import encode

MOUNT = Mount(0.35, 8.0)
CAL = oakd_calibration(mount=MOUNT)


@pytest.fixture(scope="module")
def perception() -> Perception:
    cfg = Config()
    cfg.pedestrians.detector = "none"
    return Perception(cfg, CAL)


def device(frame: StereoFrame) -> StereoFrame:
    return DeviceDepthEmulator(StereoDepthSettings(), CAL).apply(frame)


def box_frame(distance: float, width: float, height: float, texture: str = "brick") -> StereoFrame:
    depth = 0.1 if width < 0.1 else 0.4
    return render(Scene((Box.at_distance(distance, 0.1, width, depth, height, texture=texture),), seed=3), CAL)


@pytest.mark.parametrize(("distance", "texture"), [(2.0, "cardboard"), (5.0, "brick")])
def test_the_paper_box_on_device_depth_has_its_size(perception: Perception, distance: float, texture: str) -> None:
    """No host-SGBM fattening is taken off device depth: the device's own (measured) is. Before: 0.554 m."""
    frame = device(box_frame(distance, 0.589, 0.558, texture))
    assert frame.truth is not None
    (ob,) = perception.process(frame).obstacles
    truth = frame.truth.obstacles[0]
    assert ob.width_m == pytest.approx(truth.width_m, abs=0.03)
    assert ob.height_m == pytest.approx(truth.height_m, abs=0.03)


def test_a_thin_post_keeps_a_positive_width_and_height(perception: Perception) -> None:
    """A 3 cm post: the host-SGBM correction on device depth made such widths negative (-0.017 m on a street)."""
    frame = device(box_frame(3.0, 0.03, 0.6))
    (ob,) = perception.process(frame).obstacles
    assert 0.0 < ob.width_m < 0.06 and 0.5 < ob.height_m < 0.7
    # even on exact depth (no fattening at all, so the device's correction takes too much) both stay > 0
    assert frame.truth is not None and frame.truth.depth_m is not None
    exact = dataclasses.replace(frame, depth_m=frame.truth.depth_m)
    for ob in perception.process(exact).obstacles:
        assert ob.width_m > 0 and ob.height_m > 0
    assert set(DEVICE_MASK_FAT_PX) == {0, 3, 5, 7}


def sectors(result: FrameResult) -> list[int]:
    return encode.obstacle_sectors_cm(result, CAL, Config().link)


def test_nearer_than_the_minimum_range_is_unknown_never_clear(perception: Perception) -> None:
    """A box 25 cm ahead, nearer than the device's 95 px search (35 cm): its random depth is no obstacle
    and no clear view; the sectors in front of it are UINT16_MAX."""
    frame = device(box_frame(0.25, 0.3, 0.5))
    result = perception.process(frame)
    assert result.near_unknown is not None and result.near_unknown.sum() > 40
    cols = result.near_unknown.nonzero()[0]
    values = sectors(result)
    hit = [k for k, (u0, u1) in enumerate(encode.sector_columns(CAL, CAL.width)) if u0 <= cols.mean() < u1]
    assert values[hit[0]] == encode.UINT16_MAX
    assert sum(v == encode.UINT16_MAX for v in values) >= 5
    # 40 cm: nearer than depth.min_range_m (50 cm) though the device measures it
    assert perception.process(device(box_frame(0.4, 0.3, 0.5))).near_unknown.any()  # type: ignore[union-attr]


@pytest.mark.parametrize("scene", [Scene(()), Scene((), ground_slope_deg=10.0)])
def test_a_lawn_has_no_near_zone(perception: Perception, scene: Scene) -> None:
    for seed in range(2):
        result = perception.process(device(render(dataclasses.replace(scene, seed=seed, mount=MOUNT), CAL)))
        assert result.near_unknown is not None and not result.near_unknown.any()
        assert encode.UINT16_MAX not in sectors(result)[10:62]
