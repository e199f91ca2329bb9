"""Depth jumps: where neighbouring disparities differ by more than a share of the nearer one, the cuts that
part one obstacle from what stands behind it (``perception.obstacles``)."""

from __future__ import annotations

import numpy as np


def jump_px(near_px: float, ratio: float, min_jump_px: float) -> float:
    """How much smaller a disparity than ``near_px`` is a depth jump (the cuts' definition, for one
    pair of values): ``ratio`` of the nearer's, at least ``min_jump_px``."""
    return max(ratio * near_px, min_jump_px)


def _far_side(p: np.ndarray, q: np.ndarray, ratio: np.float32, min_jump_px: np.float32) -> np.ndarray:
    """True where disparity ``p`` is the far side of a depth jump to its neighbour's ``q``.

    Neighbours jump when ``|p - q| > max(ratio * max(p, q), min_jump_px)``; the far side is the
    smaller disparity, so ``p`` is cut when ``q - p > max(ratio * q, min_jump_px)`` and ``p > 0``
    (then ``q > 0`` too: an unknown neighbour never cuts).
    """
    return np.asarray((p > 0) & (q - p > np.maximum(ratio * q, min_jump_px)))


#: the 4-neighbours (row, column offsets) a depth jump is looked for between
_NEIGHBOURS = ((0, -1), (0, 1), (-1, 0), (1, 0))


def discontinuities(disparity: np.ndarray, ratio: float, min_jump_px: float) -> np.ndarray:
    """True on the far side of a depth jump between 4-neighbours (both valid)."""
    d = np.asarray(disparity, dtype=np.float32)
    ys, xs = np.indices(d.shape).reshape(2, -1)
    return far_side_of_jumps(d, ys, xs, ratio, min_jump_px).reshape(d.shape)


def far_side_of_jumps(disparity: np.ndarray, ys: np.ndarray, xs: np.ndarray, ratio: float, min_jump_px: float) -> np.ndarray:
    """``discontinuities`` at the pixels ``(ys, xs)`` only: (N,) bool.

    The obstacle mask holds a few percent of the image; testing its pixels alone costs that share
    of the full-image test.
    """
    d = np.asarray(disparity, dtype=np.float32)
    height, width = d.shape
    p = d[ys, xs]
    r, mj = np.float32(ratio), np.float32(min_jump_px)
    cut = np.zeros(p.shape, dtype=bool)
    for dy, dx in _NEIGHBOURS:
        ny, nx = ys + dy, xs + dx
        inside = (ny >= 0) & (ny < height) & (nx >= 0) & (nx < width)
        # 0 beyond the border: never a cut
        q = np.where(inside, d[np.clip(ny, 0, height - 1), np.clip(nx, 0, width - 1)], np.float32(0.0))
        cut |= _far_side(p, q, r, mj)
    return cut
