"""Ground: the per-frame plane fit recovers slopes and pitch errors within bounds of the mount prior."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from camera.frames import Mount
from camera.mount_geometry import ground_points_to_camera
from camera.synthetic import Scene, oakd_calibration, render
from mowerd.config import Config, GroundConfig
from perception.depth import StereoDepth
from perception.geometry import GroundPlane, back_project
from perception.ground import GroundEstimator

MOUNT = Mount(0.35, 8.0, 0.0)


def _fit(scene: Scene, mount: Mount = MOUNT):  # type: ignore[no-untyped-def]
    calib = oakd_calibration(mount=mount)
    frame = render(scene, calib)
    cfg = Config()
    dm = StereoDepth(cfg.depth, calib).compute(frame.left_gray, frame.right_gray)  # type: ignore[arg-type]
    fit = GroundEstimator(cfg.ground, calib).estimate(back_project(dm.depth_m, calib), dm.valid)
    return frame, calib, fit


@pytest.mark.parametrize("pitch_error", [2.0, -2.0])
def test_pitch_error_is_recovered(pitch_error: float) -> None:
    true = Mount(MOUNT.height_m, MOUNT.pitch_deg + pitch_error)
    _, _, fit = _fit(Scene(mount=true, seed=11), MOUNT)
    assert fit.refined
    pitch, roll = fit.plane.pitch_roll_deg()
    assert pitch == pytest.approx(true.pitch_deg, abs=0.3)
    assert roll == pytest.approx(0.0, abs=0.3)
    assert fit.plane.offset_m == pytest.approx(true.height_m, abs=0.02)


def test_ten_degree_slope_is_followed() -> None:
    frame, calib, fit = _fit(Scene(ground_slope_deg=10.0, seed=12))
    assert fit.refined
    assert fit.plane.tilt_to_deg(GroundPlane.from_mount(MOUNT)) == pytest.approx(10.0, abs=1.0)
    # the true ground points (exact depth) are within 3 cm of the fitted plane out to 6 m
    assert frame.truth is not None and frame.truth.depth_m is not None
    z = frame.truth.depth_m
    pts = back_project(z, calib)[(z > 0) & (z < 6.0)]
    assert float(np.percentile(np.abs(fit.plane.height(pts)), 95)) < 0.03


def test_plane_outside_the_bounds_falls_back_to_the_prior() -> None:
    calib = oakd_calibration(mount=MOUNT)
    cfg = GroundConfig()
    # a "ground" tilted 30 degrees from the mount (say, a wall filling the view): not accepted
    rng = np.random.default_rng(3)
    g = np.c_[rng.uniform(-2, 2, 5000), rng.uniform(1, 6, 5000), np.zeros(5000)]
    pts = ground_points_to_camera(g, Mount(0.35, 38.0)).reshape(50, 100, 3).astype(np.float32)
    fit = GroundEstimator(cfg, calib).estimate(pts, np.ones((50, 100), dtype=bool))
    assert not fit.refined
    assert fit.plane.tilt_to_deg(GroundPlane.from_mount(MOUNT)) == pytest.approx(0.0, abs=1e-9)
    # the same points from the right mount are accepted and fitted exactly
    pts = ground_points_to_camera(g, Mount(0.33, 9.0)).reshape(50, 100, 3).astype(np.float32)
    fit = GroundEstimator(cfg, calib).estimate(pts, np.ones((50, 100), dtype=bool))
    assert fit.refined and fit.plane.pitch_roll_deg()[0] == pytest.approx(9.0, abs=1e-3)
    assert fit.plane.offset_m == pytest.approx(0.33, abs=1e-4)


def test_ransac_ignores_clutter_above_the_ground() -> None:
    # 40 % of the candidates are clutter 6-15 cm above a ground 4 degrees steeper than the mount says:
    # a plain least-squares fit through all of them would lift the plane by ~4 cm
    calib = oakd_calibration(mount=MOUNT)
    rng = np.random.default_rng(8)
    n_ground, n_clutter = 3000, 2000
    n = n_ground + n_clutter
    g = np.c_[rng.uniform(-2, 2, n), rng.uniform(1, 7, n), np.zeros(n)]
    g[n_ground:, 2] = rng.uniform(0.06, 0.15, n_clutter)
    true = Mount(0.35, 12.0)
    pts = ground_points_to_camera(g, true).reshape(50, 100, 3).astype(np.float32)
    cfg = GroundConfig()
    fit = GroundEstimator(cfg, calib).estimate(pts, np.ones((50, 100), dtype=bool))
    assert fit.refined
    assert fit.plane.pitch_roll_deg()[0] == pytest.approx(12.0, abs=0.1)
    assert fit.plane.offset_m == pytest.approx(0.35, abs=0.005)
    naive = GroundPlane.from_points(pts.reshape(-1, 3).astype(np.float64))
    assert abs(naive.offset_m - 0.35) > 0.02  # the clutter does pull a plain fit


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("foot_share", [0.09, 0.3])
def test_an_obstacles_foot_far_away_does_not_tilt_the_near_lawn(seed: int, foot_share: float) -> None:
    # a flat lawn seen at 0.5-2 m (0.3 cm of scatter, as a noisy camera's near lawn: the only ground it
    # matches) and the lower part of an obstacle 5 m ahead, 5-30 cm above the ground (9 % of the
    # candidates, or 30 % as a big box's on tuning seed 0's first ladder frame): a plane pitched 0.1-0.4
    # degrees up keeps the near lawn within the 3 cm tolerance and takes in the obstacle's foot, whose
    # tolerance has grown with range, so it has more inliers than the true ground (and at 30 % a lower
    # truncated squared residual too); every 0.1 degree is 1.7 cm of height at 10 m. Most candidates are
    # the lawn, and the median of their distances from the plane rules it out.
    calib = oakd_calibration(mount=MOUNT)
    rng = np.random.default_rng(seed)
    n_lawn = 64000  # (the fit samples every 4th pixel both ways: 4000 of them, and of the foot's)
    n_foot = round(n_lawn * foot_share / (1.0 - foot_share))
    lawn = np.c_[rng.uniform(-1, 1, n_lawn), rng.uniform(0.5, 2.0, n_lawn), rng.normal(0, 0.003, n_lawn)]
    foot = np.c_[rng.uniform(-0.3, 0.3, n_foot), rng.uniform(5.0, 5.4, n_foot), rng.uniform(0.05, 0.30, n_foot)]
    pts = ground_points_to_camera(rng.permutation(np.vstack([lawn, foot])), MOUNT)
    cols = 400
    rows = pts.shape[0] // cols
    grid = pts[: rows * cols].reshape(rows, cols, 3).astype(np.float32)
    fit = GroundEstimator(GroundConfig(), calib).estimate(grid, np.ones((rows, cols), dtype=bool))
    assert fit.refined
    assert fit.plane.tilt_to_deg(GroundPlane.from_mount(MOUNT)) < 0.05
    assert fit.plane.offset_m == pytest.approx(MOUNT.height_m, abs=0.003)


def test_the_resolvable_range_follows_the_frames_own_scatter() -> None:
    # the height error at a range is the ground's own scatter there, or the disparity model beyond the
    # farthest range with ground: more scatter, a shorter resolvable range; past it only a tall obstacle counts
    calib = oakd_calibration(mount=MOUNT)
    cfg = Config()
    frame = render(Scene(seed=21), calib)
    dm = StereoDepth(cfg.depth, calib).compute(frame.left_gray, frame.right_gray)  # type: ignore[arg-type]
    est = GroundEstimator(cfg.ground, calib)
    fit = est.estimate(back_project(dm.depth_m, calib), dm.valid)
    assert fit.disparity_sd_px > 0 and fit.height_sd_by_range is not None
    clear = est.resolvable_range_m(fit)
    assert 2.0 < clear < float("inf")
    far = clear * 1.2
    assert est.resolves(far, 0.5, fit) and not est.resolves(far, cfg.ground.min_height_m + 0.001, fit)
    # a lawn whose ground scatters 1 cm at every range resolves the band (3 sd = 5 cm) nowhere short of
    # where the scatter reaches 1.67 cm; twice the scatter, half the range
    edges = np.arange(1.0, 9.0)
    smooth = replace(fit, height_sd_by_range=(edges, 0.002 * edges), disparity_sd_px=0.0)
    rough = replace(fit, height_sd_by_range=(edges, 0.004 * edges), disparity_sd_px=0.0)
    assert est.resolvable_range_m(smooth) == pytest.approx(8.0, abs=0.3)
    assert est.resolvable_range_m(rough) == pytest.approx(4.0, abs=0.3)
    # beyond the last bin with ground the error grows with range (the disparity model)
    assert est.height_error_m(fit, 20.0) > est.height_error_m(fit, 15.0) > 0
