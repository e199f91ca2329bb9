"""The StereoDepth emulator (``camera.device_depth``): the device's properties, measured on rendered pairs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from camera.device_depth import DeviceDepthEmulator, StereoDepthSettings
from camera.frames import StereoFrame
from camera.source import open_source
from camera.synthetic import Box, Scene, oakd_calibration, render
from mowerd.errors import ConfigError

CAL = oakd_calibration()


def true_disparity(frame: StereoFrame) -> np.ndarray:
    assert frame.truth is not None and frame.truth.depth_m is not None
    z = frame.truth.depth_m
    return np.where(z > 0, CAL.fx * CAL.baseline_m / np.maximum(z, 1e-6), 0.0)


@pytest.fixture(scope="module")
def box_frame() -> StereoFrame:
    return render(Scene((Box.at_distance(1.5, 0.0, 0.589, 0.4, 0.558),)), CAL)


def disparity(frame: StereoFrame, **settings: object) -> np.ndarray:
    assert frame.right is not None and frame.truth is not None
    emulator = DeviceDepthEmulator(StereoDepthSettings(**settings), CAL)  # type: ignore[arg-type]
    return emulator.disparity(frame.left, frame.right, frame.truth.depth_m)


@pytest.mark.parametrize(("settings", "step"), [({}, 1 / 8), ({"subpixel_bits": 4}, 1 / 16), ({"subpixel": False}, 1.0)])
def test_disparity_is_quantised_to_the_subpixel_step(box_frame: StereoFrame, settings: dict[str, object], step: float) -> None:
    d = disparity(box_frame, **settings)
    valid = d[d > 0]
    assert valid.size > 0.4 * d.size  # (the sky, a third of the view, has none)
    steps = valid / step
    assert np.array_equal(steps, np.rint(steps))
    # and the grid is used, not only whole pixels
    assert np.unique(np.round(steps % (1 / step), 6)).size == round(1 / step) if step < 1 else True
    assert StereoDepthSettings(**settings).step_px == step  # type: ignore[arg-type]


def test_depth_is_uint16_millimetres_of_the_quantised_disparity(box_frame: StereoFrame) -> None:
    assert box_frame.right is not None
    em = DeviceDepthEmulator(StereoDepthSettings(), CAL)
    mm = em.depth_mm(box_frame.left, box_frame.right)
    d = em.disparity(box_frame.left, box_frame.right)
    assert mm.dtype == np.uint16 and mm.shape == (CAL.height, CAL.width)
    far = CAL.fx * CAL.baseline_m / 65.535  # beyond what 16-bit millimetres hold: unknown
    assert np.array_equal(mm == 0, d < far)
    ok = d >= far
    assert np.array_equal(mm[ok], np.rint(CAL.fx * CAL.baseline_m * 1000.0 / d[ok]).astype(np.uint16))
    # depth steps at the box (1.5 m, ~22 px): one 1/8 px step is ~9 mm there
    bx, by, bw, bh = box_frame.truth.obstacles[0].bbox  # type: ignore[union-attr]
    values = np.unique(mm[by + 20 : by + bh - 20, bx + 20 : bx + bw - 20])
    gaps = np.diff(values[values > 0]).astype(float)
    assert gaps.min() >= 8


def test_the_lr_check_leaves_holes_where_the_matches_were_wrong(box_frame: StereoFrame) -> None:
    truth = true_disparity(box_frame)
    on = disparity(box_frame, median_px=0)
    off = disparity(box_frame, median_px=0, lr_check=False)
    holes = (off > 0) & (on == 0)
    assert holes.sum() > 0.01 * on.size
    # the pixels the check removed were mostly wrong; the ones it kept mostly right
    wrong = np.abs(off - truth) > 1.0
    assert wrong[holes].mean() > 0.5
    assert wrong[(on > 0) & (truth > 0)].mean() < 0.1
    # a stricter threshold removes more
    assert (disparity(box_frame, median_px=0, lr_threshold_px=1) > 0).sum() < (on > 0).sum()


def small_blobs(mask: np.ndarray, below_px: int = 10) -> int:
    labels, _ = ndimage.label(mask)
    return int((np.bincount(labels.ravel())[1:] < below_px).sum())


def test_the_7x7_median_takes_out_specks_and_pinholes(box_frame: StereoFrame) -> None:
    """The median (holes included, as the device's) removes islands of disparity and of holes smaller than
    its majority; measured with it off: 321 islands of < 10 px, 743 such pinholes, 10330 outlier pixels."""
    off = disparity(box_frame, median_px=0)
    on = disparity(box_frame, median_px=7)
    assert small_blobs(on > 0) < 0.1 * small_blobs(off > 0)
    assert small_blobs(on == 0) < 0.1 * small_blobs(off == 0)

    def outliers(d: np.ndarray) -> int:  # pixels more than 1 px off their 3x3 neighbourhood's median
        return int(((d > 0) & (np.abs(d - ndimage.median_filter(d, size=3)) > 1.0)).sum())

    assert outliers(on) < 0.5 * outliers(off)


def test_below_the_minimum_depth_the_device_gives_wrong_depth_not_none() -> None:
    """0.25 m is nearer than the 95 px search reaches (0.35 m at 640x400): most pixels get a depth, all wrong
    (the stand-in matcher alone would leave 70 % holes there: the device's random values are modelled)."""
    s = StereoDepthSettings()
    assert s.min_depth_m(CAL) == pytest.approx(CAL.fx * CAL.baseline_m / 95)
    frame = render(Scene((Box.at_distance(0.25, 0.0, 1.2, 0.4, 1.0, texture="brick"),)), CAL)
    truth = true_disparity(frame)
    near = truth > 100
    assert near.mean() > 0.25
    d = disparity(frame)
    assert (d[near] > 0).mean() > 0.3  # not only holes (the weakly textured third of the wall has none) ...
    assert (np.abs(d[near] - truth[near]) > 5).mean() > 0.95  # ... but wrong depth
    # extended disparity (search 0..190) reaches it
    ext = disparity(frame, extended_disparity=True)
    assert StereoDepthSettings(extended_disparity=True).min_depth_m(CAL) == pytest.approx(s.min_depth_m(CAL) / 2, rel=0.01)
    seen = near & (np.arange(CAL.width)[None, :] >= truth + 3)  # (the leftmost columns have no match in the right view)
    measured = seen & (ext > 0)
    assert measured.sum() > 0.25 * seen.sum()
    assert (np.abs(ext[measured] - truth[measured]) < 0.05 * truth[measured]).mean() > 0.8


def test_flat_surfaces_fall_under_the_confidence_threshold() -> None:
    frame = render(Scene(()), CAL)
    sky = frame.truth.depth_m == 0  # type: ignore[union-attr]
    assert (disparity(frame)[sky] > 0).mean() < 0.05
    assert (disparity(frame, confidence_threshold=255)[sky] > 0).mean() > 0.5


def test_a_source_option_on_synthetic_and_replay(tmp_path: object) -> None:
    src = open_source("synthetic:demo?width=160&height=100&supersample=1&frames=1&depth=device")
    (frame,) = list(src)
    assert frame.depth_m is not None and frame.right is not None and frame.depth_m.dtype == np.float32
    assert src.stereo_settings is not None and src.stereo_settings["median_px"] == 7
    with pytest.raises(ConfigError, match="parameter 'depth' must be one of device, host"):
        open_source("synthetic:demo?depth=fast")
    with pytest.raises(ConfigError, match="stereo_subpixel_bits: expected 3, 4 or 5"):
        StereoDepthSettings(subpixel_bits=6)
