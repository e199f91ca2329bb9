"""Stage 3: obstacles from the points that stand above the ground.

Height band -> morphology -> cuts at depth discontinuities -> connected components -> area
threshold in square metres at the component's range -> per obstacle a sub-pixel disparity of
its face (``perception.depth.refine_face_disparity``) and robust measures from its 3-D points:
``distance_m`` (a low percentile of the horizontal distances from the point under the camera),
``bearing_deg``, ``width_m`` across the heading, ``height_m`` above the ground, bbox, confidence.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from camera.frames import Calibration
from mowerd.config import DepthConfig, GroundConfig, ObstacleConfig
from perception.depth import DepthMap, fit_disparity_plane, refine_face_disparity
from perception.geometry import GroundPlane, back_project_pixels, bearing_deg
from perception.result import Obstacle

log = logging.getLogger(__name__)

#: the face refinement ignores this many pixels along the component's border, where SGBM
#: smears the background into the face (~3 px with a 5 px window) and the right view is occluded
_FACE_ERODE_PX = 4


@dataclass
class Measured:
    """The 3-D points of one obstacle in ground coordinates (after the face refinement)."""

    forward_m: np.ndarray
    right_m: np.ndarray
    height_m: np.ndarray
    refined: bool
    #: the points on the refined face (the nearest point of an obstacle is on its front face)
    on_face: np.ndarray


def obstacle_mask(
    depth: DepthMap, points: np.ndarray, plane: GroundPlane, ground: GroundConfig, obstacles: ObstacleConfig
) -> np.ndarray:
    """uint8 mask (0/1) of the pixels inside the height band and within range."""
    fwd, right, h = plane.ground_coordinates(points)
    dist = np.hypot(fwd, right)
    m = depth.valid & (h > ground.min_height_m) & (h < ground.max_height_m)
    m &= (fwd > 0) & (dist < obstacles.max_distance_m)
    return m.astype(np.uint8)


def discontinuities(disparity: np.ndarray, ratio: float, min_jump_px: float) -> np.ndarray:
    """True on the far side of a depth jump between 4-neighbours (both valid)."""
    d = disparity
    cut = np.zeros(d.shape, dtype=bool)
    for a, b, sa, sb in (
        (d[:, :-1], d[:, 1:], (slice(None), slice(None, -1)), (slice(None), slice(1, None))),
        (d[:-1, :], d[1:, :], (slice(None, -1), slice(None)), (slice(1, None), slice(None))),
    ):
        both = (a > 0) & (b > 0)
        jump = both & (np.abs(a - b) > np.maximum(ratio * np.maximum(a, b), min_jump_px))
        cut[sa] |= jump & (a < b)
        cut[sb] |= jump & (b < a)
    return cut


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
        self._erode = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * _FACE_ERODE_PX + 1, 2 * _FACE_ERODE_PX + 1))

    def mask(self, depth: DepthMap, points: np.ndarray, plane: GroundPlane) -> np.ndarray:
        m = obstacle_mask(depth, points, plane, self.ground_config, self.config)
        if self.config.open_px > 1:
            m = cv2.morphologyEx(m, cv2.MORPH_OPEN, self._open)
        if self.config.close_px > 1:
            m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, self._close)
        cut = discontinuities(depth.disparity_px, self.config.split_disparity_ratio, self.config.split_min_jump_px)
        m[cut] = 0
        return m

    def extract(
        self,
        depth: DepthMap,
        points: np.ndarray,
        plane: GroundPlane,
        left_gray: np.ndarray | None = None,
        right_gray: np.ndarray | None = None,
    ) -> list[Obstacle]:
        m = self.mask(depth, points, plane)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=4)
        found: list[Obstacle] = []
        for label in range(1, count):
            x, y, w, h, area_px = (int(v) for v in stats[label])
            if area_px < self.config.min_pixels:
                continue
            sub = labels[y : y + h, x : x + w] == label
            ob = self._measure(depth, plane, sub, (x, y, w, h), left_gray, right_gray)
            if ob is not None:
                found.append(ob)
        found.sort(key=lambda o: o.distance_m)
        for i, ob in enumerate(found, start=1):
            ob.id = i
        return found

    def _face_points(
        self,
        depth: DepthMap,
        plane: GroundPlane,
        sub: np.ndarray,
        box: tuple[int, int, int, int],
        left_gray: np.ndarray | None,
        right_gray: np.ndarray | None,
    ) -> Measured | None:
        x, y, w, h = box
        disp = depth.disparity_px[y : y + h, x : x + w]
        vy, vx = np.nonzero(sub & (disp > 0))
        if vx.size < self.config.min_pixels:
            return None
        d = disp[vy, vx].astype(np.float64)
        u = (vx + x).astype(np.float64)
        v = (vy + y).astype(np.float64)
        refined = False
        on_face = np.ones(d.shape, dtype=bool)
        inner = cv2.erode(sub.astype(np.uint8), self._erode).astype(bool) & (disp > 0)
        iy, ix = np.nonzero(inner)
        plane_d: np.ndarray | None = None
        if left_gray is not None and right_gray is not None and self.depth_config.refine_faces and ix.size >= 30:
            fit = refine_face_disparity(
                left_gray, right_gray, (ix + x).astype(np.float64), (iy + y).astype(np.float64),
                disp[iy, ix].astype(np.float64), self.depth_config,
            )
            if fit is not None:
                plane_d = fit.disparity(u, v)
        if plane_d is None and ix.size >= 30:
            res = fit_disparity_plane(u, v, d)
            if res is not None:
                coef, _ = res
                plane_d = coef[0] * (u - u.mean()) + coef[1] * (v - v.mean()) + coef[2]
        if plane_d is not None:
            # pixels on the face take the face's disparity; the rest (other faces) keep SGBM's
            on_face = np.abs(d - plane_d) < 0.5 + 0.05 * plane_d
            d = np.where(on_face & (plane_d > 0), plane_d, d)
            refined = True
        z = self.calib.fx * self.calib.baseline_m / d
        pts = back_project_pixels(u, v, z, self.calib)
        fwd, right, hh = plane.ground_coordinates(pts)
        return Measured(fwd, right, hh, refined, on_face)

    def _measure(
        self,
        depth: DepthMap,
        plane: GroundPlane,
        sub: np.ndarray,
        box: tuple[int, int, int, int],
        left_gray: np.ndarray | None,
        right_gray: np.ndarray | None,
    ) -> Obstacle | None:
        c = self.config
        pts = self._face_points(depth, plane, sub, box, left_gray, right_gray)
        if pts is None:
            return None
        z_med = float(np.median(np.hypot(pts.forward_m, pts.right_m)))
        area_m2 = float(sub.sum()) * (z_med / self.calib.fx) * (z_med / self.calib.fy)
        if area_m2 < c.min_area_m2:
            return None
        dist = np.hypot(pts.forward_m, pts.right_m)
        face = pts.on_face if pts.on_face.sum() >= c.min_pixels else np.ones(dist.shape, dtype=bool)
        distance = float(np.percentile(dist[face], c.distance_percentile))
        if distance > c.max_distance_m:
            return None
        p = c.extent_percentile
        lo, hi = np.percentile(pts.right_m, [p, 100.0 - p])
        # percentiles of a uniform spread cut p % off each side; one pixel's footprint covers the
        # half pixels beyond the outermost pixel centres
        pixel_m = z_med / self.calib.fx
        width = float(hi - lo) / (1.0 - 2.0 * p / 100.0) + pixel_m
        h_lo, h_hi = np.percentile(pts.height_m, [p, 100.0 - p])
        height = float(h_hi + p / 100.0 * (h_hi - h_lo) / (1.0 - 2.0 * p / 100.0)) + 0.5 * z_med / self.calib.fy
        bearings = bearing_deg(pts.forward_m, pts.right_m)
        b_lo, b_hi = np.percentile(bearings, [p, 100.0 - p])
        centre = float(bearing_deg(float(np.median(pts.forward_m)), float(0.5 * (lo + hi))))
        valid_frac = float(pts.forward_m.size) / float(max(1, sub.sum()))
        confidence = min(1.0, valid_frac) * min(1.0, pts.forward_m.size / (4.0 * c.min_pixels))
        if not pts.refined:
            confidence *= 0.8
        return Obstacle(
            id=0,
            distance_m=distance,
            bearing_deg=centre,
            width_m=width,
            height_m=max(0.0, height),
            bbox=box,
            confidence=confidence,
            bearing_min_deg=float(b_lo),
            bearing_max_deg=float(b_hi),
            lateral_m=float(0.5 * (lo + hi)),
        )
