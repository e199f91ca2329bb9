"""Fusion of person boxes with stereo obstacles: the right obstacle gets ``pedestrian: true``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from people_data import person_cutouts

from camera.frames import Mount
from camera.synthetic import Billboard, Box, Scene, get_scenario, oakd_calibration, render
from mowerd.config import Config
from perception.fusion import distance_from_depth, fuse
from perception.geometry import GroundPlane
from perception.pedestrians.base import PersonBox
from perception.pipeline import Perception
from perception.result import Obstacle
from perception.stop_decision import StopDecision

CALIB = oakd_calibration(640, 400)


def obstacle(bbox: tuple[int, int, int, int], distance_m: float) -> Obstacle:
    return Obstacle(id=0, distance_m=distance_m, bearing_deg=0.0, width_m=0.5, height_m=1.0, bbox=bbox,
                    confidence=1.0)


def _foot_row(distance_m: float) -> int:
    """The image row of the flat ground ``distance_m`` ahead under CALIB's mount (35 cm, 8 deg down)."""
    m = CALIB.mount
    return round(CALIB.cy + CALIB.fy * math.tan(math.atan2(m.height_m, distance_m) - math.radians(m.pitch_deg)))


def test_the_person_obstacle_is_labelled_not_the_carton_beside_it() -> None:
    # (the boxes stand on the ground at their distances: 4 m ahead is row 176, 3.8 m row 178)
    person, carton = obstacle((300, 40, 50, 137), 4.0), obstacle((340, 120, 80, 59), 3.8)
    assert (_foot_row(4.0), _foot_row(3.8)) == (176, 178)
    sightings = fuse([PersonBox(295, 35, 60, 145, 0.9)], [person, carton], 0.5, None, CALIB)
    assert person.pedestrian and not carton.pedestrian
    assert sightings[0].obstacle_indices == (0,) and sightings[0].distance_m == 4.0


def test_a_person_merged_with_a_hedge_labels_the_merged_obstacle() -> None:
    merged = obstacle((200, 60, 300, 130), 3.0)  # much larger than the person box, which lies inside it
    assert _foot_row(3.0) == 189
    fuse([PersonBox(300, 40, 60, 150, 0.8)], [merged], 0.5, None, CALIB)
    assert merged.pedestrian


def test_a_person_stands_where_the_obstacle_it_is_fused_with_stands() -> None:
    # a tuning ladder frame (field_ladder seed 6 frame 0): a weak SSD box (0.34) over a tree's crown and
    # trunk, the paper's box 2.72 m away at its foot, and the lawn in front of the box down to the image's
    # bottom row 363, 1 m below the ground at 2.72 m: fused with the box, it stopped the mower for 5 frames
    box = obstacle((331, 109, 130, 86), 2.72)
    assert _foot_row(2.72) == 194
    fuse([PersonBox(291, 2, 109, 361, 0.34)], [box], 0.5, None, CALIB, fused_score_threshold=0.15,
         person_height_m=(0.8, 2.3))
    assert not box.pedestrian
    # the same box down to the obstacle's foot, or below it by under a fifth of its height (a detector's slack)
    for bottom in (194, 194 + round(0.2 * 192)):
        box.pedestrian = False
        fuse([PersonBox(291, 2, 109, bottom - 2, 0.34)], [box], 0.5, None, CALIB, fused_score_threshold=0.15,
             person_height_m=(0.8, 2.3))
        assert box.pedestrian


def test_no_person_is_seen_in_a_tree_standing_behind_a_box() -> None:
    scenario = get_scenario("field_ladder")
    calib = oakd_calibration(mount=scenario.mount_at(6))
    f = render(scenario.scene_at(0, 10.0, 6), calib, 2)
    r = Perception(Config(), calib).process(f)
    assert not r.stop
    assert not any(o.pedestrian for o in r.obstacles)
    assert any(o.distance_m == pytest.approx(2.74, rel=0.05) for o in r.obstacles)  # the box itself is found


def test_a_box_of_the_wrong_size_for_its_distance_is_not_a_person() -> None:
    # a 100 px tall box on an obstacle 3 m away is 0.68 m tall (fy 441): a carton, not a person
    carton = obstacle((300, 150, 100, 100), 3.0)
    fuse([PersonBox(300, 140, 50, 100, 0.9)], [carton], 0.5, None, CALIB, person_height_m=(0.8, 2.3))
    assert not carton.pedestrian
    # the same box cut by the image top (legs only) is at least 0.68 m tall: it may be a person's legs
    legs = obstacle((300, 0, 60, 100), 3.0)
    fuse([PersonBox(300, 0, 60, 100, 0.9)], [legs], 0.5, None, CALIB, person_height_m=(0.8, 2.3))
    assert legs.pedestrian
    # but one cut by the top whose part in view is already taller than a person is none: a weak detection
    # over trees and sky down to a box 8.4 m away (128 px there are 2.44 m; field_ladder seed 3)
    box = obstacle((261, 98, 50, 36), 8.4)
    fuse([PersonBox(253, 0, 374, 128, 0.9)], [box], 0.5, None, CALIB, person_height_m=(0.8, 2.3))
    assert not box.pedestrian


