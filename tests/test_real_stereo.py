"""Depth on real photographs (Middlebury, tests/data/real_stereo) against plain OpenCV SGBM, computed here.

The perception's confidence filter must hold beyond the renderer it was built on: on every real pair,
with the same disparity range, it gives at least plain SGBM's density and at most SGBM's share of bad
disparities (KITTI's D1: off by more than 3 px and 5 %), with the production defaults.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from bench.real import (
    BUNDLED_SCALES,
    bundled_pairs,
    folder_pairs,
    motorcycle_pair,
    mowerd_disparity,
    plain_sgbm,
    scores,
)
from mowerd.config_loader import load_config
from mowerd.errors import ConfigError
from perception.depth import prefilter_cap
from perception.noise import noise_sigma

PAIRS = {p.name: p for p in bundled_pairs()}


@pytest.mark.parametrize("name", sorted(BUNDLED_SCALES))
def test_real_pair_is_denser_and_no_worse_than_plain_sgbm(name: str) -> None:
    pair = PAIRS[name]
    ours, ref = scores(mowerd_disparity(pair), pair.truth_px), scores(plain_sgbm(pair), pair.truth_px)
    assert ours.density >= ref.density, (ours, ref)
    assert ours.bad_given <= ref.bad_given, (ours, ref)
    assert ours.bad_or_missing < ref.bad_or_missing, (ours, ref)


def test_a_real_pair_never_tuned_on_is_denser_with_fewer_bad_or_missing() -> None:
    # Middlebury 2014 "Motorcycle" (scikit-image's copy), never tuned on: denser than plain SGBM with fewer
    # bad-or-missing pixels, and at most SGBM's bad share among the given ones (measured 5.34 vs 5.39 %
    # since the enclosed flat areas, depth.enclosed_max_diff_px; 5.43 % before them)
    pair = motorcycle_pair()
    ours, ref = scores(mowerd_disparity(pair), pair.truth_px), scores(plain_sgbm(pair), pair.truth_px)
    assert ours.density >= ref.density, (ours, ref)
    assert ours.bad_or_missing < ref.bad_or_missing, (ours, ref)
    assert ours.bad_given <= ref.bad_given, (ours, ref)


@pytest.mark.parametrize("name", [*sorted(BUNDLED_SCALES), "motorcycle"])
def test_the_neighbours_agreement_lowers_the_bad_share_and_keeps_the_density_above_sgbm(name: str) -> None:
    # depth.neighbour_max_diff_px = 1 (off by default, see mowerd/config.py): on every real pair fewer bad
    # pixels among the given ones than without it, and still at least SGBM's density; on Motorcycle it
    # takes the bad share under plain SGBM's
    pair = motorcycle_pair() if name == "motorcycle" else PAIRS[name]
    config = load_config()
    config.depth.neighbour_max_diff_px = 1.0
    on = scores(mowerd_disparity(pair, config), pair.truth_px)
    off, ref = scores(mowerd_disparity(pair), pair.truth_px), scores(plain_sgbm(pair), pair.truth_px)
    assert on.bad_given < off.bad_given, (on, off)
    assert on.density >= ref.density, (on, ref)
    if name == "motorcycle":
        assert on.bad_given <= ref.bad_given, (on, ref)


@pytest.mark.parametrize("name", [*sorted(BUNDLED_SCALES), "motorcycle"])
def test_the_right_views_order_lowers_the_bad_share_for_little_density(name: str) -> None:
    # depth.occlusion_tol_px (1 px, the default; mowerd/config.py) against 0 (off): on every real pair
    # fewer bad pixels among the given ones, at most 1 % of the density (measured on Cones 3.70 -> 3.67 %
    # bad, 86.7 -> 86.0 % dense; Wood2 1.67 -> 1.43, 81.4 -> 81.1; Motorcycle 5.33 -> 5.13, 89.6 -> 88.7)
    pair = motorcycle_pair() if name == "motorcycle" else PAIRS[name]
    config = load_config()
    config.depth.occlusion_tol_px = 0.0
    on, off = scores(mowerd_disparity(pair), pair.truth_px), scores(mowerd_disparity(pair, config), pair.truth_px)
    assert on.bad_given < off.bad_given, (on, off)
    assert on.density > off.density - 0.01, (on, off)


def test_enclosed_flat_areas_raise_the_density_without_more_bad_pixels() -> None:
    # depth.enclosed_max_diff_px (1 px, the default; mowerd/config.py) against 0 (off) on Wood2 (its planks'
    # flat stretches are vetoed) and Motorcycle: denser with it (measured 79.5 -> 81.1 and 87.3 -> 88.7 %),
    # the bad share among the given pixels no higher (1.43 -> 1.43, 5.21 -> 5.13 %: under SGBM's 5.39; with
    # the right view's order filter, depth.occlusion_tol_px; 1.84 -> 1.83 and 5.43 -> 5.34 % before it).
    # On Wood2 the two shares agree to a ten-millionth: "no higher" allows a hundredth of a point
    config = load_config()
    config.depth.enclosed_max_diff_px = 0.0
    for pair in (PAIRS["wood2"], motorcycle_pair()):
        on, off = scores(mowerd_disparity(pair), pair.truth_px), scores(mowerd_disparity(pair, config), pair.truth_px)
        ref = scores(plain_sgbm(pair), pair.truth_px)
        assert on.density > off.density + 0.01, (pair.name, on, off)
        assert on.bad_given <= off.bad_given + 1e-4, (pair.name, on, off)
        assert on.bad_given <= ref.bad_given, (pair.name, on, ref)


def _pfm(path: Path, img: np.ndarray, little: bool) -> None:
    """A one-channel PFM as Middlebury 2014 writes it: bottom row first."""
    data = np.ascontiguousarray(img[::-1], dtype="<f4" if little else ">f4").tobytes()
    path.write_bytes(f"Pf\n{img.shape[1]} {img.shape[0]}\n{-1.0 if little else 1.0}\n".encode() + data)


@pytest.mark.parametrize("little", [True, False])
def test_a_folder_of_pairs_is_read_with_its_ground_truth(tmp_path: Path, little: bool) -> None:
    left = PAIRS["cones"].left
    truth = np.full((4, 5), np.inf, np.float32)
    truth[1:, 2:] = np.arange(9, dtype=np.float32).reshape(3, 3) + 1.0
    for name in ("a_pfm", "b_png"):
        (tmp_path / name).mkdir()
        for side in ("left.png", "right.png"):
            cv2.imwrite(str(tmp_path / name / side), left)
    _pfm(tmp_path / "a_pfm" / "gt.pfm", truth, little)
    cv2.imwrite(str(tmp_path / "b_png" / "gt.png"), np.array([[0, 8], [16, 40]], np.uint8))
    (tmp_path / "b_png" / "gt_scale.txt").write_text("4\n")
    a, b = folder_pairs(tmp_path)
    assert (a.name, b.name) == ("a_pfm", "b_png")
    expected = np.where(np.isfinite(truth), truth, np.nan)
    np.testing.assert_array_equal(np.isnan(a.truth_px), np.isnan(expected))
    np.testing.assert_array_equal(a.truth_px[1:, 2:], expected[1:, 2:])  # top row first, in pixels
    np.testing.assert_array_equal(b.truth_px, np.array([[np.nan, 2.0], [4.0, 10.0]], np.float32))


def test_a_bad_folder_of_pairs_is_one_line_naming_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not a folder"):
        folder_pairs(tmp_path / "missing")
    with pytest.raises(ConfigError, match="no folder with"):
        folder_pairs(tmp_path)
    (tmp_path / "p").mkdir()
    cv2.imwrite(str(tmp_path / "p" / "left.png"), PAIRS["cones"].left)
    with pytest.raises(ConfigError, match="gt_scale.txt"):
        folder_pairs(tmp_path)
    (tmp_path / "p" / "gt.pfm").write_bytes(b"P6\n2 2\n")
    with pytest.raises(ConfigError, match="gt.pfm"):
        folder_pairs(tmp_path)


def test_a_cap_from_the_frames_noise_clips_a_clean_photograph_lower_and_lowers_its_bad_share() -> None:
    # depth.prefilter_cap_noise_sd (9, the default, see mowerd/config.py): 9 sd of the frame's noise in the
    # pre-filter's gradient is OpenCV's floor of 15 to 34 on these clean photographs (sigma 0.3-1.1) and
    # 62 at the renderer's sigma 2 (63, prefilter_cap, from 2.03); against the fixed cap of 63 it lowers
    # the bad share among the given pixels of the three bundled pairs together, and of none by more than
    # a hundredth of a point (measured Cloth3 1.23 -> 1.19, Wood2 1.56 -> 1.43, Cones 3.66 -> 3.67 % with
    # the right view's order filter, depth.occlusion_tol_px; 3.82 -> 3.70 on Cones before it)
    config = load_config()
    assert config.depth.prefilter_cap_noise_sd == 9.0
    assert prefilter_cap(config.depth, 2.0) == 62
    assert prefilter_cap(config.depth, 5.0) == config.depth.prefilter_cap == 63
    fixed = load_config()
    fixed.depth.prefilter_cap_noise_sd = 0.0
    assert prefilter_cap(fixed.depth, 0.5) == 63
    gains = []
    for name in sorted(BUNDLED_SCALES):
        pair = PAIRS[name]
        grey = cv2.cvtColor(pair.left, cv2.COLOR_BGR2GRAY) if pair.left.ndim == 3 else pair.left
        assert 15 <= prefilter_cap(config.depth, noise_sigma(grey)) <= 34, name
        on, off = scores(mowerd_disparity(pair), pair.truth_px), scores(mowerd_disparity(pair, fixed), pair.truth_px)
        assert on.bad_given <= off.bad_given + 1e-4, (name, on, off)
        gains.append(off.bad_given - on.bad_given)
        assert on.density >= scores(plain_sgbm(pair), pair.truth_px).density, (name, on)
    assert sum(gains) > 0.001, gains  # measured 0.0016: 0.04 + 0.13 - 0.01 points
