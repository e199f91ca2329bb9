"""The frame's own noise estimate (perception/noise.py) on real photographs and known added noise."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from perception.noise import (
    QUANTISATION_SIGMA,
    block_codec_sigma,
    noise_sigma,
    noise_texture_quantile,
    texture_strength,
    weak_patch_sigma,
)

DATA = Path(__file__).parent / "data" / "real_stereo"


def _real(name: str) -> np.ndarray:
    img = cv2.imread(str(DATA / name / "left.png"), cv2.IMREAD_GRAYSCALE)
    assert img is not None, name
    return img


@pytest.mark.parametrize("name", ["cones", "wood2"])
@pytest.mark.parametrize("sigma", [2.0, 4.0, 6.0])
def test_added_noise_is_measured_on_real_photographs(name: str, sigma: float) -> None:
    # a real photograph has texture everywhere and little noise of its own; Gaussian noise of a
    # known sigma added to it must be found within 15 %, and the texture not taken for noise
    clean = _real(name).astype(np.float32)
    own = noise_sigma(clean)
    noisy = clean + np.random.default_rng(1).normal(0.0, sigma, clean.shape).astype(np.float32)
    assert noise_sigma(noisy) == pytest.approx(float(np.hypot(own, sigma)), rel=0.15)


def test_noise_of_a_flat_image_is_the_quantisation_floor() -> None:
    assert noise_sigma(np.full((120, 160), 77, np.uint8)) == pytest.approx(QUANTISATION_SIGMA)
    assert noise_sigma(np.zeros((3, 3), np.uint8)) == pytest.approx(QUANTISATION_SIGMA)


def test_texture_quantiles_of_white_noise() -> None:
    # the mean |gradient| of white noise is sqrt(0.75 * 2 / pi) sigma = 0.69 sigma; its upper
    # quantiles fall towards that mean as the window grows
    q5, q15 = noise_texture_quantile(5, 0.999), noise_texture_quantile(15, 0.999)
    assert 0.69 < q15 < q5 < 1.6
    assert noise_texture_quantile(5, 0.99) < q5
    rng = np.random.default_rng(5)
    noise = rng.normal(0.0, 3.0, (300, 300)).astype(np.float32)
    t = texture_strength(noise, 5)[10:-10, 10:-10]
    assert float(np.mean(t > 3.0 * q5)) == pytest.approx(0.001, abs=0.001)
    assert float(np.mean(t)) == pytest.approx(3.0 * 0.691, rel=0.03)


def _strength_per_patch(gray: np.ndarray, stride: int) -> np.ndarray:
    """Each strided 7x7 patch's summed absolute horizontal and vertical steps, patch by patch."""
    from numpy.lib.stride_tricks import sliding_window_view

    g = gray.astype(np.float32)
    grid = sliding_window_view(g, (7, 7))[::stride, ::stride].reshape(-1, 7, 7)
    return np.abs(np.diff(grid, axis=2)).sum(axis=(1, 2)) + np.abs(np.diff(grid, axis=1)).sum(axis=(1, 2))


@pytest.mark.parametrize("name", ["cones", "wood2"])
def test_patch_strengths_from_integral_images_are_the_patches_own(name: str) -> None:
    """The estimator sums each patch's steps from integral images: on an 8-bit frame the very integers
    summing every patch gives, so the same patches are kept (any tie broken the same way)."""
    from perception.noise import _box_sums

    img = _real(name)
    for gray, stride in ((img, 7), (img[:150, :211], 3), (img[3:40, 5:30], 1)):
        h, w = gray.shape
        rows, cols = np.arange(0, h - 6, stride), np.arange(0, w - 6, stride)
        got = (_box_sums(cv2.absdiff(gray[:, 1:], gray[:, :-1]), rows, cols, 7, 6)
               + _box_sums(cv2.absdiff(gray[1:], gray[:-1]), rows, cols, 6, 7)).ravel()
        np.testing.assert_array_equal(got, _strength_per_patch(gray, stride))


def _jpeg(img: np.ndarray, quality: int) -> np.ndarray:
    ok, buf = cv2.imencode(".jpg", np.clip(img, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)


@pytest.mark.parametrize("name", ["cones", "wood2"])
@pytest.mark.parametrize("quality", [40, 75])
def test_a_jpeg_frames_noise_is_read_from_its_blocks(name: str, quality: int) -> None:
    # JPEG flattens the weakest patches the covariance estimate is taken from: a photograph with noise
    # sigma 4 reads far lower there after compression; the blocks' boundary steps give back the order of
    # the error the two views' matching faces (the field scenes' JPEG frames: 0.5-1.1 times the sensor's sigma)
    sigma = 4.0
    clean = _real(name).astype(np.float32)
    noisy = clean + np.random.default_rng(2).normal(0.0, sigma, clean.shape).astype(np.float32)
    frame = _jpeg(noisy, quality)
    assert weak_patch_sigma(frame) < 0.6 * sigma
    assert block_codec_sigma(frame) is not None
    assert 0.5 * sigma <= noise_sigma(frame) <= 1.5 * sigma


def test_frames_without_a_block_codec_show_no_blocks() -> None:
    # the bundled real photographs (PNG) and the independent renderer's frames: no grid, the estimate as it was
    frames = [_real(name) for name in ("cones", "cloth3", "wood2")]
    frames += [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted((DATA.parent / "foreign_renders").glob("*/left/*.png"))]
    assert len(frames) > 10
    for frame in frames:
        assert block_codec_sigma(frame) is None
    clean = frames[0].astype(np.float32)
    noisy = clean + np.random.default_rng(3).normal(0.0, 3.0, clean.shape).astype(np.float32)
    assert block_codec_sigma(np.clip(noisy, 0, 255).astype(np.uint8)) is None


def test_a_block_grid_reads_its_boundary_step_and_needs_both_directions() -> None:
    # flat 8 x 8 blocks, a checkerboard 3 grey levels apart: every boundary step is 3, every step
    # inside a block 0, so the codec's error reads as the mean step of a difference of two Gaussians
    blocks = (np.indices((40, 60)).sum(axis=0) % 2 * 3 + 100).astype(np.uint8)
    grid = np.kron(blocks, np.ones((8, 8), np.uint8))
    assert block_codec_sigma(grid) == pytest.approx(3.0 * math.sqrt(math.pi) / 2.0)
    # the same steps across the rows only (vertical stripes): no grid down the columns, no codec
    stripes = np.kron(blocks[:1], np.ones((320, 8), np.uint8))
    assert block_codec_sigma(stripes) is None
    assert block_codec_sigma(np.ascontiguousarray(stripes.T)) is None