def test_a_weak_box_counts_only_where_the_stereo_confirms_it() -> None:
    o = obstacle((300, 60, 50, 104), 6.0)
    assert _foot_row(6.0) == 164
    weak_on_obstacle = PersonBox(298, 58, 54, 108, 0.35)
    weak_alone = PersonBox(50, 100, 40, 100, 0.35)
    sightings = fuse([weak_on_obstacle, weak_alone], [o], 0.5, None, CALIB, score_threshold=0.5,
                     fused_score_threshold=0.3)
    assert o.pedestrian
    assert [s.box for s in sightings] == [weak_on_obstacle]


def test_an_unfused_person_gets_a_distance_from_depth_or_ground_geometry() -> None:
    depth = np.zeros((CALIB.height, CALIB.width), np.float32)
    depth[100:250, 50:90] = 9.5
    box = (50, 100, 40, 150)
    assert distance_from_depth(box, depth, CALIB) == 9.5
    # no depth: the foot row on the flat ground under the mount (35 cm high, 8 degrees down)
    m = CALIB.mount
    foot = 250
    expected = m.height_m / math.tan(math.radians(m.pitch_deg) + math.atan2(foot - CALIB.cy, CALIB.fy))
    assert distance_from_depth(box, None, CALIB) == expected
    # the same ground as a fitted plane: the same distance (the foot's forward distance on it)
    flat = GroundPlane.from_mount(m)
    assert distance_from_depth(box, None, CALIB, flat) == pytest.approx(expected, rel=1e-6)
    # feet above the horizon: the foot meets no ground the frame sees, so whoever stands there is farther
    # than any of it (the trees of a held-out terrain frame, beyond the depth range, with an SSD box over
    # them cut by the image's top, stopped the mower); on the lawn rising ahead of the mower, the fitted
    # ground's horizon is higher and the same foot meets it
    above = (50, 0, 40, 130)
    assert CALIB.cy - CALIB.fy * math.tan(math.radians(m.pitch_deg)) > 130
    assert distance_from_depth(above, None, CALIB) == math.inf
    assert distance_from_depth(above, None, CALIB, flat) == math.inf
    rising = GroundPlane.from_mount(Mount(m.height_m, m.pitch_deg + 8.0, 0.0))  # the lawn 8 deg up: more ground in view
    assert 0.0 < distance_from_depth(above, None, CALIB, rising) < math.inf


def test_a_person_box_whose_foot_is_above_the_horizon_is_no_stop() -> None:
    # no obstacle, no depth, its foot above the horizon: a sighting beyond every ground point, no stop
    sightings = fuse([PersonBox(44, 0, 349, 114, 0.7)], [], 0.5, None, CALIB, score_threshold=0.5)
    assert [s.distance_m for s in sightings] == [math.inf]
    assert not StopDecision(Config().stop).update(0, [s.distance_m for s in sightings])
    # the same box standing on the ground (its foot 100 rows lower) stops the mower in that frame
    standing = fuse([PersonBox(44, 0, 349, 214, 0.7)], [], 0.5, None, CALIB, score_threshold=0.5)
    assert standing[0].distance_m is not None and standing[0].distance_m < Config().stop.stop_distance_m
    assert StopDecision(Config().stop).update(0, [s.distance_m for s in standing])


def _scene(with_person: bool, seed: int) -> Scene:
    objects: list[Box | Billboard] = [
        Box.at_distance(4.0, -1.2, 0.59, 0.40, 0.56, texture="cardboard", name="carton"),
        Box(6.5, 1.6, 0.12, 0.12, 1.2, texture="plastic", name="post"),
    ]
    if with_person:
        objects.append(Billboard(6.0, 0.2, 0.62, 1.75, texture=person_cutouts()[1], pedestrian=True, name="person"))
    return Scene(objects, seed=seed)


def test_end_to_end_the_person_among_a_carton_and_a_post_is_the_only_pedestrian() -> None:
    perception = Perception(Config(), CALIB)
    f = render(_scene(True, 1), CALIB, supersample=1, timestamp_ns=0)
    r = perception.process(f)
    assert f.truth is not None
    person_truth = next(t for t in f.truth.obstacles if t.name == "person")
    peds = [o for o in r.obstacles if o.pedestrian]
    assert peds and all(abs(o.bearing_deg - person_truth.bearing_deg) < 5 for o in peds)
    assert any(abs(o.distance_m - person_truth.distance_m) < 0.5 for o in peds)
    assert sum(not o.pedestrian for o in r.obstacles) >= 2  # the carton and the post stay plain obstacles
    assert r.stop and r.to_json()["stop"] is True
    assert any(o["pedestrian"] for o in r.to_json()["obstacles"])
    assert "pedestrians" in r.stage_ms and "tracking" in r.stage_ms


