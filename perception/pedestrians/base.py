"""The person-detector interface and the image helpers every detector shares.

A detector takes one image (8-bit grayscale ``(H, W)`` or BGR ``(H, W, 3)``, as
``StereoFrame.left`` / ``StereoFrame.color``) and returns person boxes in that
image's pixels with a score in [0, 1].  Detectors that can search only where
the stereo found obstacles take ``rois`` (x, y, w, h boxes): the search is
then faster and sees small, far people at a usable scale.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from mowerd.config import PedestrianConfig

Box = tuple[int, int, int, int]  # x, y, w, h in pixels

#: the whole-frame search of the classic detectors makes a person at the stop distance this many times
#: the detector's smallest person (HOG: 96 px, the person in its 64x128 window)
STOP_PERSON_MARGIN = 1.25


@dataclass(frozen=True)
class PersonBox:
    """One detected person: a box in image pixels and a score in [0, 1]."""

    x: int
    y: int
    w: int
    h: int
    score: float

    @property
    def bbox(self) -> Box:
        return (self.x, self.y, self.w, self.h)

    @property
    def area(self) -> int:
        return max(0, self.w) * max(0, self.h)


class PersonDetector(ABC):
    """Finds people in one image."""

    #: registry name ("ssd", "hog", "cascade")
    name: str = ""
    #: True when ``detect`` uses ``rois`` (searches obstacle candidates only)
    uses_rois: bool = False
    #: the height of a person at the stop distance as a fraction of the image's height (``set_view``);
    #: None = unknown (a photo without a camera): the whole-frame search keeps its default scale
    stop_person_frac: float | None = None

    def set_view(self, stop_person_frac: float | None) -> None:
        """Tell the detector how tall (fraction of the image's height) a person at the stop distance is:
        detectors that search the whole frame choose their scale so that such a person stays well above
        their smallest findable size (the pedestrian stage sets it from the camera's calibration)."""
        self.stop_person_frac = stop_person_frac

    @classmethod
    @abstractmethod
    def from_config(cls, config: PedestrianConfig) -> PersonDetector:
        """Build the detector from the ``pedestrians`` config section."""

    @abstractmethod
    def detect(self, image: np.ndarray, rois: Sequence[Box] | None = None) -> list[PersonBox]:
        """Person boxes in ``image`` pixels; ``rois`` restricts the search where supported."""

    def detect_parts(self, image: np.ndarray) -> list[Callable[[], Any]]:
        """The whole-image ``detect`` as independent parts (each may run on any thread); ``combine`` joins
        their results, in order, into the boxes ``detect`` gives.  Default: one part, ``detect`` itself."""
        return [lambda: self.detect(image)]

    def combine(self, image: np.ndarray, results: Sequence[Any]) -> list[PersonBox]:
        """The boxes of ``image`` from the results of its ``detect_parts``."""
        return list(results[0])

    def detect_legs(self, image: np.ndarray, candidates: Sequence[Box]) -> list[PersonBox]:
        """A second look at obstacle candidates whose top the image cuts (legs only), in ``image`` pixels.

        Detectors that cannot tell a person from their legs return nothing (the default).
        """
        return []


class SlidingWindowDetector(PersonDetector):
    """The classic branch's common frame (HOG, cascade): a detector with a training ``window`` slid
    over the obstacle candidates (``roi_only``, each rescaled to ``roi_height_px``) or over the
    whole frame (upscaled by ``full_frame_upscale``), overlapping hits merged."""

    #: the detector's training window (w, h)
    window: tuple[int, int] = (0, 0)
    #: the smallest person (pixels tall) the whole-frame search finds
    min_person_px: float = 0.0

    def __init__(
        self,
        roi_only: bool = True,
        roi_margin_frac: float = 0.2,
        scale_step: float = 1.05,
        full_frame_upscale: float = 1.0,
        nms_iou: float = 0.4,
        legs_second_look: bool = False,
    ) -> None:
        self.roi_only = roi_only
        self.uses_rois = roi_only
        self.roi_margin_frac = float(roi_margin_frac)
        self.scale_step = float(scale_step)
        self.full_frame_upscale = float(full_frame_upscale)
        self.nms_iou = float(nms_iou)
        self.legs_second_look = bool(legs_second_look)

    @staticmethod
    def window_options(config: PedestrianConfig) -> dict[str, Any]:
        """This class's constructor options from the ``pedestrians`` config section."""
        return {
            "roi_only": config.roi_only,
            "roi_margin_frac": config.roi_margin_frac,
            "full_frame_upscale": config.full_frame_upscale,
            "legs_second_look": config.classic_legs_second_look,
        }

    @abstractmethod
    def roi_height_px(self) -> int:
        """The height a candidate's search window is rescaled to (a person in it at the window's scale)."""

    @abstractmethod
    def detect_crop(self, gray: np.ndarray) -> list[PersonBox]:
        """Hits in a rescaled candidate window."""

    @abstractmethod
    def detect_frame(self, gray: np.ndarray) -> list[PersonBox]:
        """Hits in the whole (upscaled) frame."""

    def prepare(self, image: np.ndarray) -> np.ndarray:
        """The grayscale image the window slides over."""
        return to_gray(image)

    def detect(self, image: np.ndarray, rois: Sequence[Box] | None = None) -> list[PersonBox]:
        gray = self.prepare(image)
        if self.roi_only and rois is not None:
            boxes = detect_in_windows(
                gray, rois, self.roi_margin_frac, self.roi_height_px(), self.window, self.detect_crop
            )
        else:
            boxes = detect_upscaled(gray, self.frame_upscale(gray.shape[0]), self.detect_frame)
        return merge_overlapping(boxes, self.nms_iou)

    def frame_upscale(self, img_h: int) -> float:
        """The whole-frame search's upscale: ``full_frame_upscale``, or when that is 0 (automatic) the
        factor that makes a person at the stop distance ``STOP_PERSON_MARGIN`` times the detector's
        smallest person (``min_person_px``), never below 1 (1 when the view is unknown)."""
        if self.full_frame_upscale > 0:
            return self.full_frame_upscale
        if not self.stop_person_frac or self.stop_person_frac <= 0 or img_h <= 0:
            return 1.0
        return max(1.0, STOP_PERSON_MARGIN * self.min_person_px / (self.stop_person_frac * img_h))

    def detect_legs(self, image: np.ndarray, candidates: Sequence[Box]) -> list[PersonBox]:
        """The second look at candidates the image's top cuts (``legs_second_look``): the search window
        keeps its part above the image (mirrored: ``detect_in_windows``'s ``fill_outside``) and the
        detector runs at its more permissive setting (``detect_crop_legs``); the stage keeps only hits
        on the candidates themselves (``PedestrianStages.detect_legs``)."""
        if not self.legs_second_look:
            return []
        boxes = detect_in_windows(
            self.prepare(image), candidates, self.roi_margin_frac, self.roi_height_px(), self.window,
            self.detect_crop_legs, True,
        )
        return merge_overlapping(boxes, self.nms_iou)

    def detect_crop_legs(self, gray: np.ndarray) -> list[PersonBox]:
        """Hits in a rescaled top-cut candidate window (the detector's more permissive setting)."""
        return self.detect_crop(gray)


def to_bgr(image: np.ndarray) -> np.ndarray:
    """An 8-bit 3-channel image: grayscale (the OAK-D's mono cameras) is replicated to 3 channels."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    if img.ndim == 2:
        return np.repeat(img[:, :, None], 3, axis=2)
    if img.ndim == 3 and img.shape[2] == 1:
        return np.repeat(img, 3, axis=2)
    if img.ndim == 3 and img.shape[2] == 4:
        return np.ascontiguousarray(img[:, :, :3])
    return img


def is_gray(image: np.ndarray) -> bool:
    """Whether ``image`` is single-channel (the OAK-D's mono cameras), ``(H, W)`` or ``(H, W, 1)``."""
    return image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 1)


def to_gray(image: np.ndarray) -> np.ndarray:
    """An 8-bit single-channel image (BGR is converted, grayscale passes through)."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    if img.ndim == 2:
        return img
    if img.shape[2] == 1:
        return img[:, :, 0]
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(img[:, :, :3]), cv2.COLOR_BGR2GRAY)


def person_search_window(roi: Box, image_w: int, image_h: int, margin_frac: float) -> Box:
    """The region to search for a person around an obstacle candidate.

    The candidate box (from the stereo) is grown by ``margin_frac`` of its
    height on every side and widened to at least half its height (a standing
    person's box is about 1:2), then clipped to the image.
    """
    x0, y0, w, h = unclipped_search_window(roi, margin_frac)
    x1, y1 = min(image_w, x0 + w), min(image_h, y0 + h)
    x0, y0 = max(0, x0), max(0, y0)
    return (x0, y0, max(0, x1 - x0), max(0, y1 - y0))


def unclipped_search_window(roi: Box, margin_frac: float) -> Box:
    """``person_search_window`` before the clipping: it may reach past the image's edges."""
    x, y, w, h = roi
    pad = int(round(margin_frac * max(h, w)))
    cx = x + w / 2.0
    half_w = max(w / 2.0 + pad, (h + 2 * pad) / 4.0)
    x0 = int(np.floor(cx - half_w))
    x1 = int(np.ceil(cx + half_w))
    return (x0, y - pad, x1 - x0, h + 2 * pad)


def box_iou(a: Box, b: Box) -> float:
    """Intersection over union of two x, y, w, h boxes."""
    inter = box_intersection(a, b)
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 0 else 0.0


def box_intersection(a: Box, b: Box) -> int:
    """Intersection area (pixels) of two x, y, w, h boxes."""
    ix = min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0])
    iy = min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1])
    return max(0, ix) * max(0, iy)


