"""Stage 2: the ground plane, refined per frame with the mount as the prior.

The paper removes the ground by the height above it, ``h = h_c - y`` for a level camera.  Here
the height is taken against a plane in the camera frame (``perception.geometry.GroundPlane``),
which covers the mount's pitch and roll; and since a real mount is never exact and a lawn is
not flat, the plane is re-fitted in every frame: RANSAC on the points near the prior plane,
then least squares on the inliers, accepted only while it stays within ``max_tilt_deg`` and
``max_offset_m`` of the prior (so a large obstacle can never *become* the ground), and only where it
explains the candidates better than the prior does (the least median of their disparities' distances
from it, ``disparity_scatter``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from camera.frames import Calibration
from mowerd.config import GroundConfig
from perception.geometry import GroundPlane, back_project
from perception.order_stats import median

log = logging.getLogger(__name__)

#: sampling stride (pixels) of the candidate grid; the ground is smooth, every 4th pixel is plenty
_STRIDE_PX = 4
#: the RANSAC inlier tolerance grows with range by this many metres per metre (depth noise)
_TOL_PER_M = 0.003


@dataclass
class GroundFit:
    plane: GroundPlane
    #: True when the per-frame fit was accepted (its plane may be the prior itself, where that explains the
    #: candidates best: ``GroundEstimator._fit``)
    refined: bool
    #: fraction of the ground candidates within tolerance of the plane
    inlier_fraction: float
    candidates: int
    #: the ground's disparity scatter about the plane (robust sd of its inliers, pixels; 0 = unmeasured):
    #: the frame's own measure of how well stereo resolves height (matching noise and the lawn's roughness)
    disparity_sd_px: float = 0.0
    #: the ground's height scatter by range: the far edges of 1 m range bins and the robust sd of the ground
    #: candidates' heights in each (NaN where too few): stereo fails gradually with range as texture fades
    height_sd_by_range: tuple[np.ndarray, np.ndarray] | None = None


def rays_and_disparities(points: np.ndarray, fb: float) -> tuple[np.ndarray, np.ndarray]:
    """The rays ``(x / z, y / z, 1)`` (N, 3) through camera-frame ``points`` and their disparities ``fB / z``."""
    z = points[:, 2]
    return points / z[:, None], fb / z


def disparity_scatter(points: np.ndarray, plane: GroundPlane, fb: float) -> float:
    """Robust sd (1.4826 MAD, pixels) of the disparities of camera-frame ``points`` about ``plane``'s
    (``d = -(fB / h) n . r``, see ``plane_in_disparity``)."""
    return scatter_about(*rays_and_disparities(points, fb), plane, fb)


def scatter_about(rays: np.ndarray, d: np.ndarray, plane: GroundPlane, fb: float) -> float:
    """``disparity_scatter`` from the points' ``rays_and_disparities`` (taken once for several planes)."""
    if len(d) < 3:
        return 0.0
    predicted = -(fb / plane.offset_m) * (rays @ plane.normal)
    return float(1.4826 * median(np.abs(d - predicted)))


#: range bins (m) of the height scatter, and the ground points below the plane a bin needs
_BIN_M = 1.0
_BIN_MIN_BELOW = 15
#: ground candidates this far below the plane take no part in its scatter (gross mismatches)
_SCATTER_BAND_M = 0.3


