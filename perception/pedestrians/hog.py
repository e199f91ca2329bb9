"""PD-ML: OpenCV's HOG descriptor (64x128 window, 3780 values) with its default people SVM.

As in the paper, the descriptor is a sliding window.  By default it slides only
over the obstacle candidates found by the stereo (``roi_only``): each candidate
is rescaled so that a person filling it fits the 64x128 window, which is both
faster than a full-frame pyramid and finds small, far people the full frame
would need upscaling for.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from perception.pedestrians.base import PersonBox, SlidingWindowDetector

if TYPE_CHECKING:
    from mowerd.config import PedestrianConfig

#: the default people detector's window (the paper's 64x128, 3780-dimensional descriptor)
WINDOW = (64, 128)
#: a person fills about the middle 3/4 of the INRIA training window; the returned window is shrunk to that
PERSON_FRACTION = 0.75


def _window_to_person(x: float, y: float, w: float, h: float, score: float) -> PersonBox:
    mx, my = w * (1 - PERSON_FRACTION) / 2, h * (1 - PERSON_FRACTION) / 2
    return PersonBox(int(round(x + mx)), int(round(y + my)), int(round(w - 2 * mx)), int(round(h - 2 * my)), score)


class HOGDetector(SlidingWindowDetector):
    name = "hog"
    window = WINDOW
    min_person_px = WINDOW[1] * PERSON_FRACTION

    def __init__(self, hit_threshold: float = 0.0, legs_hit_threshold: float = 0.0, **window: Any) -> None:
        """``window``: the ``SlidingWindowDetector`` options (roi_only, roi_margin_frac, ...);
        ``legs_hit_threshold``: the SVM margin for the second look at top-cut candidates."""
        super().__init__(**window)
        self.hit_threshold = float(hit_threshold)
        self.legs_hit_threshold = float(legs_hit_threshold)
        self.hog = cv2.HOGDescriptor()  # the defaults are the 64x128 people window
        self.hog.setSVMDetector(np.asarray(cv2.HOGDescriptor.getDefaultPeopleDetector(), dtype=np.float32))

    @classmethod
    def from_config(cls, config: PedestrianConfig) -> HOGDetector:
        return cls(
            hit_threshold=config.hog_hit_threshold, legs_hit_threshold=config.hog_legs_hit_threshold,
            **cls.window_options(config),
        )

    def _windows(self, gray: np.ndarray, stride: int, hit_threshold: float | None = None) -> list[PersonBox]:
        if gray.shape[0] < WINDOW[1] or gray.shape[1] < WINDOW[0]:
            return []
        rects, weights = self.hog.detectMultiScale(
            gray,
            hitThreshold=self.hit_threshold if hit_threshold is None else hit_threshold,
            winStride=(stride, stride),
            padding=(8, 8),
            scale=self.scale_step,
        )
        out = []
        for (x, y, w, h), wt in zip(np.asarray(rects).reshape(-1, 4), np.asarray(weights).reshape(-1), strict=True):
            score = 1.0 / (1.0 + math.exp(-float(wt)))  # SVM margin -> (0, 1); margin 0 is 0.5
            out.append(_window_to_person(float(x), float(y), float(w), float(h), score))
        return out

    def roi_height_px(self) -> int:
        # a person filling the candidate (plus margins) must fit the window at about its training scale
        return int(round(WINDOW[1] * (1 + 2 * self.roi_margin_frac) * PERSON_FRACTION * 1.1))

    def detect_crop(self, gray: np.ndarray) -> list[PersonBox]:
        return self._windows(gray, 4)

    def detect_crop_legs(self, gray: np.ndarray) -> list[PersonBox]:
        return self._windows(gray, 4, self.legs_hit_threshold)

    def detect_frame(self, gray: np.ndarray) -> list[PersonBox]:
        return self._windows(gray, 8)
