"""Stage 1: dense depth of the left rectified view.

``StereoDepth.compute(left, right)`` runs OpenCV's semi-global matcher with a disparity
range derived from the calibration (``fx * baseline / min_range_m`` rounded up to a multiple
of 16, never a constant) and masks everything it cannot trust: low texture (sky, flat paint),
ambiguous matches (uniqueness), left-right inconsistency, speckles and ranges beyond
``max_range_m``.  An honest 0 beats an invented depth.

``refine_face_disparity`` is the sub-pixel step for obstacles: SGBM's parabola interpolation
locks disparities towards whole pixels (the classic *pixel-locking* bias, up to ~0.1 px,
i.e. 3 % of the disparity at 10 m), and since every pixel of a flat face shares the same
fractional disparity, a median over the face does not remove it.  Directly aligning the
face's pixels between the two images with a plane disparity model (Gauss-Newton on the
photometric error, thousands of pixels for 3 parameters) does.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np

from camera.frames import Calibration
from mowerd.config import DepthConfig
from mowerd.errors import ConfigError
from perception.geometry import depth_from_disparity, disparity_from_depth

log = logging.getLogger(__name__)

_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh": cv2.STEREO_SGBM_MODE_HH,
}


@dataclass
class DepthMap:
    """Disparity and z-depth of the left view; both 0 where unknown."""

    disparity_px: np.ndarray  # float32 (H, W)
    depth_m: np.ndarray  # float32 (H, W)

    @property
    def valid(self) -> np.ndarray:
        return self.depth_m > 0


def num_disparities(calib: Calibration, min_range_m: float) -> int:
    """SGBM's search range: the disparity at ``min_range_m`` rounded up to a multiple of 16."""
    if min_range_m <= 0:
        raise ConfigError(f"depth.min_range_m: must be positive, got {min_range_m}")
    d = calib.max_disparity_px(min_range_m)
    return max(16, int(math.ceil(d / 16.0)) * 16)


def texture_mask(gray: np.ndarray, min_texture: float, window_px: int) -> np.ndarray:
    """True where the mean absolute horizontal gradient over the window reaches ``min_texture``."""
    gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3, scale=0.25)  # Sobel 3x3 sums 4x the central difference
    mean = cv2.blur(np.abs(gx), (window_px, window_px))
    return np.asarray(mean >= min_texture)


class StereoDepth:
    """Host stereo depth with OpenCV StereoSGBM and a confidence filter."""

    def __init__(self, config: DepthConfig, calib: Calibration) -> None:
        if config.sgbm_mode not in _MODES:
            raise ConfigError(f"depth.sgbm_mode: '{config.sgbm_mode}' is not one of {', '.join(_MODES)}")
        if config.block_size_px < 3 or config.block_size_px % 2 == 0:
            raise ConfigError(f"depth.block_size_px: must be odd and >= 3, got {config.block_size_px}")
        self.config = config
        self.calib = calib
        self.num_disparities = num_disparities(calib, config.min_range_m)
        self.min_disparity_px = calib.fx * calib.baseline_m / config.max_range_m
        self._matchers: dict[int, cv2.StereoSGBM] = {}
        log.debug("SGBM: %d disparities for fx=%.1f B=%.3f", self.num_disparities, calib.fx, calib.baseline_m)

    def matcher(self, channels: int = 1) -> cv2.StereoSGBM:
        m = self._matchers.get(channels)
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
                preFilterCap=63,
                uniquenessRatio=c.uniqueness_ratio_pct,
                speckleWindowSize=c.speckle_window_px,
                speckleRange=c.speckle_range_px,
                mode=_MODES[c.sgbm_mode],
            )
            self._matchers[channels] = m
        return m

    def raw_disparity(self, left_gray: np.ndarray, right_gray: np.ndarray) -> np.ndarray:
        """SGBM alone: float32 disparity in pixels, negative where SGBM found no match."""
        d16 = self.matcher().compute(left_gray, right_gray)
        return d16.astype(np.float32) * np.float32(1.0 / 16.0)

    def compute(self, left_gray: np.ndarray, right_gray: np.ndarray) -> DepthMap:
        if left_gray.shape != right_gray.shape:
            raise ConfigError(f"stereo pair: left {left_gray.shape} and right {right_gray.shape} differ")
        disp = self.raw_disparity(left_gray, right_gray)
        keep = disp >= self.min_disparity_px
        keep &= texture_mask(left_gray, self.config.min_texture, self.config.block_size_px)
        disp[~keep] = 0.0
        return DepthMap(disp, depth_from_disparity(disp, self.calib.fx, self.calib.baseline_m))

    def from_device_depth(self, depth_m: np.ndarray) -> DepthMap:
        """Wrap on-device depth (float32 metres, 0 unknown), applying the same range limits."""
        z = np.asarray(depth_m, dtype=np.float32).copy()
        z[~np.isfinite(z)] = 0.0
        z[(z < self.config.min_range_m * 0.5) | (z > self.config.max_range_m)] = 0.0
        return DepthMap(disparity_from_depth(z, self.calib.fx, self.calib.baseline_m), z)


