"""PD-ML: OpenCV's HOG people detector and the full-body Haar cascade, on real photographs."""

from __future__ import annotations

import subprocess
import sys

import cv2
import pytest
from people_data import BASKETBALL_MAN, VTEST_WALKERS, load

from mowerd.config import PedestrianConfig
from mowerd.errors import ConfigError, ModelError
from perception.fusion import overlap
from perception.pedestrians import make_detector
from perception.pedestrians.base import (
    PersonBox,
    box_iou,
    detect_in_windows,
    person_search_window,
    unclipped_search_window,
)
from perception.pedestrians.cascade import CascadeDetector
from perception.pedestrians.hog import HOGDetector


def test_hog_full_frame_finds_the_upright_man() -> None:
    hog = HOGDetector(roi_only=False)
    boxes = hog.detect(load("basketball1.png", cv2.IMREAD_GRAYSCALE))
    assert max(box_iou(b.bbox, BASKETBALL_MAN) for b in boxes) > 0.5


def test_hog_over_candidates_finds_him_and_nothing_on_the_wall() -> None:
    hog = HOGDetector(roi_only=True)
    gray = load("basketball1.png", cv2.IMREAD_GRAYSCALE)
    boxes = hog.detect(gray, [BASKETBALL_MAN])
    assert len(boxes) == 1 and box_iou(boxes[0].bbox, BASKETBALL_MAN) > 0.5
    wall_and_door = [(250, 100, 120, 300), (180, 0, 200, 120)]
    assert hog.detect(gray, wall_and_door) == []


def test_hog_over_candidates_finds_small_far_walkers() -> None:
    # 60-90 px tall people: below the 128 px window, found because each candidate is rescaled
    hog = HOGDetector(roi_only=True)
    boxes = hog.detect(load("vtest_frame300.jpg"), VTEST_WALKERS)
    found = sum(any(box_iou(b.bbox, t) > 0.4 for b in boxes) for t in VTEST_WALKERS)
    assert found >= 5


def test_cascade_finds_walkers() -> None:
    cascade = CascadeDetector(roi_only=False)
    boxes = cascade.detect(load("vtest_frame300.jpg"))
    found = sum(any(box_iou(b.bbox, t) > 0.3 for b in boxes) for t in VTEST_WALKERS)
    assert found >= 3


def test_cascade_bad_file_is_a_model_error(tmp_path) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "cascade.xml"
    bad.write_text("<opencv_storage></opencv_storage>")
    with pytest.raises(ModelError, match="cascade.xml"):
        CascadeDetector(cascade_path=bad)


def test_search_window_is_person_shaped_and_clipped() -> None:
    # a 20x100 leg blob grows to a 1:2 window with margins; at the border it is clipped
    x, y, w, h = person_search_window((300, 100, 20, 100), 640, 400, 0.2)
    assert h == 140 and w >= h // 2 and x + w / 2 == pytest.approx(310, abs=1)
    x, y, w, h = person_search_window((0, 350, 40, 50), 640, 400, 0.2)
    assert x == 0 and y + h == 400


def test_registry_by_name() -> None:
    cfg = PedestrianConfig()
    assert make_detector("none", cfg) is None
    assert isinstance(make_detector("HOG", cfg), HOGDetector)
    assert isinstance(make_detector("cascade", cfg), CascadeDetector)
    with pytest.raises(ConfigError, match="pedestrians.detector 'yolo'"):
        make_detector("yolo", cfg)


def test_classic_detectors_do_not_import_onnxruntime() -> None:
    code = (
        "import sys\n"
        "from mowerd.config import PedestrianConfig\n"
        "from perception.pedestrians import make_detector\n"
        "make_detector('hog', PedestrianConfig())\n"
        "print('onnxruntime' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _top_cut_man() -> tuple[object, tuple[int, int, int, int]]:
    # basketball1 with its top 185 rows cut off: the man's head is above the image, as for a person
    # close to the low mower camera; his stereo candidate starts at the image's top edge
    gray = load("basketball1.png", cv2.IMREAD_GRAYSCALE)[185:]
    x, _, w, h = BASKETBALL_MAN
    return gray, (x, 0, w, h - 100)


def test_hog_second_look_finds_a_top_cut_person_the_first_look_misses() -> None:
    gray, cand = _top_cut_man()
    hog = HOGDetector(roi_only=True, legs_second_look=True, legs_hit_threshold=-1.0)
    assert hog.detect(gray, [cand]) == []
    legs = hog.detect_legs(gray, [cand])
    assert legs and max(overlap(b.bbox, cand) for b in legs) >= PedestrianConfig().fusion_min_overlap
    # the wall and the door beside him, cut by the same edge, get no box
    assert hog.detect_legs(gray, [(250, 0, 120, 250), (180, 0, 200, 120)]) == []


def test_classic_second_look_is_off_unless_configured() -> None:
    gray, cand = _top_cut_man()
    assert HOGDetector(roi_only=True, legs_hit_threshold=-1.0).detect_legs(gray, [cand]) == []
    cfg = PedestrianConfig()
    det = make_detector("hog", cfg)
    assert isinstance(det, HOGDetector) and det.legs_second_look == cfg.classic_legs_second_look
    assert det.legs_hit_threshold == cfg.hog_legs_hit_threshold


def test_search_window_past_the_top_keeps_its_size_and_maps_boxes_back() -> None:
    # a candidate at the top edge: the unclipped window reaches above the image by the margin
    assert unclipped_search_window((300, 0, 40, 100), 0.2) == (280, -20, 80, 140)
    gray, cand = _top_cut_man()
    seen: list[tuple[int, int]] = []

    def whole_crop(crop):  # type: ignore[no-untyped-def]
        seen.append(crop.shape)
        return [PersonBox(0, 0, crop.shape[1], crop.shape[0], 1.0)]

    (box,) = detect_in_windows(gray, [cand], 0.2, 128, (64, 128), whole_crop, fill_outside=True)
    x0, y0, w, h = unclipped_search_window(cand, 0.2)
    assert seen[0][0] == 128 and y0 < 0
    assert abs(box.x - x0) <= 1 and abs(box.y - y0) <= 1 and abs(box.h - h) <= 2
