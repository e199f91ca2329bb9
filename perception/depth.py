"""Stage 1: dense depth of the left rectified view.

``StereoDepth.compute(left, right)`` runs OpenCV's semi-global matcher with a disparity
range derived from the calibration (``fx * baseline / min_range_m`` rounded up to a multiple
of 16, never a constant) and masks everything it cannot trust: low texture (sky, flat paint),
ambiguous matches (uniqueness), left-right inconsistency, speckles and ranges beyond
``max_range_m``.  An honest 0 beats an invented depth.

``refine_face_disparity`` is the sub-pixel step for obstacles: SGBM's parabola interpolation
locks disparities towards whole pixels (the classic *pixel-locking* bias: measured up to 0.19 px
on an exact band-limited texture, ~6 % of the disparity at 10 m, see tests/test_depth.py), and
since every pixel of a flat face shares the same fractional disparity, a median over the face
does not remove it.  Directly aligning the face's pixels between the two images with a linear
disparity model (a coarse offset search, then Gauss-Newton on the photometric error with Tukey
weights; hundreds to thousands of pixels for 1-3 parameters) does: < 0.03 px.  On a small far face
in sensor noise (~200 pixels at 10 m, 640x400) the photometric fit itself is only good to ~0.1 px,
so its move away from SGBM's start is weighted by its variance against ``refine_prior_sd_px``.
"""

from __future__ import annotations

import itertools
import logging
import math
import threading
from concurrent.futures import Executor, Future
from dataclasses import dataclass

import cv2
import numpy as np

from camera.frames import Calibration
from mowerd.config import DepthConfig
from mowerd.errors import ConfigError, DisparityRangeError
from perception.geometry import depth_from_disparity, disparity_from_depth
from perception.noise import noise_sigma, noise_texture_quantile, texture_strength
from perception.order_stats import median
from perception.row_bands import batch_sd, row_bands
from perception.work_sharing import join_taking_back

log = logging.getLogger(__name__)

_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}


@dataclass(frozen=True)
class Band:
    """Rows ``match`` = [a, b) of the image are matched; rows ``keep`` = [k0, k1) of them are kept."""

    match: tuple[int, int]
    keep: tuple[int, int]


def band_rows(height: int, bands: int, overlap_px: int, tail_px: int, first_share: float | None = None) -> list[Band]:
    """``bands`` horizontal bands covering ``height`` rows: the first (top) one ``first_share`` of them
    (``None``: all bands of equal height), the others splitting the rest evenly.  Each is matched from
    ``overlap_px`` rows above its top (SGBM's single pass aggregates its costs down from the rows
    above: they need rows to settle) to ``tail_px`` rows below its bottom (the matching window's half
    and the speckle filter are all a row's result owes to the rows below it)."""
    bands = max(1, min(bands, height))
    first = height / bands if first_share is None or bands == 1 else height * first_share
    first = min(max(first, 1.0), height - (bands - 1.0))  # every band keeps at least one row
    cuts = [0] + [round(first + i * (height - first) / (bands - 1)) for i in range(bands)] if bands > 1 else [0, height]
    return [Band((max(0, k0 - overlap_px), min(height, k1 + tail_px)), (k0, k1)) for k0, k1 in itertools.pairwise(cuts)]


@dataclass
class PendingDepth:
    """A pair whose depth ``StereoDepth.start`` began: the (possibly downscaled) images, the first band
    (matched by ``finish`` on its caller's thread) and the other bands' futures."""

    size: tuple[int, int]  # (width, height) of the full images
    left: np.ndarray
    right: np.ndarray
    first: Band
    #: the other bands and their futures on the pool (``finish`` matches those not yet begun itself)
    rest: list[Band]
    others: list[Future[np.ndarray]]
    #: the noise of the left image (grey levels), estimated from it (perception.noise) once the workers
    #: have their bands (they need it only after SGBM, for the texture mask); always set by ``start``
    noise_sigma: Future[float]


@dataclass
class DepthMap:
    """Disparity and z-depth of the left view; both 0 where unknown."""

    disparity_px: np.ndarray  # float32 (H, W)
    depth_m: np.ndarray  # float32 (H, W)
    #: the image noise the confidence filter measured (grey levels; 0 = not measured: on-device depth)
    noise_sigma: float = 0.0

    @property
    def valid(self) -> np.ndarray:
        return self.depth_m > 0


def rows_with_depth(valid: np.ndarray) -> tuple[int, int]:
    """(first, last + 1) of the rows of a validity mask (H, W) with any valid pixel; (0, 0) without
    one.  Above a lawn's horizon there is seldom any depth: per-pixel work can skip those rows."""
    seen = np.flatnonzero(valid.any(axis=1))
    return (int(seen[0]), int(seen[-1]) + 1) if seen.size else (0, 0)


