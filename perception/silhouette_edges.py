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


def _peak(grad: np.ndarray, lo: int, hi: int, sign: float) -> tuple[float, float] | None:
    """The sub-pixel column of the strongest step of ``sign`` in ``grad[lo:hi]`` (``grad[i]`` lies
    between pixels i and i + 1), and its size; None at the window's ends."""
    lo, hi = max(0, lo), min(grad.size, hi)
    if hi - lo < 3:
        return None
    seg = grad[lo:hi] * sign
    i = int(np.argmax(seg))
    if i == 0 or i == seg.size - 1:
        return None
    a, b, c = float(seg[i - 1]), float(seg[i]), float(seg[i + 1])
    curve = a - 2.0 * b + c
    off = 0.5 * (a - c) / curve if curve < 0 else 0.0
    return lo + i + 0.5 + off, b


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
        cols, shifts = [], []
        for r in range(r1 - r0):
            at_l = _peak(gl[r], lo, hi, sign)
            if at_l is None or at_l[1] < step:
                continue
            # the same edge in the right view: within a few pixels of where the blob's disparity puts it
            at = int(round(at_l[0] - disparity_px))
            at_r = _peak(gr[r], at - _SEARCH_DISPARITY_PX, at + _SEARCH_DISPARITY_PX + 1, sign)
            if at_r is None or at_r[1] < step:
                continue
            cols.append(at_l[0])
            shifts.append(at_l[0] - at_r[0])
        if len(cols) < _MIN_ROWS:
            return None
        sides.append((median(np.asarray(cols)), median(np.asarray(shifts))))
    (xl, dl), (xr, dr) = sides
    d = 0.5 * (dl + dr)
    # the two edges of one face agree, and with the blob's own disparity (SGBM's, smeared along them)
    if not (d > 0 and xr > xl) or abs(dl - dr) > max(_AGREE_PX, _AGREE_SHARE * d):
        return None
    if abs(d - disparity_px) > max(_AGREE_PX, _AGREE_SHARE * disparity_px):
        return None
    return EdgeFace(d, xl + c0, xr + c0, (r0, r1), (dl, dr))
