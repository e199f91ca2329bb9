"""A stereo rig whose rectification has drifted, as its right camera sees a recording (the tests of
perception/vertical_alignment.py and the hardware-in-the-loop tests).

A misaligned right camera samples the same scene on other rows; ``moved`` resamples a view that way with
a windowed sinc (Lanczos), which is that resampling without the blur a bilinear shift would add.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np


def moved(img: np.ndarray, offset_px: float, x_slope_px: float = 0.0) -> np.ndarray:
    """``img`` as a camera sees it whose rows lie ``offset_px + x_slope_px * (x - w/2) / w`` lower."""
    h, w = img.shape[:2]
    m = np.array([[1.0, 0.0, 0.0], [x_slope_px / w, 1.0, offset_px - x_slope_px / 2.0]])
    return np.asarray(cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LANCZOS4, borderMode=cv2.BORDER_REPLICATE))


def moved_recording(src: Path, dst: Path, offset_px: float, first_frame: int = 0) -> Path:
    """A copy of the recording ``src`` in ``dst`` whose right views from ``first_frame`` on are ``moved``."""
    shutil.copytree(src, dst)
    for path in sorted((dst / "right").glob("*.png"))[first_frame:]:
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert img is not None and cv2.imwrite(str(path), moved(img, offset_px))
    return dst
