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

Where SGBM matched one side of such a face only (``lone_edge_face``: the other side too faint in a noisy
camera, or against a backdrop as dark), the strip along it is the start: across the flat side, the next
vertical edge in the mean of the strip's rows that both views show where one face's other side would be.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from perception.order_stats import median, row_medians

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
#: a face's vertical edge is a straight line down its rows, tilted where the camera is rolled, or pitched
#: and the edge off the image's centre: the rows' sub-pixel columns lie within this much of the line
#: through them (the median absolute residual about a Theil-Sen line) ...
_MAX_EDGE_RESIDUAL_PX = 1.0
#: ... whose slope (px of column per row) is at most this: a camera rolled 5 deg tilts an upright edge by
#: 0.09, one pitched 12 deg by 0.1 at 230 px from the centre of a 440 px focal length (the ratio holds at
#: any resolution); a rounded thing's outline (a rock, a bush) slants or curves across its rows
_MAX_EDGE_SLOPE = 0.25
#: the Theil-Sen line is taken over at most this many of the rows (evenly spaced)
_LINE_MAX_ROWS = 48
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


def _peaks(grad: np.ndarray, lo: np.ndarray, width: int, sign: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``grad`` (``grad[r, i]`` lies between pixels i and i + 1), the sub-pixel column of the
    strongest step of ``sign`` (one for all rows, or a column of one per row) among the ``width`` columns
    from ``lo[r]`` (a parabola through the peak), and its size; NaN and 0 where the window leaves the
    strip or the peak is at its ends."""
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


def _upright(rows: np.ndarray, cols: np.ndarray) -> bool:
    """Do an edge's sub-pixel ``cols`` in its (distinct) ``rows`` lie on a line as an upright edge's do
    (``_MAX_EDGE_RESIDUAL_PX``, ``_MAX_EDGE_SLOPE``)?  The line is Theil-Sen's (the median of the pairwise
    slopes), which the rows where a stronger step inside the face was taken for the edge do not tilt."""
    few = np.linspace(0, rows.size - 1, min(rows.size, _LINE_MAX_ROWS)).astype(np.intp)
    r, c = rows[few], cols[few]
    i, j = np.triu_indices(r.size, 1)
    slope = median((c[j] - c[i]) / (r[j] - r[i]))
    level = cols - slope * rows  # each row's column moved along the line to row 0
    return abs(slope) <= _MAX_EDGE_SLOPE and median(np.abs(level - median(level))) <= _MAX_EDGE_RESIDUAL_PX


def _one_face(dl: float, dr: float, disparity_px: float) -> bool:
    """Are edges at disparities ``dl`` and ``dr`` the two sides of one face that SGBM read at
    ``disparity_px``?  They agree with each other, and their mean with SGBM's reading (smeared along
    them), within ``_AGREE_PX`` or ``_AGREE_SHARE``: a blur or gain difference between the views shifts
    the two by opposite amounts, which the mean cancels."""
    d = 0.5 * (dl + dr)
    return (d > 0 and abs(dl - dr) <= max(_AGREE_PX, _AGREE_SHARE * d)
            and abs(d - disparity_px) <= max(_AGREE_PX, _AGREE_SHARE * disparity_px))


def flat_face_edges(
    left: np.ndarray, right: np.ndarray, box: tuple[int, int, int, int], disparity_px: float, noise_sigma: float
) -> EdgeFace | None:
    """The face in ``box`` (its blob's box in the left view) measured from its vertical edges, starting
    from the blob's ``disparity_px``; None when either edge has too few rows with a clear step."""
    x, y, w, h = box
    w, h = min(w, left.shape[1] - x), min(h, left.shape[0] - y)  # (of a box reaching past the image, its part in it)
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
    # smoothed, a step of contrast C rises by at most C / (sqrt(2 pi) sigma) from one pixel to the next: a row
    # whose face and background differ by less cannot show its silhouette edge at ``step``
    min_contrast = step * math.sqrt(2.0 * math.pi) * _SMOOTH_SIGMA_PX
    # the face's grey level and the background's beside it, row by row: a face that stands across the
    # horizon has the sky beside its top rows and the lawn beside its lower ones, one brighter than the
    # face and the other darker, so its edge steps one way in some rows and the other way in the rest
    inside = row_medians(lv[:, x - c0 + w // 4 : x - c0 + max(w // 4 + 1, 3 * w // 4)])
    mid = x - c0 + w // 2
    sides = []
    for lo, hi, outside_cols, into in (
        (x - c0 - _SEARCH_MARGIN_PX, mid, slice(max(0, x - c0 - _SEARCH_MARGIN_PX), max(1, x - c0)), 1.0),
        (mid, x - c0 + w + _SEARCH_MARGIN_PX, slice(x - c0 + w, x - c0 + w + _SEARCH_MARGIN_PX), -1.0),
    ):
        outside = lv[:, outside_cols]
        if outside.size == 0:
            return None
        # the step's sign going left to right in each row: into the face on its left edge, out of it on
        # its right; none in a row where the face and the background beside differ too little for even a
        # sharp edge between them to make a step of ``step`` (``min_contrast``): a step found there is the
        # face's texture
        contrast = inside - row_medians(outside)
        sign = into * np.where(np.abs(contrast) >= min_contrast, np.sign(contrast), 0.0)[:, None]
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
        if not _upright(np.flatnonzero(good).astype(np.float64), cols):
            return None  # no edge of a face: an outline that slants or curves across the rows
        sides.append((median(cols), median(shifts)))
    (xl, dl), (xr, dr) = sides
    if not (xr > xl and _one_face(dl, dr, disparity_px)):
        return None
    return EdgeFace(0.5 * (dl + dr), xl + c0, xr + c0, (r0, r1), (dl, dr))


#: a vertical edge steps with one sign in this share of its rows at least (noise alone: half of them)
_ROW_SIGN_SHARE = 0.7
#: the step of a column profile is the difference of the means of this many columns on either side
#: (a step filter: noise falls with the columns averaged, a face's edge blurred over 2-3 px keeps it)
_STEP_COLUMNS = 3
#: the same edge in the right view, within a few columns of where the left view's puts it, needs this
#: many sigmas of its step (noise alone reaches it at one of those 5 columns in about one look in 150;
#: the left view's search over a face's width, a hundred columns or more, is held to _MIN_STEP_SIGMAS)
_CONFIRM_SIGMAS = 3.0


def _steps(profile: np.ndarray) -> np.ndarray:
    """``out[i]``: the mean of ``profile``'s ``_STEP_COLUMNS`` values from i + 1 less the mean of those
    up to i (the step between i and i + 1), 0 where either side leaves the profile."""
    k = _STEP_COLUMNS
    c = np.concatenate([[0.0], np.cumsum(profile, dtype=np.float64)])
    out = np.zeros(profile.size - 1)
    i = np.arange(k - 1, profile.size - k)
    out[i] = ((c[i + 1 + k] - c[i + 1]) - (c[i + 1] - c[i + 1 - k])) / k
    return out


def _profile_edge(
    rows_l: np.ndarray, steps_l: np.ndarray, steps_r: np.ndarray, lo: int, width: int, sign: float,
    disparity_px: float, step: float,
) -> tuple[float, float] | None:
    """The column (in the profiles' frame) and disparity of the step of ``sign`` among ``width`` columns
    from ``lo`` in the rows' mean profile of each view (``steps_l``, ``steps_r``: ``_steps`` of them),
    where it makes ``step`` in both and most of the left view's rows (``rows_l``) step with it; None
    elsewhere."""
    lo = max(0, lo)
    width = min(steps_l.size, lo + width) - lo
    if width < 3:
        return None
    at_l, size_l = _peaks(steps_l[None, :], np.array([lo]), width, sign)
    if not (np.isfinite(at_l[0]) and size_l[0] >= step):
        return None
    col = int(at_l[0])
    k = _STEP_COLUMNS
    if col - k + 1 < 0 or col + 1 + k > rows_l.shape[1]:
        return None
    row_steps = rows_l[:, col + 1 : col + 1 + k].mean(axis=1) - rows_l[:, col - k + 1 : col + 1].mean(axis=1)
    if (row_steps * sign > 0).mean() < _ROW_SIGN_SHARE:
        return None
    # the right view is looked at in a few columns only, where the left view's edge puts it: fewer
    # chances for noise to make a step there than over the left view's search
    guess = int(round(float(at_l[0]) - disparity_px))
    at_r, size_r = _peaks(steps_r[None, :], np.array([guess - _SEARCH_DISPARITY_PX]), 2 * _SEARCH_DISPARITY_PX + 1, sign)
    if not (np.isfinite(at_r[0]) and size_r[0] >= step * _CONFIRM_SIGMAS / _MIN_STEP_SIGMAS):
        return None
    return float(at_l[0]), float(at_l[0] - at_r[0])


def lone_edge_face(
    left: np.ndarray, right: np.ndarray, box: tuple[int, int, int, int], disparity_px: float, noise_sigma: float,
    max_width_px: int, flat_side: Callable[[int, int, int, int], bool],
) -> EdgeFace | None:
    """A flat face of which SGBM matched one vertical side only (its blob, ``box``, a strip along it at
    ``disparity_px``): the face runs from that edge across a flat side (``flat_side(r0, r1, c0, c1)``:
    is that part of the left view as flat as the depth's texture veto calls flat) to the next vertical
    edge, its other side, which both views show where one face's other side would be (``_one_face``, the
    flat face's own test, on the two edges' disparities and SGBM's reading).  The edges are found in
    the mean of the strip's rows by a step filter (a vertical edge keeps its step there, the noise falls
    with the pixels averaged: ``_MIN_STEP_SIGMAS`` of what remains).  None unless exactly one side has
    such a partner within ``max_width_px``: a lone edge between two flat surfaces says nothing of which
    is the face unless only one of them ends at its disparity."""
    x, y, w, h = box
    r0, r1 = max(y + _END_ROWS, 0), min(y + h - _END_ROWS, left.shape[0])
    if r1 - r0 < _MIN_ROWS or w < 1 or not 0 <= x < left.shape[1]:
        return None
    reach = int(math.ceil(disparity_px)) + _SEARCH_DISPARITY_PX + _SEARCH_MARGIN_PX + 2
    c0 = max(0, x - max_width_px - reach)
    c1 = min(left.shape[1], x + w + max_width_px + _SEARCH_MARGIN_PX + 2)
    rows_l = left[r0:r1, c0:c1].astype(np.float32)
    steps_l = _steps(rows_l.mean(axis=0))
    steps_r = _steps(right[r0:r1, c0:c1].astype(np.float32).mean(axis=0))
    # the noise of a difference of two means of _STEP_COLUMNS columns of (r1 - r0) rows
    step = _MIN_STEP_SIGMAS * max(noise_sigma, 0.5) * math.sqrt(2.0 / (_STEP_COLUMNS * (r1 - r0)))
    # the lone edge: the strongest step across the strip
    bx0, bx1 = max(0, x - c0 - _SEARCH_MARGIN_PX), min(steps_l.size, x - c0 + w + _SEARCH_MARGIN_PX)
    if bx1 - bx0 < 3:
        return None
    sign = math.copysign(1.0, float(steps_l[bx0 + int(np.argmax(np.abs(steps_l[bx0:bx1])))]))
    own = _profile_edge(rows_l, steps_l, steps_r, bx0, bx1 - bx0, sign, disparity_px, step)
    if own is None:
        return None
    own_col, own_d = own
    at = int(own_col)
    found = []
    for outward in (-1, 1):
        # the face side begins past the lone edge's step (the step filter's reach) and the strip
        if outward > 0:
            start = max(at + _STEP_COLUMNS, x - c0 + w)
            cols = np.arange(start, min(steps_l.size, start + max_width_px))
        else:
            start = min(at - _STEP_COLUMNS, x - c0 - 1)
            cols = np.arange(start, max(-1, start - max_width_px), -1)
        if cols.size < 3:
            continue
        hit = np.flatnonzero(np.abs(steps_l[cols]) >= step)
        if hit.size == 0:
            continue
        col = int(cols[hit[0]])
        a, b = sorted((at, col))
        if not flat_side(r0, r1, a + 2 + c0, b - 1 + c0):
            continue
        # the step filter's response rises over _STEP_COLUMNS columns to its peak: the walk meets its
        # near flank first, the peak lies beyond
        lo = col - 1 if outward > 0 else col - 2 * _STEP_COLUMNS - 1
        partner = _profile_edge(rows_l, steps_l, steps_r, lo, 2 * _STEP_COLUMNS + 3,
                                math.copysign(1.0, float(steps_l[col])), own_d, step)
        if partner is None:
            continue
        p_col, p_d = partner
        if not _one_face(own_d, p_d, disparity_px):
            continue
        found.append((p_col, p_d))
    if len(found) != 1:
        return None
    # the lone edge and its partner, left to right (the partner lies past the strip on one side)
    (xl, dl), (xr, dr) = sorted([own, found[0]])
    return EdgeFace(0.5 * (dl + dr), xl + c0, xr + c0, (r0, r1), (dl, dr))
