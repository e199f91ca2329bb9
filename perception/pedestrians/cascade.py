"""PD-ML, the cheaper variant: OpenCV's Haar cascade of full bodies (``haarcascade_fullbody.xml``).

The cascade ships with opencv-python-headless (``cv2.data.haarcascades``).  Like
the HOG detector it searches the obstacle candidates only by default.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from mowerd.errors import ModelError
from perception.pedestrians.base import (
    Box,
    PersonBox,
    PersonDetector,
    detect_in_windows,
    detect_upscaled,
    merge_overlapping,
    to_gray,
)

if TYPE_CHECKING:
    from mowerd.config import PedestrianConfig

CASCADE_FILE = "haarcascade_fullbody.xml"
#: the cascade's training window (w, h)
WINDOW = (14, 28)
#: a search window this tall (pixels) holds a full body at the cascade's reliable scales
ROI_HEIGHT_PX = 160


class CascadeDetector(PersonDetector):
    name = "cascade"

    def __init__(
        self,
        roi_only: bool = True,
        min_neighbors: int = 3,
        roi_margin_frac: float = 0.2,
        scale_step: float = 1.05,
        cascade_path: str | Path | None = None,
        nms_iou: float = 0.4,
        full_frame_upscale: float = 1.0,
    ) -> None:
        path = Path(cascade_path) if cascade_path else Path(cv2.data.haarcascades) / CASCADE_FILE  # type: ignore[attr-defined]
        try:
            self.cascade = cv2.CascadeClassifier(str(path))
            empty = self.cascade.empty()
        except (cv2.error, SystemError) as exc:  # OpenCV raises on a malformed XML file
            raise ModelError(f"pedestrian cascade {path}: not a cascade file") from exc
        if empty:
            raise ModelError(f"pedestrian cascade {path}: missing or not a cascade file")
        self.roi_only = roi_only
        self.uses_rois = roi_only
        self.min_neighbors = int(min_neighbors)
        self.roi_margin_frac = float(roi_margin_frac)
        self.scale_step = float(scale_step)
        self.nms_iou = float(nms_iou)
        self.full_frame_upscale = float(full_frame_upscale)

    @classmethod
    def from_config(cls, config: PedestrianConfig) -> CascadeDetector:
        return cls(
            roi_only=config.roi_only,
            min_neighbors=config.cascade_min_neighbors,
            roi_margin_frac=config.roi_margin_frac,
            full_frame_upscale=config.full_frame_upscale,
        )

    def _run(self, gray: np.ndarray, min_height_px: int) -> list[PersonBox]:
        min_size = (max(WINDOW[0], min_height_px // 2), max(WINDOW[1], min_height_px))
        rects, neighbors = self.cascade.detectMultiScale2(
            gray, scaleFactor=self.scale_step, minNeighbors=self.min_neighbors, minSize=min_size
        )
        out = []
        for (x, y, w, h), n in zip(np.asarray(rects).reshape(-1, 4), np.asarray(neighbors).reshape(-1), strict=True):
            # more overlapping raw hits = more certain; min_neighbors hits is the 0.5 point
            score = float(n) / (float(n) + self.min_neighbors)
            out.append(PersonBox(int(x), int(y), int(w), int(h), score))
        return out

    def detect(self, image: np.ndarray, rois: Sequence[Box] | None = None) -> list[PersonBox]:
        gray = cv2.equalizeHist(to_gray(image))
        if self.roi_only and rois is not None:
            boxes = detect_in_windows(
                gray, rois, self.roi_margin_frac, ROI_HEIGHT_PX, WINDOW,
                lambda crop: self._run(crop, int(ROI_HEIGHT_PX / (1 + 3 * self.roi_margin_frac))),
            )
        else:
            boxes = detect_upscaled(gray, self.full_frame_upscale, lambda img: self._run(img, WINDOW[1] * 2))
        return merge_overlapping(boxes, self.nms_iou)