def num_disparities(calib: Calibration, min_range_m: float, downscale: int = 1) -> int:
    """SGBM's search range: the disparity at ``min_range_m`` (in images ``downscale`` times smaller)
    rounded up to a multiple of 16."""
    if min_range_m <= 0:
        raise ConfigError(f"depth.min_range_m: must be positive, got {min_range_m}")
    full = calib.max_disparity_px(min_range_m)
    if not full <= calib.width:
        # nothing that near is in both views at all, and SGBM would need a cost volume that many
        # disparities deep (a baseline of 46 m asked for 8128 of them, tens of GB, on a 128 px image)
        raise DisparityRangeError(
            f"fx {calib.fx:g} px x baseline_m {calib.baseline_m:g} m put {full:.0f} px of disparity at "
            f"depth.min_range_m {min_range_m:g} m, more than the image's width ({calib.width} px)")
    d = full / downscale
    return max(16, int(math.ceil(d / 16.0)) * 16)


def texture_mask(
    gray: np.ndarray, min_texture: float | np.ndarray, window_px: int, rows_px: int | None = None
) -> np.ndarray:
    """True where the mean absolute horizontal gradient over the window (``window_px`` wide,
    ``rows_px`` high: default square) reaches ``min_texture`` (one threshold, or one per pixel)."""
    return np.asarray(texture_strength(gray, window_px, rows_px) >= min_texture)


#: the neighbourhood of ``disagrees_with_neighbours`` (OpenCV's float median filter takes 3 or 5)
NEIGHBOURS_PX = 5


