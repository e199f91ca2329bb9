"""A blob's matching cost at every disparity: the evidence behind the one SGBM picked.

SGBM gives each pixel one disparity; it does not say whether another disparity would have matched
as well.  Over a whole blob that question has a clear answer: the mean photometric error of the
blob's pixels, left view against the right view shifted by each candidate disparity, is a curve
whose minimum is the blob's disparity.  Its shape is the confidence measure the stereo literature
calls the peak ratio or distinctiveness (Hu and Mordohai, "A quantitative evaluation of confidence
measures for stereo vision", TPAMI 2012):

- a surface with its own texture gives one deep minimum, every other disparity matches worse;
- a periodic texture (pickets, bricks, lattice panels, planks) gives a minimum every period, each as
  deep as the next: the images cannot tell those readings apart;
- a blob SGBM made of nothing (noise, compression blocks in a flat sky) matches at its disparity no
  better than at any other.

The error is taken on the views with their local mean removed (a 9x9 box) and the right view scaled
to the left's contrast over the blob's strip, so a gain, exposure or vignetting difference between
the two cameras leaves it unchanged, and on 3x3 means, so the noise of single pixels averages out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from perception.order_stats import median
from perception.row_bands import MIN_BANDS, batch_sd, row_bands

#: the local mean removed from both views before matching (px): a camera's gain and offset vary slowly
_MEAN_WINDOW_PX = 9
#: the candidate disparities' step (px): finer than the 3x3 error's reach
STEP_PX = 0.25
#: a second reading is another minimum at least this far from the blob's own (px): SGBM's locking and
#: the 3x3 error's reach are within it, a texture period is longer
OTHER_MIN_PX = 2.0
#: the blob's own reading is the best within this of SGBM's median disparity (px)
OWN_REACH_PX = 0.5
#: the error a reading between the candidates carries whatever its bands say: the vertex through three
#: candidates on the step's grid is pulled towards the grid by the same amount in every band (the
#: uniform quantization error of the step, its sd step / sqrt(12))
_GRID_SD_PX = STEP_PX / math.sqrt(12.0)


@dataclass(frozen=True)
class CostCurve:
    """The mean matching error of a blob's pixels at each candidate disparity."""

    #: the candidate disparities (px), from 0 up
    disparity_px: np.ndarray
    #: the mean error (contrast-normalised grey levels) at each
    cost: np.ndarray
    #: SGBM's median disparity of the blob's pixels (px)
    sgbm_px: float
    #: the mean error over each band of the pixels' rows (``perception.row_bands``; bands x candidates), or
    #: None where not taken
    band_cost: np.ndarray | None = None

    def _own(self) -> int:
        near = np.abs(self.disparity_px - self.sgbm_px) <= OWN_REACH_PX
        return int(np.flatnonzero(near)[np.argmin(self.cost[near])])

    def _own_margin(self) -> tuple[int, float]:
        """The own reading's candidate and how much better it matches than a typical disparity (the
        curve's median): the scale of ``distinctness`` and ``farther_match``."""
        i = self._own()
        return i, float(median(self.cost)) - float(self.cost[i])

    def distinctness(self) -> float:
        """How far the best other reading stays from the blob's own, as a share of how much better the
        own reading matches than a typical disparity (the curve's median): 1 = no other minimum better
        than typical, 0 = another as good (a periodic texture), < 0 = another better; -inf when the own
        reading is no better than typical (nothing in the images supports it)."""
        i, margin = self._own_margin()
        if margin <= 0.0:
            return -np.inf
        c = self.cost
        local = np.zeros(c.shape, dtype=bool)
        local[1:-1] = (c[1:-1] <= c[:-2]) & (c[1:-1] <= c[2:])
        local &= np.abs(self.disparity_px - self.disparity_px[i]) >= OTHER_MIN_PX
        if not local.any():
            return 1.0
        return (float(c[local].min()) - float(c[i])) / margin

    def own_px(self) -> float:
        """The blob's own reading to a fraction of the candidates' step: the vertex of the parabola
        through the best candidate within ``OWN_REACH_PX`` of SGBM's and its two neighbours."""
        return _vertex(self.disparity_px, self.cost, self._own())

    def own_sd_px(self) -> float:
        """The standard error of ``own_px`` (px) from how the row bands read it (``perception.row_bands``):
        each band's best candidate within ``OWN_REACH_PX`` of the blob's own, to a fraction of the step; inf
        where the bands were not taken or are too few."""
        if self.band_cost is None:
            return math.inf
        d = self.disparity_px
        near = np.flatnonzero(np.abs(d - d[self._own()]) <= OWN_REACH_PX)
        sd = batch_sd([_vertex(d, c, int(near[np.argmin(c[near])])) for c in self.band_cost])
        return math.hypot(sd, _GRID_SD_PX)

    def lowest_px(self) -> float:
        """The candidate disparity that matches best."""
        return float(self.disparity_px[np.argmin(self.cost)])

    def support(self) -> float:
        """The own reading's error as a share of a typical disparity's (the curve's median): 1 = the
        images do not prefer it (a flat sky, a flat wall), 0 = they match only there."""
        typical = float(median(self.cost))
        return float(self.cost[self._own()]) / typical if typical > 0 else 1.0

    def farther_match(self, max_px: float) -> float:
        """How close the best reading at most ``max_px`` and at least ``OTHER_MIN_PX`` farther than the
        blob's own comes to it, on ``distinctness``'s scale (its error above the own reading's, as a share
        of the own reading's margin over a typical disparity: 0 = as good, < 0 = better); inf when there
        is no such reading or nothing supports the own one."""
        i, margin = self._own_margin()
        farther = self.disparity_px <= min(max_px, float(self.disparity_px[i]) - OTHER_MIN_PX)
        if margin <= 0.0 or not farther.any():
            return np.inf
        return (float(self.cost[farther].min()) - float(self.cost[i])) / margin

    def centred_at(self, reading_px: float) -> CostCurve:
        """An offset curve (``offset_cost_curve``: its hypothesis at 0) on the disparity axis of a
        reading ``reading_px`` that the hypothesis holds (a slanted blob's median): each candidate
        is that reading moved by the candidate's offset."""
        return CostCurve(self.disparity_px + (reading_px - self.sgbm_px), self.cost, reading_px)

    def farther_as_good(self) -> bool:
        """Does a disparity at least ``OTHER_MIN_PX`` smaller (farther) match at least as well as the
        blob's own reading?"""
        farther = self.disparity_px <= self.sgbm_px - OTHER_MIN_PX
        return bool(farther.any()) and float(self.cost[farther].min()) <= float(self.cost[self._own()])


