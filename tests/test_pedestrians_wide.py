"""Every part of a frame of any size and aspect is searched (issue 9): the SSD's windows, the classic
detectors' whole-frame scale, on real photographs at KITTI's 1224x370."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from people_data import (
    KITTI_FX,
    KITTI_WIDE,
    heldout_cutouts,
    kitti_calibration,
    leuven_street,
    paste_person,
    person_cutouts,
    wide_vtest,
)

from mowerd.config import Config, PedestrianConfig
from perception.pedestrians import make_detector
from perception.pedestrians.base import SlidingWindowDetector, box_iou
from perception.pedestrians.ssd import TILE_OVERLAP, SSDDetector
from perception.pedestrians.stage import PedestrianStages, stop_person_frac

KITTI = kitti_calibration()
#: a person at the 8 m stop distance in KITTI's camera, as a fraction of the frame's height (151 px of 370)
KITTI_STOP_FRAC = KITTI_FX * 1.7 / 8.0 / KITTI_WIDE[1]


@pytest.fixture(scope="module")
def ssd() -> SSDDetector:
    det = SSDDetector.from_config(PedestrianConfig())
    det.set_view(KITTI_STOP_FRAC)
    return det


def _covered(windows: list[tuple[int, int, int, int]], w: int, h: int) -> np.ndarray:
    seen = np.zeros((h, w), bool)
    for x, y, ww, hh in windows:
        assert 0 <= x and 0 <= y and x + ww <= w and y + hh <= h, "a window reaches past the frame"
        seen[y : y + hh, x : x + ww] = True
    return seen


@pytest.mark.parametrize("size", [(640, 400), (1224, 370), (1280, 800), (400, 640), (2000, 300), (300, 300), (100, 60)])
def test_windows_cover_any_frame_with_overlapping_squares(size: tuple[int, int]) -> None:
    w, h = size
    det = SSDDetector.from_config(PedestrianConfig())
    windows = det.tile_windows(w, h)
    assert _covered(windows, w, h).all()
    assert len({(ww, hh) for _, _, ww, hh in windows}) == 1 and windows[0][2] == windows[0][3] == min(w, h)
    xs = sorted({x for x, _, _, _ in windows})
    for a, b in zip(xs, xs[1:], strict=False):  # neighbours overlap by at least a third of a window
        assert windows[0][2] - (b - a) >= TILE_OVERLAP * windows[0][2] - 1


def test_640x400_keeps_its_two_windows_and_1224x370_gets_five() -> None:
    det = SSDDetector.from_config(PedestrianConfig())
    assert det.tile_windows(640, 400) == [(0, 0, 400, 400), (240, 0, 400, 400)]
    assert len(det.tile_windows(*KITTI_WIDE)) == 5


def test_windows_shrink_when_a_person_at_the_stop_distance_would_be_too_small() -> None:
    """A wide-angle camera: a person at 8 m is 10 % of the frame's height. In a full-height window
    squashed into 300x300 that is 30 px, under ssd_min_person_px: the windows shrink (a grid) and the
    person stays at 50 px of the model's input."""
    det = SSDDetector.from_config(PedestrianConfig())
    det.set_view(0.10)
    windows = det.tile_windows(1280, 800)
    side = windows[0][2]
    assert 0.10 * 800 * 300 / side >= PedestrianConfig().ssd_min_person_px
    assert len({y for _, y, _, _ in windows}) >= 2 and _covered(windows, 1280, 800).all()


def test_the_stage_tells_the_detector_the_person_size_from_the_calibration() -> None:
    stages = PedestrianStages(Config(), KITTI)
    assert stages.detector is not None
    assert stages.detector.stop_person_frac == pytest.approx(stop_person_frac(KITTI, 8.0))
    assert stop_person_frac(KITTI, 8.0) * KITTI.height == pytest.approx(KITTI_FX * 1.7 / 8.0)


def test_walkers_in_the_middle_of_a_real_wide_frame_are_found() -> None:
    """vtest frame 300 at KITTI's size: four walkers 130-190 px tall stand between x 413 and 756, the part
    of the frame two full-height tiles never looked at.  Through the pedestrian stage (KITTI's calibration,
    production defaults), in colour and in grayscale."""
    frame, walkers = wide_vtest()
    middle = [t for t in walkers if 370 < t[0] and t[0] + t[2] < KITTI_WIDE[0] - 370]
    assert len(middle) == 4
    stages = PedestrianStages(Config(), KITTI)
    threshold = Config().pedestrians.score_threshold
    for img in (frame, cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)):
        boxes = [b for b in stages.detect(img, []) if b.score >= threshold]
        found = sum(any(box_iou(b.bbox, t) > 0.4 for b in boxes) for t in middle)
        assert found >= 3, boxes
        # one box per walker: the detections of overlapping windows are merged
        assert all(sum(box_iou(b.bbox, t) > 0.4 for b in boxes) <= 1 for t in walkers)
    # the old meaning of ssd_tiles = 2 (still available) sees none of them: the test can fail
    old = SSDDetector(score_threshold=threshold, tiles=2)
    assert not any(box_iou(b.bbox, t) > 0.4 for b in old.detect(frame) for t in middle)


def test_a_person_at_the_stop_distance_in_the_middle_of_a_real_street(ssd: SSDDetector) -> None:
    """Real people photographed elsewhere, 165 px tall (8.4 m in KITTI's camera), standing in the middle of
    a real street photograph; the street alone has no person."""
    street = leuven_street()
    assert [b for b in ssd.detect(street) if b.score >= ssd.score_threshold] == []
    for cut in [*heldout_cutouts(), *person_cutouts()[1:3]]:
        img, truth = paste_person(street, cut, KITTI_WIDE[0] // 2, 330, 165)
        for view in (img, cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)):
            boxes = [b for b in ssd.detect(view) if b.score >= PedestrianConfig().score_threshold]
            assert any(box_iou(b.bbox, truth) > 0.5 for b in boxes), (truth, boxes)


def test_whole_frame_hog_is_scaled_for_the_person_at_the_stop_distance() -> None:
    """The classic detectors' whole-frame path (roi_only off) upscales the frame so that a person at the
    stop distance is 1.25x the smallest person their window holds; on the 640x400 OAK-D (94 px at 8 m)
    the HOG (96 px) is upscaled, on KITTI (151 px) it is not; and it finds the walkers of the street."""
    cfg = PedestrianConfig()
    cfg.roi_only = False
    hog = make_detector("hog", cfg)
    assert isinstance(hog, SlidingWindowDetector)
    oakd_frac = 441.25 * 1.7 / 8.0 / 400
    hog.set_view(oakd_frac)
    assert hog.frame_upscale(400) * oakd_frac * 400 >= 1.25 * 96 - 1e-6
    hog.set_view(KITTI_STOP_FRAC)
    assert hog.frame_upscale(370) == 1.0
    street = leuven_street()
    found = 0
    cuts = person_cutouts()[1:]
    for cut in cuts:
        img, truth = paste_person(street, cut, KITTI_WIDE[0] // 2, 330, 165)
        found += any(box_iou(b.bbox, truth) > 0.5 for b in hog.detect(img) if b.score >= cfg.score_threshold)
    assert found >= len(cuts) - 1
