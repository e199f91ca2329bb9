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


def noise_sigma(gray: np.ndarray) -> float:
    """The standard deviation (grey levels) of the frame's additive noise, at least the 8-bit
    quantisation's."""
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
