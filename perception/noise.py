"""The sensor noise of a frame, estimated from the frame itself.

A threshold on image texture means nothing without the noise it has to stand out from: a clean
studio photograph (sigma ~0.3 grey levels) shows real surface texture at gradients that a noisy
outdoor frame (sigma 3-6) produces from noise alone.  So the depth stage measures the noise of
every frame instead of assuming one.

The estimator is the weak-texture patch PCA of Liu, Tanaka and Okutomi ("Single-image noise level
estimation for blind denoising", IEEE TIP 2013), simplified: from a grid of 7x7 patches keep the
most weakly textured (the patches whose summed absolute gradient is below the median of the
patches kept so far, three times over: the weakest ~1/8), and take the smallest eigenvalue of their
covariance, corrected for the bias of a sample covariance's smallest eigenvalue, as the noise
variance.  Natural texture has little energy in its weakest principal
direction (a checkerboard at the pixel pitch), white noise has the same in every direction, so the
smallest eigenvalue is the noise even where there is no flat area in the frame.

A block codec (a JPEG link, MJPEG) defeats that: it flattens the weakest patches, and a frame with
sigma 5 reads 0.3-0.5 there.  Where the frame shows the codec's 8x8 grid, the steps across its
flattened blocks' boundaries give the error instead (``block_codec_sigma``), and the larger counts.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from perception.order_stats import median

#: patch side (Liu et al. use 7: 49 dimensions is enough to find a direction without texture)
PATCH_PX = 7
#: patches sampled per frame at the most (a grid with this many cells): ~0.8 ms at 640x400
MAX_PATCHES = 6000
#: rounds of keeping the patches below the median gradient of those kept (1/2, 1/4, 1/8 of them)
SELECTION_ROUNDS = 3
#: the noise of an 8-bit image is never below its quantisation's (a uniform error of +-0.5 grey levels)
QUANTISATION_SIGMA = 1.0 / math.sqrt(12.0)
#: the block side of JPEG's (and MJPEG's) transform
BLOCK_PX = 8
#: a frame shows a block codec's grid when, along the flat stretches of its rows (the steps on either side
#: of a column both at most _FLAT_STEP), the mean step across one column phase (mod 8) is this many times
#: the median phase's, and the same down its columns: the field scenes' JPEG frames measure 1.4-10 each
#: way, uncompressed frames and the real photographs of bench/real.py at most 1.2 (one, Aloe, 2.4 and 1.8:
#: its copy was compressed once)
BLOCK_STEP_RATIO = 1.3
_FLAT_STEP = 1
#: side of the white-noise image the texture quantiles are measured on (147k windows)
_NOISE_IMAGE_PX = 384


def texture_strength(gray: np.ndarray, window_px: int, rows_px: int | None = None) -> np.ndarray:
    """float32 mean absolute horizontal gradient (grey levels per pixel) over a window ``window_px``
    wide and ``rows_px`` (default: as many) high: what a stereo matcher along the rows locks on to."""
    gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3, scale=0.25)  # Sobel 3x3 sums 4x the central difference
    return np.asarray(cv2.blur(np.abs(gx, out=gx), (window_px, window_px if rows_px is None else rows_px)))


@lru_cache(maxsize=16)
def noise_texture_quantile(window_px: int, quantile: float, rows_px: int | None = None) -> float:
    """The ``quantile`` of ``texture_strength`` over white noise of unit sigma: a window whose texture
    is above ``sigma`` times this is textured with that confidence, not noise.  Measured once on a
    fixed-seed noise image (deterministic), so it holds for any window: 1.28 at 5x5 px, 99.9 %."""
    rng = np.random.default_rng(0)
    noise = rng.standard_normal((_NOISE_IMAGE_PX, _NOISE_IMAGE_PX)).astype(np.float32)
    m = max(window_px, rows_px or 0) + 2
    return float(np.quantile(texture_strength(noise, window_px, rows_px)[m:-m, m:-m], quantile))


def _box_sums(steps: np.ndarray, rows: np.ndarray, cols: np.ndarray, height: int, width: int) -> np.ndarray:
    """float64 sums of ``steps`` over the ``height`` x ``width`` boxes whose top-left corners are each of
    ``rows`` x ``cols`` (one integral image; exact integers for 8-bit steps)."""
    s = cv2.integral(steps, sdepth=cv2.CV_32S if steps.dtype == np.uint8 else cv2.CV_64F)
    r, c = rows[:, None], cols[None, :]
    return np.asarray(s[r + height, c + width] - s[r, c + width] - s[r + height, c] + s[r, c], dtype=np.float64)


def _block_steps(steps: np.ndarray) -> tuple[float, float]:
    """(how many times the median phase's, mean step) of the column phase (mod ``BLOCK_PX``) whose mean
    step across flat stretches of the rows is the largest; ``steps``: each row's absolute steps from one
    column to the next."""
    w = steps.shape[1]
    # the steps across columns BLOCK_PX .. w - BLOCK_PX - 1 with both neighbouring steps flat, summed and
    # counted per column, then per phase (column mod BLOCK_PX): integer sums, so each phase's mean is the
    # mean of its flat steps exactly (one pass over the image instead of one per phase)
    b = BLOCK_PX
    at = steps[:, b : w - b]
    flat = (steps[:, b - 1 : w - b - 1] <= _FLAT_STEP) & (steps[:, b + 1 : w - b + 1] <= _FLAT_STEP)
    phase = np.arange(b, w - b) % b
    counts = np.bincount(phase, weights=flat.sum(axis=0, dtype=np.int64), minlength=b)
    sums = np.bincount(phase, weights=(at * flat).sum(axis=0, dtype=np.int64), minlength=b)
    enough = counts >= 2 * PATCH_PX * PATCH_PX
    means = np.where(enough, sums / np.maximum(counts, 1.0), 0.0)
    strongest = float(means.max())
    return strongest / max(float(np.median(means)), 1e-3), strongest


def block_codec_sigma(gray: np.ndarray) -> float | None:
    """The sd of the error a block codec (JPEG, MJPEG) left in the frame; None when it shows no blocks.

    A codec flattens the blocks it quantises hardest, which are the weakest patches the noise estimate is
    taken from (a frame with noise sigma 5 reads 0.3-0.5 there after JPEG at quality 35-75), while the two
    views' errors still differ where SGBM matches.  Between two flattened blocks the error shows as the
    step across their boundary, the difference of two independent errors: for Gaussian ones its mean is
    ``2 sigma / sqrt(pi)``.  Only a grid in both directions counts (``BLOCK_STEP_RATIO``).
    """
    g = np.asarray(gray)
    if g.ndim != 2 or min(g.shape) < 4 * BLOCK_PX:
        return None
    if g.dtype != np.uint8:
        g = np.clip(g, 0, 255).astype(np.uint8)
    # along every other row, and down every other column (its steps as the rows of a transposed view)
    across, step = _block_steps(cv2.absdiff(g[::2, 1:], g[::2, :-1]))
    down, _ = _block_steps(cv2.absdiff(g[1:, ::2], g[:-1, ::2]).T)
    if across < BLOCK_STEP_RATIO or down < BLOCK_STEP_RATIO:
        return None
    return step * math.sqrt(math.pi) / 2.0


def noise_sigma(gray: np.ndarray) -> float:
    """The standard deviation (grey levels) of the frame's additive noise, at least the 8-bit
    quantisation's, and at least a block codec's error where the frame shows its grid
    (``block_codec_sigma``)."""
    liu = weak_patch_sigma(gray)
    blocks = block_codec_sigma(gray)
    return liu if blocks is None else max(liu, blocks)


def weak_patch_sigma(gray: np.ndarray) -> float:
    """The noise sd from the weakest patches' covariance (the module's docstring)."""
    g = np.asarray(gray)
    if g.dtype != np.uint8:
        g = g.astype(np.float32)
    h, w = g.shape[:2]
    p = PATCH_PX
    if h < p or w < p:
        return QUANTISATION_SIGMA
    cells = (h - p + 1) * (w - p + 1)
    stride = max(1, math.ceil(math.sqrt(cells / MAX_PATCHES)))
    # a patch's summed absolute gradient (its 7 x 6 horizontal and 6 x 7 vertical steps) from the steps'
    # integral images: the same integers for an 8-bit frame as summing every patch's own steps, at half
    # the cost; only the weakest patches (a few hundred) are then copied out
    rows, cols = np.arange(0, h - p + 1, stride), np.arange(0, w - p + 1, stride)
    strength = (_box_sums(cv2.absdiff(g[:, 1:], g[:, :-1]), rows, cols, p, p - 1)
                + _box_sums(cv2.absdiff(g[1:], g[:-1]), rows, cols, p - 1, p)).ravel()
    keep = np.ones(strength.size, dtype=bool)
    for _ in range(SELECTION_ROUNDS):
        weaker = keep & (strength <= median(strength[keep]))
        if weaker.sum() < 2 * p * p:  # too few patches for a covariance
            break
        keep = weaker
    patches = sliding_window_view(g, (p, p))[::stride, ::stride]
    sel = patches[keep.reshape(patches.shape[:2])].reshape(-1, p * p).astype(np.float64)
    sel -= sel.mean(axis=0)
    n, dims = sel.shape
    cov = sel.T @ sel / max(1, n - 1)
    smallest = math.sqrt(max(0.0, float(np.linalg.eigvalsh(cov)[0])))
    # the smallest eigenvalue of a sample covariance of n white-noise vectors in `dims` dimensions sits
    # at the lower edge of the Marchenko-Pastur law, sigma^2 (1 - sqrt(dims / n))^2, not at sigma^2
    return max(QUANTISATION_SIGMA, smallest / max(0.1, 1.0 - math.sqrt(dims / n)))
