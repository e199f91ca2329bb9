"""Stereo rectification of an unrectified recording (the paper's step IV.A).

``stereo_rectify`` runs ``cv2.stereoRectify`` on the raw calibration (zero
disparity at infinity, no black borders: ``alpha=0``) and ``Rectifier``
builds the remap tables once and rectifies every pair with them.  The
rectified left camera's intrinsics and the baseline are what the perception
then uses.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from camera.frames import Calibration, Mount, RawStereoCalibration
from camera.mount_geometry import camera_to_ground, mount_from_rotation

log = logging.getLogger(__name__)

#: 0 keeps only valid pixels (no black borders that would look like texture-less regions)
RECTIFY_ALPHA = 0.0
#: a rectifying yaw beyond this (a badly aligned pair) is worth a warning: bearings shift by it
YAW_WARN_DEG = 1.0


@dataclass(frozen=True)
class StereoRectification:
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray

    @property
    def fx(self) -> float:
        return float(self.P1[0, 0])

    @property
    def fy(self) -> float:
        return float(self.P1[1, 1])

    @property
    def cx(self) -> float:
        return float(self.P1[0, 2])

    @property
    def cy(self) -> float:
        return float(self.P1[1, 2])

    @property
    def baseline_m(self) -> float:
        return float(-self.P2[0, 3] / self.P2[0, 0])


def stereo_rectify(raw: RawStereoCalibration, size: tuple[int, int]) -> StereoRectification:
    """Rectifying rotations and projections for image ``size`` = (width, height)."""
    r1, r2, p1, p2, _q, _roi1, _roi2 = cv2.stereoRectify(
        np.asarray(raw.left_K, np.float64),
        np.asarray(raw.left_D, np.float64),
        np.asarray(raw.right_K, np.float64),
        np.asarray(raw.right_D, np.float64),
        size,
        np.asarray(raw.R, np.float64),
        np.asarray(raw.T, np.float64).reshape(3, 1),
        flags=cv2.CALIB_ZERO_DISPARITY,
        alpha=RECTIFY_ALPHA,
    )
    rect = StereoRectification(r1, r2, p1, p2)
    if not (rect.fx > 0 and rect.baseline_m > 0 and np.all(np.isfinite(p1)) and np.all(np.isfinite(p2))):
        raise ValueError("field 'T' / 'R': stereo rectification failed (not a horizontal stereo pair)")
    return rect


def rectified_mount(mount: Mount, r1: np.ndarray) -> Mount:
    """The mount of the rectified left camera, given the raw left camera's mount.

    Rectification only rotates the left camera (``p_rect = R1 p_raw``), so its pitch and roll
    change by R1's share; the small yaw it may add cannot be held by a Mount and is logged.
    """
    rot = camera_to_ground(mount) @ np.asarray(r1, np.float64).T
    out, yaw = mount_from_rotation(rot, mount.height_m)
    if abs(yaw) > YAW_WARN_DEG:
        log.warning("rectification turns the left camera %.2f degrees in yaw; bearings shift by as much", yaw)
    return out


class Rectifier:
    """Remaps raw left/right images to the rectified pair described by ``rectified_calibration``."""

    def __init__(self, calib: Calibration) -> None:
        if calib.raw is None:
            raise ValueError("Rectifier needs an unrectified calibration (calib.raw)")
        raw = calib.raw
        size = calib.image_size
        rect = stereo_rectify(raw, size)
        self._raw, self._size = raw, size
        #: the remap tables, built at the first ``rectify``: a recording is validated (its images against
        #: the calibration's size) before they cost their memory
        self._maps: list[tuple[np.ndarray, np.ndarray]] | None = None
        self.rectification = rect
        #: what the rectified frames are: the rectified left camera, raw = None
        self.rectified_calibration = Calibration(
            calib.width, calib.height, rect.fx, rect.fy, rect.cx, rect.cy, rect.baseline_m,
            rectified_mount(calib.mount, rect.R1),
        )

    @property
    def maps(self) -> list[tuple[np.ndarray, np.ndarray]]:
        if self._maps is None:
            raw, rect = self._raw, self.rectification
            maps = []
            for k, d, r, p in ((raw.left_K, raw.left_D, rect.R1, rect.P1), (raw.right_K, raw.right_D, rect.R2, rect.P2)):
                m1, m2 = cv2.initUndistortRectifyMap(
                    np.asarray(k, np.float64), np.asarray(d, np.float64), r, p, self._size, cv2.CV_16SC2
                )
                maps.append((m1, m2))
            self._maps = maps
        return self._maps

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = []
        for img, (m1, m2) in zip((left, right), self.maps, strict=True):
            out.append(cv2.remap(img, m1, m2, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE))
        return out[0], out[1]