def _vertex(d: np.ndarray, c: np.ndarray, i: int) -> float:
    """The vertex of the parabola through candidate ``i`` of the curve ``c`` (at the disparities ``d``)
    and its two neighbours; the candidate itself at the curve's ends or where the three do not open up."""
    if not 0 < i < c.size - 1:
        return float(d[i])
    den = float(c[i - 1] - 2.0 * c[i] + c[i + 1])
    if den <= 0.0:
        return float(d[i])
    return float(d[i]) + 0.5 * float(d[i + 1] - d[i]) * float(c[i - 1] - c[i + 1]) / den


def _views(
    left: np.ndarray, right: np.ndarray, ys: np.ndarray, xs: np.ndarray, reach: int, normalised: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The 3x3 means of the two views around the pixels (``ys``, ``xs``), ``reach`` px of the right
    view to their left included: (left at the pixels, the right view's patch, the pixels' rows and
    columns in it).  ``normalised``: local mean removed, the right view at the left's contrast."""
    pad = _MEAN_WINDOW_PX if normalised else 1
    x0 = max(0, int(xs.min()) - reach - pad)
    x1 = min(left.shape[1], int(xs.max()) + 1 + pad)
    y0 = max(0, int(ys.min()) - pad)
    y1 = min(left.shape[0], int(ys.max()) + 1 + pad)
    lv = left[y0:y1, x0:x1].astype(np.float32)
    rv = right[y0:y1, x0:x1].astype(np.float32)
    if normalised:
        box = (_MEAN_WINDOW_PX, _MEAN_WINDOW_PX)
        lv -= cv2.blur(lv, box)
        rv -= cv2.blur(rv, box)
        spread = float(rv.std())
        if spread > 0:
            rv *= float(lv.std()) / spread
    lb = cv2.blur(lv, (3, 3))
    rb = cv2.blur(rv, (3, 3))
    py, px = ys - y0, xs - x0
    return lb[py, px], rb, py, px


def blob_cost_curve(
    left: np.ndarray, right: np.ndarray, ys: np.ndarray, xs: np.ndarray, sgbm_px: float, max_px: float,
    normalised: bool = True, bands: bool = False,
) -> CostCurve:
    """The cost curve of the pixels (``ys``, ``xs``) of the rectified pair at the disparities 0 ..
    ``max_px`` (the right view is sampled that far left of the left view's pixel, linearly between
    whole pixels); ``sgbm_px`` is SGBM's reading of them.  ``normalised``: on the views with their
    local mean removed and the right one at the left's contrast (see the module); otherwise on the
    grey levels themselves, 3x3 means.  ``bands``: the curve of each band of the pixels' rows too
    (``CostCurve.own_sd_px``)."""
    reach = int(np.ceil(max_px)) + 1
    ref, rb, py, px = _views(left, right, ys, xs, reach, normalised)
    # the right view at every whole shift 0 .. reach (its first column repeated beyond the left edge),
    # one row per shift with the blob's pixels contiguous (each candidate's mean below is then numpy's
    # pairwise sum over them): each pixel's shifts are one run of the padded view's flat pixels
    padded = cv2.copyMakeBorder(rb, 0, 0, reach, 0, cv2.BORDER_REPLICATE).ravel()
    runs = sliding_window_view(padded, reach + 1)[py * (rb.shape[1] + reach) + px]
    shifted = np.ascontiguousarray(runs[:, ::-1].T)
    ds = np.arange(0.0, max_px + 1e-9, STEP_PX)
    # ... and at every candidate, linearly between whole pixels: candidate j lies between shifts j // k
    # and j // k + 1 (k candidates per pixel) at the fraction (j % k) / k, so the candidates of one
    # fraction are every k-th row and their shifts consecutive rows
    k = round(1.0 / STEP_PX)
    err = np.empty((ds.size, ref.size), dtype=np.float32)
    for phase in range(min(k, ds.size)):
        n = len(range(phase, ds.size, k))
        f = np.float32(phase / k)
        err[phase::k] = shifted[:n] if phase == 0 else shifted[:n] * (np.float32(1.0) - f) + shifted[1 : n + 1] * f
    np.subtract(ref[None, :], err, out=err)
    np.abs(err, out=err)
    cost = err.mean(axis=1)
    parts = row_bands(ys) if bands else []
    band_cost = np.stack([err[:, b].mean(axis=1) for b in parts]) if len(parts) >= MIN_BANDS else None
    return CostCurve(ds, cost, sgbm_px, band_cost)


def _sample(rb: np.ndarray, py: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The right view's 3x3 means at rows ``py`` and fractional columns ``at`` (linear between pixels)."""
    lo = np.floor(at).astype(np.intp)
    f = (at - lo).astype(np.float32)
    last = rb.shape[1] - 1
    return rb[py, np.clip(lo, 0, last)] * (1.0 - f) + rb[py, np.clip(lo + 1, 0, last)] * f


def pixel_costs(
    left: np.ndarray, right: np.ndarray, ys: np.ndarray, xs: np.ndarray, disparity_px: np.ndarray
) -> np.ndarray:
    """The contrast-normalised 3x3 matching error of each pixel (``ys``, ``xs``) at its own candidate
    disparity (``disparity_px``, one per pixel, linearly between whole pixels): the same error as the
    normalised cost curve's, for readings that differ from pixel to pixel (the ground's, row by row)."""
    d = np.maximum(np.asarray(disparity_px, dtype=np.float64), 0.0)
    reach = int(np.ceil(float(d.max()))) + 1 if d.size else 1
    ref, rb, py, px = _views(left, right, ys, xs, reach, normalised=True)
    return np.abs(ref - _sample(rb, py, px - d))


def offset_cost_curve(
    left: np.ndarray, right: np.ndarray, ys: np.ndarray, xs: np.ndarray, disparity_px: np.ndarray,
    max_nearer_px: float, normalised: bool = True,
) -> CostCurve:
    """The cost curve of pixels whose readings differ from pixel to pixel (a slanted face): the mean
    error at each pixel's own ``disparity_px`` plus a common offset, from the offset that reaches
    disparity 0 at the smallest reading up to ``max_nearer_px`` nearer.  Its ``disparity_px`` axis is
    the offset (so the hypothesis itself is at 0: ``CostCurve.sgbm_px`` = 0; ``CostCurve.centred_at``
    puts it on a disparity axis).  ``normalised`` as for ``blob_cost_curve``."""
    d = np.maximum(np.asarray(disparity_px, dtype=np.float64), 0.0)
    reach = int(np.ceil(float(d.max()) + max_nearer_px)) + 1
    ref, rb, py, px = _views(left, right, ys, xs, reach, normalised)
    offsets = np.arange(-np.floor(float(d.min()) / STEP_PX) * STEP_PX, max_nearer_px + 1e-9, STEP_PX)
    # every offset at once: one row of sample columns per offset
    at = (px - d)[None, :] - offsets[:, None]
    err = np.abs(ref[None, :] - _sample(rb, np.broadcast_to(py, at.shape), at))
    return CostCurve(offsets, err.mean(axis=1, dtype=np.float32).astype(np.float64), 0.0)
