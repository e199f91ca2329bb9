"""The cost curve of a blob (perception/cost_curve.py) on real-valued image pairs built here: a
surface with texture of its own, a periodic one, independent noise, and cameras that differ in gain."""

from __future__ import annotations

import numpy as np

from perception.cost_curve import STEP_PX, blob_cost_curve, offset_cost_curve, pixel_costs

_H, _W = 80, 160
_DISP = 12.0


def _pair(left: np.ndarray, disparity: float) -> tuple[np.ndarray, np.ndarray]:
    """The right view of a fronto-parallel surface: the left view shifted left by ``disparity`` px."""
    xs = np.arange(_W, dtype=np.float64)
    right = np.stack([np.interp(xs + disparity, xs, row) for row in left.astype(np.float64)])
    return left.astype(np.float64), right


def _blob() -> tuple[np.ndarray, np.ndarray]:
    ys, xs = np.mgrid[20:60, 60:120]
    return ys.ravel(), xs.ravel()


def _u8(img: np.ndarray, rng: np.random.Generator, sigma: float) -> np.ndarray:
    return np.clip(np.rint(img + rng.normal(0.0, sigma, img.shape)), 0, 255).astype(np.uint8)


def _smooth_texture(rng: np.random.Generator) -> np.ndarray:
    import cv2

    return 120.0 + 6.0 * cv2.GaussianBlur(rng.normal(0.0, 10.0, (_H, _W)), (0, 0), 1.2)


def test_a_surface_with_its_own_texture_has_one_distinct_minimum_at_its_disparity() -> None:
    rng = np.random.default_rng(1)
    left, right = _pair(_smooth_texture(rng), _DISP)
    ys, xs = _blob()
    curve = blob_cost_curve(_u8(left, rng, 2.0), _u8(right, rng, 2.0), ys, xs, _DISP, 2 * _DISP + 4)
    assert abs(curve.disparity_px[np.argmin(curve.cost)] - _DISP) <= 0.25
    assert curve.distinctness() > 0.6
    assert not curve.farther_as_good()
    # no farther reading comes near the own one, wherever the foot would put it; the own reading's valley
    # (within OTHER_MIN_PX of it) is no other reading
    assert curve.farther_match(_DISP - 0.5) > 0.6
    assert curve.farther_match(_DISP / 2) > 0.6


def test_a_periodic_texture_is_ambiguous_a_period_away() -> None:
    rng = np.random.default_rng(2)
    period = 5.0
    pickets = 120.0 + 50.0 * np.sin(2 * np.pi * np.arange(_W) / period)[None, :].repeat(_H, axis=0)
    left, right = _pair(pickets, _DISP)
    ys, xs = _blob()
    curve = blob_cost_curve(_u8(left, rng, 2.0), _u8(right, rng, 2.0), ys, xs, _DISP, 2 * _DISP + 4)
    assert curve.distinctness() < 0.3
    assert curve.farther_as_good()
    # a period farther matches as well (7 px, and again at 2); readings from 0 to 1 px lie between two
    # periods' minima
    assert curve.farther_match(_DISP - period + 0.5) < 0.3
    assert curve.farther_match(1.0) > 0.6


def test_a_blob_of_independent_noise_has_no_support_at_any_disparity() -> None:
    # a flat sky: what the two cameras see there is their own noise (or their own compression blocks)
    rng = np.random.default_rng(3)
    flat = np.full((_H, _W), 200.0)
    ys, xs = _blob()
    curve = blob_cost_curve(_u8(flat, rng, 3.0), _u8(flat, rng, 3.0), ys, xs, _DISP, 2 * _DISP + 4)
    assert curve.distinctness() < 0.3


def test_a_gain_and_offset_difference_between_the_cameras_changes_nothing() -> None:
    rng = np.random.default_rng(4)
    left, right = _pair(_smooth_texture(rng), _DISP)
    ys, xs = _blob()
    noise = rng.normal(0.0, 2.0, left.shape)
    same = blob_cost_curve(_u8(left, rng, 0.0), _u8(right + noise, rng, 0.0), ys, xs, _DISP, 2 * _DISP + 4)
    # the right camera 12 % brighter and 9 grey levels lifted (a gain and a black level of its own)
    brighter = blob_cost_curve(_u8(left, rng, 0.0), _u8(1.12 * (right + noise) + 9.0, rng, 0.0), ys, xs, _DISP,
                               2 * _DISP + 4)
    assert abs(brighter.distinctness() - same.distinctness()) < 0.1
    assert abs(brighter.disparity_px[np.argmin(brighter.cost)] - _DISP) <= 0.25


