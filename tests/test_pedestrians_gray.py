"""Grayscale frames (the OAK-D's mono cameras): each SSD window's levels are stretched before the model
(``ssd_gray_stretch``), so a dim, low-contrast gray view finds the people a full-contrast one does."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from people_data import BASKETBALL_MAN, VTEST_WALKERS, load

from mowerd.config import PedestrianConfig
from perception.pedestrians.base import box_iou
from perception.pedestrians.ssd import SSDDetector


def _dim(gray: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """The photo's levels squeezed into lo..hi (an under-exposed or hazy mono view)."""
    return (lo + gray.astype(np.float32) * (hi - lo) / 255.0).astype(np.uint8)


@pytest.mark.parametrize(("lo", "hi"), [(60, 160), (90, 140)])
def test_dim_gray_street_photo_finds_the_walkers(lo: int, hi: int) -> None:
    gray = _dim(cv2.cvtColor(load("vtest_frame300.jpg"), cv2.COLOR_BGR2GRAY), lo, hi)
    threshold = PedestrianConfig().score_threshold

    def scores(det: SSDDetector) -> list[float]:
        """Each walker's best score (0: no box on them)."""
        boxes = det.detect(gray)
        return [max([b.score for b in boxes if box_iou(b.bbox, t) > 0.4], default=0.0) for t in VTEST_WALKERS]

    stretched = scores(SSDDetector.from_config(PedestrianConfig()))
    assert sum(s >= threshold for s in stretched) >= 4
    cfg = PedestrianConfig()
    cfg.ssd_gray_stretch = False
    # without the stretch the dim view loses score on the walkers: 60-160 loses 0.6-0.8 of the summed
    # scores (a walker each side of the 0.5 threshold), 90-140 over 2 (float and int8 models alike)
    assert sum(scores(SSDDetector.from_config(cfg))) < sum(stretched) - 0.5


def test_dim_gray_photo_keeps_the_full_contrast_score() -> None:
    gray = load("basketball1.png", cv2.IMREAD_GRAYSCALE)
    det = SSDDetector.from_config(PedestrianConfig())

    def best(img: np.ndarray) -> float:
        return max((b.score for b in det.detect(img) if box_iou(b.bbox, BASKETBALL_MAN) > 0.5), default=0.0)

    assert best(_dim(gray, 100, 125)) >= best(gray) - 0.1 >= 0.8


def test_colour_frames_are_not_stretched() -> None:
    """The stretch is for single-channel frames: a colour photo gives the same boxes with and without it."""
    bgr = load("vtest_frame300.jpg")
    cfg = PedestrianConfig()
    cfg.ssd_gray_stretch = False
    a = SSDDetector.from_config(PedestrianConfig()).detect(bgr)
    b = SSDDetector.from_config(cfg).detect(bgr)
    assert a == b and a