def height_scatter(points: np.ndarray, plane: GroundPlane, up_to_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Robust sd (m) of the ground's heights about ``plane`` per 1 m range bin up to ``up_to_m``, from the
    ground candidates ``points`` *below* the plane: obstacles stand above the ground, never below it, so
    the half below is the ground's scatter alone (a half-normal: sd = 1.4826 x its median depth below the
    plane); (far edges, sd), NaN where a bin has too few points."""
    fwd, right, h = plane.ground_coordinates(points)
    dist = np.hypot(fwd, right)
    below = (h < 0) & (h > -_SCATTER_BAND_M)
    edges = np.arange(_BIN_M, up_to_m + _BIN_M / 2, _BIN_M)
    sd = np.full(edges.shape, np.nan)
    for i, far in enumerate(edges):
        m = below & (dist >= far - _BIN_M) & (dist < far)
        if m.sum() >= _BIN_MIN_BELOW:
            sd[i] = 1.4826 * median(-h[m])
    return edges, sd


def plane_in_disparity(points: np.ndarray, fb: float) -> GroundPlane | None:
    """The ground plane by least squares in disparity space, through camera-frame ``points`` (N, 3).

    A plane ``n . p + h = 0`` is seen with the disparity ``d = -(fB / h) n . r`` through the ray
    ``r = (x / z, y / z, 1)``: linear in the ray.  Stereo's error is (nearly) the same in disparity at
    every range, so ordinary least squares of ``d`` on the ray weighs every point by its real
    precision; a fit of the 3-D points instead lets the far ground, whose depth error grows as Z^2,
    pull the plane (the v-disparity argument of Labayrade et al., 2002, in closed form).
    """
    if len(points) < 3 or np.any(points[:, 2] <= 0):
        return None
    basis, d = rays_and_disparities(points, fb)
    try:
        coef = np.linalg.lstsq(basis, d, rcond=None)[0]
    except np.linalg.LinAlgError:
        return None
    norm = float(np.linalg.norm(coef))
    if not norm > 0:
        return None
    return GroundPlane(-coef / norm, fb / norm)


class GroundEstimator:
    def __init__(self, config: GroundConfig, calib: Calibration) -> None:
        self.config = config
        self.calib = calib
        self.prior = GroundPlane.from_mount(calib.mount)
        self._rng = np.random.default_rng(config.seed)

    def _in_bounds(self, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """Which planes (normals (K, 3), offsets (K,)) stay within the bounds around the prior."""
        tilt = np.degrees(np.arccos(np.clip(normals @ self.prior.normal, -1.0, 1.0)))
        return np.asarray(
            (tilt <= self.config.max_tilt_deg) & (np.abs(offsets - self.prior.offset_m) <= self.config.max_offset_m)
        )

    def _within_bounds(self, plane: GroundPlane) -> bool:
        return bool(self._in_bounds(plane.normal[None, :], np.array([plane.offset_m]))[0])

    def candidates(self, points: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """(N, 3) float64 points that may be ground: valid, ahead, within range and near the prior."""
        s = _STRIDE_PX
        return self._near_prior(points[::s, ::s][valid[::s, ::s]])

    def _near_prior(self, sampled: np.ndarray) -> np.ndarray:
        """``candidates`` of the valid points (N, 3) of the pixels the fit samples (``_STRIDE_PX``)."""
        p = sampled.astype(np.float64)
        if p.size == 0:
            return p.reshape(0, 3)
        fwd, right, h = self.prior.ground_coordinates(p)
        dist = np.hypot(fwd, right)
        # how far the true ground may be from the prior at this range, given the bounds
        slack = self.config.max_offset_m + dist * math.tan(math.radians(self.config.max_tilt_deg))
        keep = (fwd > 0) & (dist < self.config.fit_range_m) & (np.abs(h) < slack)
        return p[keep]

    def _ransac(self, cand: np.ndarray, tol: np.ndarray) -> GroundPlane:
        """The plane through 3 random candidates (within the bounds) with the most inliers, or the prior.

        All ``ransac_iterations`` hypotheses at once: (I, 3) normals, one (N, I) product for the
        inlier counts; a triple that repeats a point or is collinear is no hypothesis.
        """
        prior = self.prior
        n = len(cand)
        idx = self._rng.integers(0, n, (self.config.ransac_iterations, 3))
        tri = cand[idx]  # (I, 3 points, xyz)
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(normal, axis=1)
        ok = (norm > 1e-9) & (idx[:, 0] != idx[:, 1]) & (idx[:, 1] != idx[:, 2]) & (idx[:, 0] != idx[:, 2])
        normal = normal / np.where(ok, norm, 1.0)[:, None]
        d = -np.einsum("ij,ij->i", normal, tri[:, 0])
        flip = np.where(d < 0, -1.0, 1.0)  # the camera is above the ground: offset positive
        normal, d = normal * flip[:, None], d * flip
        ok &= self._in_bounds(normal, d)
        dist = cand @ normal.T
        dist += d
        counts = (np.abs(dist, out=dist) < tol[:, None]).sum(axis=0)
        counts[~ok] = -1
        prior_count = int((np.abs(prior.height(cand)) < tol).sum())
        k = int(np.argmax(counts)) if len(counts) else 0
        if len(counts) == 0 or counts[k] <= prior_count:
            return prior
        return GroundPlane(normal[k], float(d[k]))

    def estimate(self, points: np.ndarray, valid: np.ndarray) -> GroundFit:
        """The ground plane of this frame from camera-frame points (H, W, 3) and their validity."""
        if not self.config.refine:
            return GroundFit(self.prior, False, 0.0, 0)
        return self._fit(self.candidates(points, valid))

    def estimate_depth(self, depth_m: np.ndarray) -> GroundFit:
        """``estimate`` from the z-depth map (H, W) itself (valid where positive): only the pixels the
        fit samples are back-projected (a sixteenth of the frame's points)."""
        if not self.config.refine:
            return GroundFit(self.prior, False, 0.0, 0)
        s = _STRIDE_PX
        return self._fit(self._near_prior(back_project(depth_m, self.calib, s)[depth_m[::s, ::s] > 0]))

    def _fit(self, cand: np.ndarray) -> GroundFit:
        """``estimate`` from the ground candidates (``candidates``)."""
        prior = self.prior
        n = len(cand)
        if n < 30:
            return GroundFit(prior, False, 0.0, n)
        if n > self.config.ransac_samples:
            cand = cand[self._rng.choice(n, self.config.ransac_samples, replace=False)]
        tol = self.config.inlier_tol_m + _TOL_PER_M * cand[:, 2]
        best = self._ransac(cand, tol)
        inliers = cand[np.abs(best.height(cand)) < tol]
        if len(inliers) < 30:
            return GroundFit(prior, False, 0.0, len(cand))
        fb = self.calib.fx * self.calib.baseline_m
        refined = plane_in_disparity(inliers, fb) or best
        if not self._within_bounds(refined):
            refined = best
        # the count of inliers within a tolerance that grows with range lets a tilted plane win by taking
        # in an obstacle's lower points while the near lawn, whose scatter is a tenth of the tolerance,
        # lies centimetres off it; of the three planes the one with the least median distance from all
        # the candidates' disparities stands (Rousseeuw's least median: no tolerance, and it holds while
        # most candidates are ground)
        rays, d = rays_and_disparities(cand, fb)
        refined = min((refined, best, prior), key=lambda plane: scatter_about(rays, d, plane, fb))
        near = np.abs(refined.height(cand)) < tol
        frac = float(near.mean())
        reach = self.config.fit_range_m
        if frac < self.config.min_inlier_fraction:
            log.debug("ground fit rejected: %.0f %% inliers", 100 * frac)
            on_prior = cand[np.abs(prior.height(cand)) < tol]
            return GroundFit(prior, False, frac, len(cand), disparity_scatter(on_prior, prior, fb),
                             height_scatter(cand, prior, reach))
        return GroundFit(refined, True, frac, len(cand), scatter_about(rays[near], d[near], refined, fb),
                         height_scatter(cand, refined, reach))

    def height_error_m(self, fit: GroundFit, distance_m: float) -> float:
        """The sd of a height measured at ``distance_m`` in this frame: the ground's own scatter in the
        1 m bin of that range where enough ground was seen, else the disparity model ``Z h sd / fB`` (a
        point on the ground at range Z seen from height h moves by that in height when its disparity is
        off by ``sd``) with the disparity scatter implied by the farthest bin measured (stereo only gets
        worse with range) or, without one, the frame's overall disparity scatter.  0 when unmeasured."""
        h, fb = fit.plane.offset_m, self.calib.fx * self.calib.baseline_m
        sd_px = fit.disparity_sd_px
        if fit.height_sd_by_range is not None:
            edges, sd = fit.height_sd_by_range
            seen = np.flatnonzero(np.isfinite(sd))
            i = int(np.searchsorted(edges, distance_m, side="right"))
            if i < len(sd) and np.isfinite(sd[i]):
                return float(sd[i])
            if seen.size:
                j = int(seen[-1])
                sd_px = max(sd_px, float(sd[j]) * fb / ((edges[j] - _BIN_M / 2) * h))
        return distance_m * h * sd_px / fb if h > 0 else 0.0

    def resolvable_range_m(self, fit: GroundFit) -> float:
        """How far the frame's stereo still tells ``min_height_m`` from the ground at ``resolve_sigmas``
        sd of its height error (``height_error_m``); ``inf`` when unmeasured.  Beyond it a blob in the
        height band could be the ground itself."""
        if not fit.disparity_sd_px > 0 and fit.height_sd_by_range is None:
            return math.inf
        k, band = self.config.resolve_sigmas, self.config.min_height_m
        for z in np.arange(0.5, 60.0, 0.25):
            if k * self.height_error_m(fit, float(z)) >= band:
                return float(z)
        return math.inf

    def resolves(self, distance_m: float, height_m: float, fit: GroundFit) -> bool:
        """Does an obstacle this tall at this range rise above the height band by ``resolve_sigmas`` sd
        of the height error there (``height_error_m``)?"""
        return height_m - self.config.min_height_m >= self.config.resolve_sigmas * self.height_error_m(fit, distance_m)