def disagrees_with_neighbours(disp: np.ndarray, max_diff_px: float) -> np.ndarray:
    """True where a disparity (float32, 0 = none) is more than ``max_diff_px`` from the median of the
    valid disparities in its ``NEIGHBOURS_PX`` square, where more than half of that square is valid.

    A match that its neighbours do not share is an isolated mismatch (noise, an occlusion's edge, a
    repeated pattern): along a surface, neighbouring disparities change by a fraction of a pixel.  The
    median of the valid values alone lies between the square's median with the missing ones counted as
    the lowest and with them counted as the highest, so a pixel beyond both by ``max_diff_px`` is beyond
    it (two median filters, no per-pixel sorting)."""
    valid = disp > 0
    low = cv2.medianBlur(disp, NEIGHBOURS_PX)
    high = cv2.medianBlur(np.where(valid, disp, np.float32(np.finfo(np.float32).max / 4)), NEIGHBOURS_PX)
    n = NEIGHBOURS_PX * NEIGHBOURS_PX
    count = cv2.boxFilter(valid.view(np.uint8), cv2.CV_16U, (NEIGHBOURS_PX, NEIGHBOURS_PX), normalize=False)
    off = (disp > high + max_diff_px) | (disp < low - max_diff_px)
    return np.asarray(valid & (count > n // 2) & off)


def out_of_order_in_right_view(disp: np.ndarray, tol_px: float) -> np.ndarray:
    """True where a disparity (float32, 0 = none) breaks the order the right view must keep: a pixel
    further right along the row lands, in the right image, more than ``tol_px`` left of where this one
    lands.

    A left pixel at column ``x`` with disparity ``d`` is seen at ``x - d`` in the right image. Along a
    row, the points both cameras see keep their order (the ordering constraint of dynamic-programming
    stereo); a pixel whose right-view position lies beyond that of a pixel to its right is, for an
    object at least as wide as its lead in disparity, behind that object in the right view (occluded
    there), so no match of it can be right: the strip left of a near object's edge taken for the
    background behind it, or a pixel whose true match lies off the right image's edge, matched at a
    disparity it does not have. Of the two, the farther one (this one) is dropped and the nearer one
    stays whatever it is: an obstacle is never removed here. Beside an object narrower than its lead
    (a post, a leg) the right camera does see some of the background left of it, in the other order:
    those background pixels go too. One pass: a running minimum from the right of ``x - d``."""
    valid = disp > 0
    cols = np.arange(disp.shape[1], dtype=np.float32)[None, :]
    lands = np.where(valid, cols - disp, np.float32(np.inf))
    # the least right-view position of the pixels right of each one
    beyond = np.minimum.accumulate(lands[:, :0:-1], axis=1)[:, ::-1]
    out = np.zeros_like(valid)
    out[:, :-1] = valid[:, :-1] & (beyond < lands[:, :-1] - np.float32(tol_px))
    return out


def _bounded_by_agreement(kept: np.ndarray, disp: np.ndarray, max_diff_px: float) -> np.ndarray:
    """True at a pixel not ``kept`` when the kept pixels that bound its run along the row, on both sides,
    exist and have a disparity within ``max_diff_px`` of its own (one pass over the runs, not the pixels)."""
    h, w = kept.shape
    padded = np.ones((h, w + 2), dtype=bool)  # a kept sentinel at both ends of every row
    padded[:, 1:-1] = kept
    flat = padded.ravel()
    changes = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    starts, ends = changes[0::2], changes[1::2]  # each run of pixels not kept: [start, end) in padded terms
    lengths = ends - starts
    row = starts // (w + 2)
    first = starts - row * (w + 2) - 1  # the run's first column
    past = first + lengths  # one past its last
    values = disp.ravel()
    base = row * w
    nan = np.float32(np.nan)
    left = np.where(first > 0, values[np.maximum(base + first - 1, 0)], nan)
    right = np.where(past < w, values[np.minimum(base + past, h * w - 1)], nan)
    inside = ~kept.ravel()
    own = values[inside]
    with np.errstate(invalid="ignore"):
        agree = (np.abs(own - np.repeat(left, lengths)) <= max_diff_px) & (
            np.abs(own - np.repeat(right, lengths)) <= max_diff_px
        )
    out = np.zeros(h * w, dtype=bool)
    out[inside] = agree
    return out.reshape(h, w)


def enclosed_by_agreement(disp: np.ndarray, kept: np.ndarray, candidates: np.ndarray, max_diff_px: float) -> np.ndarray:
    """True at a ``candidates`` pixel whose disparity is within ``max_diff_px`` of the nearest ``kept``
    pixel's in each of the four directions (left, right, up, down).

    A flat area the texture veto drops (a painted wall, a smooth face) is matched by SGBM from its
    textured borders, its paths carrying their disparity across it; where the borders on all four sides
    agree with what SGBM put inside, the inside is that surface.  A sky has nothing above it, a covered
    lens no border at all, and an area SGBM filled with noise does not agree with its borders."""
    rows = _bounded_by_agreement(kept, disp, max_diff_px)
    columns = _bounded_by_agreement(np.ascontiguousarray(kept.T), np.ascontiguousarray(disp.T), max_diff_px).T
    return np.asarray(candidates & rows & columns)


#: SGBM's pre-filter, a 3x3 horizontal Sobel (rows weighted 1, 2, 1), multiplies white noise's sd by this
_PREFILTER_NOISE_GAIN = math.sqrt(12.0)
#: OpenCV's SGBM raises any preFilterCap below this to it
_PREFILTER_CAP_FLOOR = 15


def prefilter_cap(config: DepthConfig, sigma: float) -> int:
    """SGBM's pre-filter cap for a frame whose noise is ``sigma`` grey levels: ``prefilter_cap_noise_sd``
    sd of that noise in the pre-filter's gradient, between OpenCV's floor and ``prefilter_cap``; the cap
    bounds what one strong edge weighs in a window's cost, and so clips the same share of the noise in
    a noisy outdoor frame and in a clean photograph (``prefilter_cap`` itself when the setting is 0)."""
    if config.prefilter_cap_noise_sd <= 0:
        return config.prefilter_cap
    cap = round(config.prefilter_cap_noise_sd * _PREFILTER_NOISE_GAIN * sigma)
    return int(min(config.prefilter_cap, max(_PREFILTER_CAP_FLOOR, cap)))


class StereoDepth:
    """Host stereo depth with OpenCV StereoSGBM and a confidence filter."""

    def __init__(self, config: DepthConfig, calib: Calibration) -> None:
        if config.sgbm_mode not in _MODES:
            raise ConfigError(f"depth.sgbm_mode: '{config.sgbm_mode}' is not one of {', '.join(_MODES)}")
        if config.face_model not in ("upright", "plane"):
            raise ConfigError(f"depth.face_model: '{config.face_model}' is not one of upright, plane")
        if config.block_size_px < 3 or config.block_size_px % 2 == 0:
            raise ConfigError(f"depth.block_size_px: must be odd and >= 3, got {config.block_size_px}")
        if config.sgbm_downscale < 1:
            raise ConfigError(f"depth.sgbm_downscale: must be 1 or more, got {config.sgbm_downscale}")
        self.config = config
        self.calib = calib
        #: SGBM runs on images this many times smaller (the face refinement uses the full images)
        self.downscale = int(config.sgbm_downscale)
        self.num_disparities = num_disparities(calib, config.min_range_m, self.downscale)
        #: rows a band is matched below its own: the window's half, and as many again for the speckle filter
        self.band_tail_px = 2 * (config.block_size_px // 2 + 1)
        self.min_disparity_px = calib.fx * calib.baseline_m / config.max_range_m
        #: one matcher per (thread, channels): a StereoSGBM keeps its work buffers in the object, so
        #: two bands matched at once on one matcher corrupt each other
        self._matchers: dict[tuple[int, int], cv2.StereoSGBM] = {}
        log.debug("SGBM: %d disparities for fx=%.1f B=%.3f", self.num_disparities, calib.fx, calib.baseline_m)

    def matcher(self, channels: int = 1) -> cv2.StereoSGBM:
        key = (threading.get_ident(), channels)
        m = self._matchers.get(key)
        if m is None:
            c = self.config
            area = channels * c.block_size_px * c.block_size_px
            m = cv2.StereoSGBM.create(
                minDisparity=0,
                numDisparities=self.num_disparities,
                blockSize=c.block_size_px,
                P1=c.smoothness_p1 * area,
                P2=c.smoothness_p2 * area,
                disp12MaxDiff=c.lr_max_diff_px,
                preFilterCap=c.prefilter_cap,
                uniquenessRatio=c.uniqueness_ratio_pct,
                speckleWindowSize=c.speckle_window_px,
                speckleRange=c.speckle_range_px,
                mode=_MODES[c.sgbm_mode],
            )
            self._matchers[key] = m
        return m

    def raw_disparity(self, left_gray: np.ndarray, right_gray: np.ndarray, cap: int | None = None) -> np.ndarray:
        """SGBM alone: float32 disparity in pixels, negative where SGBM found no match; ``cap``: the
        pre-filter's cap for this pair (``prefilter_cap``; None: ``depth.prefilter_cap``).

        With ``depth.pad_left`` both images get ``num_disparities`` black columns on the left first:
        OpenCV leaves the leftmost ``num_disparities`` columns (80 px, 12 % of the view at 640x400)
        without any disparity, although everything there farther than ``fx B / x`` is visible in
        both views; the black band cannot match textured pixels, so nearer points stay unknown.
        """
        matcher = self.matcher()
        matcher.setPreFilterCap(self.config.prefilter_cap if cap is None else cap)
        if not self.config.pad_left:
            d16 = matcher.compute(left_gray, right_gray)
            return d16.astype(np.float32) * np.float32(1.0 / 16.0)
        pad = self.num_disparities
        lp = cv2.copyMakeBorder(left_gray, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)
        rp = cv2.copyMakeBorder(right_gray, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)
        disp = matcher.compute(lp, rp)[:, pad:].astype(np.float32) * np.float32(1.0 / 16.0)
        # a match whose window reaches into the black band is no match, nor one within a further window
        # of it: SGBM's left-to-right path enters the image from the band, and its aggregated costs take
        # a window's width to settle (on Middlebury Cones the bad share of the band's pixels fell from
        # 4.9 % at the bare window to under plain SGBM's 3.9 % with this margin)
        margin = self.config.block_size_px + self.config.block_size_px // 2 + 1
        # (SGBM's disparities are under num_disparities: only that many columns more can be so near it)
        near = disp[:, : margin + pad]
        cols = np.arange(near.shape[1], dtype=np.float32)[None, :]
        near[cols - near < margin] = -1.0
        return disp

    def texture_threshold(self, disp: np.ndarray, sigma: float) -> float | np.ndarray:
        """The texture mask's threshold per pixel of SGBM's disparity (at whatever size SGBM runs) in a
        frame whose noise is ``sigma`` grey levels: what noise alone exceeds in only
        ``1 - texture_noise_quantile`` of the windows (``min_texture`` at the least), and the laxer
        ``texture_noise_quantile_far`` (``min_texture_far``) where a pixel spans more than
        ``far_texture_mm_per_px`` of the surface it sees (``Z / fx = baseline / disparity``, in the
        images SGBM matches): there a face's texture is finer than the pixels and its gradient weaker
        (a brick face at 10.6 m, 640x400: most of it is lost at the near threshold, see
        tests/test_depth.py); at 1280x800 the same face has pixels half that size."""
        c = self.config
        window = c.block_size_px
        near = max(c.min_texture, sigma * noise_texture_quantile(window, c.texture_noise_quantile))
        far = max(c.min_texture_far, sigma * noise_texture_quantile(window, c.texture_noise_quantile_far))
        if far == near:
            return near
        far_px = self.calib.baseline_m / (c.far_texture_mm_per_px * 1e-3)
        return np.where(disp < far_px, np.float32(far), np.float32(near))

    def start(
        self, left_gray: np.ndarray, right_gray: np.ndarray, pool: Executor | None = None, first_share: float | None = None
    ) -> PendingDepth:
        """Begin the depth of a pair: with a ``pool`` and ``depth.bands`` > 1, every band but the first is
        submitted to it now (work the caller submits to a one-thread pool afterwards queues behind them);
        ``finish`` matches the first band, ``first_share`` of the rows (``None``: an even split), on the
        calling thread and joins the others."""
        if left_gray.shape != right_gray.shape:
            raise ConfigError(f"stereo pair: left {left_gray.shape} and right {right_gray.shape} differ")
        k = self.downscale
        h, w = left_gray.shape
        if k > 1:
            size = (w // k, h // k)
            left_gray = cv2.resize(left_gray, size, interpolation=cv2.INTER_AREA)
            right_gray = cv2.resize(right_gray, size, interpolation=cv2.INTER_AREA)
        bands = self.config.bands if pool is not None else 1
        rows = band_rows(left_gray.shape[0], bands, self.config.band_overlap_px, self.band_tail_px, first_share)
        sigma: Future[float] = Future()
        others = [pool.submit(self._band, left_gray, right_gray, band, sigma) for band in rows[1:]] if pool else []
        try:  # after the bands are handed out: a worker that picks its band up meanwhile waits for it (the cap)
            sigma.set_result(noise_sigma(left_gray))
        except Exception as exc:
            sigma.set_exception(exc)  # the workers' bands fail with it rather than wait
            raise
        return PendingDepth((w, h), left_gray, right_gray, rows[0], rows[1:], others, sigma)

    def finish(self, pending: PendingDepth) -> DepthMap:
        """Match the first band here, then every other band no worker has begun yet, and join the
        workers' bands (``perception.work_sharing``: the thread that gets more CPU matches more rows)."""
        disp = self._band(pending.left, pending.right, pending.first, pending.noise_sigma)
        if pending.others:
            rest = join_taking_back(
                pending.others, lambda i: self._band(pending.left, pending.right, pending.rest[i], pending.noise_sigma)
            )
            disp = np.vstack([disp, *rest])
        if self.downscale > 1:
            disp = cv2.resize(disp, pending.size, interpolation=cv2.INTER_NEAREST) * np.float32(self.downscale)
        return DepthMap(disp, depth_from_disparity(disp, self.calib.fx, self.calib.baseline_m),
                        pending.noise_sigma.result())

    def compute(
        self, left_gray: np.ndarray, right_gray: np.ndarray, pool: Executor | None = None, first_share: float | None = None
    ) -> DepthMap:
        return self.finish(self.start(left_gray, right_gray, pool, first_share))

    def _band(self, left: np.ndarray, right: np.ndarray, band: Band, sigma: Future[float]) -> np.ndarray:
        """The trusted disparity of rows ``band.keep`` (SGBM over ``band.match``, then the range and
        texture masks; ``sigma`` is the image noise the texture must stand out from, which also sets SGBM's
        pre-filter cap, so a worker's band waits for it: ~2.5 ms, the estimate's time on the perception thread)."""
        (a, b), (k0, k1) = band.match, band.keep
        noise = sigma.result()
        disp = self.raw_disparity(left[a:b], right[a:b], prefilter_cap(self.config, noise))
        keep = disp >= self.min_disparity_px / self.downscale
        textured = texture_mask(left[a:b], self.texture_threshold(disp, noise), self.config.block_size_px)
        wide = self.config.texture_vote_window_px
        if wide > 1:
            # a weak window is still trusted where most windows around it are textured: faint real
            # texture (wood grain, weathered paint) leaves its weak windows scattered among strong ones,
            # and SGBM, aggregating along whole image paths, matches it; in a flat area (sky, paint, a
            # covered lens) the few windows that noise lifts over the threshold stay a small minority,
            # and beside an obstacle's edge the flat side is the majority
            # (more than half: a count over the window, the mean's border and all)
            count = cv2.boxFilter(textured.view(np.uint8), cv2.CV_16U, (wide, wide), normalize=False)
            textured |= count > (wide * wide) // 2
        c = self.config
        if c.enclosed_max_diff_px > 0:
            textured |= enclosed_by_agreement(disp, keep & textured, keep & ~textured, c.enclosed_max_diff_px)
        keep &= textured
        disp[~keep] = 0.0
        if c.occlusion_tol_px > 0:
            disp[out_of_order_in_right_view(disp, c.occlusion_tol_px)] = 0.0
        if c.neighbour_max_diff_px > 0:
            disp[disagrees_with_neighbours(disp, c.neighbour_max_diff_px)] = 0.0
        if c.speckle_window_px > 0:
            # the masks leave islands SGBM's own speckle filter never saw (it ran before them, on the
            # whole image): the few windows of a flat sky that noise lifts over the threshold; the same
            # criterion removes them now
            d16 = np.round(disp * 16.0).astype(np.int16)
            cv2.filterSpeckles(d16, 0, c.speckle_window_px, c.speckle_range_px * 16)
            disp[d16 == 0] = 0.0
        return disp[k0 - a : k1 - a]

    def from_device_depth(self, depth_m: np.ndarray) -> DepthMap:
        """Wrap on-device depth (float32 metres, 0 unknown), applying the same range limits."""
        z = np.asarray(depth_m, dtype=np.float32).copy()
        z[~np.isfinite(z)] = 0.0
        z[(z < self.config.min_range_m * 0.5) | (z > self.config.max_range_m)] = 0.0
        return DepthMap(disparity_from_depth(z, self.calib.fx, self.calib.baseline_m), z)


#: cv2.remap needs maps narrower than SHRT_MAX (32767) pixels each way: a face's pixels are laid
#: out in as few rows as fit under this width
_REMAP_ROW_PX = 32766


class PointSampler:
    """Sub-pixel samples of an image at N points ``(x, y)`` with one ``cv2.remap`` call.

    The points are laid out row by row in a 2-D map of at most ``_REMAP_ROW_PX`` columns (a single
    row would hit OpenCV's 32767-pixel limit on a near face); the padding (fewer points than rows)
    samples pixel (0, y0).  A map of one row (up to 32766 points: any fitted face) is sampled on
    the calling thread: OpenCV splits a remap by rows, and waking its pool for a 2000-point map
    doubles the CPU time without saving any wall time.
    """

    def __init__(self, y: np.ndarray) -> None:
        self.n = int(y.size)
        self.rows = max(1, -(-self.n // _REMAP_ROW_PX))
        self.cols = max(1, -(-self.n // self.rows))
        self.mapy = self._layout(np.asarray(y, dtype=np.float32))

    def _layout(self, values: np.ndarray) -> np.ndarray:
        if self.n == self.rows * self.cols:  # no padding: the values as they are
            return values.reshape(self.rows, self.cols)
        out = np.empty(self.rows * self.cols, dtype=np.float32)
        out[: self.n] = values
        out[self.n :] = values[0] if self.n else 0.0
        return out.reshape(self.rows, self.cols)

    def sample(
        self, image: np.ndarray, x: np.ndarray, interpolation: int = cv2.INTER_CUBIC, border: int = cv2.BORDER_CONSTANT
    ) -> np.ndarray:
        """float32 (N,) values of ``image`` at the points' ``x`` (and their fixed ``y``)."""
        mapx = self._layout(np.asarray(x, dtype=np.float32))
        return np.asarray(cv2.remap(image, mapx, self.mapy, interpolation, borderMode=border)).ravel()[: self.n]


#: the face refinement scans the disparity offset over +-this range before Gauss-Newton (SGBM's
#: start is within ~0.3 px; a texture period, e.g. a brick's, is longer than 2 x this)
_SCAN_RANGE_PX = 0.6
_SCAN_STEP_PX = 0.15
#: Gauss-Newton stops once a step moves the face's centre disparity by less than this (0.03 % at 10 m)
_CONVERGED_PX = 1e-3
#: the refinement corrects SGBM's sub-pixel error (within ~0.3 px, the scan covers +-0.6 px): a fit that
#: moves the face's centre farther than this from SGBM's start has locked onto something else (a weakly
#: textured face beside a flat sky: a 10 m box "refined" to 4.7 m) and is refused
_MAX_MOVE_PX = 1.0


class PlaneModel:
    """Any plane: d(u, v) = a (u - u0) + b (v - v0) + c (3 parameters)."""

    def __init__(self, u0: float, v0: float) -> None:
        self.u0, self.v0 = u0, v0

    def basis(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
        return np.stack([u - self.u0, v - self.v0, np.ones_like(u)], axis=-1)


class UprightModel:
    """An upright (vertical) face of any yaw: 2 parameters, the obstacle prior on a lawn.

    A vertical plane ``m . p = D`` with a horizontal normal ``m = cos(psi) fwd + sin(psi) right``
    seen through the ray ``r(u, v) = ((u - cx) / fx, (v - cy) / fy, 1)`` has the disparity
    ``d = fB (m . r) / D``, i.e. ``d = alpha (fwd . r) + beta (right . r)``: linear in two
    parameters.  Unlike a free plane it cannot tilt to absorb the ground at the obstacle's foot or
    the background smeared into its top, which on a small far face is worth a tenth of a pixel.
    """

    def __init__(self, calib: Calibration, forward: np.ndarray, right: np.ndarray, yaw: bool = True) -> None:
        self.calib = calib
        self.forward = np.asarray(forward, dtype=np.float64)
        self.right = np.asarray(right, dtype=np.float64)
        #: False: the face looks straight back at the mower (1 parameter, beta = 0)
        self.yaw = yaw

    def basis(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        c = self.calib
        rx = (np.asarray(u, dtype=np.float64) - c.cx) / c.fx
        ry = (np.asarray(v, dtype=np.float64) - c.cy) / c.fy
        f, r = self.forward, self.right
        cols = [f[0] * rx + f[1] * ry + f[2]]
        if self.yaw:
            cols.append(r[0] * rx + r[1] * ry + r[2])
        return np.stack(cols, axis=-1)


DisparityModel = PlaneModel | UprightModel


@dataclass
class FaceFit:
    """A disparity model ``d(u, v) = basis(u, v) @ coef`` fitted to one face."""

    model: DisparityModel
    coef: np.ndarray
    #: centre of the fitted pixels
    u0: float
    v0: float
    #: photometric RMS residual (grey levels) and the number of pixels that agreed
    rms: float
    inliers: int
    #: the standard error of the centre's disparity (px) from how the face's row bands read it
    #: (``perception.row_bands``: each band's own Gauss-Newton step from the fit); inf with too few rows
    sd_px: float = math.inf

    def disparity(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return _matvec(self.model.basis(u, v), self.coef)

    @property
    def c(self) -> float:
        """Disparity at the centre of the fitted pixels."""
        return float(self.disparity(np.array([self.u0]), np.array([self.v0]))[0])


def _mean(values: np.ndarray) -> float:
    """``np.mean`` of a float64 array: the same sum and division, without the wrapper (a face's fit
    takes about forty of them)."""
    return float(np.add.reduce(values, axis=None) / values.size)


def _matvec(basis: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """``basis @ coef``.  For an (N, k) basis ``np.dot`` gives the same values several times faster
    for a single column (1 vs 10 us at N = 2000: matmul does not hand k = 1 to BLAS); a grid's
    (H, W, k) basis stays with matmul (one product per row: np.dot there is slower, and its
    summation differs in the last bit)."""
    return np.asarray(np.dot(basis, coef) if basis.ndim == 2 else basis @ coef)


def _rows(basis: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``basis[keep]`` for an (N, k) basis and an (N,) mask: ``np.compress`` selects the same rows
    in under half the time (7 vs 18 us at N = 2000)."""
    return np.compress(keep, basis, axis=0)


def _solve_normal(basis: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Least squares ``basis @ coef ~ d`` by the normal equations: 1-3 parameters over thousands of
    rows, where the SVD of ``np.linalg.lstsq`` costs ten times more for the same answer."""
    try:
        return np.asarray(np.linalg.solve(np.dot(basis.T, basis), np.dot(basis.T, d)))  # np.dot: see _matvec
    except np.linalg.LinAlgError:  # degenerate pixels (one row or column): the minimum-norm solution
        return np.asarray(np.linalg.lstsq(basis, d, rcond=None)[0])


def robust_lstsq(basis: np.ndarray, d: np.ndarray, rounds: int = 3) -> tuple[np.ndarray, np.ndarray] | None:
    """Trimmed least squares ``basis @ coef ~ d``; returns (coefficients, inlier mask)."""
    n, k = basis.shape
    if n < max(10, 3 * k):
        return None
    keep = np.ones(n, dtype=bool)
    coef = np.zeros(k)
    for _ in range(rounds):
        if keep.sum() < max(10, 3 * k):
            return None
        coef = _solve_normal(_rows(basis, keep), d[keep])
        res = np.abs(_matvec(basis, coef) - d)
        mad = median(res[keep]) * 1.4826 + 0.05
        keep = res < 3.0 * mad
    return coef, keep


def fit_disparity_plane(
    u: np.ndarray, v: np.ndarray, d: np.ndarray, rounds: int = 3
) -> tuple[np.ndarray, np.ndarray] | None:
    """Robust least-squares plane through SGBM disparities (centred on the pixels' mean)."""
    model = PlaneModel(float(np.mean(u)), float(np.mean(v)))
    return robust_lstsq(model.basis(u, v), np.asarray(d, dtype=np.float64), rounds)


def refine_face_disparity(
    left_gray: np.ndarray,
    right_gray: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    d_init: np.ndarray,
    config: DepthConfig,
    model: DisparityModel | None = None,
    scan: bool = True,
) -> FaceFit | None:
    """Sub-pixel disparity of a face from its pixels ``(u, v)`` and their SGBM disparities.

    Minimizes sum w * (L(u, v) - R(u - d(u, v), v) - beta)^2 over the model's parameters and a
    brightness offset ``beta`` with Gauss-Newton and Tukey weights (occluded or mismatched pixels
    get weight 0), starting from a trimmed least-squares fit to ``d_init`` (and, with ``scan``, the
    best of a coarse search of its offset).  ``model`` defaults to a free plane.  Without ``scan``,
    ``d_init`` is taken to come from an earlier fit (no outliers to trim: one least-squares solve).
    Returns ``None`` when there are too few pixels or the fit diverges.
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if model is None:
        model = PlaneModel(float(u.mean()), float(v.mean()))
    basis = model.basis(u, v)
    init = robust_lstsq(basis, np.asarray(d_init, dtype=np.float64), rounds=3 if scan else 1)
    if init is None:
        return None
    coef, keep = init
    start = coef.copy()
    u, v, basis = u[keep], v[keep], _rows(basis, keep)
    u0, v0 = float(u.mean()), float(v.mean())
    centre = model.basis(np.array([u0]), np.array([v0]))[0]
    k = basis.shape[1]
    params = np.append(coef, 0.0)
    x0, x1 = int(u.min()), int(u.max())
    y0, y1 = int(v.min()), int(v.max())
    h, w = left_gray.shape
    dmax = float(np.max(_matvec(basis, coef))) + 4.0
    rx0 = max(0, int(x0 - dmax - 4))
    rx1 = min(w, x1 + 4)
    ry0, ry1 = max(0, y0 - 2), min(h, y1 + 3)
    lx0 = max(0, x0 - 4)
    sigma = config.refine_blur_px
    lpatch: np.ndarray = left_gray[ry0:ry1, lx0 : min(w, x1 + 5)].astype(np.float32)
    rpatch: np.ndarray = right_gray[ry0:ry1, rx0:rx1].astype(np.float32)
    if sigma > 0:
        lpatch = np.asarray(cv2.GaussianBlur(lpatch, (0, 0), sigma))
        rpatch = np.asarray(cv2.GaussianBlur(rpatch, (0, 0), sigma))
    lval = lpatch[(v - ry0).astype(np.intp), (u - lx0).astype(np.intp)]
    rgrad = cv2.Sobel(rpatch, cv2.CV_32F, 1, 0, ksize=1) * np.float32(0.5)
    sampler = PointSampler(v - ry0)

    def residual(par: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The photometric residuals under ``par`` and the right-patch columns they were sampled at."""
        mapx = u - _matvec(basis, par[:k]) - rx0
        return lval - sampler.sample(rpatch, mapx).astype(np.float64) - par[k], mapx

    def robust_cost(r: np.ndarray) -> float:
        # the brightness offset does not matter here; _mean: np.mean without its wrapper's overhead
        return _mean(np.abs(r - _mean(r)))

    # coarse search of the disparity offset first: on a sharp or repetitive texture (brick) a start
    # 0.3 px off (SGBM's locking) can be outside Gauss-Newton's basin
    to_offset = np.append(centre / float(centre @ centre), 0.0)  # moves the centre's disparity by 1 px
    shifts = np.arange(-_SCAN_RANGE_PX, _SCAN_RANGE_PX + 1e-9, _SCAN_STEP_PX) if scan else np.zeros(1)
    scanned = [residual(params + sh * to_offset) for sh in shifts]
    costs = [robust_cost(res) for res, _ in scanned]
    best = int(np.argmin(costs))
    params += float(shifts[best]) * to_offset
    cost = costs[best]
    # the residuals at the current parameters: each Gauss-Newton step starts where the scan or the
    # last accepted trial evaluated them
    r, mapx = scanned[best]
    rms = float("inf")
    weights = np.ones(u.size)
    minus_ones = -np.ones((u.size, 1))  # d r / d beta
    damping = np.eye(k + 1) * 1e-6
    for _ in range(max(1, config.refine_iterations)):
        inside = (mapx >= 0) & (mapx <= rpatch.shape[1] - 1)
        gv = sampler.sample(rgrad, mapx).astype(np.float64)
        scale = 1.4826 * median(np.abs(r[inside])) + 1e-3 if inside.any() else 1.0
        t = r / (4.685 * scale)
        weights = np.where(inside & (np.abs(t) < 1.0), (1.0 - t * t) ** 2, 0.0)
        rms = float(np.sqrt(np.sum(weights * r * r) / max(1.0, float(weights.sum()))))
        # d r / d disp = +R_x(u - disp); d r / d beta = -1
        jac = np.concatenate([gv[:, None] * basis, minus_ones], axis=1)
        jw = jac * weights[:, None]
        normal = np.dot(jac.T, jw) + damping
        try:
            step = np.linalg.solve(normal, -np.dot(jw.T, r))
        except np.linalg.LinAlgError:
            return None
        # accept only steps that lower the robust cost (halving up to 4 times): sharp textures
        # make the linearization poor far from the minimum; a step that moves the centre's
        # disparity by less than _CONVERGED_PX is not worth evaluating (converged)
        moved = float(centre @ step[:k])
        for _halving in range(5):
            if abs(moved) < _CONVERGED_PX:
                break
            trial = params + step
            trial_r, trial_mapx = residual(trial)
            trial_cost = robust_cost(trial_r)
            if trial_cost <= cost:
                params, cost, r, mapx = trial, trial_cost, trial_r, trial_mapx
                break
            step = step * 0.5
            moved *= 0.5
        else:
            break
        if abs(moved) < _CONVERGED_PX:
            break
    n_in = int((weights > 0).sum())
    if n_in < max(10, u.size // 4):
        return None
    coef = params[:k].copy()
    if abs(float(centre @ (coef - start))) > _MAX_MOVE_PX:
        log.debug("face refinement moved %.2f px from SGBM's start: refused", float(centre @ (coef - start)))
        return None
    prior = config.refine_prior_sd_px
    shrink = 1.0
    if prior > 0:
        inflation = _correlation_inflation(r, u, v, weights)
        shrink = _shrinkage(normal, centre, rms * math.sqrt(inflation), prior)
        coef = start + shrink * (coef - start)
    steps = _band_steps(r, sampler.sample(rgrad, mapx).astype(np.float64) * _matvec(basis, to_offset[:k]), v, weights)
    return FaceFit(model, coef, u0, v0, rms, n_in, batch_sd(steps) * shrink)


def _band_steps(r: np.ndarray, jd: np.ndarray, v: np.ndarray, weights: np.ndarray) -> list[float]:
    """Each row band's own reading of the centre's disparity, as its move from the fit's: one weighted
    Gauss-Newton step on the band's pixels alone, of the disparity (``jd``: the residuals' derivative by
    it, per pixel) and a brightness offset of the band's own."""
    steps = []
    for band in row_bands(v, weights > 0):
        w, j, res = weights[band], jd[band], r[band]
        sw, sj = float(w.sum()), float(w @ j)
        den = float(w @ (j * j)) - sj * sj / sw
        if den > 0:
            steps.append(-(float(w @ (j * res)) - sj * float(w @ res) / sw) / den)
    return steps


#: the largest variance inflation the residuals' correlation may claim (a 5 x 5 px correlation area)
_MAX_INFLATION = 25.0


def _correlation_inflation(r: np.ndarray, u: np.ndarray, v: np.ndarray, weights: np.ndarray) -> float:
    """How much neighbouring residuals' correlation inflates the fit's variance over Gauss-Newton's
    (which takes them for independent): the AR(1) factor ``(1 + rho) / (1 - rho)`` per image axis,
    with ``rho`` the lag-one correlation of the weighted residuals of horizontally adjacent pixels
    (blur, interpolation and the texture's own grain correlate them: a blurred renderer's or a real
    lens's face is fitted to fewer independent pixels than it has)."""
    adjacent = (np.diff(u) == 1.0) & (np.diff(v) == 0.0) & (weights[:-1] > 0) & (weights[1:] > 0)
    if adjacent.sum() < 10:
        return 1.0
    a, b = r[:-1][adjacent], r[1:][adjacent]
    a, b = a - a.mean(), b - b.mean()
    denom = math.sqrt(float(a @ a) * float(b @ b))
    rho = float(a @ b) / denom if denom > 0 else 0.0
    rho = min(max(rho, 0.0), 0.9)
    return min(_MAX_INFLATION, ((1.0 + rho) / (1.0 - rho)) ** 2)


def _shrinkage(normal: np.ndarray, centre: np.ndarray, rms: float, prior_sd_px: float) -> float:
    """How much of the refinement's move away from its start to keep (0-1): the inverse-variance
    weight of the photometric estimate of the centre's disparity (Gauss-Newton's covariance
    ``rms^2 (J^T W J)^-1``) against the start's own error ``prior_sd_px``.  A near face's fit is
    certain to a few thousandths of a pixel (weight ~1); a small far face in sensor noise only to
    ~0.1 px, where a lone noisy minimum must not move it far from SGBM's estimate."""
    k = centre.size
    try:
        cov = np.linalg.inv(normal)[:k, :k] * rms * rms
    except np.linalg.LinAlgError:
        return 0.0
    var = max(0.0, float(centre @ cov @ centre))
    return prior_sd_px * prior_sd_px / (prior_sd_px * prior_sd_px + var)
