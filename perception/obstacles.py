"""Stage 3: obstacles from the points that stand above the ground.

Height band -> morphology -> cuts at depth discontinuities (``perception.depth_jumps``) -> connected
components (split again where their disparities are clearly bimodal; the components of one face joined
across the span between them, ``perception.face_spans``) -> area threshold in square metres at the
component's range -> per obstacle:

* the face's sub-pixel disparity (``perception.depth.refine_face_disparity`` over the eroded
  convex hull, an upright-face model, straight or yawed as the pixels decide);
* ``distance_m``: a low percentile of the horizontal distances of the face's points from the
  point under the camera (without a face model, the median of SGBM's points, moved to the reading
  the blob's cost curve places them at);
* ``width_m`` / ``height_m``: from the face's photometric silhouette (face vs background
  hypothesis per pixel, in both views because each view's occlusions spoil one side), which
  undoes SGBM's foreground fattening; a flat face's from its silhouette edges
  (``perception.silhouette_edges``), also where SGBM matched one of them only; SGBM's mask, corrected
  for its measured fattening, when the texture is too weak to tell;
* ``bearing_deg`` (of the face's middle) and the angular span, bbox, a confidence;
* the tests of where it meets the ground (``perception.ground_contact``): a blob that floats above
  the ground its reading puts it on is a mismatch or needs more evidence;

and the obstacles that are fragments of one face merged (``perception.fragments``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import cv2
import numpy as np

from camera.frames import Calibration
from mowerd.config import DepthConfig, GroundConfig, ObstacleConfig
from perception.cost_curve import (
    OTHER_MIN_PX,
    OWN_REACH_PX,
    CostCurve,
    blob_cost_curve,
    offset_cost_curve,
    pixel_costs,
)
from perception.depth import (
    DepthMap,
    FaceFit,
    PointSampler,
    UprightModel,
    fit_disparity_plane,
    refine_face_disparity,
    robust_lstsq,
    rows_with_depth,
)
from perception.depth_jumps import far_side_of_jumps, jump_px
from perception.evidence import CURVE_MAX_PIXELS, DISTINCT_MIN, EVIDENCE_RATIO, FACE_TOL_FRACTION, FACE_TOL_PX
from perception.face_spans import (
    BESIDE_MIN_PX,
    SPAN_MAX_SPREAD_SIGMAS,
    beside,
    join_fragments,
    span_matches_pair,
)
from perception.fragments import fragments_of_standing, merge_fragments
from perception.geometry import GroundPlane, back_project_pixels, bearing_deg, ray_dot
from perception.ground_contact import (
    Contact,
    Feet,
    column_bottoms,
    contact_gap,
    foot_disparity,
    forward_per_depth,
    ground_disparity,
    ground_visible_below,
)
from perception.noise import noise_texture_quantile, texture_strength
from perception.order_stats import median, percentiles, row_medians
from perception.result import Obstacle
from perception.row_bands import inverse_variance_weight
from perception.silhouette_edges import EdgeFace, flat_face_edges, lone_edge_face

log = logging.getLogger(__name__)

#: the face refinement ignores this many pixels (beyond the matching window) along the component's
#: border, where SGBM smears the face into its background by up to a window and the right view is
#: occluded; on a weakly textured face those pixels are not rejected as outliers and bias the fit
_FACE_ERODE_EXTRA_PX = 2
#: the silhouette test looks this far beyond the component's bbox (a face is never fattened inwards,
#: but the component's bbox may be cut by the height band or the morphology)
_SILHOUETTE_MARGIN_PX = 4
#: a pixel belongs to the face only if the face explains it better than the background by this many
#: grey levels (3x3 mean absolute error): ties go to the background ...
_SILHOUETTE_MARGIN_GREY = 1.0
#: ... and by this many standard deviations of what the frame's noise alone makes of the two errors'
#: difference, where that is more (a camera noisier than 1 grey level; 3 sd: noise alone puts 1-2 % of
#: a uniform background's pixels on the face, with the frame's estimate of its noise, which reads pure
#: noise 16 % low; a margin of 1 grey level put 25-36 % there at sigma 4) ...
_SILHOUETTE_MARGIN_SDS = 3.0
#: ... which is this many of the noise's sigma: each error is a 3x3 mean of absolute differences of two
#: pixels, |N(0, 2 sigma^2)| each, and the two hypotheses share the left view's pixel (Monte Carlo over
#: pure noise at the shifts of a face 3-10 m away: 0.28-0.35 sigma)
_SILHOUETTE_NOISE_SD = 0.34
#: the face fit uses at most this many pixels (evenly spread); its disparity error falls as 1/sqrt(n)
#: and is ~0.01 px at 2000 on grass-like texture, below the renderer's and SGBM's systematic errors
_FIT_MAX_PIXELS = 2000
#: a depth split keeps both parts only if each holds this share of the component's pixels
_SPLIT_MIN_SHARE = 0.1
#: the yawed face model must lower the photometric RMS by this fraction to be preferred
_YAW_GAIN = 0.03
#: a slanted blob's readings are its SGBM readings' means over this window (px; about 1000 readings)
_SLANT_WINDOW_PX = 31
#: beyond the range a frame resolves, a blob whose foot lies more than this many depth jumps farther
#: than its reading floats (``_floats_beyond_range``): three times what the foot test asks of a blob
#: where the images also match the farther reading (``_stands_farther``), since there no image test
#: backs it.  On a level lawn a jump's 0.5 px is 3 rows under a 0.46 m camera, 2.3 under a 0.35 m one;
#: the device's depth (its median filter and left-right check) leaves a smooth face's lowest rows
#: unmatched, 2.7 jumps of them on the demo's trash can at 7.3 m (``tests/test_production_defaults.py``)
_FAR_FLOAT_JUMPS = 3.0
#: ... unless the image below it continues it: the median grey levels of its pixels and of the gap below
#: it differ by at most this many sd of the frame's noise (two medians of one uniform face differ by a
#: fraction of one pixel's noise; on the field tuning seeds 0-29 and seeds 30-59, 9 of 11 real faces'
#: floating parts were within 2 sd, and 7 of 69 backdrops matched too near)
_SAME_SURFACE_SIGMAS = 2.0
#: the widest flat face a lone edge strip is searched across for its other side (m, at the strip's distance)
_LONE_EDGE_MAX_WIDTH_M = 1.5
#: a lone edge strip's least height (px) and height over width
_LONE_EDGE_MIN_ROWS = 15
_LONE_EDGE_MIN_ASPECT = 1.5
#: a strip of a contact gap (``_ground_shows_through``) can show the blob's own foot with this many pixels:
#: one row of a strip as wide as SGBM's window (a person's feet may fill only the gap's first row)
_GAP_STRIP_MIN_PIXELS = 5
#: at most this many of a contact gap's pixels are matched (evenly spaced)
_GAP_MAX_PIXELS = 10000
#: the silhouette is used only if each test gives the face this share of the component's pixels
_SILHOUETTE_MIN_SHARE = 0.5
#: SGBM's mask extends this many pixels beyond half its window on every side of a face (measured
#: on the bench's boxes at 1.3-10.5 m: always 3 px with a 5 px window)
_SGBM_EXTRA_FAT_PX = 1
#: the silhouette's 3x3 error window fattens it by about its radius against a textureless background
_SILHOUETTE_FAT_PX = 2


#: a refined face model must agree with at least this share of the component's SGBM disparities: one
#: that agrees with fewer has aligned something else (a weak face beside flat sky) and is not its face
_MIN_AGREEING_SHARE = 0.5


def _consistent(d: np.ndarray, model_d: np.ndarray) -> np.ndarray:
    """Which SGBM disparities ``d`` agree with a face model's ``model_d``."""
    return np.asarray(np.abs(d - model_d) < FACE_TOL_PX + FACE_TOL_FRACTION * model_d)


def _agrees(d: np.ndarray, model_d: np.ndarray) -> bool:
    return bool(_consistent(d, model_d).mean() >= _MIN_AGREEING_SHARE) if d.size else False


@dataclass
class Measured:
    """The 3-D points of one obstacle in ground coordinates (after the face refinement)."""

    forward_m: np.ndarray
    right_m: np.ndarray
    height_m: np.ndarray
    refined: bool
    #: the points on the refined face (the nearest point of an obstacle is on its front face)
    on_face: np.ndarray
    #: the points whose SGBM disparity agrees with the face model (the face with its fattened rim)
    consistent: np.ndarray
    #: the face's photometric silhouette for the width and height: right_m of the left-reference
    #: test (for the right edge), right_m of the right-reference test (left edge), height_m of both
    silhouette: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    #: False: no face model agrees with most of the blob's disparities (its distance is their median)
    coherent: bool = True
    #: a flat face measured from its silhouette edges (``perception.silhouette_edges``): its columns
    #: give the width
    edges: EdgeFace | None = None
    #: the edges give only the face's columns (a refined face whose photometric silhouette was not
    #: decisive): they are no evidence for its reading (``ObstacleExtractor._edges_support``)
    edges_for_width_only: bool = False
    #: how far inside the blob's outline ``on_face`` begins (px): the refined face is the blob's eroded
    #: interior, so its lowest points lie this far above the blob's foot
    on_face_inset_px: int = 0
    #: a slanted blob's points, at its readings' local means (``slant_field``): no noise of single
    #: readings, so their nearest is the blob's
    smoothed: bool = False
    #: for a refined face: each point's image column, the disparity it is placed at, and SGBM's own
    #: reading of it (``ObstacleExtractor._inner_edge_readings``)
    columns_px: np.ndarray | None = None
    disparity_px: np.ndarray | None = None
    sgbm_px: np.ndarray | None = None


@dataclass
class FrameViews:
    """What the measurement of every obstacle of one frame looks at."""

    depth: DepthMap
    plane: GroundPlane
    #: the rectified pair for the face refinement (None: on-device depth, no right image)
    left_gray: np.ndarray | None
    right_gray: np.ndarray | None
    #: how far the depth's obstacle mask reaches beyond a face's edges (px): a property of the
    #: depth's source (host SGBM: half its window + 1; the OAK's StereoDepth: camera.device_depth)
    mask_fat_px: float = 0.0
    #: the sd of a height measured at a range in this frame (``GroundEstimator.height_error_m``; None: unknown)
    height_error_m: Callable[[float], float] | None = None
    #: how far this frame resolves the height band from the ground (``GroundEstimator.resolvable_range_m``)
    range_m: float = float("inf")