def test_end_to_end_no_person_no_pedestrian_no_stop() -> None:
    perception = Perception(Config(), CALIB)
    for i in range(3):
        r = perception.process(render(_scene(False, i), CALIB, supersample=1, index=i, timestamp_ns=i * 100_000_000))
        assert len(r.obstacles) >= 2
        assert not any(o.pedestrian for o in r.obstacles) and not r.stop


def test_a_box_no_obstacle_confirms_must_be_as_large_as_a_person_in_some_pose() -> None:
    # fy = fx = 441 at 640x400: a 40 px box 3.7 m away is 0.34 m on each side, smaller than a sitting infant
    depth = np.zeros((CALIB.height, CALIB.width), np.float32)
    depth[150:190, 300:340] = 3.7
    bush = PersonBox(300, 150, 40, 40, 0.6)
    assert fuse([bush], [], 0.5, depth, CALIB, score_threshold=0.5, min_extent_m=0.45) == []
    # the same box with the lawn 6 m behind it as its median depth is 0.54 m there: it may be a person
    depth[150:190, 300:340] = 6.0
    assert len(fuse([bush], [], 0.5, depth, CALIB, score_threshold=0.5, min_extent_m=0.45)) == 1
    # a person lying across the view: 40 px tall but 240 px wide (2.2 m at 3.7 m)
    depth[150:190, 200:440] = 3.7
    lying = PersonBox(200, 150, 240, 40, 0.6)
    assert len(fuse([lying], [], 0.5, depth, CALIB, score_threshold=0.5, min_extent_m=0.45)) == 1


def test_a_side_the_image_cuts_or_a_distance_nothing_tells_never_refutes_a_person() -> None:
    depth = np.full((CALIB.height, CALIB.width), 3.7, np.float32)
    # cut by the top and by the left edge: it may go on beyond both
    corner = PersonBox(0, 0, 40, 40, 0.6)
    assert len(fuse([corner], [], 0.5, depth, CALIB, score_threshold=0.5, min_extent_m=0.45)) == 1
    # cut by the bottom only: the person may go on below it (a near person's legs)
    low = PersonBox(300, CALIB.height - 40, 40, 40, 0.6)
    assert len(fuse([low], [], 0.5, depth, CALIB, score_threshold=0.5, min_extent_m=0.45)) == 1
    # the same box clear of the bottom edge is 0.34 m at 3.7 m
    clear = PersonBox(300, CALIB.height - 60, 40, 40, 0.6)
    assert fuse([clear], [], 0.5, depth, CALIB, score_threshold=0.5, min_extent_m=0.45) == []
    # no depth in the box and its foot above the horizon: no distance, so nothing to measure it by
    sky = PersonBox(300, 20, 40, 40, 0.6)
    assert len(fuse([sky], [], 0.5, None, CALIB, score_threshold=0.5, min_extent_m=0.45)) == 1
    # no depth, its foot on the ground: the ground distance measures it
    m = CALIB.mount
    foot = 300
    ground = m.height_m / math.tan(math.radians(m.pitch_deg) + math.atan2(foot - CALIB.cy, CALIB.fy))
    small = PersonBox(300, foot - 20, 20, 20, 0.6)
    assert 20 * ground / CALIB.fy < 0.45
    assert fuse([small], [], 0.5, None, CALIB, score_threshold=0.5, min_extent_m=0.45) == []


@pytest.mark.parametrize("seed,frame", [(11, 1), (18, 3)])
def test_a_person_box_on_a_bush_stops_nothing(seed: int, frame: int) -> None:
    # field_garden scenes of tuning seeds (bench/splits.py): the SSD put a person box (score 0.51-0.58) on a
    # dome-shaped bush 3.7 m away, 0.33 m tall; not fused with the bush's obstacle (not person-sized there),
    # the unfused path gave it the depth map's distance and the mower stopped. At the farther of its depth
    # and its foot's ground distance the box is 0.37-0.41 m on its longer side: no person in any pose
    scenario = get_scenario("field_garden")
    calib = oakd_calibration(mount=scenario.mount_at(seed))
    f = render(scenario.scene_at(frame, 10.0, seed), calib, 2)
    r = Perception(Config(), calib).process(f)
    assert not r.stop
    assert not any(o.pedestrian for o in r.obstacles)