def merge_overlapping(boxes: list[PersonBox], iou_threshold: float) -> list[PersonBox]:
    """Greedy non-maximum suppression (OpenCV's ``cv2.dnn.NMSBoxes``): of boxes overlapping by more than
    ``iou_threshold`` (intersection over union) the best-scored is kept; best first."""
    if not boxes:
        return []
    import cv2

    keep = cv2.dnn.NMSBoxes(
        [list(b.bbox) for b in boxes], [max(float(b.score), 1e-9) for b in boxes], 0.0, float(iou_threshold)
    )
    return [boxes[int(i)] for i in np.asarray(keep).reshape(-1)]


def detect_in_windows(
    gray: np.ndarray,
    rois: Sequence[Box],
    margin_frac: float,
    target_height_px: int,
    min_window: tuple[int, int],
    detect_crop: Callable[[np.ndarray], list[PersonBox]],
    fill_outside: bool = False,
) -> list[PersonBox]:
    """Run a sliding-window detector only around obstacle candidates.

    Each candidate is grown into a person search window (``person_search_window``)
    and rescaled so that the window is ``target_height_px`` tall (at least
    ``min_window`` = (w, h) of the detector's window, padding with replicated
    borders); ``detect_crop`` gets the rescaled crop and returns boxes in its
    pixels, which are mapped back to the image.  With ``fill_outside`` a window
    reaching past the image's edges keeps its full size, the part outside filled
    by mirroring the image (a person whose head touches the top edge keeps the
    margin above the head that the detector's training windows had).
    """
    import cv2

    img_h, img_w = gray.shape[:2]
    found: list[PersonBox] = []
    for roi in rois:
        if fill_outside:
            x0, y0, w, h = unclipped_search_window(roi, margin_frac)
            cx0, cy0, cw_, ch_ = person_search_window(roi, img_w, img_h, margin_frac)
            if cw_ < 4 or ch_ < 8:
                continue
            region = cv2.copyMakeBorder(
                gray[cy0 : cy0 + ch_, cx0 : cx0 + cw_], cy0 - y0, y0 + h - cy0 - ch_, cx0 - x0,
                x0 + w - cx0 - cw_, cv2.BORDER_REFLECT_101,  # mirrored: no constant band of replicated rows
            )
        else:
            x0, y0, w, h = person_search_window(roi, img_w, img_h, margin_frac)
            region = gray[y0 : y0 + h, x0 : x0 + w]
        if w < 4 or h < 8:
            continue
        scale = target_height_px / float(h)
        cw, ch = max(1, int(round(w * scale))), max(1, int(round(h * scale)))
        crop = cv2.resize(region, (cw, ch), interpolation=cv2.INTER_LINEAR)
        pad_x, pad_y = max(0, min_window[0] - cw), max(0, min_window[1] - ch)
        if pad_x or pad_y:
            crop = cv2.copyMakeBorder(
                crop, pad_y // 2, pad_y - pad_y // 2, pad_x // 2, pad_x - pad_x // 2, cv2.BORDER_REPLICATE
            )
        for b in detect_crop(crop):
            bx = (b.x - pad_x // 2) / scale + x0
            by = (b.y - pad_y // 2) / scale + y0
            found.append(
                PersonBox(int(round(bx)), int(round(by)), int(round(b.w / scale)), int(round(b.h / scale)), b.score)
            )
    return found


def detect_upscaled(
    gray: np.ndarray, upscale: float, detect_image: Callable[[np.ndarray], list[PersonBox]]
) -> list[PersonBox]:
    """Run a whole-frame detector on the frame scaled by ``upscale`` (people smaller than its window
    become findable) and map the boxes back to the frame."""
    import cv2

    if upscale == 1.0:
        return detect_image(gray)
    big = cv2.resize(gray, None, fx=upscale, fy=upscale, interpolation=cv2.INTER_LINEAR)
    return [
        PersonBox(int(b.x / upscale), int(b.y / upscale), int(b.w / upscale), int(b.h / upscale), b.score)
        for b in detect_image(big)
    ]
