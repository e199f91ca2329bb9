"""PD-ML, the cheaper variant: OpenCV's Haar cascade of full bodies (``haarcascade_fullbody.xml``).

The cascade ships with opencv-python-headless (``cv2.data.haarcascades``).  Like
the HOG detector it searches the obstacle candidates only by default.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from mowerd.errors import ModelError
from perception.pedestrians.base import PersonBox, SlidingWindowDetector, to_gray

if TYPE_CHECKING:
    from mowerd.config import PedestrianConfig

CASCADE_FILE = "haarcascade_fullbody.xml"
#: the cascade's training window (w, h)
WINDOW = (14, 28)
#: a search window this tall (pixels) holds a full body at the cascade's reliable scales
ROI_HEIGHT_PX = 160


class CascadeDetector(SlidingWindowDetector):
    name = "cascade"
    window = WINDOW
    #: ``detect_frame``'s minSize
    min_person_px = WINDOW[1] * 2

    def __init__(
        self, min_neighbors: int = 3, cascade_path: str | Path | None = None, legs_min_neighbors: int = 3,
        roi_height_px: int = ROI_HEIGHT_PX, **window: Any,
    ) -> None:
        """``window``: the ``SlidingWindowDetector`` options (roi_only, roi_margin_frac, ...);
        ``legs_min_neighbors``: minNeighbors for the second look at top-cut candidates."""
        path = Path(cascade_path) if cascade_path else Path(cv2.data.haarcascades) / CASCADE_FILE  # type: ignore[attr-defined]
        try:
            self.cascade = cv2.CascadeClassifier(str(path))
            empty = self.cascade.empty()
        except (cv2.error, SystemError) as exc:  # OpenCV raises on a malformed XML file
            raise ModelError(f"pedestrian cascade {path}: not a cascade file") from exc
        if empty:
            raise ModelError(f"pedestrian cascade {path}: missing or not a cascade file")
        super().__init__(**window)
        self.min_neighbors = int(min_neighbors)
        self.legs_min_neighbors = int(legs_min_neighbors)
        self._roi_height_px = int(roi_height_px)

    @classmethod
    def from_config(cls, config: PedestrianConfig) -> CascadeDetector:
        return cls(
            min_neighbors=config.cascade_min_neighbors, legs_min_neighbors=config.cascade_legs_min_neighbors,
            roi_height_px=config.cascade_roi_height_px, **cls.window_options(config),
        )

    def _run(self, gray: np.ndarray, min_height_px: int, min_neighbors: int | None = None) -> list[PersonBox]:
        min_size = (max(WINDOW[0], min_height_px // 2), max(WINDOW[1], min_height_px))
        rects, neighbors = self.cascade.detectMultiScale2(
            gray, scaleFactor=self.scale_step,
            minNeighbors=self.min_neighbors if min_neighbors is None else min_neighbors, minSize=min_size,
        )
        out = []
        for (x, y, w, h), n in zip(np.asarray(rects).reshape(-1, 4), np.asarray(neighbors).reshape(-1), strict=True):
            # more overlapping raw hits = more certain; min_neighbors hits is the 0.5 point
            score = float(n) / (float(n) + self.min_neighbors)
            out.append(PersonBox(int(x), int(y), int(w), int(h), score))
        return out

    def prepare(self, image: np.ndarray) -> np.ndarray:
        return cv2.equalizeHist(to_gray(image))

    def roi_height_px(self) -> int:
        return self._roi_height_px

    def _min_height_px(self) -> int:
        return int(self._roi_height_px / (1 + 3 * self.roi_margin_frac))

    def detect_crop(self, gray: np.ndarray) -> list[PersonBox]:
        return self._run(gray, self._min_height_px())

    def detect_crop_legs(self, gray: np.ndarray) -> list[PersonBox]:
        return self._run(gray, self._min_height_px(), self.legs_min_neighbors)

    def detect_frame(self, gray: np.ndarray) -> list[PersonBox]:
        return self._run(gray, int(self.min_person_px))
