"""Camera <-> ground geometry: depth from disparity, back-projection, the ground plane.

Conventions (those of ``camera.mount_geometry``, shared with the synthetic renderer):

* camera frame: x right, y down, z forward (the left rectified camera's optical centre);
* the mount's ``pitch_deg`` is positive when the camera looks down, ``roll_deg`` positive when
  the right side of the image is lower (clockwise seen from behind);
* a ground plane is stored in the camera frame as an upward unit normal ``n`` and an offset
  ``d`` so that a point's height above the ground is ``h = n . p + d`` (``d`` is the camera's
  height above the plane);
* on the ground plane, *forward* is the camera's optical axis projected onto the plane,
  *right* is ``forward x up``; the bearing of a point is ``atan2(right, forward)`` (0 ahead,
  positive to the right) and its horizontal distance is measured from the point under the
  camera (the optical centre projected onto the plane).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from camera.frames import Calibration, Mount
from camera.mount_geometry import camera_to_ground


def _fb_over(values: np.ndarray, fx: float, baseline_m: float) -> np.ndarray:
    """``fx * baseline / values`` (float32) where the values are positive, 0 elsewhere: depth and
    disparity are each other's image under this map."""
    x = np.asarray(values, dtype=np.float32)
    out = np.zeros_like(x)
    np.divide(np.float32(fx * baseline_m), x, out=out, where=x > 0)
    return out


def depth_from_disparity(disparity_px: np.ndarray, fx: float, baseline_m: float) -> np.ndarray:
    """Z-depth in metres (float32) from disparity in pixels; 0 where the disparity is not positive."""
    return _fb_over(disparity_px, fx, baseline_m)


def disparity_from_depth(depth_m: np.ndarray, fx: float, baseline_m: float) -> np.ndarray:
    """Disparity in pixels (float32) from z-depth; 0 where the depth is unknown (0)."""
    return _fb_over(depth_m, fx, baseline_m)


