"""Depth: disparity range from the calibration, confidence filter, sub-pixel face refinement."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pytest

from camera.frames import Calibration, Mount
from camera.synthetic import Box, Scene, oakd_calibration, render
from mowerd.config import DepthConfig
from mowerd.errors import ConfigError, DisparityRangeError
from perception.depth import (
    PointSampler,
    StereoDepth,
    UprightModel,
    band_rows,
    disagrees_with_neighbours,
    enclosed_by_agreement,
    num_disparities,
    out_of_order_in_right_view,
    refine_face_disparity,
)
from perception.geometry import GroundPlane
from perception.noise import noise_texture_quantile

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
    # a search wider than the image: nothing that near is in both views, and SGBM's cost volume would
    # be tens of GB (a fuzzed calibration.json with a 46 m baseline asked for 8128 disparities at 128 px)
    with pytest.raises(DisparityRangeError, match=r"baseline_m 46 m put 8119 px .* width \(128 px\)"):
        num_disparities(_calib(128, 80, fx=88.25, baseline=46.0), 0.5)


def _band_limited_pair(
    disparity: float, seed: int = 1, height: int = H, width: int = W
) -> tuple[np.ndarray, np.ndarray]:
    """A fronto-parallel textured plane: an exact sum of sinusoids, the left view shifted by ``disparity``."""
    rng = np.random.default_rng(seed)
    k = 200
    kx = rng.uniform(-0.3, 0.3, k) * 2 * np.pi
    ky = rng.uniform(-0.3, 0.3, k) * 2 * np.pi
    ph = rng.uniform(0, 2 * np.pi, k)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)

    def img(shift: float) -> np.ndarray:
        acc = np.zeros((height, width))
        for a, b, p in zip(kx, ky, ph, strict=True):
            acc += np.cos(a * (xs + shift) + b * ys + p)
        return acc

    left, right = img(-disparity), img(0.0)
    s = 40.0 / left.std()
    noise = rng.normal(0.0, 2.0, (2, height, width))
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


def test_face_refinement_of_a_near_face_with_more_than_32767_pixels() -> None:
    # a person or a wall at ~1.3 m fills a large part of the view: cv2.remap takes maps below
    # 32767 pixels each way, so the face's pixels must not be passed as one row
    h, w, true_d = 240, 320, 24.4
    cfg = DepthConfig()
    left, right = _band_limited_pair(true_d, seed=2, height=h, width=w)
    dm = StereoDepth(cfg, _calib(w, h)).compute(left, right)
    roi = dm.disparity_px[15:225, 105:310]
    vv, uu = np.mgrid[15:225, 105:310]
    ok = roi > 0
    assert ok.sum() > 32767
    fit = refine_face_disparity(left, right, uu[ok].astype(float), vv[ok].astype(float), roi[ok].astype(float), cfg)
    assert fit is not None
    assert fit.inliers > 32767
    assert abs(fit.c - true_d) < 0.03, f"refined {fit.c:.4f} for {true_d}"


def test_point_sampler_matches_direct_interpolation_beyond_one_row() -> None:
    rng = np.random.default_rng(5)
    img = rng.uniform(0, 255, (50, 60)).astype(np.float32)
    n = 40001  # two rows of the sampler's layout (32766 columns at most), the last one padded
    x = rng.uniform(0, 58, n)
    y = rng.integers(0, 50, n).astype(np.float64)
    got = PointSampler(y).sample(img, x, cv2.INTER_LINEAR)
    x0 = np.floor(x).astype(int)
    f = x - x0
    yi = y.astype(int)
    want = img[yi, x0] * (1 - f) + img[yi, x0 + 1] * f
    assert got.shape == (n,)
    # remap interpolates at 1/32 px: up to half a step of the local gradient off
    tol = np.abs(img[yi, x0 + 1] - img[yi, x0]) / 64.0 + 1e-3
    assert np.all(np.abs(got - want) <= tol)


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


@pytest.mark.parametrize("lateral_m", [-0.6, 0.0, 0.45])
def test_far_face_keeps_its_depth_with_the_far_texture_threshold(lateral_m: float) -> None:
    # the paper's box in brick at its farthest distance (10.556 m, 640x400): its texture is finer
    # than the pixels, and with the near threshold (2.5) most of the face loses its depth, which
    # splits the obstacle into fragments or loses it (bench/accuracy.py)
    calib = oakd_calibration(mount=Mount(0.35, 8.0))
    box = Box.at_distance(10.556, lateral_m, 0.589, 0.40, 0.558, texture="brick")
    frame = render(Scene((box,), seed=1), calib)
    assert frame.truth is not None and frame.truth.depth_m is not None
    bbox = frame.truth.obstacles[0].bbox
    assert bbox is not None
    x, y, w, h = bbox
    face = (slice(y + 2, y + h - 2), slice(x + 2, x + w - 2))

    def face_depth(cfg: DepthConfig) -> np.ndarray:
        dm = StereoDepth(cfg, calib).compute(frame.left_gray, frame.right_gray)  # type: ignore[arg-type]
        return dm.depth_m[face]

    far = face_depth(DepthConfig())
    # (the near threshold alone: neither the vote nor the enclosed flat areas, which keep what the texture
    # thresholds drop)
    near_only = face_depth(DepthConfig(texture_noise_quantile_far=DepthConfig().texture_noise_quantile,
                                       texture_vote_window_px=1, enclosed_max_diff_px=0.0))
    assert (far > 0).mean() > 0.6
    assert (near_only > 0).mean() < 0.55
    truth = frame.truth.depth_m[face]
    ok = (far > 0) & (truth > 0)
    assert float(np.median(np.abs(far[ok] - truth[ok]) / truth[ok])) < 0.08


def test_far_texture_threshold_applies_beyond_its_range_only() -> None:
    calib = oakd_calibration(mount=Mount(0.35, 8.0))
    cfg = DepthConfig()
    sd = StereoDepth(cfg, calib)
    sigma = 2.0
    near = sigma * noise_texture_quantile(cfg.block_size_px, cfg.texture_noise_quantile)
    far = sigma * noise_texture_quantile(cfg.block_size_px, cfg.texture_noise_quantile_far)
    assert far < near
    far_px = calib.baseline_m / (cfg.far_texture_mm_per_px * 1e-3)
    assert 8.0 < calib.fx * calib.baseline_m / far_px < 9.0  # 640x400: beyond ~8.4 m
    disp = np.array([[far_px * 0.9, far_px * 1.1, -1.0]], dtype=np.float32)
    np.testing.assert_allclose(sd.texture_threshold(disp, sigma), [[far, near, far]], rtol=1e-6)
    # a pixel's footprint is baseline / disparity in the images SGBM matches, whatever their size
    np.testing.assert_allclose(
        StereoDepth(DepthConfig(sgbm_downscale=2), calib).texture_threshold(disp, sigma), [[far, near, far]], rtol=1e-6
    )
    hires = StereoDepth(cfg, oakd_calibration(1280, 800, mount=Mount(0.35, 8.0)))
    at_10m = np.float32(hires.calib.fx * hires.calib.baseline_m / 10.0)
    assert hires.texture_threshold(np.array([at_10m]), sigma) == pytest.approx(near)  # finer pixels: not far yet
    same = DepthConfig(texture_noise_quantile_far=cfg.texture_noise_quantile)
    assert StereoDepth(same, calib).texture_threshold(disp, sigma) == pytest.approx(near)
    # the absolute floors hold where the frame's noise is lower
    floored = StereoDepth(DepthConfig(min_texture=5.0, min_texture_far=4.0), calib)
    np.testing.assert_allclose(floored.texture_threshold(disp, sigma), [[4.0, 5.0, 4.0]])


def test_refinement_of_an_uncertain_face_stays_near_its_start() -> None:
    # a small, faint face in sensor noise (a far obstacle): its photometric minimum is no surer than
    # SGBM's start, so the refinement keeps only part of its move (depth.refine_prior_sd_px) ...
    true_d, start_d = 3.3, 3.5
    left, right = _band_limited_pair(true_d, seed=3)
    rng = np.random.default_rng(7)

    def faint(img: np.ndarray) -> np.ndarray:
        out = (img.astype(np.float64) - 128.0) * 0.06 + 128.0 + rng.normal(0.0, 2.0, img.shape)
        return np.clip(out, 0, 255).astype(np.uint8)

    fl, fr = faint(left), faint(right)
    vv, uu = np.mgrid[50:64, 150:164]
    u, v = uu.ravel().astype(float), vv.ravel().astype(float)
    start = np.full(u.size, start_d)
    free = refine_face_disparity(fl, fr, u, v, start, DepthConfig(refine_prior_sd_px=0.0))
    held = refine_face_disparity(fl, fr, u, v, start, DepthConfig())
    assert free is not None and held is not None
    assert abs(free.c - start_d) > 0.02  # the free fit moves
    assert 0.0 < (held.c - start_d) / (free.c - start_d) < 0.9
    # ... while a large textured face's fit is certain and keeps all of it
    vv, uu = np.mgrid[30:90, 110:240]
    u, v = uu.ravel().astype(float), vv.ravel().astype(float)
    start = np.full(u.size, start_d)
    free = refine_face_disparity(left, right, u, v, start, DepthConfig(refine_prior_sd_px=0.0))
    held = refine_face_disparity(left, right, u, v, start, DepthConfig())
    assert free is not None and held is not None
    assert abs(held.c - free.c) < 0.002 and abs(held.c - true_d) < 0.03


def test_band_rows_cover_the_image_once_with_overlap() -> None:
    bands = band_rows(400, 3, 32, 6)
    assert [b.keep for b in bands] == [(0, 133), (133, 267), (267, 400)]
    assert [b.match for b in bands] == [(0, 139), (101, 273), (235, 400)]
    assert [b.keep for b in band_rows(5, 8, 2, 1)] == [(i, i + 1) for i in range(5)]  # never an empty band
    # the perception thread's own (top) band takes a given share, the workers' bands split the rest
    assert [b.keep for b in band_rows(400, 2, 32, 6, 0.7)] == [(0, 280), (280, 400)]
    assert [b.keep for b in band_rows(400, 3, 32, 6, 0.5)] == [(0, 200), (200, 300), (300, 400)]
    assert [b.keep for b in band_rows(400, 1, 32, 6, 0.7)] == [(0, 400)]


@pytest.mark.parametrize(("downscale", "bands", "share"), [(1, 2, None), (2, 2, None), (1, 3, None), (1, 2, 0.7)])
def test_bands_on_worker_threads_match_the_whole_image(downscale: int, bands: int, share: float | None) -> None:
    size = (640, 400) if downscale == 1 else (1280, 800)
    calib = oakd_calibration(*size, mount=Mount(0.35, 8.0))
    frame = render(Scene(seed=7), calib, supersample=1)
    assert frame.right_gray is not None
    whole = StereoDepth(DepthConfig(bands=1, sgbm_downscale=downscale), calib).compute(frame.left_gray, frame.right_gray)
    banded = StereoDepth(DepthConfig(bands=bands, sgbm_downscale=downscale), calib)
    with ThreadPoolExecutor(bands - 1) as pool:
        runs = [banded.compute(frame.left_gray, frame.right_gray, pool, share) for _ in range(4)]
    assert runs[0].depth_m.shape == whole.depth_m.shape
    both = whole.valid & runs[0].valid
    assert abs(float(runs[0].valid.mean()) - float(whole.valid.mean())) < 1e-3
    # the speckle filter is not local (a blob cut by a band's edge is smaller in that band): with more
    # bands more weakly textured pixels near the cuts differ (3 bands: 0.14 % of the pixels)
    bound = 1e-3 if bands == 2 else 2e-3
    assert float((np.abs(runs[0].disparity_px - whole.disparity_px)[both] > 0.25).mean()) < bound
    # the bands run at once, each on its own matcher (a shared StereoSGBM corrupts its buffers): repeatable
    for r in runs[1:]:
        np.testing.assert_array_equal(r.disparity_px, runs[0].disparity_px)


def test_a_flat_area_is_kept_where_its_borders_on_all_four_sides_agree_with_it() -> None:
    disp = np.full((30, 40), 12.0, np.float32)
    kept = np.ones(disp.shape, bool)
    kept[10:20, 10:30] = False  # a flat face the veto dropped, its borders all around matched
    kept[0:8, :] = False  # a flat sky at the top: nothing above it
    disp[12:18, 22:28] = 14.0  # inside the face, SGBM's fill 2 px off its borders
    found = enclosed_by_agreement(disp, kept, ~kept, 1.0)
    face = np.zeros(disp.shape, bool)
    face[10:20, 10:30] = True
    face[12:18, 22:28] = False
    assert (found == face).all()
    assert enclosed_by_agreement(disp, kept, ~kept, 2.0)[12:18, 22:28].all()


def test_a_point_behind_a_nearer_one_in_the_right_view_is_dropped_and_the_nearer_one_stays() -> None:
    disp = np.zeros((4, 80), np.float32)
    disp[:, :] = 6.0  # a wall far away
    disp[:, 40:50] = 16.0  # a box in front of it, 10 px wide (as wide as its lead in disparity)
    disp[1, 10:14] = 0.0  # a few pixels with no match
    disp[2, 70] = 6.0 + 0.9  # the wall's disparity wobbling by less than the tolerance
    out = out_of_order_in_right_view(disp, 1.0)
    # in the right view the box covers columns 24-33, where the wall's columns 30-39 would land: they
    # are occluded there (32-39 beyond the tolerance of 1 px); the box and everything else stays
    expected = np.zeros_like(out)
    expected[:, 32:40] = True
    assert (out == expected).all(), np.argwhere(out != expected)
    assert not out_of_order_in_right_view(disp[:, :40], 1.0).any()  # the wall alone keeps its order
    assert not out_of_order_in_right_view(disp, 10.5).any()  # a tolerance beyond the box's lead
    # a post 4 px wide with the same lead: the right camera sees the wall's columns 34-39 beside it (at
    # 28-33, past the post's 24-27), but in the other order, and they go as well: background only
    disp[:, 44:50] = 6.0
    assert (out_of_order_in_right_view(disp, 1.0) == expected).all()


def test_a_disparity_its_neighbours_do_not_share_is_dropped() -> None:
    disp = np.zeros((40, 60), np.float32)
    rows = np.arange(40, dtype=np.float32)[:, None]
    disp[:, :30] = 10.0 + 0.25 * rows  # a lawn: its disparity grows a quarter pixel a row
    disp[5:35, 30:45] = 20.0  # a face standing on it, and beyond it nothing matched
    disp[20, 10] += 3.0  # an isolated mismatch on the lawn
    disp[12, 38] = 17.5  # ... and on the face
    disp[20, 52] = 8.0  # a lone match with no neighbours at all: they cannot disagree
    drop = disagrees_with_neighbours(disp, 1.0)
    # (the face's edges stay: beside the lawn and beside the empty columns, most of their valid
    # neighbours are the face's)
    assert set(map(tuple, np.argwhere(drop))) == {(20, 10), (12, 38)}
    assert not disagrees_with_neighbours(disp, 3.5).any()  # the mismatch is 3 px off


def test_a_face_fits_standard_error_comes_from_how_its_row_bands_agree() -> None:
    # a face whose lower half the left view shows 0.15 px further right (texture that aliases, or two
    # surfaces fitted as one): its readings band by band disagree, and the fit's standard error says so
    # (a larger offset makes the robust weights drop the half that fits worse, and the fit is then of
    # the other half alone)
    true_d = 5.4
    left, right = _band_limited_pair(true_d, seed=4)
    lower, _ = _band_limited_pair(true_d + 0.15, seed=4)  # (the pair's right view is its reference)
    apart = left.copy()
    apart[H // 2 :] = lower[H // 2 :]
    vv, uu = np.mgrid[30:90, 110:240]
    u, v = uu.ravel().astype(float), vv.ravel().astype(float)
    start = np.full(u.size, true_d)
    cfg = DepthConfig()
    # the obstacles' model of a face that looks back at the camera: one disparity (a free plane would
    # tilt to take the step in for a slope)
    calib = _calib()
    model = UprightModel(calib, *GroundPlane.from_mount(calib.mount).axes(), yaw=False)
    one = refine_face_disparity(left, right, u, v, start, cfg, model)
    two = refine_face_disparity(apart, right, u, v, start, cfg, model)
    assert one is not None and two is not None
    # three bands read 5.4 and three 5.55: their mean is uncertain by about 0.08 / sqrt(6)
    assert one.sd_px < 0.01, one.sd_px
    assert 0.02 < two.sd_px < 0.06, two.sd_px
    # a face of too few rows for three bands has no standard error
    few = refine_face_disparity(left, right, uu[0].astype(float), vv[0].astype(float), np.full(uu.shape[1], true_d), cfg,
                                model)
    assert few is None or few.sd_px == float("inf")
