"""The rig's vertical misalignment, measured on the frames, and the right view resampled to undo it.

A rectified pair shows a point on the same row in both views, and SGBM matches row by row.  A rig whose
rectification has drifted (a knock, heat, a camera remounted, a calibration of another unit) shows the
right view a fraction of a pixel to a few pixels higher or lower, and every match compares a point with
its neighbour above or below it.  Near textured surfaces barely notice; a far box's face, a few pixels of
texture tall, does: on the independent renderer's frames a right view 1 px low put the box at 9.3 m 16 %
too far, and 2 px lost every box beyond 6 m, with nothing in the depth saying it was unsure.

The offset is measured the way feature-based self-calibration of a stereo rig does it: corners of the
left view (Shi and Tomasi) are found again in the right view by normalised cross-correlation over the
whole disparity range and a few rows up and down (invariant to the cameras' gain and offset, and
indifferent to which horizontal match a repeating texture picks: every period lies on the same row), then
refined to a fraction of a pixel by Lucas-Kanade started there.  A robust least-squares fit of the
vertical disparity model

    dy(x) = offset + x_slope * (x - w/2) / w

(a pitch difference between the two cameras, a roll difference) keeps the terms the tracks determine
(each more than ``_SIGNIFICANT_SE`` standard errors from 0).  A slope down the frame (a focal length
difference) is left out: rectification makes the focal lengths equal, and that slope is what corners on a
few rows near the horizon fit instead (this project's renderer, perfectly rectified, gave 0.5-1.9 px rms
on 15 of 2000 frames with it).  The right view
is resampled by it (Lanczos: a cubic kernel blurs the fine texture of a far face) when its rms over the
frame is at least ``depth.vertical_min_rms_px``: above what the real photographs this project was checked
on show (up to half a pixel, where resampling helps some and hurts others).

``VerticalAlignment`` measures the first frame whole before its depth (so a single pair is corrected too),
then one strip of the rows per frame, and fits each cycle of ``depth.vertical_check_frames`` strips: a
fixed schedule (a replay gives the same results every time) at under a millisecond a frame.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from perception.order_stats import median

log = logging.getLogger(__name__)

#: the correlation window's half size (px): 15 x 15 pixels, as many as Lucas-Kanade's window
_HALF_PX = 7
#: corners looked for in the left view, at least this far apart (px)
_CORNERS, _CORNER_SPACING_PX = 200, 12
#: a corner is found again where its normalised cross-correlation peaks at least this high
_MIN_NCC = 0.7
#: Lucas-Kanade may move the correlation's whole-pixel row by less than this (px)
_MAX_REFINE_PX = 1.0
#: ... and the right view's point leads back to the corner within this (px)
_MAX_ROUND_TRIP_PX = 0.2
#: too few tracks say nothing about the rig (a night frame, a covered lens, a flat sky)
_MIN_TRACKS = 40
#: the views are off each other's rows beyond the search (``VerticalAlignment.off_rows``) when of at least
#: this many corners fewer than this share are found again within it: on 800 aligned frames of this
#: project's renderer the share was 0.18 at the least (noise sigma 6), 0.42 at the 1st percentile; with the
#: independent renderer's right view 6 or 10 px low (search 4 px) 0-0.02
_OFF_ROWS_MIN_CORNERS, _OFF_ROWS_MAX_SHARE = 100, 0.05
#: a term of the model is kept when it lies this many of its standard errors from 0
_SIGNIFICANT_SE = 4.0
_LK_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.01)


@dataclass(frozen=True)
class VerticalOffset:
    """Where the right view shows, in rows, what the left view shows at (x, y): ``y + dy(x)``."""

    offset_px: float
    x_slope_px: float
    #: the tracks the model was fitted to (inliers)
    tracks: int
    #: the frame it was measured on (w, h)
    size: tuple[int, int]

    def rms_px(self) -> float:
        """The rms of dy over the frame (x uniform across its width)."""
        return float(np.sqrt(self.offset_px**2 + self.x_slope_px**2 / 12.0))

    def affine(self) -> np.ndarray:
        """The 2 x 3 map from a corrected right pixel (x, y) to the raw right view's (x, y + dy)."""
        w = self.size[0]
        a, b = self.offset_px, self.x_slope_px
        return np.array([[1.0, 0.0, 0.0], [b / w, 1.0, a - b / 2.0]])