def nonzero_pixels(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero`` of a 2-D bool or uint8 mask: (rows, columns) in row-major order, ``np.intp``.

    ``cv2.findNonZero`` lists the same pixels in the same order several times faster (0.1 vs 0.7 ms
    on a 640x400 mask).
    """
    pts = cv2.findNonZero(np.ascontiguousarray(mask).view(np.uint8))
    if pts is None:  # no pixel set
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    yx = pts.reshape(-1, 2)[:, ::-1].T.astype(np.intp)
    return yx[0], yx[1]


def components(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """``cv2.connectedComponentsWithStats(mask, connectivity=4)`` (count, labels, stats), labelled on the
    mask's bounding box only: the same labels (numbered in raster order) and boxes in frame coordinates,
    at a fraction of the cost on a mask of a few percent of the frame (0.02 against 0.8 ms on 640x400).
    The background's row of ``stats`` is not measured (zeros)."""
    labels = np.zeros(mask.shape, dtype=np.int32)
    rows = np.flatnonzero(mask.any(axis=1))
    if not rows.size:
        return 1, labels, np.zeros((1, 5), dtype=np.int32)
    cols = np.flatnonzero(mask.any(axis=0))
    r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    count, crop, stats, _ = cv2.connectedComponentsWithStats(mask[r0:r1, c0:c1], connectivity=4)
    labels[r0:r1, c0:c1] = crop
    stats[0] = 0
    stats[1:, 0] += c0
    stats[1:, 1] += r0
    return count, labels, stats


def obstacle_mask(
    depth: DepthMap, plane: GroundPlane, calib: Calibration, ground: GroundConfig, obstacles: ObstacleConfig,
    height_error_m: Callable[[float], float] | None = None,
) -> np.ndarray:
    """uint8 mask (0/1) of the pixels inside the height band and within range.

    Straight from the z-depth: a pixel's point is ``z * ray``, so its height is ``z (n . ray) + d``
    (``perception.geometry.ray_dot``: one sum of a row and a column vector, no (H, W, 3) points);
    the range test then looks only at the few percent of pixels inside the band.  With the frame's
    ``height_error_m`` (the sd of a height at a range), a pixel must also stand ``mask_floor_sigmas`` of it
    above the ground at its own range: far beyond the range the frame resolves the band to, the lawn's
    own scatter reaches into the band, and those pixels would join an obstacle there and widen it.
    """
    z = depth.depth_m
    valid = z > 0
    m = np.zeros(z.shape, dtype=bool)
    a, b = rows_with_depth(valid)  # the rows with any depth only
    zn = z[a:b] * ray_dot(calib, plane.normal)[a:b]  # the height above the ground minus the camera's
    off = np.float32(plane.offset_m)
    m[a:b] = valid[a:b] & (zn > np.float32(ground.min_height_m) - off) & (zn < np.float32(ground.max_height_m) - off)
    ys, xs = nonzero_pixels(m[a:b])
    ys += a
    pts = back_project_pixels(xs, ys, z[ys, xs], calib)
    fwd, right, _ = plane.ground_coordinates(pts)
    far = (fwd <= 0) | (fwd * fwd + right * right >= obstacles.max_distance_m**2)
    if height_error_m is not None and ys.size:
        # the floor at each pixel's range (the error grows smoothly with range: sampled every 0.25 m)
        reach = np.arange(0.0, obstacles.max_distance_m + 0.5, 0.25)
        floor = ground.mask_floor_sigmas * np.array([height_error_m(float(r)) for r in reach])
        above = zn[ys - a, xs] + off  # the pixels' heights above the ground
        far |= above < np.interp(np.hypot(fwd, right), reach, floor)
    m[ys[far], xs[far]] = False
    return m.view(np.uint8)


def inner_edge_at_own_depth(lo_m: float, hi_m: float, placed_px: float, seen_px: float) -> tuple[float, float]:
    """A face's extent across (``lo_m`` < ``hi_m``, right of the heading, both on one side of it,
    placed at disparity ``placed_px``) with its inner edge, the one nearer the heading, at that edge's own
    reading ``seen_px`` where that is farther.  A thing wholly to one side of the heading shows the camera
    its side that faces the heading, behind its front face: the silhouette's inner edge is that side's far
    end, and at the front face's depth it lies nearer the heading than it is (a box 1 m to the left at
    3.6 m: 7 cm).  A reading nearer than the face's moves nothing: a side is never nearer than the front."""
    if not 0.0 < seen_px < placed_px or lo_m * hi_m <= 0.0:
        return lo_m, hi_m
    scale = placed_px / seen_px
    return (lo_m, hi_m * scale) if hi_m < 0.0 else (lo_m * scale, hi_m)


def slant_field(dsub: np.ndarray, ok: np.ndarray) -> np.ndarray | None:
    """A blob's readings where no one disparity holds it (a wall along the path, a car seen at an angle):
    over the crop ``dsub``, the mean of the blob's SGBM readings (``ok``) within ``_SLANT_WINDOW_PX``,
    where those means span more than a cost curve's own reading reaches on either side of their median
    (``OWN_REACH_PX``, 5 to 95 % of the blob's pixels); None for a blob that one disparity holds (a face
    across the view), and for one less than two windows wide (its means are then those of its halves,
    which on a noisy camera differ by SGBM's errors, not by a slant).  The window holds hundreds of
    readings, so no pixel's own (SGBM's choice, with its noise) weighs in what it is tested or measured
    at."""
    if dsub.shape[1] < 2 * _SLANT_WINDOW_PX:
        return None
    k = (_SLANT_WINDOW_PX, _SLANT_WINDOW_PX)
    total = cv2.boxFilter(np.where(ok, dsub, 0.0).astype(np.float32), -1, k, normalize=False,
                          borderType=cv2.BORDER_CONSTANT)
    count = cv2.boxFilter(ok.astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    field = total / np.maximum(count, np.float32(1.0))
    return field if readings_span(field[ok]) else None


def readings_span(readings: np.ndarray) -> bool:
    """Do a blob's readings span more than a cost curve's own reading reaches on either side of their
    median (``OWN_REACH_PX``, 5 to 95 % of them), so that no one disparity holds them?"""
    lo, hi = percentiles(readings.astype(np.float64), (5.0, 95.0))
    return bool(hi - lo > 2.0 * OWN_REACH_PX)


@dataclass(frozen=True)
class Found:
    """A blob's obstacle, and whether it floats beyond the range its frame resolves
    (``ObstacleExtractor._floats_beyond_range``): kept only as a fragment of a standing one."""

    obstacle: Obstacle
    floats: bool


def face_silhouette(
    left_gray: np.ndarray,
    right_gray: np.ndarray,
    fit: FaceFit,
    plane: GroundPlane,
    calib: Calibration,
    region: tuple[int, int, int, int],
    floor_px: float,
    noise_sigma: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which pixels of ``region`` (x0, y0, x1, y1) show the face rather than the ground or sky behind.

    SGBM's window smears a face ~half a window into its background ("foreground fattening"), which
    inflates widths and heights by centimetres.  Here each pixel compares two hypotheses with a
    3x3 photometric error: the face's refined disparity plane, and the background (the ground
    plane's disparity, or ``floor_px`` above the horizon).  A pixel is the face's where its error is
    the smaller by a grey level, and by more than the frame's noise (``noise_sigma``, grey levels; 0:
    unknown, as for the device's depth) could make it (``_SILHOUETTE_MARGIN_SDS``): on a uniform
    background (sky, a shadowed lawn) both hypotheses match as well, and noise alone would otherwise put
    a share of it on the face.  Returns two masks in left-view pixels:
    from the left-reference test (trusted for the right edge) and from the right-reference test
    (trusted for the left edge); occlusions spoil each test on the other side.  The third array is
    the face's disparity at the region's pixels.
    """
    x0, y0, x1, y1 = region
    # the warps stay on the region's rows (horizontal shifts only): only those rows are needed
    lf, rf = left_gray[y0:y1].astype(np.float32), right_gray[y0:y1].astype(np.float32)
    # the right reference (pixel u of the right view shows the face's left-view pixel u + d) looks
    # d pixels further left: one grid (and background disparity) from there serves both tests
    c = fit.c
    rx0 = max(0, x0 - int(np.ceil(max(c, 0.0))) - 2)
    # pixel coordinates as a row and a column: the per-pixel arithmetic broadcasts to the grid
    uu = np.arange(rx0, x1, dtype=np.float64)[None, :]
    vv = np.arange(y0, y1, dtype=np.float64)[:, None]
    bg_all = ground_disparity(uu, vv, plane, calib, floor_px)
    margin = max(_SILHOUETTE_MARGIN_GREY, _SILHOUETTE_MARGIN_SDS * _SILHOUETTE_NOISE_SD * noise_sigma)
    rows_all = np.broadcast_to((vv - y0).astype(np.float32), bg_all.shape)

    def verdict(ref: np.ndarray, other: np.ndarray, cx0: int, sign: float) -> tuple[np.ndarray, np.ndarray]:
        """Face-better-than-background per pixel of ``ref[:, cx0:x1]``, and the face disparity there."""
        cols = slice(cx0 - rx0, None)
        u, v, rows = uu[:, cols], vv, rows_all[:, cols]
        # the face's disparity at the matching left-view pixel (the plane varies slowly: one
        # evaluation at the reference pixel, shifted by the centre disparity, is enough)
        d_face = fit.disparity(u + c, v) if sign > 0 else fit.disparity(u, v)
        patch = ref[:, cx0:x1]
        # the region's pixels as sampler points (one remap row on the calling thread when they fit)
        sampler = PointSampler(rows.ravel())

        def error(disp: np.ndarray) -> np.ndarray:
            warped = sampler.sample(other, (u + sign * disp).ravel(), cv2.INTER_LINEAR, cv2.BORDER_REPLICATE)
            return np.asarray(cv2.blur(cv2.absdiff(patch, warped.reshape(patch.shape)), (3, 3)))

        return error(d_face) + margin < error(bg_all[:, cols]), d_face

    # left reference: background just left of a face is occluded in the right view, so this test
    # is trusted for the face's right edge only ...
    left_ref, d_l = verdict(lf, rf, x0, -1.0)
    # ... and the right reference for its left edge; the face sits d pixels further left there
    right_ref, d_r = verdict(rf, lf, rx0, 1.0)
    shifted = np.zeros_like(left_ref)
    cols = np.rint(np.arange(rx0, x1)[None, :] + d_r).astype(np.intp) - x0
    rows = np.broadcast_to(np.arange(y1 - y0)[:, None], cols.shape)
    ok = right_ref & (cols >= 0) & (cols < x1 - x0)
    shifted[rows[ok], cols[ok]] = True
    return np.asarray(left_ref), shifted, d_l


def decisive_rows(
    gray: np.ndarray, disparity: np.ndarray, box: tuple[int, int, int, int], rows: tuple[int, int], gap_px: int,
    noise_sigma: float, beyond_range: np.ndarray,
) -> np.ndarray:
    """The rows of ``rows`` in which the photometric silhouette can tell a face from its background.

    A row is indecisive where the lawn beside the blob (``beside``: strips as wide as the blob, at least
    ``BESIDE_MIN_PX``) lies beyond the depth's range (``beyond_range``,
    one per row: the ground plane's disparity there is under ``depth.max_range_m``'s), the stereo did
    not match it (under a quarter of the strips' pixels have a disparity) and it is not flat (its grey
    levels spread over ``SPAN_MAX_SPREAD_SIGMAS`` times the frame's noise).  There, near the horizon,
    the lawn's texture is finer than the pixels (aliased to noise): any shift explains it as badly as
    the true one, and about half of its pixels beside a far face pass as face, widening it by tens of
    cm.  A flat background (the sky, a wall) loses every tie, and a matched or nearer one is resolved."""
    side = max(box[2], BESIDE_MIN_PX)
    d = np.hstack(beside(disparity, box, rows, gap_px, side))
    g = np.hstack(beside(gray, box, rows, gap_px, side)).astype(np.float32)
    if d.shape[1] == 0:
        return np.ones(rows[1] - rows[0], dtype=bool)
    matched = (d > 0).mean(axis=1) >= 0.25
    level = row_medians(g)[:, None]
    spread = 1.4826 * row_medians(np.abs(g - level))
    flat = spread <= SPAN_MAX_SPREAD_SIGMAS * max(noise_sigma, 1.0)
    ok = matched | flat | ~beyond_range
    # the test's 3x3 error window reaches one row up and down: a row next to an indecisive one is spoiled
    eroded = ok.copy()
    eroded[1:] &= ok[:-1]
    eroded[:-1] &= ok[1:]
    return np.asarray(eroded)


def filled_hull(sub: np.ndarray) -> np.ndarray:
    """uint8 mask of the filled convex hull of a boolean mask.

    Only each row's first and last pixel can be hull vertices (the rest lie between them): the hull
    of those ~2 h points is the same polygon as that of all the mask's pixels, at a twentieth of
    the cost on a near face.
    """
    out = np.zeros(sub.shape, dtype=np.uint8)
    hull = hull_polygon(sub)
    if hull.size:
        cv2.fillConvexPoly(out, hull, 1)
    return out


def hull_polygon(sub: np.ndarray) -> np.ndarray:
    """(K, 2) int32 (x, y) vertices of a boolean mask's convex hull (empty for an empty mask), from each
    row's first and last pixel (only those can be vertices)."""
    rows = np.flatnonzero(sub.any(axis=1))
    if not rows.size:
        return np.zeros((0, 2), dtype=np.int32)
    ends = sub[rows]
    first = np.argmax(ends, axis=1)
    last = ends.shape[1] - 1 - np.argmax(ends[:, ::-1], axis=1)
    pts = np.concatenate([np.stack([first, rows], axis=1), np.stack([last, rows], axis=1)]).astype(np.int32)
    return cv2.convexHull(pts).reshape(-1, 2)


def split_by_depth(sub: np.ndarray, disp: np.ndarray, min_pixels: int, min_ratio: float) -> list[np.ndarray]:
    """Split a component whose disparities are clearly bimodal (two objects at different ranges).

    Otsu's threshold on the log-disparity; split only when it explains most of the spread
    (effectiveness > 0.85; a slanted face's uniform spread gives 0.75) and the two medians
    differ by more than ``min_ratio``.
    """
    ok = sub & (disp > 0)
    vals = np.log(disp[ok])
    if vals.size < 2 * min_pixels:
        return [sub]
    hist, edges = np.histogram(vals, bins=64)
    centres = 0.5 * (edges[:-1] + edges[1:])
    w0 = np.cumsum(hist)[:-1].astype(np.float64)
    w1 = vals.size - w0
    s0 = np.cumsum(hist * centres)[:-1]
    m0 = s0 / np.maximum(w0, 1)
    m1 = (float((hist * centres).sum()) - s0) / np.maximum(w1, 1)
    between = w0 * w1 * (m0 - m1) ** 2 / float(vals.size) ** 2
    k = int(np.argmax(between))
    total = float(vals.var())
    if total <= 0 or between[k] / total < 0.85:
        return [sub]
    thr = float(np.exp(edges[k + 1]))
    near, far = ok & (disp >= thr), ok & (disp < thr)
    # both must be substantial: a ragged strip of smeared disparities along an edge is no object
    least = max(min_pixels, int(_SPLIT_MIN_SHARE * vals.size))
    if near.sum() < least or far.sum() < least:
        return [sub]
    if median(disp[near]) < (1.0 + min_ratio) * median(disp[far]):
        return [sub]
    return [near, far]


class ObstacleExtractor:
    def __init__(
        self, config: ObstacleConfig, ground: GroundConfig, depth: DepthConfig, calib: Calibration
    ) -> None:
        self.config = config
        self.ground_config = ground
        self.depth_config = depth
        self.calib = calib
        self._open = cv2.getStructuringElement(cv2.MORPH_RECT, (config.open_px, config.open_px))
        self._close = cv2.getStructuringElement(cv2.MORPH_RECT, (config.close_px, config.close_px))
        #: a vertical line as tall as SGBM's window: a strip thinner than the window cannot have been
        #: resolved by the matcher (its disparity is the window's neighbours' smeared along the rows:
        #: an obstacle's disparity carried along the horizon), so it is opened away
        self._open_rows = cv2.getStructuringElement(cv2.MORPH_RECT, (1, depth.block_size_px))
        k = depth.block_size_px + _FACE_ERODE_EXTRA_PX
        self._erode = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * k + 1, 2 * k + 1))
        #: the refined face's inset from the blob's outline (the erosion's reach)
        self._face_inset_px = k
        #: how far below a blob's lowest rows its foot is taken (rows): SGBM's window blurs a foot up by half
        #: its width
        self._foot_blur_rows = depth.block_size_px // 2 + 1

    def mask(self, depth: DepthMap, plane: GroundPlane, height_error_m: Callable[[float], float] | None = None) -> np.ndarray:
        m = obstacle_mask(depth, plane, self.calib, self.ground_config, self.config, height_error_m)
        if self.config.open_px > 1:
            m = cv2.morphologyEx(m, cv2.MORPH_OPEN, self._open)
            m = cv2.morphologyEx(m, cv2.MORPH_OPEN, self._open_rows)
        if self.config.close_px > 1:
            m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, self._close)
        ys, xs = nonzero_pixels(m)
        cut = far_side_of_jumps(depth.disparity_px, ys, xs, self.config.split_disparity_ratio, self.config.split_min_jump_px)
        m[ys[cut], xs[cut]] = 0
        return m

    def extract(
        self,
        depth: DepthMap,
        plane: GroundPlane,
        left_gray: np.ndarray | None = None,
        right_gray: np.ndarray | None = None,
        mask_fat_px: float | None = None,
        height_error_m: Callable[[float], float] | None = None,
        range_m: float = float("inf"),
    ) -> list[Obstacle]:
        """The obstacles of one frame; without both images the faces are not refined.  ``mask_fat_px``
        is the depth source's fattening of a face's mask (None: host SGBM's); ``height_error_m`` the sd
        of a height at a range in this frame (``FrameViews.height_error_m``), ``range_m`` the range it
        resolves the height band to (``FrameViews.range_m``)."""
        if mask_fat_px is None:
            mask_fat_px = self.depth_config.block_size_px // 2 + _SGBM_EXTRA_FAT_PX
        views = FrameViews(depth, plane, left_gray, right_gray, mask_fat_px, height_error_m, range_m)
        m = self.mask(depth, plane, height_error_m)
        _, labels, stats = components(m)
        count, labels, stats = self._join(labels, stats, views)
        found: list[Obstacle] = []
        floating: list[Obstacle] = []  # beyond the resolved range, far above their feet
        for label in range(1, count):
            x, y, w, h, area_px = (int(v) for v in stats[label])
            if area_px < self.config.min_pixels:
                continue
            sub = labels[y : y + h, x : x + w] == label
            disp = depth.disparity_px[y : y + h, x : x + w]
            parts = split_by_depth(sub, disp, self.config.min_pixels, 2.0 * self.config.split_disparity_ratio)
            for part in parts:
                for psub, box in self._pieces(views, part, x, y, whole=part is sub):
                    measured = self._measure(views, psub, box)
                    if measured is not None:
                        (floating if measured.floats else found).append(measured.obstacle)
        c = self.config
        found += fragments_of_standing(found, floating, c.close_px, c.split_disparity_ratio)
        found = merge_fragments(found, c.close_px, c.split_disparity_ratio)
        found.sort(key=lambda o: o.distance_m)
        for i, ob in enumerate(found, start=1):
            ob.id = i
        return found

    def _join(self, labels: np.ndarray, stats: np.ndarray, views: FrameViews) -> tuple[int, np.ndarray, np.ndarray]:
        """``join_fragments`` with this frame's views and the extractor's settings."""
        c = self.config
        return join_fragments(
            labels, stats, views.depth.disparity_px, c.close_px, c.split_disparity_ratio, c.split_min_jump_px,
            views.left_gray, views.depth.noise_sigma, self._surface_between(views), c.min_pixels, views.right_gray,
        )

    def _surface_between(
        self, views: FrameViews
    ) -> Callable[[tuple[int, int, int, int], tuple[int, int, int, int], float, float], bool] | None:
        """``span_matches_pair`` on this frame's views (None without both of them)."""
        left, right = views.left_gray, views.right_gray
        if left is None or right is None:
            return None
        l_img, r_img = left, right

        def ground_px(ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
            return ground_disparity(xs.astype(np.float64), ys.astype(np.float64), views.plane, self.calib, 0.0)

        def between(a: tuple[int, int, int, int], b: tuple[int, int, int, int], d_a: float, d_b: float) -> bool:
            return span_matches_pair(l_img, r_img, views.depth.disparity_px, a, b, d_a, d_b, self.config.min_pixels,
                                     ground_px)

        return between

    def _pieces(
        self, views: FrameViews, part: np.ndarray, x: int, y: int, whole: bool
    ) -> list[tuple[np.ndarray, tuple[int, int, int, int]]]:
        """The pieces (of at least ``min_pixels``) of a part of the component whose box starts at (x, y),
        with their boxes.  An unsplit (``whole``) component is 4-connected, so it is one piece filling
        its own box: no labelling needed.  A part split off by depth is labelled 8-connected and its
        pieces joined as the whole frame's components are (``join_fragments``): the two edges of a flat
        face stay one face when something nearer seen between them is split away."""
        if whole:
            return [(part, (x, y, part.shape[1], part.shape[0]))]
        n, plabels, pstats, _ = cv2.connectedComponentsWithStats(part.astype(np.uint8), connectivity=8)
        if n > 2:
            # the pieces in frame coordinates, as the joining sees components
            frame_labels = np.zeros(views.depth.disparity_px.shape, dtype=np.int32)
            frame_labels[y : y + part.shape[0], x : x + part.shape[1]] = plabels
            shifted = pstats.copy()
            shifted[:, 0] += x
            shifted[:, 1] += y
            n, joined, pstats = self._join(frame_labels, shifted, views)
            plabels = joined[y : y + part.shape[0], x : x + part.shape[1]]
            pstats = pstats.copy()
            pstats[:, 0] -= x
            pstats[:, 1] -= y
        pieces = []
        for pl in range(1, n):
            px, py, pw, ph, parea = (int(v) for v in pstats[pl])
            if parea >= self.config.min_pixels:
                pieces.append((plabels[py : py + ph, px : px + pw] == pl, (x + px, y + py, pw, ph)))
        return pieces

    def _face_points(
        self, views: FrameViews, sub: np.ndarray, box: tuple[int, int, int, int], own_shift_px: float = 0.0,
        slant: np.ndarray | None = None, reading: tuple[float, float] | None = None,
    ) -> Measured | None:
        """The blob's points: on its refined face where a face model fits, placed by its silhouette edges
        where none fits or the fit misses them; where no face model could be fitted at all and no edges
        place it, SGBM's own moved by ``own_shift_px`` (the blob's cost curve: where the images match it
        best against SGBM's median reading); where a model fits but explains too little of the blob
        (incoherent: a smear, a mixture), SGBM's own as they are.  A slanted blob (``slant``, its
        ``slant_field``) that no face model explains (a wall along the path, a car seen at an angle) has
        its points at those readings, moved by ``own_shift_px``.

        ``reading``: the blob's cost curve's own reading and its standard error (px), a second
        measurement of a face one disparity holds.  A face placed by its photometric fit is moved to the
        two measurements' inverse-variance mean, each weighted by how its own row bands agree
        (``perception.row_bands``; the curve's also by its candidates' grid): on texture that aliases,
        one of the two can be off by a fifth of a pixel while its pixels' scatter says nothing (the
        independent renderer's box at 9.3 m: the fit 3.43 px, standard error 0.10 px by its bands; the
        curve 3.57 px, 0.05 by its bands and 0.07 by its grid; the truth 3.57)."""
        depth, plane, left_gray, right_gray = views.depth, views.plane, views.left_gray, views.right_gray
        x, y, w, h = box
        disp = depth.disparity_px[y : y + h, x : x + w]
        vy, vx = nonzero_pixels(sub & (disp > 0))
        if vx.size < self.config.min_pixels:
            return None
        d = disp[vy, vx].astype(np.float64)
        u = (vx + x).astype(np.float64)
        v = (vy + y).astype(np.float64)

        def along_slant() -> Measured | None:
            # a slanted blob that no face model explains: at its readings' local means, moved to where the
            # images match them best (the blob's cost curve was taken at them)
            if slant is None:
                return None
            every = np.ones(d.shape, dtype=bool)
            at = np.maximum(slant[vy, vx].astype(np.float64) + own_shift_px, 1e-3)
            return Measured(*self._ground_points(plane, u, v, at), False, every, every, None, smoothed=True)

        refined = False
        sgbm_own = d
        on_face = np.ones(d.shape, dtype=bool)
        consistent = np.ones(d.shape, dtype=bool)
        # (pixels beyond the crop are background: erode with a zero border)
        hull = filled_hull(sub)  # weak texture leaves holes in the mask; the face has none
        eroded = cv2.erode(hull, self._erode, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        inner = eroded.astype(bool)
        iy, ix = nonzero_pixels(inner)
        if ix.size > _FIT_MAX_PIXELS:  # a near face has tens of thousands: an even subsample is as good
            keep = np.linspace(0, ix.size - 1, _FIT_MAX_PIXELS).astype(np.intp)
            iy, ix = iy[keep], ix[keep]
        # weakly textured pixels have no SGBM disparity but still take part in the photometric fit
        # (they carry little gradient, so little weight); they start from the component's median
        sgbm_d = median(d)
        d_start = np.where(disp[iy, ix] > 0, disp[iy, ix], sgbm_d)

        # a flat face: SGBM matched its silhouette, not its interior; its edges give its width (the fit
        # still its distance: the silhouette's edges may be the box's back corners, seen past its sides)

        def locate_edges() -> EdgeFace | None:
            if left_gray is None or right_gray is None:
                return None
            return self._bounding(views, sub, box, flat_face_edges(left_gray, right_gray, box, sgbm_d, depth.noise_sigma))

        flat = self._flat(views, box)
        flat_edges = locate_edges() if flat else None

        def from_edges() -> Measured | None:
            # no face model: the silhouette's edges place the face (better than SGBM's smear); a flat
            # face's were located already
            edges = flat_edges if flat else locate_edges()
            if edges is None:
                return None
            every = np.ones(d.shape, dtype=bool)
            at = np.full(d.shape, edges.disparity_px)
            return Measured(*self._ground_points(plane, u, v, at), True, every, every, None, edges=edges)

        plane_d: np.ndarray | None = None
        fit_sd_px: float | None = None
        #: the move of a photometrically fitted face to its two measurements' mean (px)
        shift = 0.0
        silhouette: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if left_gray is not None and right_gray is not None and self.depth_config.refine_faces and ix.size >= 30:
            fit = self._fit_face(left_gray, right_gray, plane, (ix + x).astype(np.float64),
                                 (iy + y).astype(np.float64), d_start.astype(np.float64))
            if fit is not None and _agrees(d, fit.disparity(u, v)):
                plane_d = fit.disparity(u, v)
                fit_sd_px = fit.sd_px
                silhouette = self._silhouette(views, fit, hull > 0, box)
        if plane_d is None and ix.size >= 30:
            plane_d = self._fit_sgbm_face(plane, u, v, d)
        if plane_d is not None:
            # pixels on the face take the face's disparity; the rest (other faces) keep SGBM's
            # the distance comes from the inner pixels the plane was fitted on (not extrapolated)
            consistent = _consistent(d, plane_d)
            if consistent.mean() < _MIN_AGREEING_SHARE:
                # no face model explains most of the blob: its depth is incoherent (a smear, a
                # mixture); its silhouette edges may still place it, else the SGBM disparities stand as
                # they are, and the distance is their median
                measured = along_slant() or from_edges()
                if measured is not None:
                    return measured
                everywhere = np.ones(d.shape, dtype=bool)
                return Measured(*self._ground_points(plane, u, v, d), False, everywhere, everywhere, None, coherent=False)
            on_face = inner[vy, vx] & consistent
            sgbm_own = d
            placed = consistent & (plane_d > 0)
            d = np.where(placed, plane_d, d)
            refined = True
            if reading is not None and fit_sd_px is not None and on_face.any():
                w_curve = inverse_variance_weight(fit_sd_px, reading[1])
                if w_curve:
                    shift = w_curve * (reading[0] - median(plane_d[on_face]))
        if not refined:
            measured = along_slant() or from_edges()
            if measured is not None:
                return measured
            # no face model and no edges: SGBM's disparities, at the reading the images match best (SGBM's
            # smoothing pulls a strip a few windows wide, a face's lone edge, towards what surrounds it)
            d = np.maximum(d + own_shift_px, 1e-3)
        width_only = False
        undecided = silhouette is None and left_gray is not None and right_gray is not None
        if refined and (flat_edges is not None or undecided):
            fit_d = median(d[on_face]) if on_face.any() else median(d)
            if flat_edges is not None:
                # a face's disparity lies between its silhouette's edges' (its front corners, or a front and
                # a back corner seen past a side): a fit outside them missed the face, and the nearer edge's
                # reading places it, as a flat face (the fit's slant missed it too).  On the field tuning
                # seeds 0-29 the truth lay within the edges' readings +-0.25 px for 162 of 166 flat faces; a
                # fit outside them was 7-16 % off where the nearer edge was within 2 %, and the edges'
                # middle, where SGBM's reading sided with the edges, 3-11 % off where the fit had been just
                # outside them
                lo, hi = sorted(flat_edges.edge_disparity_px)
                if not lo <= fit_d <= hi:
                    fit_d, shift = min(max(fit_d, lo), hi), 0.0
                    d = np.where(placed, fit_d, d)
                else:  # its two measurements' mean, kept within the edges' readings
                    shift = min(max(fit_d + shift, lo), hi) - fit_d
                # the edges' columns, at the face's disparity
                flat_edges = replace(flat_edges, disparity_px=fit_d + shift)
            elif left_gray is not None and right_gray is not None:  # (undecided)
                # the photometric silhouette could not tell the face from what is behind it (a weak or
                # blurred texture against lawn aliased to noise at the horizon): its width would be the
                # mask's, which holds SGBM's smear along the horizon (tens of cm beside a box 8 m away); its
                # silhouette edges, located about the fitted face's disparity and agreeing with it, give its
                # columns (and are no evidence for its reading)
                found = flat_face_edges(left_gray, right_gray, box, fit_d, depth.noise_sigma)
                if found is not None:
                    flat_edges, width_only = replace(found, disparity_px=fit_d + shift), True
        if shift:
            # (after the edges' test above, which sets the edges against the fit itself)
            d = np.where(placed, d + shift, d)
        return Measured(*self._ground_points(plane, u, v, d), refined, on_face, consistent, silhouette,
                        edges=flat_edges, edges_for_width_only=width_only,
                        on_face_inset_px=self._face_inset_px if plane_d is not None else 0,
                        columns_px=u if refined else None, disparity_px=d if refined else None,
                        sgbm_px=sgbm_own if refined else None)

    def _lone_edge(self, views: FrameViews, box: tuple[int, int, int, int], pts: Measured, distance_m: float,
                   contact: Contact | None) -> Measured:
        """``pts`` with the columns of the flat face a blob is the lone edge strip of, where it is one
        (``silhouette_edges.lone_edge_face``: SGBM matched one side of a face without texture, the
        interior vetoed and the other side too faint or against something as dark); the face's columns
        give only its width, at the blob's reading (its median SGBM disparity, ``contact``'s).  A strip
        is no wider than SGBM smears one edge (the mask's fattening and a window on each side) and taller
        than it is wide, a vertical side over at least ``_LONE_EDGE_MIN_ROWS`` rows: a blob a few rows
        tall is a fragment, and over its few rows noise alone passes the edges' test of most rows
        stepping together more often (measured over the rows less 2 at each end: at 9 px 4 of 5 rows in
        19 % of columns, at 15 px 8 of 11 in 11 %)."""
        _, _, w, h = box
        if views.left_gray is None or views.right_gray is None or w > 2 * (views.mask_fat_px + self.depth_config.block_size_px):
            return pts
        if h < _LONE_EDGE_MIN_ROWS or h < _LONE_EDGE_MIN_ASPECT * w:
            return pts
        if contact is None:
            return pts
        reading = contact.disparity_px
        max_width_px = int(math.ceil(self.calib.fx * _LONE_EDGE_MAX_WIDTH_M / max(distance_m, 1e-3)))
        face = lone_edge_face(views.left_gray, views.right_gray, box, reading, views.depth.noise_sigma, max_width_px,
                              lambda r0, r1, c0, c1: self._flat_region(views, r0, r1, c0, c1))
        if face is None:
            return pts
        log.debug("blob at %s is the lone edge of a flat face from %.1f to %.1f px", box, face.left_px, face.right_px)
        return replace(pts, edges=replace(face, disparity_px=reading), edges_for_width_only=True)

    def _bounding(self, views: FrameViews, sub: np.ndarray, box: tuple[int, int, int, int],
                  edges: EdgeFace | None) -> EdgeFace | None:
        """A flat face's ``edges`` where they are the blob's outer silhouette, else None.  SGBM matched a
        flat face's sides only, so its blob is the two edge strips: its pixels in the edges' rows (2 to
        98 % of their columns) reach past neither edge by more than SGBM smears a face into what lies
        beside it (the mask's fattening, a matching window, and the occluded strip beside the face, which
        the right view cannot see and SGBM fills from the face: as wide as the face's disparity less the
        background's).  Two vertical lines inside a face that looks flat in its middle (a close brick
        wall's mortar, whole bricks between) step as clearly in both views as its sides do, and the face
        SGBM matched well beyond them shows that they are not its sides.  Beyond the range the frame
        resolves (``FrameViews.range_m``) the smear along the horizon reaches tens of centimetres past a
        far face's sides, so there the blob's extent says nothing of them."""
        if edges is None or self.calib.fx * self.calib.baseline_m > views.range_m * edges.disparity_px:
            return edges
        x, y, _, _ = box
        r0, r1 = max(edges.rows[0] - y, 0), max(edges.rows[1] + 1 - y, 0)
        _, cols = nonzero_pixels(sub[r0:r1])
        if cols.size == 0:
            return edges
        lo, hi = percentiles((cols + x).astype(np.float64), (2.0, 98.0))
        reach = views.mask_fat_px + self.depth_config.block_size_px + edges.disparity_px
        if lo < edges.left_px - reach or hi > edges.right_px + reach:
            log.debug("blob at %s reaches past its edges at %.1f and %.1f px (%.1f to %.1f)", box, edges.left_px,
                      edges.right_px, lo, hi)
            return None
        return edges

    def _inner_edge_readings(self, pts: Measured, right: bool) -> tuple[float, float] | None:
        """(the disparity the face's inner edge is placed at, that edge's own reading) for
        ``inner_edge_at_own_depth``; ``right``: the inner edge is the face's right one.  A flat face's
        edges were each measured (``EdgeFace.edge_disparity_px``); a refined face's inner edge is the
        ``block_size_px`` columns on that side that agree with the face model, inside SGBM's smear beyond
        the edge, as SGBM reads them: its sub-pixel bias on the front face (one fraction of a pixel: a box
        5 m away, 0.26 px nearer than the face model) does not carry over to a side whose readings span
        a pixel, so the reading is not moved by it (moved, that box came out 6 cm too narrow).  None
        without either."""
        if pts.edges is not None:
            return pts.edges.disparity_px, pts.edges.edge_disparity_px[1 if right else 0]
        u, d, own = pts.columns_px, pts.disparity_px, pts.sgbm_px
        face = pts.consistent
        if u is None or d is None or own is None or not face.any():
            return None
        # SGBM's window smears the face into the background beyond it: the columns within half a window
        # of the edge read a mixture, the window's width inside them the edge
        k = self.depth_config.block_size_px
        fat = k // 2 + 1
        inward = u[face].max() - u if right else u - u[face].min()
        at_edge = face & (inward >= fat) & (inward < fat + k)
        if not at_edge.any():
            return None
        return median(d[at_edge]), median(own[at_edge])

    def _flat(self, views: FrameViews, box: tuple[int, int, int, int]) -> bool:
        """Is the middle of the blob's box (its central half each way: the face, whatever the mask's
        fattening) as flat as the depth's texture veto calls flat in this frame's noise?"""
        x, y, w, h = box
        return self._flat_region(views, y + h // 4, y + max(h // 4 + 1, 3 * h // 4), x + w // 4, x + max(w // 4 + 1, 3 * w // 4))

    def _flat_region(self, views: FrameViews, r0: int, r1: int, c0: int, c1: int) -> bool:
        """Is the left view's rows ``r0:r1``, columns ``c0:c1`` as flat as the depth's texture veto calls
        flat in this frame's noise (the median window's texture under the veto's limit)?"""
        if views.left_gray is None:
            return False
        core = views.left_gray[max(r0, 0) : r1, max(c0, 0) : c1]
        window = self.depth_config.block_size_px
        if min(core.shape) < window:
            return False
        strength = texture_strength(core, window)[window // 2 : -(window // 2) or None, window // 2 : -(window // 2) or None]
        limit = views.depth.noise_sigma * noise_texture_quantile(window, self.depth_config.texture_noise_quantile)
        return strength.size > 0 and median(strength.ravel()) < limit

    def _ground_points(
        self, plane: GroundPlane, u: np.ndarray, v: np.ndarray, d: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(forward, right, height) on the ground of the pixels (u, v) seen at disparities ``d``."""
        z = self.calib.fx * self.calib.baseline_m / d
        return plane.ground_coordinates(back_project_pixels(u, v, z, self.calib))

    def _fit_sgbm_face(self, plane: GroundPlane, u: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray | None:
        """The face's model disparity at (u, v) fitted to SGBM's disparities alone (no photometric
        refinement): trimmed least squares of the configured face model (an upright face cannot tilt
        to take in the ground at its foot or a smear along the horizon)."""
        if self.depth_config.face_model != "upright":
            res = fit_disparity_plane(u, v, d)
            if res is None:
                return None
            coef, _ = res
            return np.asarray(coef[0] * (u - u.mean()) + coef[1] * (v - v.mean()) + coef[2])
        fwd_axis, right_axis = plane.axes()
        basis = UprightModel(self.calib, fwd_axis, right_axis, yaw=True).basis(u, v)
        fitted = robust_lstsq(basis, d)
        return None if fitted is None else np.asarray(basis @ fitted[0])

    def _angled_readings(self, views: FrameViews, sub: np.ndarray, box: tuple[int, int, int, int],
                         dsub: np.ndarray) -> np.ndarray | None:
        """A blob's readings as the upright face its SGBM readings fit (``_fit_sgbm_face``), over its crop
        (its own pixels only), where they span more than one disparity holds (``readings_span``, as
        ``slant_field``'s); else None."""
        ok = sub & (dsub > 0)
        vy, vx = nonzero_pixels(ok)
        if vy.size < self.config.min_pixels:
            return None
        model = self._fit_sgbm_face(views.plane, (vx + box[0]).astype(np.float64), (vy + box[1]).astype(np.float64),
                                    dsub[vy, vx].astype(np.float64))
        if model is None:
            return None
        if not readings_span(model) or not np.all(model > 0):
            return None
        field = np.zeros(dsub.shape, dtype=np.float32)
        field[vy, vx] = model
        return field

    def _fit_face(
        self, left_gray: np.ndarray, right_gray: np.ndarray, plane: GroundPlane,
        u: np.ndarray, v: np.ndarray, d_start: np.ndarray,
    ) -> FaceFit | None:
        """The face's disparity model; for "upright", the yawed model only when the data ask for it.

        A small far face hardly constrains its yaw, and a noisy yaw tilts the nearest point by
        decimetres; the straight-on model is kept unless the yawed one explains the face's pixels
        clearly better (``_YAW_GAIN``, relative photometric RMS).
        """
        cfg = self.depth_config
        if cfg.face_model != "upright":
            return refine_face_disparity(left_gray, right_gray, u, v, d_start, cfg)
        fwd_axis, right_axis = plane.axes()
        straight = refine_face_disparity(
            left_gray, right_gray, u, v, d_start, cfg, UprightModel(self.calib, fwd_axis, right_axis, yaw=False)
        )
        # the yawed fit starts from the straight one (no offset search needed)
        start = d_start if straight is None else straight.disparity(u, v)
        yawed = refine_face_disparity(
            left_gray, right_gray, u, v, start, cfg, UprightModel(self.calib, fwd_axis, right_axis, yaw=True),
            scan=straight is None,
        )
        if straight is None or (yawed is not None and yawed.rms < (1.0 - _YAW_GAIN) * straight.rms):
            return yawed
        return straight

    def _silhouette_masks(
        self, views: FrameViews, fit: FaceFit, sub: np.ndarray, box: tuple[int, int, int, int]
    ) -> tuple[tuple[int, int], np.ndarray, np.ndarray, np.ndarray]:
        """(region origin, left-reference mask, right-reference mask), both within the grown component,
        and the face's disparity in the region."""
        left_gray, right_gray = views.left_gray, views.right_gray
        assert left_gray is not None and right_gray is not None, "the silhouette needs both views"
        x, y, w, h = box
        m = _SILHOUETTE_MARGIN_PX
        hh_img, ww_img = left_gray.shape
        x0, y0, x1, y1 = max(0, x - m), max(0, y - m), min(ww_img, x + w + m), min(hh_img, y + h + m)
        # above the horizon the background is sky, infinitely far: disparity 0
        sil_l, sil_r, model = face_silhouette(left_gray, right_gray, fit, views.plane, self.calib, (x0, y0, x1, y1),
                                              0.0, views.depth.noise_sigma)
        comp = np.zeros(sil_l.shape, dtype=np.uint8)
        comp[y - y0 : y - y0 + h, x - x0 : x - x0 + w] = sub
        grown = comp > 0  # SGBM fattens outwards: the true face lies within the component
        return (x0, y0), sil_l & grown, sil_r & grown, model

    def _silhouette(
        self, views: FrameViews, fit: FaceFit, sub: np.ndarray, box: tuple[int, int, int, int]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        (x0, y0), sil_l, sil_r, model = self._silhouette_masks(views, fit, sub, box)
        plane, sgbm_px = views.plane, views.depth.disparity_px
        hh, ww = sil_l.shape
        sgbm = sgbm_px[y0 : y0 + hh, x0 : x0 + ww]
        # a side face seen at an angle passes the photometric test near its corner but SGBM puts it
        # clearly behind the front face: it is not part of the width across the heading
        other_face = (sgbm > 0) & (np.abs(sgbm - model) > FACE_TOL_PX + FACE_TOL_FRACTION * model)
        assert views.left_gray is not None
        # the lawn beside the blob, row by row: beyond the depth's range where the plane's disparity is
        # under its least (above the horizon the plane's 0: the sky, which the flatness test judges)
        u_mid = np.full((hh, 1), box[0] + 0.5 * box[2])
        v_rows = np.arange(y0, y0 + hh, dtype=np.float64)[:, None]
        least = self.calib.fx * self.calib.baseline_m / self.depth_config.max_range_m
        beyond = ground_disparity(u_mid, v_rows, plane, self.calib, 0.0)[:, 0] < least
        rows = decisive_rows(views.left_gray, sgbm_px, box, (y0, y0 + hh), _SILHOUETTE_MARGIN_PX,
                             views.depth.noise_sigma, beyond)
        out = []
        for sil in (sil_l & ~other_face, sil_r & ~other_face):
            # too weak a texture (or too small a disparity step) to tell the face from its background
            if int(sil.sum()) < max(self.config.min_pixels, _SILHOUETTE_MIN_SHARE * float(sub.sum())):
                return None
            sy, sx = nonzero_pixels(sil)
            su, sv = (sx + x0).astype(np.float64), (sy + y0).astype(np.float64)
            sd = fit.disparity(su, sv)
            if np.any(sd <= 0):
                return None
            pts = back_project_pixels(su, sv, self.calib.fx * self.calib.baseline_m / sd, self.calib)
            _, right, height = plane.ground_coordinates(pts)
            keep = height > self.ground_config.min_height_m
            if keep.sum() < self.config.min_pixels:
                return None
            # the extents across from the rows where the test is decisive, when enough of the face is in
            # them; the heights from all of it
            across = keep & rows[sy]
            if across.sum() < self.config.min_pixels:
                across = keep
            out.append((right[across], height[keep]))
        (right_l, height_l), (right_r, height_r) = out
        return right_l, right_r, np.concatenate([height_l, height_r])

    def _contact(self, views: FrameViews, sub: np.ndarray, box: tuple[int, int, int, int]) -> Contact | None:
        """The blob's median disparity, the median forward distance of its SGBM points (an upright face's,
        ``forward_per_depth``) and its ``contact_gap`` there; None when no pixel of it has depth."""
        x, y, w, h = box
        dsub = views.depth.disparity_px[y : y + h, x : x + w]
        vy, vx = nonzero_pixels(sub & (dsub > 0))
        if vy.size == 0:
            return None
        own = dsub[vy, vx].astype(np.float64)
        d_o = median(own)
        fb = self.calib.fx * self.calib.baseline_m
        forward = median(fb * forward_per_depth(vx + x, vy + y, views.plane, self.calib) / own)
        gy, gx, gd, gf = contact_gap(sub, box, views.plane, self.calib, forward, views.depth.disparity_px.shape[0])
        return Contact(d_o, forward, gy, gx, gd, gf)

    def _floats(
        self, views: FrameViews, sub: np.ndarray, box: tuple[int, int, int, int], contact: Contact | None,
        distance_m: float,
    ) -> bool:
        """Does the blob float above the ground seen behind it (``ground_visible_below`` of its
        ``contact``), with no strip of it standing (``_stands_somewhere``)?  Then its disparity
        contradicts its place in the image and it is no obstacle (a mismatch)."""
        if contact is None:
            return False
        c = self.config
        d_o = contact.disparity_px
        tol = jump_px(d_o, c.split_disparity_ratio, c.split_min_jump_px)
        gap, known, behind = ground_visible_below(views.depth.disparity_px, contact.rows, contact.cols,
                                                  contact.face_px, tol)
        floats = (
            gap >= c.min_pixels
            and known >= c.floating_min_seen_fraction * gap
            and behind >= c.floating_behind_fraction * known
        )
        if floats and self._stands_somewhere(views, sub, box, contact.forward_m, tol, distance_m):
            return False
        if floats:
            log.debug("blob at %s floats: %d of %d pixels below it see the ground behind it", box, behind, gap)
        return floats

    def _stands_somewhere(
        self, views: FrameViews, sub: np.ndarray, box: tuple[int, int, int, int], forward_m: float, tol_px: float,
        distance_m: float,
    ) -> bool:
        """Does some strip of the blob's columns (as wide as SGBM's window) stand on the ground at the
        blob's reading: its ``foot_disparity`` (its lowest points at the obstacle mask's floor at that
        range, ``_mask_floor_m``) within a depth jump (``tol_px``) of what the upright face ``forward_m``
        ahead reads at that foot (``_face_at_foot``)?  A thing wider above than at its foot (a pole under
        a traffic light, a trunk under a canopy) shows the ground behind below its wider part only; a
        mismatch floats over all of its columns."""
        k = max(1, self.depth_config.block_size_px)
        floor = self._mask_floor_m(views, distance_m)
        x, y, w, h = box
        for c0 in range(0, w, k):
            part = sub[:, c0 : c0 + k]
            if not part.any():
                continue
            part_box = (x + c0, y, part.shape[1], h)
            foot = foot_disparity(part, part_box, views.plane, self.calib, self._foot_blur_rows, floor)
            if foot >= self._face_at_foot(views, part, part_box, forward_m) - tol_px:
                return True
        return False

    def _face_at_foot(self, views: FrameViews, sub: np.ndarray, box: tuple[int, int, int, int], forward_m: float) -> float:
        """The disparity an upright face ``forward_m`` ahead reads at the blob's foot, the pixel
        ``foot_disparity`` takes (its lowest-reaching columns' lowest rows, SGBM's blur below them): the
        reading to set against the ground's there (``forward_per_depth``: under a camera pitched down, a
        close face's foot reads less than its middle)."""
        cols, bottom = column_bottoms(sub, box)
        if cols.size == 0 or not forward_m > 0:
            return 0.0
        (row,) = percentiles(bottom.astype(np.float64), [90.0])
        at = forward_per_depth(np.array([box[0] + 0.5 * box[2]]), np.array([row + 0.5 + self._foot_blur_rows]), views.plane, self.calib)
        return float(self.calib.fx * self.calib.baseline_m / forward_m * at[0])

    def _mask_floor_m(self, views: FrameViews, distance_m: float) -> float:
        """How high above the ground the obstacle mask begins at ``distance_m``: the height band, or
        ``mask_floor_sigmas`` of the frame's height error where that is higher (``obstacle_mask``)."""
        g = self.ground_config
        if views.height_error_m is None:
            return g.min_height_m
        return max(g.min_height_m, g.mask_floor_sigmas * views.height_error_m(distance_m))

    def _edges_support(self, views: FrameViews, edges: EdgeFace | None) -> bool:
        """Do the images prefer a flat face's reading at its silhouette edges (``CostCurve.support`` of
        the columns around its two edges, at most ``EVIDENCE_RATIO``)?  A flat face's evidence is at its
        edges only, so its blob's whole curve is no test of it; noise steps taken for edges in a flat sky
        match no better at the face's reading than anywhere."""
        left, right = views.left_gray, views.right_gray
        if edges is None or left is None or right is None:
            return False
        r0, r1 = edges.rows
        half = self.depth_config.block_size_px // 2
        cols = np.concatenate([np.arange(round(c) - half, round(c) + half + 1) for c in (edges.left_px, edges.right_px)])
        cols = cols[(cols >= 0) & (cols < left.shape[1])]
        ys, xs = np.mgrid[r0 : r1 + 1, 0 : cols.size]
        ys, xs = ys.ravel(), cols[xs.ravel()]
        if ys.size < self.config.min_pixels:
            return False
        few = np.linspace(0, ys.size - 1, min(ys.size, CURVE_MAX_PIXELS)).astype(np.intp)
        d = edges.disparity_px
        curve = blob_cost_curve(left, right, ys[few], xs[few], d, max(2.0 * d + 4.0, d + 8.0))
        return curve.support() <= EVIDENCE_RATIO

    def _ground_shows_through(self, views: FrameViews, box: tuple[int, int, int, int], contact: Contact | None) -> bool:
        """Do the images show the ground behind the blob where its foot would be?  The photometric side
        of ``_floats``, for the gaps SGBM left without depth (a lawn too fine or too far to match pixel by
        pixel): over the blob's ``contact`` gap (subsampled), the mean matching error at the ground's
        disparity, row by row, against the error at the blob's own (its upright face's, pixel by pixel:
        ``Contact.face_px``).  Its own foot, or something nearer in front, matches the blob's reading at
        least as well; the lawn behind matches its own.  Summed
        over hundreds of pixels, a texture too weak for SGBM's windows still tells the two apart."""
        left, right = views.left_gray, views.right_gray
        if left is None or right is None or contact is None:
            return False
        x, y, w, h = box
        d_o, gy, gx, gd, gf = contact.disparity_px, contact.rows, contact.cols, contact.ground_px, contact.face_px
        # below the whole blob (a column it covers only in part may show more of its own face there: a
        # brick face matched at the ground's reading a period off), where the right view sees the pixel
        # at the blob's reading, and where the ground's reading is another one (``OTHER_MIN_PX`` from it,
        # and a depth jump, as ``_floats`` tells the ground behind: just above the contact row the two
        # cannot be told apart, and close by, where a pixel of the reading is many rows, the blob's
        # median reading, a fattened flat face's edge strips, may put the contact row below its foot)
        c = self.config
        apart = max(OTHER_MIN_PX, jump_px(d_o, c.split_disparity_ratio, c.split_min_jump_px))
        inside = (gy >= y + h) & (gx - gf >= 0) & (gd <= gf - apart)
        gy, gx, gd, gf = gy[inside], gx[inside], gd[inside], gf[inside]
        if gy.size < self.config.min_pixels:
            return False
        # (subsampled only beyond _GAP_MAX_PIXELS: the two errors differ by a fifth or so, and a few hundred
        # pixels of a noisy lawn leave that to the subsample's luck)
        few = np.linspace(0, gy.size - 1, min(gy.size, _GAP_MAX_PIXELS)).astype(np.intp)
        gy, gx, gd, gf = gy[few], gx[few], gd[few], gf[few]
        e_own = pixel_costs(left, right, gy, gx, gf)
        e_ground = pixel_costs(left, right, gy, gx, gd)
        if float(e_ground.mean()) > EVIDENCE_RATIO * float(e_own.mean()):
            return False
        # column by column (strips as wide as SGBM's window): a thing wider above than at its foot (a
        # person's legs, a table's, a trunk under a canopy) shows the lawn below its wider part, but in
        # some strip its own foot matches its reading a fifth better than the ground's
        strip = (gx - x) // max(1, self.depth_config.block_size_px)
        for s in np.unique(strip):
            part = strip == s
            if part.sum() >= _GAP_STRIP_MIN_PIXELS and float(e_own[part].mean()) <= EVIDENCE_RATIO * float(
                e_ground[part].mean()
            ):
                return False
        log.debug("blob at %s: the ground behind shows below it (error %.2f against %.2f at its reading)",
                  box, float(e_ground.mean()), float(e_own.mean()))
        return True

    def _stands_farther(self, box: tuple[int, int, int, int], curve: CostCurve, feet: Feet | None) -> bool:
        """Does the blob's foot stand on the ground at a farther reading than its own, one the images match
        about as well?  Where its lowest columns meet the ground (``foot_disparity``, its lowest points as
        high above the ground as the obstacle mask's floor at its range: the band, or
        ``mask_floor_sigmas`` of the frame's height error where that is higher) lies more than a depth
        jump (the cuts' ``jump_px``) farther than its own reading, and a reading at most that far and
        ``OTHER_MIN_PX`` farther than its own is within ``DISTINCT_MIN`` of its match
        (``CostCurve.farther_match``), the blob is a farther thing matched a texture period too near (a
        picket fence or a hedge at the horizon): its own reading puts it in the air, the farther one on
        its foot.  At any range: the test is on the images and the blob's place in them, where the
        hover test's height error at a range beyond the one the frame resolves lets any blob stand.  The
        foot is set against what the blob's reading, as an upright face (its ``contact``'s forward
        distance moved to the reading), reads at the foot's pixel (``_face_at_foot``), and the farther
        reading looked for is the foot's moved back to the blob's own pixels.  ``feet``: the blob's
        ``_foot_readings`` at the curve's own reading."""
        if feet is None:
            return False
        own = curve.own_px()
        foot, at_foot, jump = feet
        if at_foot - foot <= jump:
            return False
        foot = foot * own / at_foot  # the foot's reading at the blob's own pixels
        closeness = curve.farther_match(foot)
        if closeness >= DISTINCT_MIN:
            return False
        log.debug("blob at %s stands at %.2f px by its foot, %.2f by its match, and the images match there "
                  "as well (%.2f)", box, foot, own, closeness)
        return True

    def _foot_readings(
        self, views: FrameViews, sub: np.ndarray, box: tuple[int, int, int, int], own_px: float,
        contact: Contact | None, distance_m: float,
    ) -> Feet | None:
        """Where the blob's lowest columns meet the ground (``foot_disparity``, its lowest points as high
        above the ground as the obstacle mask's floor at ``distance_m``), what its reading ``own_px`` as
        an upright face (its ``contact``'s forward distance moved to the reading) reads at that pixel
        (``_face_at_foot``), and a depth jump there (the cuts' ``jump_px``): (foot, face there, jump) in
        px; None without a contact or a reading."""
        if contact is None or not own_px > 0:
            return None
        c = self.config
        foot = foot_disparity(sub, box, views.plane, self.calib, self._foot_blur_rows, self._mask_floor_m(views, distance_m))
        at_foot = self._face_at_foot(views, sub, box, contact.forward_m * contact.disparity_px / own_px)
        return foot, at_foot, jump_px(at_foot, c.split_disparity_ratio, c.split_min_jump_px)

    def _floats_beyond_range(
        self, views: FrameViews, sub: np.ndarray, box: tuple[int, int, int, int], feet: Feet | None,
        contact: Contact | None, distance_m: float,
    ) -> bool:
        """Beyond the range the frame resolves the height band to (``FrameViews.range_m``), does the
        blob's foot (``_foot_readings``) lie more than ``_FAR_FLOAT_JUMPS`` depth jumps farther than
        its own reading?  There the hover test's height error lets any blob stand and SGBM seldom
        matches the lawn below to show the ground behind (``_floats``), but where a blob meets the
        ground in the image is measured as well as near by: on a level lawn the ground's disparity grows
        by the baseline over the camera's height with each row down (a sixth of a pixel for a mower's
        camera), whatever the range.  A blob that far above its foot, with no silhouette edges that make
        it a face (a face's edge strip may end above its foot where its lower part is as grey as the
        lawn, and its other side reaches down), is a backdrop matched too near: a hedge, a fence or a
        wall at the horizon, or a tree's crown.  Unless its foot may be hidden behind something nearer:
        between its lowest pixels and where it would meet the ground (its ``contact`` gap), in some strip
        of its columns as wide as SGBM's window, more of the pixels read a depth jump nearer than it than
        ``_floats``' ground-behind test leaves (``floating_behind_fraction``): a tree trunk behind a parked
        car, or a thing wider above than at its foot whose foot is hidden so (``_stands_somewhere``'s
        strips); the few nearer readings that noise leaves on a far lawn are not enough.  Nor where the
        image below it continues its own face: the median grey level of that gap within
        ``_SAME_SURFACE_SIGMAS`` of the frame's noise of the blob's (a uniform face's lower part, as grey
        as the lawn, left unmatched; a backdrop's blob is the sky, a fence or a hedge over a lawn of
        another grey).  ``feet``: the blob's ``_foot_readings`` at its own reading."""
        if feet is None or contact is None or distance_m <= views.range_m:
            return False
        foot, at_foot, jump = feet
        if at_foot - foot <= _FAR_FLOAT_JUMPS * jump:
            return False
        nearer = views.depth.disparity_px[contact.rows, contact.cols] > contact.face_px + jump
        strip = (contact.cols - box[0]) // max(1, self.depth_config.block_size_px)
        hidden = np.bincount(strip, weights=nearer) > (1.0 - self.config.floating_behind_fraction) * np.bincount(strip)
        if hidden.any():
            return False
        if views.left_gray is not None:
            x, y, w, h = box
            own = median(views.left_gray[y : y + h, x : x + w][sub].astype(np.float64))
            below = median(views.left_gray[contact.rows, contact.cols].astype(np.float64))
            if abs(below - own) <= _SAME_SURFACE_SIGMAS * max(views.depth.noise_sigma, 1.0):
                return False
        log.debug("blob at %s beyond the resolved range floats: its foot reads %.2f px, its face there %.2f",
                  box, foot, at_foot)
        return True

    def _hovers(self, views: FrameViews, distance_m: float, bottom_m: float, inset_px: int = 0) -> bool:
        """Are the blob's lowest points above the height band by more than this frame's height error at
        its range (``ground.resolve_sigmas`` sd, plus half of SGBM's window, which blurs a foot, and the
        ``inset_px`` the points were taken inside the blob's outline: the refined face is its eroded
        interior)?  A face standing on the lawn reaches down to the band; without a height error (unknown)
        nothing hovers."""
        if views.height_error_m is None:
            return False
        g = self.ground_config
        foot_m = (0.5 * self.depth_config.block_size_px + inset_px) * distance_m / self.calib.fy
        return bottom_m - g.min_height_m > g.resolve_sigmas * views.height_error_m(distance_m) + foot_m

    def _cost_curves(
        self, views: FrameViews, sub: np.ndarray, box: tuple[int, int, int, int], slant: np.ndarray | None
    ) -> tuple[CostCurve, CostCurve] | None:
        """The blob's matching cost at every disparity (``perception.cost_curve``), over its core
        (without SGBM's fattening into the background): contrast-normalised from 0 to twice its own
        disparity, and on the grey levels from 0 to its own; a slanted blob's (``slant_field``, over its
        crop) at its readings moved by a common offset.  None without the right view or enough pixels."""
        left, right = views.left_gray, views.right_gray
        if left is None or right is None:
            return None
        x, y, w, h = box
        dsub = views.depth.disparity_px[y : y + h, x : x + w]
        fat = self.depth_config.block_size_px // 2 + 1
        core = cv2.erode(sub.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_RECT, (2 * fat + 1, 1))) > 0
        ok = sub & (dsub > 0)
        if (core & ok).sum() >= self.config.min_pixels:
            ok &= core
        vy, vx = nonzero_pixels(ok)
        if vy.size < self.config.min_pixels:
            return None
        d_o = median(dsub[ok])
        if vy.size > _FIT_MAX_PIXELS:
            pick = np.linspace(0, vy.size - 1, _FIT_MAX_PIXELS).astype(np.intp)
            vy, vx = vy[pick], vx[pick]
        ys, xs = vy + y, vx + x
        few = np.linspace(0, ys.size - 1, min(ys.size, CURVE_MAX_PIXELS)).astype(np.intp)
        # nearer readings up to twice the disparity (half the distance), a few pixels at the least
        top = max(2.0 * d_o + 4.0, d_o + 8.0)
        if slant is None:
            whole = blob_cost_curve(left, right, ys[few], xs[few], d_o, top, bands=True)
            return whole, blob_cost_curve(left, right, ys, xs, d_o, d_o + 0.5, normalised=False)
        # a slanted blob (a wall along the path, a car seen at an angle): no one disparity holds all of
        # it, so the candidates are its readings (``slant_field``) moved by a common offset
        at = slant[vy, vx]
        whole = offset_cost_curve(left, right, ys[few], xs[few], at[few], top - d_o).centred_at(d_o)
        return whole, offset_cost_curve(left, right, ys, xs, at, 0.5, normalised=False).centred_at(d_o)

    def _measure(self, views: FrameViews, sub: np.ndarray, box: tuple[int, int, int, int]) -> Found | None:
        c = self.config
        # matching evidence first (before the costlier face fit): the cost curve says whether the images
        # support SGBM's reading (perception/cost_curve.py); a blob whose reading nothing supports, or
        # another reading matches better, is a mismatch (a flat sky's noise or compression blocks)
        x, y, w, h = box
        dsub = views.depth.disparity_px[y : y + h, x : x + w]
        slant = slant_field(dsub, sub & (dsub > 0))
        curves = self._cost_curves(views, sub, box, slant)
        distinct = 1.0 if curves is None else curves[0].distinctness()
        if slant is None and curves is not None and (distinct < 0.0 or curves[0].support() > EVIDENCE_RATIO):
            # no one disparity holds it: a face seen at an angle, too narrow for ``slant_field`` (a box's
            # side face close by), is held by the upright face its readings fit, if the images support that
            angled = self._angled_readings(views, sub, box, dsub)
            again = None if angled is None else self._cost_curves(views, sub, box, angled)
            again_distinct = -np.inf if again is None else again[0].distinctness()
            if again is not None and again_distinct >= 0.0 and again[0].support() <= EVIDENCE_RATIO:
                slant, curves, distinct = angled, again, again_distinct
        if distinct < 0.0 and not self._flat(views, box):
            log.debug("blob at %s: no support for SGBM's disparity, or another matches it better", box)
            return None
        # the curve's own reading and its standard error: a second measurement of a face one disparity holds,
        # where the curve is clear (one minimum, and the images prefer it)
        reading = None
        own_shift = 0.0
        support: float | None = None  # the curve's support of its own reading (the images' preference)
        if curves is not None:
            support = curves[0].support()
            own = curves[0].own_px()
            own_shift = own - curves[0].sgbm_px
            if slant is None and distinct >= DISTINCT_MIN and support <= EVIDENCE_RATIO:
                reading = (own, curves[0].own_sd_px())
        pts = self._face_points(views, sub, box, own_shift, slant, reading)
        if pts is None:
            return None
        evidence_edges = None if pts.edges_for_width_only else pts.edges
        if distinct < 0.0:
            # a flat face: its blob's core (the edge strips eroded by SGBM's fattening) is its flat interior,
            # which matches every disparity alike (a thin post of no texture 0.8 m ahead); its evidence is at
            # its silhouette edges, and the curve's minima say nothing of it (nor of a repeating texture)
            if not self._edges_support(views, evidence_edges):
                log.debug("blob at %s: no support for SGBM's disparity, or another matches it better", box)
                return None
            distinct = 1.0
        if support is not None and support > EVIDENCE_RATIO and not self._edges_support(views, evidence_edges):
            log.debug("blob at %s: the images barely prefer its reading (support %.2f)", box, support)
            return None
        dist = np.hypot(pts.forward_m, pts.right_m)
        z_med = median(dist)
        # the area threshold on the blob's convex hull, the paper's: the two edge strips of a flat face joined
        # as one are its outline, and their own pixels a fraction of its area (a low box 0.8 m ahead: 0.004
        # against 0.06 m^2)
        area_m2 = float(filled_hull(sub).sum()) * (z_med / self.calib.fx) * (z_med / self.calib.fy)
        if area_m2 < c.min_area_m2:
            return None
        # the nearest point is on the refined face; without enough of it, on the pixels that agree with
        # the face's model (never the disagreeing rest: a stray SGBM match there would set the distance);
        # without a face model, SGBM's per-pixel disparities are noise about the blob's reading (a low
        # percentile of them is their noise, 10-23 % too near on lone edge strips): their median
        on_face = pts.on_face.sum() >= c.min_pixels
        face = pts.on_face if on_face else pts.consistent
        if face.sum() < c.min_pixels:
            return None
        nearest = pts.coherent and (pts.refined or pts.smoothed)
        (distance,) = percentiles(dist[face], [c.distance_percentile if nearest else 50.0])
        if distance > c.max_distance_m:
            return None
        # ground contact: a blob cut off by the image's lower edge (a thing close in front of a camera
        # mounted high) shows no foot: where it meets the ground is out of view, and the ground seen below
        # its ragged side columns lies beside it, not behind, so nothing below says where it stands
        foot_in_view = y + h < views.depth.disparity_px.shape[0] - self.depth_config.block_size_px // 2
        contact = self._contact(views, sub, box)
        if foot_in_view and self._floats(views, sub, box, contact, distance):
            return None
        # where the blob meets the ground, at the curve's own reading (the foot tests here and after the lone edge)
        feet = None
        if foot_in_view and curves is not None:
            feet = self._foot_readings(views, sub, box, curves[0].own_px(), contact, distance)
        if curves is not None and self._stands_farther(box, curves[0], feet):
            return None

        # overhead: a blob whose lowest points are above the camera (the mower's top) by a margin passes
        # over the mower, and one that high above a lawn is most often a mismatch in the sky or a backdrop
        (bottom,) = percentiles(pts.height_m[face], [c.extent_percentile])
        # (within the range the frame resolves the height band to, by the lowest of the points that agree
        # with the face's model, as the height's extent is taken: the refined face is the blob's eroded
        # interior, on a thin post with hardly any texture a patch of its middle, 0.63 m up a post that
        # stands on the lawn 2.5 m ahead of a level camera; beyond that range the heights of a backdrop
        # matched too near reach as low by their error alone)
        lowest = bottom
        if distance <= views.range_m and pts.consistent.sum() >= c.min_pixels:
            lowest = min(bottom, float(percentiles(pts.height_m[pts.consistent], [c.extent_percentile])[0]))
        if lowest > views.plane.offset_m + c.overhead_margin_m:
            log.debug("blob at %s is overhead: its bottom is %.2f m above the ground", box, lowest)
            return None
        # ground contact with the matching evidence: a blob that hovers above the ground where it should
        # stand is a mismatch when its texture repeats (another reading matches as well: a fence or a wall
        # at the horizon matched a period too near), and suspect, needing a second sighting, when a
        # farther reading fits its grey levels as well as its own
        hovers = foot_in_view and self._hovers(views, distance, float(bottom), pts.on_face_inset_px if on_face else 0)
        if hovers and distinct < DISTINCT_MIN:
            log.debug("blob at %s hovers and its texture repeats (distinctness %.2f)", box, distinct)
            return None
        if hovers and self._ground_shows_through(views, box, contact):
            return None
        suspect = hovers and curves is not None and curves[1].farther_as_good()
        # a lone edge strip's face (only its width and image box, so only for a blob that is kept)
        out_box = box
        if pts.edges is None:
            pts = self._lone_edge(views, box, pts, z_med, contact)
            if pts.edges is not None:  # the face's image box spans its two sides
                x0 = min(x, int(math.floor(pts.edges.left_px)))
                x1 = max(x + w, int(math.ceil(pts.edges.right_px)) + 1)
                out_box = (x0, y, x1 - x0, h)
        floats = pts.edges is None and self._floats_beyond_range(views, sub, box, feet, contact, distance)
        p = c.extent_percentile
        if pts.edges is not None:
            # the edges' columns at the face's disparity, on the ground
            e = pts.edges
            mid_row = np.full(2, 0.5 * (e.rows[0] + e.rows[1]))
            _, edge_right, _ = self._ground_points(views.plane, np.array([e.left_px, e.right_px]), mid_row,
                                                   np.full(2, e.disparity_px))
            lo, hi = float(edge_right[0]), float(edge_right[1])
            # the heights from the points that agree with the face model (all of a face placed by its edges)
            ext_height = pts.height_m[pts.consistent] if pts.consistent.sum() >= c.min_pixels else pts.height_m
            fat_px: float = views.mask_fat_px
        elif pts.silhouette is not None:
            right_edge_pts, left_edge_pts, ext_height = pts.silhouette
            (lo,) = percentiles(left_edge_pts, [p])
            (hi,) = percentiles(right_edge_pts, [100.0 - p])
            fat_px = _SILHOUETTE_FAT_PX
        else:
            sel = pts.consistent if pts.consistent.sum() >= c.min_pixels else np.ones(dist.shape, dtype=bool)
            ext_height = pts.height_m[sel]
            lo, hi = percentiles(pts.right_m[sel], [p, 100.0 - p])
            fat_px = views.mask_fat_px
        if lo * hi > 0.0:
            readings = self._inner_edge_readings(pts, right=hi < 0.0)
            if readings is not None:
                lo, hi = inner_edge_at_own_depth(lo, hi, *readings)
        # percentiles of a uniform spread cut p % off each side; the outermost pixel centres lie half
        # a pixel inside the edges, and the mask is fattened by fat_px on each side
        pixel_m = z_med / self.calib.fx
        if pts.edges is not None:  # the edges are the face's own borders
            width = float(hi - lo)
        else:
            width = float(hi - lo) / (1.0 - 2.0 * p / 100.0) + (1.0 - 2.0 * fat_px) * pixel_m
        h_lo, h_hi = percentiles(ext_height, [p, 100.0 - p])
        top = float(h_hi + p / 100.0 * (h_hi - h_lo) / (1.0 - 2.0 * p / 100.0))
        height = top + (0.5 - fat_px) * z_med / self.calib.fy
        # the invariants every reported obstacle keeps: ahead of the mower, at least a pixel wide, and
        # its top above the height band it was found in
        if not distance > 0:
            return None
        width = max(width, pixel_m)
        height = max(height, self.ground_config.min_height_m)
        mid = 0.5 * (lo + hi)
        fwd_face = median(pts.forward_m[face])
        centre = float(bearing_deg(fwd_face, mid))
        b_lo = float(bearing_deg(fwd_face, mid - 0.5 * width))
        b_hi = float(bearing_deg(fwd_face, mid + 0.5 * width))
        valid_frac = float(pts.forward_m.size) / float(max(1, sub.sum()))
        confidence = min(1.0, valid_frac) * min(1.0, pts.forward_m.size / (4.0 * c.min_pixels))
        if not pts.refined:
            confidence *= 0.8
        if not pts.coherent:
            confidence *= 0.5
        if suspect:
            confidence *= 0.5
        return Found(Obstacle(
            id=0,
            distance_m=distance,
            bearing_deg=centre,
            width_m=width,
            height_m=height,
            bbox=out_box,
            hull_px=hull_polygon(sub) + np.array(box[:2], dtype=np.int32),
            confidence=confidence,
            bearing_min_deg=b_lo,
            bearing_max_deg=b_hi,
            lateral_m=float(mid),
        ), floats)
