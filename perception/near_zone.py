"""The zone nearer than the minimum range: where stereo depth cannot be trusted, said so, never "clear".

An object nearer than the disparity search reaches (the OAK's StereoDepth searches 0..95 px: 35 cm
at 640x400, 70 cm at 1280x800) has no right match; the device then returns random depth rather
than none (see ``camera.device_depth``), and even depth that is right but nearer than
``depth.min_range_m`` is outside what the perception promises.  Such a view is

* depth nearer than ``depth.min_range_m`` (a face really there, too near to measure well);
* depth that no surface gives: points far below the ground (the random values are mostly farther
  than the truth, which puts a downward ray under the lawn), or disparity that jumps from pixel to
  pixel (random values survive the device's 7x7 median with a spread of several pixels; a surface,
  even a slanted one, varies smoothly);

``near_zone_columns`` marks the image columns where a large share of the pixels is such; the
OBSTACLE_DISTANCE sectors over them are unknown (UINT16_MAX) and the status carries
``MOWER_STOP_REASON_NEAR_UNKNOWN``.
"""

from __future__ import annotations

import cv2
import numpy as np

from camera.frames import Calibration
from perception.depth import DepthMap, rows_with_depth
from perception.geometry import GroundPlane, ray_dot

#: a point this far below the fitted ground is no surface (the lawn's bumps and the plane fit's error
#: are centimetres)
BELOW_GROUND_M = 0.15
#: disparity that differs from its 5x5 median by more than this (px) is noise, not a surface
ROUGH_PX = 2.0
#: a column is near-unknown when this share of its pixels is implausible ...
MIN_COLUMN_SHARE = 0.25
#: ... and it lies in a run of at least this many such columns (a depth edge spoils a few columns)
MIN_RUN_PX = 9


#: the roughness test's median window (px)
_MEDIAN_PX = 5


def implausible(depth: DepthMap, plane: GroundPlane, calib: Calibration, min_range_m: float) -> np.ndarray:
    """(H, W) bool: depth nearer than ``min_range_m``, below the ground, or noise.  Only the rows from the
    first to the last with any depth are looked at (above the horizon a lawn's frame has none)."""
    z = depth.depth_m
    valid = z > 0
    out = np.zeros(z.shape, dtype=bool)
    a, b = rows_with_depth(valid)
    if a == b:
        return out
    # the median's window reaches this many rows beyond: those take part, its border stays the image's
    reach = _MEDIAN_PX // 2
    m0, m1 = max(0, a - reach), min(z.shape[0], b + reach)
    d = np.ascontiguousarray(depth.disparity_px[m0:m1], dtype=np.float32)
    rough = np.abs(d - cv2.medianBlur(d, _MEDIAN_PX))[a - m0 : b - m0] > ROUGH_PX
    zb = z[a:b]
    height = zb * ray_dot(calib, plane.normal)[a:b] + np.float32(plane.offset_m)
    out[a:b] = valid[a:b] & ((zb < min_range_m) | (height < -BELOW_GROUND_M) | rough)
    return out


def near_zone_columns(depth: DepthMap, plane: GroundPlane, calib: Calibration, min_range_m: float) -> np.ndarray:
    """(W,) bool: the image columns where something may be nearer than ``min_range_m``."""
    bad = implausible(depth, plane, calib, min_range_m)
    share = bad.mean(axis=0)
    cols = (share >= MIN_COLUMN_SHARE).astype(np.uint8)[None, :]
    kernel = np.ones((1, MIN_RUN_PX), np.uint8)
    return np.asarray(cv2.morphologyEx(cols, cv2.MORPH_OPEN, kernel)[0] > 0)
