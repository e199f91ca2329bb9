"""The data that travels from a frame source to the perception.

Timestamps travel with the data: every ``StereoFrame`` carries the index and
the capture time (nanoseconds, monotonic for live sources, from ``frames.csv``
for recordings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Mount:
    """Where the camera sits on the mower.

    ``height_m`` is the optical centre's height above the ground, ``pitch_deg``
    the downward pitch (positive = looking down) and ``roll_deg`` the roll
    (positive = the right side of the image lower, i.e. clockwise seen from behind).
    """

    height_m: float
    pitch_deg: float = 0.0
    roll_deg: float = 0.0


@dataclass(frozen=True)
class RawStereoCalibration:
    """Unrectified stereo calibration in OpenCV ``stereoCalibrate`` conventions."""

    left_K: np.ndarray
    left_D: np.ndarray
    right_K: np.ndarray
    right_D: np.ndarray
    R: np.ndarray
    T: np.ndarray


@dataclass(frozen=True)
class Calibration:
    """Pinhole intrinsics of the rectified left camera, the baseline and the mount."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    baseline_m: float
    mount: Mount
    raw: RawStereoCalibration | None = None

    @property
    def rectified(self) -> bool:
        return self.raw is None

    @property
    def image_size(self) -> tuple[int, int]:
        return (self.width, self.height)

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan2(self.width / 2.0, self.fx))

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan2(self.height / 2.0, self.fy))

    def max_disparity_px(self, min_range_m: float) -> float:
        """The largest disparity an object at ``min_range_m`` produces: fx * B / Z."""
        return self.fx * self.baseline_m / min_range_m

    def with_mount(self, mount: Mount) -> Calibration:
        return Calibration(
            self.width, self.height, self.fx, self.fy, self.cx, self.cy, self.baseline_m, mount, self.raw
        )


@dataclass(frozen=True)
class TruthObstacle:
    """Exact ground truth of one synthetic obstacle (same definitions as the perception output)."""

    name: str
    distance_m: float
    bearing_deg: float
    width_m: float
    height_m: float
    pedestrian: bool = False
    bbox: tuple[int, int, int, int] | None = None
    head_visible: bool = True
    #: lateral position of the footprint's centre (ground frame X, positive right)
    x_m: float = 0.0

    def to_json(self) -> dict[str, float | bool]:
        """The truth.json entry of this obstacle (the format of the foreign renders' truth)."""
        return {
            "distance_m": float(self.distance_m),
            "width_m": float(self.width_m),
            "height_m": float(self.height_m),
            "x_m": float(self.x_m),
            "bearing_deg": float(self.bearing_deg),
            "pedestrian": bool(self.pedestrian),
        }


@dataclass
class SceneTruth:
    """Ground truth of a synthetic frame."""

    obstacles: list[TruthObstacle] = field(default_factory=list)
    depth_m: np.ndarray | None = None  # z-depth of the left rectified view, 0 for sky


@dataclass
class StereoFrame:
    """One synchronized capture.

    Either ``right`` (host stereo) or ``depth_m`` (on-device depth, float32
    metres of z-depth in the left rectified view, 0 where unknown) is set.
    Images are rectified 8-bit grayscale (H, W) or BGR (H, W, 3).
    """

    index: int
    timestamp_ns: int
    left: np.ndarray
    right: np.ndarray | None
    calibration: Calibration
    depth_m: np.ndarray | None = None
    color: np.ndarray | None = None
    truth: SceneTruth | None = None

    @property
    def left_gray(self) -> np.ndarray:
        return _gray(self.left)

    @property
    def right_gray(self) -> np.ndarray | None:
        return None if self.right is None else _gray(self.right)


def _gray(img: np.ndarray) -> np.ndarray:
    if img.ndim == 2:
        return img
    import cv2

    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
