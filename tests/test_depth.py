"""Depth: disparity range from the calibration, confidence filter, sub-pixel face refinement."""

from __future__ import annotations

import numpy as np
import pytest

from camera.frames import Calibration, Mount
from camera.synthetic import Scene, oakd_calibration, render
from mowerd.config import DepthConfig
from mowerd.errors import ConfigError
from perception.depth import StereoDepth, num_disparities, refine_face_disparity

H, W = 120, 260  # SGBM leaves the first num_disparities (80) columns unknown


def _calib(width: int = W, height: int = H, fx: float = 441.25, baseline: float = 0.075) -> Calibration:
    return Calibration(width, height, fx, fx, (width - 1) / 2, (height - 1) / 2, baseline, Mount(0.35))


def test_num_disparities_follows_the_calibration() -> None:
    assert num_disparities(_calib(), 0.5) == 80  # 441.25 * 0.075 / 0.5 = 66.2 -> 80
    assert num_disparities(_calib(baseline=0.15), 0.5) == 144  # 132.4 -> 144
    assert num_disparities(_calib(1280, 800, fx=882.5), 0.5) == 144
    assert num_disparities(_calib(), 1.0) == 48  # 33.1 -> 48
    with pytest.raises(ConfigError, match="min_range_m"):
        num_disparities(_calib(), 0.0)


def _band_limited_pair(disparity: float, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A fronto-parallel textured plane: an exact sum of sinusoids, the left view shifted by ``disparity``."""
    rng = np.random.default_rng(seed)
    k = 200
    kx = rng.uniform(-0.3, 0.3, k) * 2 * np.pi
    ky = rng.uniform(-0.3, 0.3, k) * 2 * np.pi
    ph = rng.uniform(0, 2 * np.pi, k)
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)

    def img(shift: float) -> np.ndarray:
        acc = np.zeros((H, W))
        for a, b, p in zip(kx, ky, ph, strict=True):
            acc += np.cos(a * (xs + shift) + b * ys + p)
        return acc

    left, right = img(-disparity), img(0.0)
    s = 40.0 / left.std()
    noise = rng.normal(0.0, 2.0, (2, H, W))
    return (
        np.clip(left * s + 128 + noise[0], 0, 255).astype(np.uint8),
        np.clip(right * s + 128 + noise[1], 0, 255).astype(np.uint8),
    )


@pytest.mark.parametrize("true_d", [3.25, 3.625, 6.4])
def test_face_refinement_removes_pixel_locking(true_d: float) -> None:
    cfg = DepthConfig()
    left, right = _band_limited_pair(true_d)
    dm = StereoDepth(cfg, _calib()).compute(left, right)
    roi = dm.disparity_px[30:90, 110:240]
    assert (roi > 0).mean() > 0.95
    sgbm_err = abs(float(np.median(roi[roi > 0])) - true_d)
    vv, uu = np.mgrid[30:90, 110:240]
    ok = roi > 0
    fit = refine_face_disparity(left, right, uu[ok].astype(float), vv[ok].astype(float), roi[ok].astype(float), cfg)
    assert fit is not None
    err = abs(fit.c - true_d)
    assert err < 0.03, f"refined {fit.c:.4f} for {true_d}"
    assert err <= sgbm_err + 0.005
    assert abs(fit.coef[0]) < 0.002 and abs(fit.coef[1]) < 0.002  # a fronto-parallel plane (PlaneModel)


def test_textureless_regions_get_no_depth() -> None:
    cfg = DepthConfig()
    rng = np.random.default_rng(2)
    flat = np.clip(150 + rng.normal(0, 2.0, (H, W)), 0, 255).astype(np.uint8)
    flat2 = np.clip(150 + rng.normal(0, 2.0, (H, W)), 0, 255).astype(np.uint8)
    dm = StereoDepth(cfg, _calib()).compute(flat, flat2)
    assert dm.valid.mean() < 0.01  # flat paint: an honest 0, not invented depth


def test_rendered_lawn_depth_is_accurate_and_sky_is_unknown() -> None:
    calib = oakd_calibration(mount=Mount(0.35, 8.0))
    frame = render(Scene(seed=4), calib)
    assert frame.right is not None and frame.truth is not None and frame.truth.depth_m is not None
    dm = StereoDepth(DepthConfig(), calib).compute(frame.left_gray, frame.right_gray)  # type: ignore[arg-type]
    truth = frame.truth.depth_m
    sky = truth == 0
    assert sky.mean() > 0.1
    assert dm.valid[sky].mean() < 0.01
    near = (truth > 0) & (truth < 6.0) & dm.valid
    assert near.sum() > 0.3 * ((truth > 0) & (truth < 6.0)).sum()
    rel = np.abs(dm.depth_m[near] - truth[near]) / truth[near]
    assert float(np.median(rel)) < 0.02


def test_device_depth_keeps_range_limits() -> None:
    cfg = DepthConfig()
    sd = StereoDepth(cfg, _calib())
    z = np.array([[0.1, 1.0, 5.0, 20.0, np.nan]], dtype=np.float32)
    dm = sd.from_device_depth(z)
    np.testing.assert_array_equal(dm.valid, [[False, True, True, False, False]])
    assert dm.disparity_px[0, 1] == pytest.approx(441.25 * 0.075)


def test_bad_sgbm_settings_name_the_field() -> None:
    with pytest.raises(ConfigError, match="depth.sgbm_mode"):
        StereoDepth(DepthConfig(sgbm_mode="bm"), _calib())
    with pytest.raises(ConfigError, match="depth.block_size_px"):
        StereoDepth(DepthConfig(block_size_px=4), _calib())


def test_left_band_gets_depth_when_padded() -> None:
    calib = oakd_calibration(mount=Mount(0.35, 8.0))
    frame = render(Scene(seed=5), calib)
    assert frame.truth is not None and frame.truth.depth_m is not None
    truth = frame.truth.depth_m
    band = (slice(200, None), slice(0, 80))  # the lawn in the leftmost num_disparities columns
    unpadded = StereoDepth(DepthConfig(pad_left=False), calib).compute(frame.left_gray, frame.right_gray)  # type: ignore[arg-type]
    padded = StereoDepth(DepthConfig(), calib).compute(frame.left_gray, frame.right_gray)  # type: ignore[arg-type]
    assert not unpadded.valid[band].any()
    ok = padded.valid[band] & (truth[band] > 0)
    assert ok.mean() > 0.3
    rel = np.abs(padded.depth_m[band][ok] - truth[band][ok]) / truth[band][ok]
    assert float(np.median(rel)) < 0.02


def test_downscaled_sgbm_gives_full_size_depth() -> None:
    calib = oakd_calibration(1280, 800, mount=Mount(0.35, 8.0))
    frame = render(Scene(seed=6), calib, supersample=1)
    assert frame.truth is not None and frame.truth.depth_m is not None
    sd = StereoDepth(DepthConfig(sgbm_downscale=2), calib)
    assert sd.num_disparities == 80  # 882.5 * 0.075 / 0.5 / 2 = 66.2 -> 80
    dm = sd.compute(frame.left_gray, frame.right_gray)  # type: ignore[arg-type]
    assert dm.depth_m.shape == (800, 1280)
    truth = frame.truth.depth_m
    near = dm.valid & (truth > 0) & (truth < 6.0)
    assert near.sum() > 0.3 * ((truth > 0) & (truth < 6.0)).sum()
    assert float(np.median(np.abs(dm.depth_m[near] - truth[near]) / truth[near])) < 0.02
