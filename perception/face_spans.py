"""Two components of one face, joined across the span between them (``join_fragments``).

On a flat or faintly textured face SGBM matches only its silhouette's edges, and a slanted face's two
edges stand at two depths: the obstacle mask holds two strips a face's width apart.  They are one face
where the images say so: a flat span unlike the background beside the pair, or closed by the face's top
edge (``spans_one_face``), the face's silhouette edges at the pair's outer sides in both views
(``outer_edges_found``), or the span matching as the surface joining them (``span_matches_pair``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import cv2
import numpy as np

from perception.cost_curve import OWN_REACH_PX, offset_cost_curve, pixel_costs
from perception.depth_jumps import jump_px
from perception.evidence import CURVE_MAX_PIXELS, DISTINCT_MIN, EVIDENCE_RATIO, FACE_TOL_FRACTION, FACE_TOL_PX
from perception.fragments import boxes_touch
from perception.order_stats import median
from perception.silhouette_edges import flat_face_edges

#: the background beside a blob is looked at in strips at least this wide (px) on each side
BESIDE_MIN_PX = 16


def beside(
    image: np.ndarray, box: tuple[int, int, int, int], rows: tuple[int, int], gap_px: int, side_px: int
) -> tuple[np.ndarray, np.ndarray]:
    """The strips of ``image`` left and right of a box (x, y, w, h) in ``rows`` (y0, y1): ``side_px`` wide,
    ``gap_px`` clear of the box, clipped to the image (a strip may be narrower, or empty)."""
    x, _, w, _ = box
    y0, y1 = rows
    width = image.shape[1]
    return (image[y0:y1, max(0, x - gap_px - side_px) : max(0, x - gap_px)],
            image[y0:y1, min(width, x + w + gap_px) : min(width, x + w + gap_px + side_px)])


#: a flat span joins two edges only where the disparities seen in it contradict the pair's in at most
#: this share of its pixels (a face's own faint texture may match; something else seen between may not)
_SPAN_MAX_CONTRARY = 0.1
#: ... where its grey levels spread no more than this many times the frame's noise (a flat surface's
#: spread is the noise's; at least one grey level, the 8-bit quantum) ...
SPAN_MAX_SPREAD_SIGMAS = 2.0
#: ... and where at most this share of the background beside the pair (on each side, the same rows) lies
#: within this many of those spreads of the span's level
_SPAN_MAX_LOOKALIKE = 0.5
_SPAN_MIN_CONTRAST_SIGMAS = 3.0


def _contradicted(seen: np.ndarray, expected: float | np.ndarray, tol_px: float | np.ndarray) -> bool:
    """Do more than ``_SPAN_MAX_CONTRARY`` of the disparities SGBM saw in a span (0 = none) stand
    farther than ``tol_px`` from the ``expected`` one?"""
    return bool(np.mean((seen > 0) & (np.abs(seen - expected) > tol_px)) > _SPAN_MAX_CONTRARY)


def spans_one_face(
    gray: np.ndarray,
    disparity: np.ndarray,
    a: tuple[int, int, int, int],
    b: tuple[int, int, int, int],
    d_pair: float,
    tol_px: float,
    noise_sigma: float,
    right: np.ndarray | None = None,
) -> bool:
    """Are two fragments at one disparity the two vertical edges of one weakly textured face?

    On a flat face (a painted box, a board) SGBM matches only the silhouette's vertical edges: the
    interior is vetoed as flat, so the mask holds two strips a face's width apart and the face would
    be measured as two thin obstacles.  They are one face when they share most of their rows, nothing
    seen between them stands at another depth, and the span between them is a surface of its own: flat
    (its grey levels spread like the frame's noise, ``DepthMap.noise_sigma``) and unlike the background
    beside the pair: on each side in view, at most half of the background's pixels in those rows lie
    within ``_SPAN_MIN_CONTRAST_SIGMAS`` of that spread of the span's level.  Two posts with the sky or
    a flat wall between them fail the last test (the span looks like their outside), a hedge or a trunk
    seen between two blobs the flatness test (and the outer edges' test below), a lawn the depth test.

    A span that is not flat (a face's faint texture under the sensor's noise, mortar or plank lines, the
    lawn beside its lower rows) is still one face's when, with the ``right`` view, the face's silhouette
    edges are found at the pair's outer sides (``outer_edges_found``): a gain, blur or vignetting
    difference between the cameras moves a face's two edges by opposite amounts, so SGBM reads them at
    two disparities, and with a far face's interior unmatched they are two fragments.

    Two that share only their foot (one edge's strip cut short above, where the face is as dark as the
    backdrop beside it) are one face only where all three hold: the span flat, unlike the background
    beside the pair, and the face's silhouette edges at the pair's outer sides in both views (a fragment
    of lawn or shadow at a thing's foot also shares its row).
    """
    (ax, ay, aw, ah), (bx, by, bw, bh) = sorted((a, b))
    x0, x1 = ax + aw, bx  # the span's columns
    r0, r1 = max(ay, by), min(ay + ah, by + bh)
    shares_most = r1 - r0 >= 0.5 * max(ah, bh)
    shares_half = r1 - r0 >= 0.5 * min(ah, bh)
    # an edge strip cut short below (its lower part too faint against the lawn beside it) still shares
    # the face's top with the other edge: only the top edge may then join them
    same_top = shares_half and abs(ay - by) <= _TOP_EDGE_SEARCH_PX
    # one cut short above (its upper part against a backdrop of the face's own grey) still meets the lawn
    # in the other's row, but so does a fragment of lawn or shadow at a thing's foot: only a flat span
    # unlike the background beside the pair, with both views' silhouette edges at the pair's outer
    # sides, may then join them
    foot_only = not (shares_most or same_top)
    if foot_only and not (shares_half and abs(ay + ah - by - bh) <= _TOP_EDGE_SEARCH_PX):
        return False
    if x1 - x0 < 3:
        return False
    if _contradicted(disparity[r0:r1, x0:x1], d_pair, tol_px):
        return False
    inside = gray[r0:r1, x0:x1].astype(np.float32)
    level = median(inside.ravel())
    spread = max(1.4826 * median(np.abs(inside.ravel() - level)), noise_sigma)
    flat = spread <= SPAN_MAX_SPREAD_SIGMAS * max(noise_sigma, 1.0)
    if not flat and right is None:
        return False
    pair = (ax, r0, bx + bw - ax, r1 - r0)
    sides = [sd for sd in beside(gray, pair, (r0, r1), 0, x1 - x0) if sd.shape[1] >= 3]
    band = _SPAN_MIN_CONTRAST_SIGMAS * spread
    # the background seen through a gap would show the span's level beside the pair too
    surface = (shares_most or foot_only) and bool(sides) and all(
        float(np.mean(np.abs(sd.astype(np.float32) - level) <= band)) <= _SPAN_MAX_LOOKALIKE for sd in sides
    )
    if foot_only:
        return flat and surface and right is not None and outer_edges_found(gray, right, a, b, d_pair, noise_sigma)
    # where the background beside the pair looks like the span (a dark face before a shadowed lawn or a
    # dark wall), the face's own top edge still tells it: an occluding face ends in an edge at its top
    # that runs across the whole span and stops where the face stops
    if not (surface or top_edge_closes(gray, (ax, min(ay, by), bx + bw - ax, r1 - min(ay, by)), (x0, x1),
                                       (min(ay, by), max(ay, by)), noise_sigma)):
        return False
    # a span that is not flat is one face's where both views show its outer silhouette edges (the costlier
    # test, last)
    return flat or (right is not None and outer_edges_found(gray, right, a, b, d_pair, noise_sigma))


#: a face's silhouette edge found for a pair of fragments may lie this many pixels outside the pair's
#: boxes (the edge's sub-pixel column against the mask's, which SGBM's window fattens: inside them)
_OUTER_EDGE_SLACK_PX = 2


def outer_edges_found(
    left: np.ndarray, right: np.ndarray, a: tuple[int, int, int, int], b: tuple[int, int, int, int],
    d_pair: float, noise_sigma: float,
) -> bool:
    """Are the silhouette edges of one face, measured over the box of two fragments side by side
    (``flat_face_edges`` about their disparity ``d_pair``: a clear step in both views, in enough rows,
    the two edges' disparities agreeing), the pair's outer sides, each edge within its own fragment?"""
    (ax, ay, aw, ah), (bx, by, bw, bh) = sorted((a, b))
    y0, y1 = min(ay, by), max(ay + ah, by + bh)
    edges = flat_face_edges(left, right, (ax, y0, bx + bw - ax, y1 - y0), d_pair, noise_sigma)
    if edges is None:
        return False
    m = _OUTER_EDGE_SLACK_PX
    return ax - m <= edges.left_px <= ax + aw and bx <= edges.right_px <= bx + bw + m


#: the top edge of a face between two fragments: the grey-level step between the rows above and below it,
#: each averaged over this many rows ...
_TOP_EDGE_ROWS = 3
#: ... must exceed this many of the step's noise sd (the frame's noise, ``sqrt(2 / rows)`` of it averaged)
_TOP_EDGE_SIGMAS = 4.0
#: ... in at least this share of the span's columns, one sign, and in at most _SPAN_MAX_LOOKALIKE of the
#: columns on either side of the pair (the edge stops with the face)
_TOP_EDGE_MIN_SHARE = 0.8
#: the row of the edge is searched this far about the fragments' top rows (their masks are fattened by
#: SGBM's window and the mask's morphology)
_TOP_EDGE_SEARCH_PX = 6
#: beside the pair the same edge is looked for this many rows above and below the span's
_TOP_EDGE_SLANT_PX = 3


def top_edge_closes(
    gray: np.ndarray, pair: tuple[int, int, int, int], span_cols: tuple[int, int], tops: tuple[int, int],
    noise_sigma: float,
) -> bool:
    """Does a horizontal edge at the top of two fragments close the span between them?

    A face's top occludes what lies behind it: in every column of the span its grey level steps at
    one row, the fragments' top (within ``_TOP_EDGE_SEARCH_PX`` of their mask's tops), by more than
    ``_TOP_EDGE_SIGMAS`` of the step's noise (the frame's own, ``noise_sigma``), and the step ends where the
    pair ends: beside the pair, in those rows, it shows in at most ``_SPAN_MAX_LOOKALIKE`` of the columns.
    Two posts with the sky or a wall seen between them have no such edge between them (the background
    runs on above and below their tops), and a horizon or a wall's top behind them runs on beside them."""
    x, _, w, _ = pair
    x0, x1 = span_cols
    k = _TOP_EDGE_ROWS
    lo, hi = max(k, tops[0] - _TOP_EDGE_SEARCH_PX), min(gray.shape[0] - k, tops[1] + _TOP_EDGE_SEARCH_PX)
    if x1 - x0 < 3 or hi <= lo:
        return False
    side = max(BESIDE_MIN_PX, x1 - x0)
    c0, c1 = max(0, x - side), min(gray.shape[1], x + w + side)  # the pair and what lies beside it
    # the mean of the k rows from each row down (k-row sums over the rows the search needs): the step at a
    # row is the mean below it minus the mean above it
    rows = gray[lo - k : hi + k, c0:c1].astype(np.float32)
    means = cv2.boxFilter(rows, -1, (1, k), anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
    step = means[k : k + hi - lo] - means[: hi - lo]  # (rows lo..hi, columns c0..c1)
    x, x0, x1 = x - c0, x0 - c0, x1 - c0
    limit = _TOP_EDGE_SIGMAS * max(noise_sigma, 1.0) * float(np.sqrt(2.0 / k))
    span = step[:, x0:x1]
    shares = np.maximum(np.mean(span > limit, axis=1), np.mean(span < -limit, axis=1))
    row = int(np.argmax(shares))
    if shares[row] < _TOP_EDGE_MIN_SHARE:
        return False
    sign = 1.0 if np.mean(span[row] > limit) >= np.mean(span[row] < -limit) else -1.0
    # the same edge beside the pair: a step of the same sign, at least half the span's, a few rows up or
    # down (a slanted crest or wall top runs on at a neighbouring row)
    same = max(limit, 0.5 * median(np.abs(span[row])))
    near_rows = (sign * step[max(0, row - _TOP_EDGE_SLANT_PX) : row + _TOP_EDGE_SLANT_PX + 1]).max(axis=0, keepdims=True)
    for sd in beside(near_rows, (x, 0, w, 1), (0, 1), 0, side):
        if sd.shape[1] >= 3 and float(np.mean(sd > same)) > _SPAN_MAX_LOOKALIKE:
            return False
    return True


#: two fragments farther apart in disparity than a depth jump may still be one slanted face when their
#: disparities differ by at most this ratio (a face turned up to ~60 degrees across a box's width at 3-10 m)
_SLANT_MAX_RATIO = 1.25


#: the span between two fragments is matched this far (px) clear of them: the 9x9 mean removal and the
#: 3x3 error of ``perception.cost_curve`` reach 5 px, and the fragments' own edges must not decide it
_SPAN_CLEAR_PX = 6
#: ... and in this many parts across the gap, each of which must match as the surface joining them
_SPAN_PARTS = 3


def _between(
    a: tuple[int, int, int, int], b: tuple[int, int, int, int], reach_px: int
) -> tuple[int, int, int, int] | None:
    """The part of the image between two boxes that share rows (the columns between them, the shared
    rows) or columns (the rows between them, the shared columns), at least half the smaller box's, as
    a box (x, y, w, h) ``_SPAN_CLEAR_PX`` clear of both; side by side, also ``reach_px`` clear of the
    right-hand box, so that no disparity up to it samples that box in the right view; None when they
    share too little or nothing is left between them."""
    (ax, ay, aw, ah), (bx, by, bw, bh) = sorted((a, b))
    r0, r1 = max(ay, by), min(ay + ah, by + bh)
    c0, c1 = max(ax, bx), min(ax + aw, bx + bw)
    m = _SPAN_CLEAR_PX
    if r1 - r0 < 0.5 * min(ah, bh) and c1 - c0 < 0.5 * min(aw, bw):
        return None  # a face's two edges share most of their rows (its top and its foot), or columns
    if r1 > r0 and c1 <= c0:  # side by side
        x0, x1 = ax + aw + m, bx - reach_px - m
        return (x0, r0, x1 - x0, r1 - r0) if x1 > x0 else None
    if c1 > c0 and r1 <= r0:  # one above the other
        (_, y0a, _, h0a), (_, y0b, _, h0b) = sorted((a, b), key=lambda box: box[1])
        y0, y1 = y0a + h0a + m, y0b - m
        return (c0, y0, c1 - c0, y1 - y0) if y1 > y0 else None
    return None


def _nothing_between(
    labels: np.ndarray, box_a: tuple[int, int, int, int], box_b: tuple[int, int, int, int], a: int, b: int
) -> bool:
    """Is the image between two components' boxes (``_between``) free of every other component?"""
    span = _between(box_a, box_b, 0)
    if span is None:
        return False
    x, y, w, h = span
    seen = labels[y : y + h, x : x + w]
    return bool(((seen == 0) | (seen == a) | (seen == b)).all())


def span_matches_pair(
    left: np.ndarray,
    right: np.ndarray,
    disparity: np.ndarray,
    a: tuple[int, int, int, int],
    b: tuple[int, int, int, int],
    d_a: float,
    d_b: float,
    min_pixels: int,
    ground_px: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> bool:
    """Do the images say that what lies between two fragments is the surface joining them?

    The matching-cost side of ``spans_one_face``, for a face with a texture too faint for SGBM's
    windows (vetoed as flat, or left unmatched) and for a slanted face, whose two edges stand at two
    depths: the pixels between the fragments (``_between``) are matched at the disparity of the
    surface joining them (linear in the column, from one fragment's median disparity to the other's)
    shifted by a common offset (``offset_cost_curve``).  They are that surface when the hypothesis
    or a nearer offset up to 2 px (the fragments' medians lean farther than their face) is the
    curve's lowest point and a distinct one (``CostCurve.distinctness`` at least ``DISTINCT_MIN``, as
    a blob's own reading must be) with at most ``EVIDENCE_RATIO`` of a typical offset's error
    (``CostCurve.support``), and at most that share of the error at the ground's disparity there, row
    by row (``ground_px(rows, columns)``), in each of ``_SPAN_PARTS`` parts across the gap: a hedge or a wall
    seen through a gap between two things matches better at its own, farther disparity, a flat sky or
    wall matches every offset alike, and the lawn behind matches its own disparity, which changes from
    row to row as no one offset does.  Nothing SGBM saw between them may stand at another depth
    (``_SPAN_MAX_CONTRARY``)."""
    reach = int(np.ceil(max(d_a, d_b)))
    span = _between(a, b, reach)
    if span is None:
        return False
    x, y, w, h = span
    if x - reach - 3 < 0 or w * h < min_pixels:
        return False
    ca, cb = a[0] + 0.5 * a[2], b[0] + 0.5 * b[2]
    ys, xs = np.mgrid[y : y + h, x : x + w]
    ys, xs = ys.ravel(), xs.ravel()
    t = np.clip((xs - ca) / (cb - ca), 0.0, 1.0) if abs(cb - ca) >= 1.0 else np.full(xs.size, 0.5)
    hyp = d_a + t * (d_b - d_a)
    if _contradicted(disparity[ys, xs], hyp, np.maximum(FACE_TOL_PX, FACE_TOL_FRACTION * hyp)):
        return False
    few = np.linspace(0, ys.size - 1, min(ys.size, CURVE_MAX_PIXELS)).astype(np.intp)
    ys, xs, hyp = ys[few], xs[few], hyp[few]
    # the surface must show all along the span, not only where one fragment's other edge or a tuft
    # lies in it: each third of it (across the gap between the two) must match as the surface
    across = xs if a[1] < b[1] + b[3] and b[1] < a[1] + a[3] else ys
    lo, hi = float(across.min()), float(across.max()) + 1.0
    for k in range(_SPAN_PARTS):
        part = (across >= lo + k * (hi - lo) / _SPAN_PARTS) & (across < lo + (k + 1) * (hi - lo) / _SPAN_PARTS)
        if part.sum() < min_pixels:
            return False
        py, px, ph = ys[part], xs[part], hyp[part]
        curve = offset_cost_curve(left, right, py, px, ph, 2.0)
        best = curve.lowest_px()
        if best < -OWN_REACH_PX:
            return False  # it matches farther than the pair: what is seen between them lies behind them
        # the fragments' medians lean farther than their face (SGBM fattens an edge into what lies behind
        # it): a face matching up to 2 px nearer than the line through them is that face
        curve = replace(curve, sgbm_px=best)
        if curve.distinctness() < DISTINCT_MIN or curve.support() > EVIDENCE_RATIO:
            return False
        at_pair = float(pixel_costs(left, right, py, px, ph + best).mean())
        if at_pair > EVIDENCE_RATIO * float(pixel_costs(left, right, py, px, ground_px(py, px)).mean()):
            return False
    return True


def join_fragments(
    labels: np.ndarray,
    stats: np.ndarray,
    disparity: np.ndarray,
    gap_px: int,
    depth_ratio: float,
    min_jump_px: float,
    gray: np.ndarray | None = None,
    noise_sigma: float = 0.0,
    surface_between: Callable[[tuple[int, int, int, int], tuple[int, int, int, int], float, float], bool] | None = None,
    min_pixels: int = 1,
    right_gray: np.ndarray | None = None,
) -> tuple[int, np.ndarray, np.ndarray]:
    """Relabel the components of one face as one: components whose boxes overlap or lie within
    ``gap_px`` of each other and whose median disparities differ by less than a depth jump (as the
    cuts define it: ``depth_ratio`` of the larger, at least ``min_jump_px``).  A weakly or periodically
    textured face (planks, bricks) leaves holes in SGBM's depth that split its mask; measured as one,
    the face refinement sees all of it.  With the left image (``gray``), components further apart are
    joined too where they are the two edges of one flat face (``spans_one_face``; with ``right_gray``
    also of a textured one whose outer silhouette edges both views show), and where
    ``surface_between(box_a, box_b, d_a, d_b)`` says the images show the surface joining them between
    them (``span_matches_pair``: a faint or slanted face, its two edges up to ``_SLANT_MAX_RATIO`` apart
    in disparity), if both have ``min_pixels`` and no other component lies between them (the nearer
    one is the neighbour to join).  Returns (count, labels, stats) as connectedComponentsWithStats."""
    count = len(stats)
    if count <= 2:
        return count, labels, stats
    med = np.zeros(count)
    for lab in range(1, count):
        x, y, w, h = (int(v) for v in stats[lab, :4])
        d = disparity[y : y + h, x : x + w][labels[y : y + h, x : x + w] == lab]
        d = d[d > 0]
        med[lab] = median(d) if d.size else 0.0
    parent = list(range(count))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a in range(1, count):
        for b in range(a + 1, count):
            box_a, box_b = tuple(int(v) for v in stats[a, :4]), tuple(int(v) for v in stats[b, :4])
            near, far = max(med[a], med[b]), min(med[a], med[b])
            if far <= 0 or root(a) == root(b):
                continue
            tol = jump_px(near, depth_ratio, min_jump_px)
            within = near - far <= tol
            joined = within and boxes_touch(box_a, box_b, gap_px)  # type: ignore[arg-type]
            if not joined and gray is not None and (within or near <= _SLANT_MAX_RATIO * far):
                # the two edges of one flat face; SGBM may read them apart (a slanted face, or one edge
                # misread in a noisy camera): what is seen between them may stand anywhere between the two
                joined = spans_one_face(gray, disparity, box_a, box_b, 0.5 * (near + far),  # type: ignore[arg-type]
                                        0.5 * (near - far) + tol, noise_sigma, right_gray)
            if not joined and surface_between is not None and near <= _SLANT_MAX_RATIO * far:
                joined = (
                    min(stats[a, 4], stats[b, 4]) >= min_pixels
                    and _nothing_between(labels, box_a, box_b, a, b)  # type: ignore[arg-type]
                    and surface_between(box_a, box_b, med[a], med[b])  # type: ignore[arg-type]
                )
            if joined:
                parent[root(b)] = root(a)
    roots = np.array([root(i) for i in range(count)])
    if (roots == np.arange(count)).all():
        return count, labels, stats
    uniq, group = np.unique(roots, return_inverse=True)  # root 0 (the background) stays label 0
    new_labels = group[labels].astype(np.int32)
    out_stats = np.zeros((len(uniq), 5), dtype=np.int32)
    for g in range(1, len(uniq)):
        members = stats[group == g]
        x0, y0 = members[:, 0].min(), members[:, 1].min()
        x1, y1 = (members[:, 0] + members[:, 2]).max(), (members[:, 1] + members[:, 3]).max()
        out_stats[g] = (x0, y0, x1 - x0, y1 - y0, members[:, 4].sum())
    return len(uniq), new_labels, out_stats