@dataclass
class FaceFit:
    """A plane disparity model d(u, v) = a (u - u0) + b (v - v0) + c fitted to one face."""

    a: float
    b: float
    c: float
    u0: float
    v0: float
    #: photometric RMS residual (grey levels) and the number of pixels that agreed
    rms: float
    inliers: int

    def disparity(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.a * (u - self.u0) + self.b * (v - self.v0) + self.c


def fit_disparity_plane(
    u: np.ndarray, v: np.ndarray, d: np.ndarray, rounds: int = 3
) -> tuple[np.ndarray, np.ndarray] | None:
    """Robust least-squares plane through SGBM disparities; returns (coefficients, inlier mask)."""
    if u.size < 10:
        return None
    u0, v0 = float(u.mean()), float(v.mean())
    a = np.stack([u - u0, v - v0, np.ones_like(u)], axis=1).astype(np.float64)
    keep = np.ones(u.size, dtype=bool)
    coef = np.zeros(3)
    for _ in range(rounds):
        if keep.sum() < 10:
            return None
        coef, *_ = np.linalg.lstsq(a[keep], d[keep], rcond=None)
        res = np.abs(a @ coef - d)
        mad = float(np.median(res[keep])) * 1.4826 + 0.05
        keep = res < 3.0 * mad
    return coef, keep


def refine_face_disparity(
    left_gray: np.ndarray,
    right_gray: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    d_init: np.ndarray,
    config: DepthConfig,
) -> FaceFit | None:
    """Sub-pixel disparity plane of a face from its pixels ``(u, v)`` and their SGBM disparities.

    Minimizes sum w * (L(u, v) - R(u - d(u, v), v) - beta)^2 over the plane parameters and a
    brightness offset ``beta`` with Gauss-Newton and Tukey weights (occluded or mismatched pixels
    get weight 0).  Returns ``None`` when there are too few pixels or the fit diverges.
    """
    fit = fit_disparity_plane(u.astype(np.float64), v.astype(np.float64), d_init.astype(np.float64))
    if fit is None:
        return None
    coef, keep = fit
    u_all_c, v_all_c = float(u.mean()), float(v.mean())
    u = u[keep].astype(np.float64)
    v = v[keep].astype(np.float64)
    u0, v0 = float(u.mean()), float(v.mean())
    a_, b_, c_ = (float(x) for x in coef)
    c_ += a_ * (u0 - u_all_c) + b_ * (v0 - v_all_c)  # re-centre the plane on the inliers
    params = np.array([a_, b_, c_, 0.0])
    x0, x1 = int(u.min()), int(u.max())
    y0, y1 = int(v.min()), int(v.max())
    h, w = left_gray.shape
    dmax = float(np.max(params[0] * (u - u0) + params[1] * (v - v0) + params[2])) + 4.0
    rx0 = max(0, int(x0 - dmax - 4))
    rx1 = min(w, x1 + 4)
    ry0, ry1 = max(0, y0 - 2), min(h, y1 + 3)
    sigma = config.refine_blur_px
    ksize = (0, 0)
    lpatch: np.ndarray = left_gray[ry0:ry1, max(0, x0 - 4) : min(w, x1 + 5)].astype(np.float32)
    rpatch: np.ndarray = right_gray[ry0:ry1, rx0:rx1].astype(np.float32)
    if sigma > 0:
        lpatch = np.asarray(cv2.GaussianBlur(lpatch, ksize, sigma))
        rpatch = np.asarray(cv2.GaussianBlur(rpatch, ksize, sigma))
    lx0 = max(0, x0 - 4)
    lval = lpatch[(v - ry0).astype(np.intp), (u - lx0).astype(np.intp)]
    rgrad = cv2.Sobel(rpatch, cv2.CV_32F, 1, 0, ksize=1) * np.float32(0.5)
    du = u - u0
    dv = v - v0
    mapy = (v - ry0).astype(np.float32).reshape(1, -1)
    rms = float("inf")
    weights = np.ones(u.size)
    for _ in range(max(1, config.refine_iterations)):
        disp = params[0] * du + params[1] * dv + params[2]
        mapx = (u - disp - rx0).astype(np.float32).reshape(1, -1)
        inside = (mapx[0] >= 0) & (mapx[0] <= rpatch.shape[1] - 1)
        rv = cv2.remap(rpatch, mapx, mapy, cv2.INTER_CUBIC).ravel().astype(np.float64)
        gv = cv2.remap(rgrad, mapx, mapy, cv2.INTER_CUBIC).ravel().astype(np.float64)
        r = lval - rv - params[3]
        scale = 1.4826 * float(np.median(np.abs(r[inside]))) + 1e-3 if inside.any() else 1.0
        t = r / (4.685 * scale)
        weights = np.where(inside & (np.abs(t) < 1.0), (1.0 - t * t) ** 2, 0.0)
        # d r / d disp = +R_x(u - disp); d r / d beta = -1
        jac = np.stack([gv * du, gv * dv, gv, -np.ones_like(gv)], axis=1)
        jw = jac * weights[:, None]
        hess = jac.T @ jw
        grad = jw.T @ r
        try:
            step = np.linalg.solve(hess + np.eye(4) * 1e-6, -grad)
        except np.linalg.LinAlgError:
            return None
        if abs(step[2]) > 2.0:  # a jump of more than 2 px means the model lost the face
            return None
        params += step
        rms = float(np.sqrt(np.sum(weights * r * r) / max(1.0, float(weights.sum()))))
        if abs(step[2]) < 1e-3:
            break
    n_in = int((weights > 0).sum())
    if n_in < max(10, u.size // 4):
        return None
    return FaceFit(float(params[0]), float(params[1]), float(params[2]), u0, v0, rms, n_in)