@dataclass(frozen=True)
class GroundPlane:
    """A plane in the camera frame: height above it is ``normal . p + offset_m``."""

    normal: np.ndarray  # (3,) unit, pointing up (away from the ground), camera frame
    offset_m: float  # the camera's height above the plane

    @staticmethod
    def from_mount(mount: Mount) -> GroundPlane:
        n = camera_to_ground(mount).T @ np.array([0.0, 0.0, 1.0])  # ground Z (up) in the camera frame
        return GroundPlane(n / np.linalg.norm(n), float(mount.height_m))

    @staticmethod
    def from_points(points: np.ndarray) -> GroundPlane:
        """Least-squares plane through ``points`` (N, 3), normal oriented towards the camera (up)."""
        centroid = points.mean(axis=0)
        _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
        n = vt[2]
        d = -float(n @ centroid)
        if d < 0:  # the camera is above the ground: its height must be positive
            n, d = -n, -d
        return GroundPlane(n, d)

    def height(self, points: np.ndarray) -> np.ndarray:
        """Height above the plane of points (..., 3)."""
        return points @ self.normal + self.offset_m

    def tilt_to_deg(self, other: GroundPlane) -> float:
        """Angle between the two planes' normals in degrees."""
        c = float(np.clip(self.normal @ other.normal, -1.0, 1.0))
        return math.degrees(math.acos(c))

    @cached_property
    def _axes(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.normal
        z = np.array([0.0, 0.0, 1.0])
        fwd = z - (z @ n) * n
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, n)
        fwd.setflags(write=False)  # shared by every caller
        right.setflags(write=False)
        return fwd, right

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """(forward, right) unit vectors on the plane, camera frame (computed once per plane)."""
        return self._axes

    def ground_coordinates(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(forward_m, right_m, height_m) of points (..., 3) relative to the point under the camera."""
        fwd, right = self.axes()
        # the point under the camera is -offset * n, which has no forward or right component;
        # one matrix product for the three (in the points' precision: float32 maps stay float32)
        m = np.stack([fwd, right, self.normal], axis=1).astype(points.dtype, copy=False)
        g = points @ m
        return g[..., 0], g[..., 1], g[..., 2] + points.dtype.type(self.offset_m)

    def pitch_roll_deg(self) -> tuple[float, float]:
        """The mount (pitch, roll) this plane corresponds to (inverse of ``from_mount``)."""
        nx, ny, nz = (float(v) for v in self.normal)
        # n = Rz(roll)^T Rx(pitch)^T (0,-1,0) = (-sin r cos p, -cos r cos p, -sin p)
        pitch = math.degrees(math.asin(max(-1.0, min(1.0, -nz))))
        roll = math.degrees(math.atan2(-nx, -ny))
        return pitch, roll


def rays(calib: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel normalized ray components ((u - cx) / fx, (v - cy) / fy) as float32 (H, W) grids."""
    u = (np.arange(calib.width, dtype=np.float32) - np.float32(calib.cx)) / np.float32(calib.fx)
    v = (np.arange(calib.height, dtype=np.float32) - np.float32(calib.cy)) / np.float32(calib.fy)
    return np.broadcast_to(u[None, :], (calib.height, calib.width)), np.broadcast_to(
        v[:, None], (calib.height, calib.width)
    )


def ray_dot(calib: Calibration, vector: np.ndarray) -> np.ndarray:
    """(H, W) float32 ``vector . ray(u, v)`` with ``ray = ((u - cx) / fx, (v - cy) / fy, 1)``.

    A pixel's point is ``z * ray``, so ``z * ray_dot(calib, axis)`` is its coordinate along ``axis``
    without building the (H, W, 3) points; computed as one sum of a row and a column vector, and kept
    for the last few vectors (a frame's obstacle mask and near zone both take the ground's normal):
    read-only.
    """
    c = vector
    return _ray_dot(calib.width, calib.height, calib.fx, calib.fy, calib.cx, calib.cy, float(c[0]), float(c[1]), float(c[2]))


def ray_dot_pixels(calib: Calibration, vector: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``vector . ray(u, v)`` (float64) at the pixels (u, v) only: ``ray_dot`` for a few pixels."""
    ru = (np.asarray(u, dtype=np.float64) - calib.cx) / calib.fx
    rv = (np.asarray(v, dtype=np.float64) - calib.cy) / calib.fy
    return np.asarray(vector[0] * ru + vector[1] * rv + vector[2])


@lru_cache(maxsize=4)
def _ray_dot(width: int, height: int, fx: float, fy: float, cx: float, cy: float, c0: float, c1: float, c2: float) -> np.ndarray:
    ru = (np.arange(width, dtype=np.float64) - cx) / fx
    rv = (np.arange(height, dtype=np.float64) - cy) / fy
    out = (c0 * ru).astype(np.float32)[None, :] + (c1 * rv + c2).astype(np.float32)[:, None]
    out.setflags(write=False)
    return out


def back_project(depth_m: np.ndarray, calib: Calibration, stride: int = 1) -> np.ndarray:
    """(H, W, 3) float32 camera-frame points from a z-depth map (0 depth gives the origin); with a
    ``stride``, only every ``stride``-th pixel of every ``stride``-th row (the same values there)."""
    ru, rv = rays(calib)
    if stride > 1:
        ru, rv, depth_m = ru[::stride, ::stride], rv[::stride, ::stride], depth_m[::stride, ::stride]
    z = depth_m.astype(np.float32, copy=False)
    return np.stack([ru * z, rv * z, z], axis=-1)


def back_project_pixels(u: np.ndarray, v: np.ndarray, z: np.ndarray, calib: Calibration) -> np.ndarray:
    """(N, 3) camera-frame points of pixel coordinates ``u, v`` at z-depth ``z``."""
    x = (np.asarray(u, dtype=np.float64) - calib.cx) / calib.fx * z
    y = (np.asarray(v, dtype=np.float64) - calib.cy) / calib.fy * z
    return np.stack([x, y, np.asarray(z, dtype=np.float64)], axis=-1)


def bearing_deg(forward_m: np.ndarray | float, right_m: np.ndarray | float) -> np.ndarray:
    """0 straight ahead, positive to the right."""
    return np.degrees(np.arctan2(right_m, forward_m))