def _slanted_pair(texture: np.ndarray, near_px: float, far_px: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The right view of a surface slanted across the columns: its disparity goes linearly from
    ``near_px`` at the left edge to ``far_px`` at the right one; returns (left, right, disparity per column)."""
    xs = np.arange(_W, dtype=np.float64)
    disp = near_px + (far_px - near_px) * xs / (_W - 1)
    # the right view at column x shows the surface point whose left column xl satisfies xl - d(xl) = x
    right = np.stack([np.interp(xs, xs - disp, row) for row in texture])
    return texture, right, disp


def test_a_slanted_surface_matches_at_its_own_disparity_pixel_by_pixel() -> None:
    rng = np.random.default_rng(6)
    left, right, disp = _slanted_pair(_smooth_texture(rng), 16.0, 10.0)
    ys, xs = _blob()
    lu, ru = _u8(left, rng, 2.0), _u8(right, rng, 2.0)
    slanted = offset_cost_curve(lu, ru, ys, xs, disp[xs], 2.0)
    # the hypothesis itself (offset 0) is the distinct minimum, the images prefer it clearly
    assert abs(slanted.disparity_px[np.argmin(slanted.cost)]) <= 0.25
    assert slanted.distinctness() > 0.6 and slanted.support() < 0.5
    # each pixel matches better at its own reading than at the fronto-parallel one through the middle
    own = pixel_costs(lu, ru, ys, xs, disp[xs]).mean()
    assert own < 0.6 * pixel_costs(lu, ru, ys, xs, np.full(xs.size, 13.0)).mean()


def test_a_flat_view_supports_no_reading() -> None:
    rng = np.random.default_rng(7)
    flat = np.full((_H, _W), 200.0)
    ys, xs = _blob()
    curve = offset_cost_curve(_u8(flat, rng, 3.0), _u8(flat, rng, 3.0), ys, xs, np.full(xs.size, _DISP), 2.0)
    assert curve.support() > 0.9


def test_the_own_reading_is_found_to_a_fraction_of_the_candidates_step() -> None:
    rng = np.random.default_rng(7)
    for disparity in (11.6, 12.1, 12.4):
        left, right = _pair(_smooth_texture(rng), disparity)
        ys, xs = _blob()
        curve = blob_cost_curve(_u8(left, rng, 1.0), _u8(right, rng, 1.0), ys, xs, 12.0, 2 * _DISP + 4)
        assert abs(curve.own_px() - disparity) < 0.1


def _rows_apart(rng: np.random.Generator, extra_px: float) -> tuple[np.ndarray, np.ndarray]:
    """A textured surface whose lower half the right view shows ``extra_px`` further left (a face the
    two views do not see as one plane: texture that aliases, or two surfaces in one blob)."""
    texture = _smooth_texture(rng)
    left, right = _pair(texture, _DISP)
    _, lower = _pair(texture, _DISP + extra_px)
    right[_H // 2 :] = lower[_H // 2 :]
    return _u8(left, rng, 2.0), _u8(right, rng, 2.0)


def test_the_own_readings_standard_error_comes_from_how_its_row_bands_agree() -> None:
    ys, xs = _blob()
    errors = []
    for extra in (0.0, 0.6):
        left, right = _rows_apart(np.random.default_rng(7), extra)
        curve = blob_cost_curve(left, right, ys, xs, _DISP, 2 * _DISP + 4, bands=True)
        errors.append(curve.own_sd_px())
    same, apart = errors
    # one surface: the bands agree to a few hundredths of a pixel, and what is left is the candidates'
    # grid (0.25 px: 0.072 px, the same in every band); half of them 0.6 px off: three bands read 12, three
    # 12.6, and the mean of six is uncertain by about 0.3 / sqrt(6) besides
    grid = STEP_PX / np.sqrt(12.0)
    assert grid <= same < grid + 0.01, errors
    assert 0.12 < np.sqrt(apart**2 - grid**2) < 0.2, errors
    # too few rows for three bands: no standard error (inf)
    flat = blob_cost_curve(left, right, np.full(60, 30), np.arange(60, 120), _DISP, 2 * _DISP + 4, bands=True)
    assert flat.own_sd_px() == float("inf")
    # nor where the bands were not asked for
    assert blob_cost_curve(left, right, ys, xs, _DISP, 2 * _DISP + 4).own_sd_px() == float("inf")
