"""The second look at legs-only obstacles: a person close to the low camera shows only legs, which the
SSD misses on the whole frame and finds on a window with room above them."""

from __future__ import annotations

import numpy as np
from people_data import person_cutouts

from camera.frames import Mount, StereoFrame
from camera.synthetic import Billboard, Box, Scene, SceneObject, oakd_calibration, render
from mowerd.config import Config
from perception.fusion import overlap
from perception.pedestrians.ssd import SSDDetector, pad_window
from perception.pipeline import Perception

#: the bench's mount (bench/pedestrians.py): 35 cm high, 8 degrees down; a person closer than ~4.5 m loses the head
CALIB = oakd_calibration(640, 400, Mount(height_m=0.35, pitch_deg=8.0))


def _legs_frame(person: int, distance_m: float, lateral_m: float) -> StereoFrame:
    img = person_cutouts()[person]
    height = 1.75
    bb = Billboard(distance_m, lateral_m, height * img.shape[1] / img.shape[0], height, texture=img,
                   pedestrian=True, name="person")
    return render(Scene([bb], seed=3), CALIB, supersample=1, timestamp_ns=0)


def _labelled(config: Config, frame: StereoFrame) -> tuple[bool, bool]:
    r = Perception(config, CALIB).process(frame)
    assert frame.truth is not None
    truth = next(t for t in frame.truth.obstacles if t.pedestrian)
    assert truth.bbox is not None and not truth.head_visible  # legs only
    hit = any(o.pedestrian and overlap(o.bbox, truth.bbox) >= 0.5 for o in r.obstacles)
    return hit, r.stop


def test_legs_only_person_at_2_m_is_found_by_the_second_look_only() -> None:
    frame = _legs_frame(4, 2.0, -0.3)
    with_look = Config()
    without = Config()
    without.pedestrians.legs_second_look = False
    assert _labelled(without, frame) == (False, False)  # the whole-frame SSD misses the legs
    assert _labelled(with_look, frame) == (True, True)


def test_standing_legs_at_2_m_need_the_blurred_window() -> None:
    frame = _legs_frame(0, 2.0, 0.2)  # jeans, standing: the sharp window scores below the threshold
    sharp_only = Config()
    sharp_only.pedestrians.legs_blur_sigma_px = 0.0
    assert _labelled(sharp_only, frame) == (False, False)
    assert _labelled(Config(), frame) == (True, True)


def test_the_wide_legs_window_labels_the_legs_not_a_post_far_behind_inside_it() -> None:
    img = person_cutouts()[0]
    post_lateral_m = (236 - CALIB.cx) / CALIB.fx * 8.3
    objs: list[SceneObject] = [Billboard(2.0, 0.35, 1.75 * img.shape[1] / img.shape[0], 1.75, texture=img, pedestrian=True, name="person"),
            Box(8.3, post_lateral_m, 0.12, 0.12, 1.2, texture="plastic", name="post")]
    frame = render(Scene(objs, seed=3), CALIB, supersample=1, timestamp_ns=0)
    perception = Perception(Config(), CALIB)
    r = perception.process(frame)
    legs = min(r.obstacles, key=lambda o: o.distance_m)
    post = max(r.obstacles, key=lambda o: o.distance_m)
    assert legs.distance_m < 2.5 and post.distance_m > 6.0
    # the SSD's box on the legs window does cover the post (the case this guards) ...
    raw = perception.pedestrians.detector.detect_legs(frame.left, [legs.bbox])  # type: ignore[union-attr]
    assert any(overlap(b.bbox, post.bbox) >= 0.5 for b in raw)
    # ... but only the legs become a pedestrian
    assert legs.pedestrian and not post.pedestrian


def test_close_bin_and_wall_cut_by_the_image_top_get_the_second_look_and_stay_obstacles() -> None:
    objs = [Box(1.8, -0.5, 0.5, 0.5, 1.1, texture="plastic", name="trash can"),
            Box(2.2, 0.7, 0.6, 0.3, 1.6, texture="cardboard", name="cabinet")]
    frame = render(Scene(objs, seed=5), CALIB, supersample=1, timestamp_ns=0)
    perception = Perception(Config(), CALIB)
    r = perception.process(frame)
    assert perception.pedestrians.legs_candidates(r.obstacles, []), "no top-cut candidate: the test tests nothing"
    assert not any(o.pedestrian for o in r.obstacles) and not r.stop


def test_legs_window_stands_on_the_foot_row_with_room_above() -> None:
    ssd = SSDDetector(legs_top_pad_frac=1.0, legs_context=1.0)
    x, y, side, side2 = ssd.legs_window((100, 0, 60, 200))
    assert side == side2 == 400 and x == 130 - 200
    assert y + side == 200 + 20  # the foot row plus 5 % of the window
    img = np.zeros((400, 640), np.uint8)
    img[0, :] = 77  # the top row (the cut) is replicated upwards
    win = pad_window(img, x, y, side)
    assert win.shape == (400, 400) and win[0, 200] == 77 and win[-1, 200] == 0
