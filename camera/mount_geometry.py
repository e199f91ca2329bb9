"""The one definition of the camera mount's geometry (shared by the renderer and the perception).

Frames
------
* **camera frame** (OpenCV): x right, y down, z forward along the optical axis.
* **ground frame** (the mower's): X right, Y forward (horizontal, the mower's heading),
  Z up, origin on the ground right under the left camera's optical centre.

The mount places the left camera at ``(0, 0, height_m)`` and orients it by

1. ``pitch_deg`` about the camera x axis, positive = the optical axis looks down;
2. then ``roll_deg`` about the (pitched) optical axis, positive = the camera's
   x axis (image right) tilts down, i.e. the camera turns clockwise seen from
   behind and the right side of the camera is lower.

``camera_to_ground(mount)`` returns the 3x3 rotation ``R`` whose columns are
the camera axes in ground coordinates: ``p_ground = R @ p_cam + (0, 0, h)``.
"""

from __future__ import annotations

import math

import numpy as np

from camera.frames import Mount


def camera_to_ground(mount: Mount) -> np.ndarray:
    """Rotation taking camera-frame vectors to ground-frame vectors (columns = camera axes)."""
    th = math.radians(mount.pitch_deg)
    ph = math.radians(mount.roll_deg)
    # level, unrolled camera pitched down by th
    x_c = np.array([1.0, 0.0, 0.0])
    y_c = np.array([0.0, -math.sin(th), -math.cos(th)])
    z_c = np.array([0.0, math.cos(th), -math.sin(th)])
    # roll about the optical axis: x tilts towards y (down) for a positive roll
    x_r = math.cos(ph) * x_c + math.sin(ph) * y_c
    y_r = -math.sin(ph) * x_c + math.cos(ph) * y_c
    return np.stack([x_r, y_r, z_c], axis=1)


def camera_points_to_ground(points_cam: np.ndarray, mount: Mount) -> np.ndarray:
    """(..., 3) camera-frame points -> (..., 3) ground-frame points (X right, Y forward, Z up)."""
    r = camera_to_ground(mount)
    out = points_cam @ r.T
    out[..., 2] += mount.height_m
    return out


def ground_points_to_camera(points_ground: np.ndarray, mount: Mount) -> np.ndarray:
    """(..., 3) ground-frame points -> (..., 3) camera-frame points."""
    r = camera_to_ground(mount)
    p = np.array(points_ground, dtype=np.float64, copy=True)
    p[..., 2] -= mount.height_m
    return p @ r


def mount_from_rotation(rot: np.ndarray, height_m: float) -> tuple[Mount, float]:
    """The (pitch, roll) mount closest to a camera-to-ground rotation, and the yaw it leaves out.

    Inverse of ``camera_to_ground`` for zero yaw; the yaw (degrees, positive = the optical axis
    turned right) is returned so callers can tell how much of the rotation a Mount cannot hold.
    """
    z_c = rot[:, 2]
    x_r = rot[:, 0]
    pitch = math.asin(max(-1.0, min(1.0, -float(z_c[2]))))
    cos_p = math.cos(pitch)
    roll = math.asin(max(-1.0, min(1.0, -float(x_r[2]) / cos_p))) if cos_p > 1e-9 else 0.0
    yaw = math.atan2(float(z_c[0]), float(z_c[1]))
    return Mount(height_m, math.degrees(pitch), math.degrees(roll)), math.degrees(yaw)