@dataclass(frozen=True)
class Tracks:
    """Corners of the left view found again in the right view."""

    #: (N, 3): x, y in the left view and the row offset dy to the right view's match
    xy_dy: np.ndarray
    #: the corners looked for (their whole search window inside the frame)
    looked_for: int
    #: ... and found again within the rows searched (before the refinement's checks)
    found: int

    @staticmethod
    def joined(parts: list[Tracks]) -> Tracks:
        return Tracks(np.vstack([p.xy_dy for p in parts]), sum(p.looked_for for p in parts),
                      sum(p.found for p in parts))

    def off_rows(self) -> bool:
        """Are the views off each other's rows beyond the rows searched (or not of one scene)?  Plenty of
        corners, and next to none of them found again."""
        return self.looked_for >= _OFF_ROWS_MIN_CORNERS and self.found < _OFF_ROWS_MAX_SHARE * self.looked_for


_NO_TRACKS = np.empty((0, 3))


def _tracks(
    left: np.ndarray, right: np.ndarray, max_disparity_px: int, search_px: int,
    rows: tuple[int, int] | None = None, corners: int = _CORNERS,
) -> Tracks:
    """The corner tracks of the pair; with ``rows`` (first, end) only of the corners in those rows (at most
    ``corners`` of them)."""
    h, w = left.shape
    r0, r1 = (0, h) if rows is None else (max(0, rows[0]), min(h, rows[1]))
    margin = 3  # the corner measure's 7 x 7 block
    c0, c1 = max(0, r0 - margin), min(h, r1 + margin)
    found_corners = cv2.goodFeaturesToTrack(np.ascontiguousarray(left[c0:c1]), corners, 0.01, _CORNER_SPACING_PX,
                                            blockSize=7)
    if found_corners is None:
        return Tracks(_NO_TRACKS, 0, 0)
    reach = _HALF_PX + search_px + 1  # one row more each way: the peak's neighbours for its vertex
    starts, found = [], []
    looked_for = 0
    for x, y in np.rint(found_corners.reshape(-1, 2) + np.array([0.0, c0])).astype(int):
        if not r0 <= y < r1 or y < reach or y + reach >= h or x < _HALF_PX or x + _HALF_PX + 1 >= w:
            continue
        x0 = max(0, x - _HALF_PX - max_disparity_px)
        template = left[y - _HALF_PX : y + _HALF_PX + 1, x - _HALF_PX : x + _HALF_PX + 1]
        strip = right[y - reach : y + reach + 1, x0 : x + _HALF_PX + 2]  # disparities -1 .. max
        if strip.shape[1] < template.shape[1] + 2:
            continue
        looked_for += 1
        ncc = cv2.matchTemplate(strip, template, cv2.TM_CCOEFF_NORMED)
        i, j = np.unravel_index(int(np.argmax(ncc)), ncc.shape)
        if i == 0 or i == ncc.shape[0] - 1 or ncc[i, j] < _MIN_NCC:
            continue  # no match, or one at the edge of the rows looked at (its true row may lie beyond)
        starts.append((x, y))
        found.append((x0 + j + _HALF_PX, y - reach + _HALF_PX + i))
    if not starts:
        return Tracks(_NO_TRACKS, looked_for, 0)
    p0, guess = np.array(starts, np.float32), np.array(found, np.float32)
    window = (2 * _HALF_PX + 1,) * 2
    p1, status, _ = cv2.calcOpticalFlowPyrLK(left, right, p0, guess.copy(), winSize=window, maxLevel=0,
                                             criteria=_LK_CRITERIA, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    # and back: a track whose right-view point does not lead back to its corner matched something the left
    # view does not show the same way (aliased texture at the horizon, noise, an occlusion)
    back, status_back, _ = cv2.calcOpticalFlowPyrLK(right, left, p1, p0.copy(), winSize=window, maxLevel=0,
                                                    criteria=_LK_CRITERIA, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    ok = ((status[:, 0] == 1) & (status_back[:, 0] == 1) & (np.abs(p1[:, 1] - guess[:, 1]) < _MAX_REFINE_PX)
          & (np.hypot(*(back - p0).T) < _MAX_ROUND_TRIP_PX))
    xy_dy = np.column_stack([p0[ok, 0], p0[ok, 1], p1[ok, 1] - p0[ok, 1]]).astype(np.float64)
    return Tracks(xy_dy, looked_for, len(starts))


def measure_vertical_offset(
    left: np.ndarray, right: np.ndarray, max_disparity_px: int, search_px: int
) -> VerticalOffset | None:
    """The pair's vertical offset (up to ``search_px`` rows either way), or None when too few corners
    are found again to say."""
    h, w = left.shape
    return fit_vertical_offset(_tracks(left, right, max_disparity_px, search_px).xy_dy, (w, h))


def fit_vertical_offset(tracks: np.ndarray, size: tuple[int, int]) -> VerticalOffset | None:
    """The vertical offset the corner ``tracks`` (``Tracks.xy_dy``) of frames of ``size`` (w, h) show, or
    None when they are too few to say."""
    if len(tracks) < _MIN_TRACKS:
        return None
    w, h = size
    basis = np.column_stack([np.ones(len(tracks)), (tracks[:, 0] - w / 2.0) / w])
    dy = tracks[:, 2]
    keep = np.ones(len(dy), dtype=bool)
    terms = np.ones(2, dtype=bool)
    for _ in range(6):
        fit = _fit(basis, dy, keep, terms)
        if fit is None:
            return None
        _, inliers, t = fit
        settled = bool((inliers == keep).all())
        keep = inliers
        # the slope only where the tracks determine it (a noisy frame or corners in a few columns leave it
        # open), then fitted again; the offset stays in the fit and counts only where it is significant too
        if terms[1] and t[1] < _SIGNIFICANT_SE:
            terms[1] = False
        elif settled:
            break
    fit = _fit(basis, dy, keep, terms)
    if fit is None:
        return None
    coef, inliers, t = fit
    if t[0] < _SIGNIFICANT_SE:
        coef[0] = 0.0
    return VerticalOffset(float(coef[0]), float(coef[1]), int(inliers.sum()), (w, h))


def _fit(
    basis: np.ndarray, dy: np.ndarray, keep: np.ndarray, terms: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Least squares of ``dy`` on the ``terms`` of ``basis`` over the ``keep`` tracks: (the coefficients,
    0 for the terms left out; the inliers of the fit, within 3 robust sd; each fitted term's |coefficient|
    over its standard error), or None when too few tracks are inliers."""
    sub = basis[keep][:, terms]
    coef = np.zeros(basis.shape[1])
    coef[terms] = np.linalg.lstsq(sub, dy[keep], rcond=None)[0]
    residual = np.abs(basis @ coef - dy)
    scale = 1.4826 * median(residual[keep]) + 0.02
    inliers = residual < 3.0 * scale
    if inliers.sum() < _MIN_TRACKS:
        return None
    try:
        se = np.sqrt(np.maximum(np.diag(np.linalg.inv(sub.T @ sub)), 0.0)) * scale
    except np.linalg.LinAlgError:
        return None
    return coef, inliers, np.abs(coef[terms]) / np.maximum(se, 1e-12)


def resample_right(right: np.ndarray, offset: VerticalOffset) -> np.ndarray:
    """The right view on the left view's rows (Lanczos: a cubic kernel blurs the fine texture of a far face
    that the left view keeps; the edge rows repeated)."""
    h, w = right.shape[:2]
    return np.asarray(cv2.warpAffine(right, offset.affine(), (w, h), flags=cv2.INTER_LANCZOS4 | cv2.WARP_INVERSE_MAP,
                                     borderMode=cv2.BORDER_REPLICATE))


class VerticalAlignment:
    """The right view of each frame on the left view's rows.  The first frame is measured whole, before
    its depth; after it, each frame measures the corners of one strip of the rows (1 / ``check_frames`` of
    them, top to bottom), and the offset in use is the fit of a whole cycle's tracks, taken at its last
    frame: a fixed schedule (a replay gives the same results every time) at a small, even cost per frame
    (``check_frames`` 0: never measured, the views as they come)."""

    def __init__(self, check_frames: int, min_rms_px: float, search_px: int, max_disparity_px: int) -> None:
        self.check_frames = check_frames
        self.min_rms_px = min_rms_px
        self.search_px = search_px
        self.max_disparity_px = max_disparity_px
        #: the last measurement (None before one succeeds)
        self.measured: VerticalOffset | None = None
        self._applied: VerticalOffset | None = None
        #: the last measurement found the views off each other's rows beyond the rows searched (or not of
        #: one scene): nothing can be matched, the frames are unsure (``Tracks.off_rows``)
        self.off_rows = False
        self._frames = 0
        self._cycle: list[Tracks] = []

    @property
    def applied(self) -> VerticalOffset | None:
        """The offset the right views are resampled by (None: they are used as they come)."""
        return self._applied

    def _take(self, tracks: Tracks, size: tuple[int, int]) -> None:
        off_rows = tracks.off_rows()
        if off_rows and not self.off_rows:
            log.error("the stereo views are off each other's rows by more than %d px (%d of %d corners found "
                      "again): the depth cannot be trusted; the rig's rectification or a camera has failed",
                      self.search_px, tracks.found, tracks.looked_for)
        elif self.off_rows and not off_rows:
            log.info("the stereo views match on their rows again (%d of %d corners)", tracks.found, tracks.looked_for)
        self.off_rows = off_rows
        found = fit_vertical_offset(tracks.xy_dy, size)
        if found is None:
            return  # nothing to say on these frames: the last measurement stands
        self.measured = found
        before = self._applied
        # once resampling, it goes on down to half the threshold: an offset near it is not resampled on
        # one check and left on the next
        bound = self.min_rms_px / 2.0 if before is not None else self.min_rms_px
        after = found if found.rms_px() >= bound else None
        self._applied = after
        if after is None and before is not None:
            log.info("the stereo views are on the same rows again (%.2f px rms): used as they come", found.rms_px())
        elif after is not None and (before is None or abs(after.rms_px() - before.rms_px()) >= self.min_rms_px / 2.0):
            log.warning("the right view is %.2f px rms off the left view's rows (offset %+.2f px, slope %+.2f px "
                        "across the frame, %d tracks): resampled; the rig's rectification has drifted, recalibrate "
                        "it", after.rms_px(), after.offset_px, after.x_slope_px, after.tracks)

    def right_view(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """``right`` on the left view's rows, as this frame's measurement leaves the offset in use."""
        if self.check_frames <= 0:
            return right
        n = self._frames
        self._frames += 1
        h, w = left.shape
        if n == 0:
            self._take(_tracks(left, right, self.max_disparity_px, self.search_px), (w, h))
        else:
            k = (n - 1) % self.check_frames
            rows = (h * k // self.check_frames, h * (k + 1) // self.check_frames)
            corners = max(5, -(-_CORNERS // self.check_frames))
            self._cycle.append(_tracks(left, right, self.max_disparity_px, self.search_px, rows, corners))
            if k == self.check_frames - 1:
                tracks, self._cycle = Tracks.joined(self._cycle), []
                self._take(tracks, (w, h))
        offset = self._applied
        return right if offset is None else resample_right(right, offset)
