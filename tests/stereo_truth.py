"""Test helper: the truth's disparity and the right view warped onto the left through it."""

from __future__ import annotations

import cv2
import numpy as np

from camera.frames import Calibration


def truth_disparity(depth_m: np.ndarray, calib: Calibration) -> np.ndarray:
    """fx * B / Z where the truth has depth, 0 elsewhere (float32)."""
    return np.where(depth_m > 0, calib.fx * calib.baseline_m / np.maximum(depth_m, 1e-6), 0).astype(np.float32)


def warp_right_onto_left(right: np.ndarray, disp: np.ndarray, offset: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(the right view sampled at x - disparity - ``offset`` for every left pixel, the x map used)."""
    h, w = disp.shape
    my = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    mx = (np.arange(w)[None, :] - disp - offset).astype(np.float32)
    return cv2.remap(right.astype(np.float32), mx, my, cv2.INTER_LINEAR), mx


def away_from_depth_edges(disp: np.ndarray, max_jump: float) -> np.ndarray:
    """True where the disparity changes by less than ``max_jump`` (Sobel) within 3 pixels."""
    jump = np.abs(cv2.Sobel(disp, cv2.CV_32F, 1, 0)) + np.abs(cv2.Sobel(disp, cv2.CV_32F, 0, 1))
    return cv2.dilate(jump, np.ones((7, 7), np.uint8)) < max_jump
