"""The disparity and the extent of a flat face from its two vertical silhouette edges.

On a face without texture of its own (a painted box, a board, a carton in the shade) SGBM matches only
the silhouette: the interior is vetoed as flat, and the matches along the edges mix the face with the
background behind it, their window straddling the edge.  The face fit then has nothing to lock on to,
and at 8-10 m the distance comes out 5-10 % off and the width from SGBM's mask, fattened into the sky
by several pixels on each side.  The edges themselves are the sharpest evidence there is: per row, the
strongest step of the face's contrast against the background is found to a fraction of a pixel in each
view (a parabola through the gradient's peak), and the edge's disparity is its shift between the views.

The two edges are measured apart, their medians over the rows taken, and the face's disparity is the
mean of the two: a blur, gain or vignetting difference between the cameras widens or narrows the face in
one view, shifting its two edges by opposite amounts, which the mean cancels.  The face's columns in the
left view are the two edges' medians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from perception.order_stats import median

#: the views are smoothed by a Gaussian of this sigma (px) before the edges are located: the noise of
#: single pixels moves a gradient's peak, a face's edge spans more than a pixel
_SMOOTH_SIGMA_PX = 0.8
#: an edge is searched this far beyond the blob's box (px) and, in the right view, this far around the
#: blob's disparity
_SEARCH_MARGIN_PX = 6
_SEARCH_DISPARITY_PX = 2
#: an edge counts in a row when its step is this many times the noise of a difference of two smoothed
#: pixels: noise alone reaches it in far fewer than one row in ten thousand
_MIN_STEP_SIGMAS = 5.0
#: each edge needs this many rows (at least; the rows at the box's top and bottom are left out)
_MIN_ROWS = 5
_END_ROWS = 2
#: the two edges' disparities, and theirs and the blob's, agree within this many pixels or this share
#: (a face yawed by 30 deg, 0.6 m wide, 10 m away: 0.1 px between its edges; SGBM's smear along an edge:
#: under a pixel)
_AGREE_PX = 0.75
_AGREE_SHARE = 0.2


@dataclass(frozen=True)
class EdgeFace:
    """A flat face measured from its silhouette edges."""

    #: the face's disparity (px): the mean of its two edges'
    disparity_px: float
    #: the face's left and right edge in the left view (px, sub-pixel columns)
    left_px: float
    right_px: float
    #: the rows (px) the edges were measured over
    rows: tuple[int, int]
    #: each edge's own disparity (px), left and right
    edge_disparity_px: tuple[float, float] = (0.0, 0.0)


def _peaks(grad: np.ndarray, lo: np.ndarray, width: int, sign: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``grad`` (``grad[r, i]`` lies between pixels i and i + 1), the sub-pixel column of the
    strongest step of ``sign`` among the ``width`` columns from ``lo[r]`` (a parabola through the peak),
    and its size; NaN and 0 where the window leaves the strip or the peak is at its ends."""
    rows = np.arange(grad.shape[0])
    cols = lo[:, None] + np.arange(width)[None, :]
    inside = (cols >= 0) & (cols < grad.shape[1])
    seg = np.where(inside, grad[rows[:, None], np.clip(cols, 0, grad.shape[1] - 1)] * sign, -np.inf)
    i = np.argmax(seg, axis=1)
    ok = (i > 0) & (i < width - 1) & inside.all(axis=1)
    j = np.clip(i, 1, width - 2)
    a, b, c = seg[rows, j - 1], seg[rows, j], seg[rows, j + 1]
    with np.errstate(invalid="ignore", divide="ignore"):  # rows whose window left the strip hold -inf
        curve = a - 2.0 * b + c
        off = np.where(curve < 0, 0.5 * (a - c) / curve, 0.0)
    at = np.where(ok, lo + j + 0.5 + off, np.nan)
    return at, np.where(ok, b, 0.0)


def flat_face_edges(
    left: np.ndarray, right: np.ndarray, box: tuple[int, int, int, int], disparity_px: float, noise_sigma: float
) -> EdgeFace | None:
    """The face in ``box`` (its blob's box in the left view) measured from its vertical edges, starting
    from the blob's ``disparity_px``; None when either edge has too few rows with a clear step."""
    x, y, w, h = box
    r0, r1 = y + _END_ROWS, y + h - _END_ROWS
    if r1 - r0 < _MIN_ROWS or w < 4:
        return None
    reach = int(math.ceil(disparity_px)) + _SEARCH_DISPARITY_PX + _SEARCH_MARGIN_PX + 2
    c0, c1 = max(0, x - reach), min(left.shape[1], x + w + _SEARCH_MARGIN_PX + 2)
    lv = cv2.GaussianBlur(left[r0:r1, c0:c1].astype(np.float32), (0, 0), _SMOOTH_SIGMA_PX)
    rv = cv2.GaussianBlur(right[r0:r1, c0:c1].astype(np.float32), (0, 0), _SMOOTH_SIGMA_PX)
    gl, gr = np.diff(lv, axis=1), np.diff(rv, axis=1)
    # the smoothed noise's sd, times sqrt(2) for a difference of two pixels (the smoothing's gain
    # on white noise: 1 / (2 sqrt(pi) sigma) for a 2-D Gaussian)
    step = _MIN_STEP_SIGMAS * math.sqrt(2.0) * max(noise_sigma, 0.5) / (2.0 * math.sqrt(math.pi) * _SMOOTH_SIGMA_PX)
    inside = float(np.median(lv[:, x - c0 + w // 4 : x - c0 + max(w // 4 + 1, 3 * w // 4)]))
    mid = x - c0 + w // 2
    sides = []
    for lo, hi, outside_cols, into in (
        (x - c0 - _SEARCH_MARGIN_PX, mid, slice(max(0, x - c0 - _SEARCH_MARGIN_PX), max(1, x - c0)), 1.0),
        (mid, x - c0 + w + _SEARCH_MARGIN_PX, slice(x - c0 + w, x - c0 + w + _SEARCH_MARGIN_PX), -1.0),
    ):
        outside = lv[:, outside_cols]
        if outside.size == 0:
            return None
        # the step's sign going left to right: into the face on its left edge, out of it on its right
        sign = into * math.copysign(1.0, inside - float(np.median(outside)))
        n, lo = r1 - r0, max(0, lo)
        width = min(gl.shape[1], hi) - lo
        if width < 3:
            return None
        at_l, size_l = _peaks(gl, np.full(n, lo), width, sign)
        # the same edge in the right view: within a few pixels of where the blob's disparity puts it
        guess = np.rint(np.nan_to_num(at_l) - disparity_px).astype(np.intp)
        at_r, size_r = _peaks(gr, guess - _SEARCH_DISPARITY_PX, 2 * _SEARCH_DISPARITY_PX + 1, sign)
        good = (size_l >= step) & (size_r >= step) & np.isfinite(at_l) & np.isfinite(at_r)
        cols, shifts = at_l[good], (at_l - at_r)[good]
        if cols.size < _MIN_ROWS:
            return None
        sides.append((median(cols), median(shifts)))
    (xl, dl), (xr, dr) = sides
    d = 0.5 * (dl + dr)
    # the two edges of one face agree, and with the blob's own disparity (SGBM's, smeared along them)
    if not (d > 0 and xr > xl) or abs(dl - dr) > max(_AGREE_PX, _AGREE_SHARE * d):
        return None
    if abs(d - disparity_px) > max(_AGREE_PX, _AGREE_SHARE * disparity_px):
        return None
    return EdgeFace(d, xl + c0, xr + c0, (r0, r1), (dl, dr))
