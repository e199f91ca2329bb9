"""Tracking: stable obstacle ids across frames, and a pedestrian label that survives legs-only frames."""

from __future__ import annotations

import math

import numpy as np
from people_data import person_cutouts

from camera.synthetic import Billboard, Box, Scene, oakd_calibration, render
from mowerd.config import Config
from perception.pipeline import Perception
from perception.result import Obstacle
from perception.tracking import ObstacleTracker

FRAME_NS = 100_000_000


def obstacle(x_m: float, y_m: float, pedestrian: bool = False) -> Obstacle:
    """An obstacle at (right, forward) metres on the ground."""
    d = math.hypot(x_m, y_m)
    u = int(round(320 + 441 * x_m / y_m))  # image column of a 441 px focal length camera
    return Obstacle(id=0, distance_m=d, bearing_deg=math.degrees(math.atan2(x_m, y_m)), width_m=0.5,
                    height_m=0.5, bbox=(u - 20, 150, 40, 60), confidence=1.0, pedestrian=pedestrian)


def test_ids_stay_with_moving_obstacles_and_new_ones_get_new_ids() -> None:
    tr = ObstacleTracker(gate_m=1.0, max_missed_frames=2)
    ids = []
    for i in range(10):
        obs = [obstacle(-1.0, 5.0 - 0.15 * i), obstacle(1.5 - 0.12 * i, 3.0)]  # both move, listed in fixed order
        if i % 2:
            obs.reverse()  # the extractor's order does not matter
        tr.update(obs, i * FRAME_NS)
        ids.append({round(o.distance_m, 1): o.id for o in obs})
    left_ids = {o.id for o in tr.update([obstacle(-1.0, 5.0 - 1.5), obstacle(0.3, 3.0)], 10 * FRAME_NS)}
    assert len(left_ids) == 2
    first = tr.update([obstacle(-1.0, 3.35), obstacle(0.18, 3.0), obstacle(3.0, 9.0)], 11 * FRAME_NS)
    assert {first[0].id, first[1].id} == left_ids
    assert first[2].id not in left_ids  # a new obstacle gets a new id


def test_a_track_survives_a_short_dropout_then_is_dropped() -> None:
    tr = ObstacleTracker(gate_m=1.0, max_missed_frames=2)
    a = tr.update([obstacle(0.0, 4.0)], 0)[0].id
    tr.update([], 1 * FRAME_NS)
    tr.update([], 2 * FRAME_NS)
    assert tr.update([obstacle(0.0, 4.0)], 3 * FRAME_NS)[0].id == a  # two missed frames: same track
    for i in range(4, 7):
        tr.update([], i * FRAME_NS)
    assert tr.update([obstacle(0.0, 4.0)], 7 * FRAME_NS)[0].id != a  # three missed: a new track


def test_the_pedestrian_label_sticks_to_its_track_only() -> None:
    tr = ObstacleTracker(gate_m=1.0, max_missed_frames=5, confirm_frames=2)
    tr.update([obstacle(0.0, 4.0, pedestrian=True), obstacle(2.0, 4.0)], 0)
    tr.update([obstacle(0.0, 4.0, pedestrian=True), obstacle(2.0, 4.0)], 1)  # confirmed by a second frame
    for i in range(1, 8):  # the detector no longer fires (legs only): the label stays on the walker
        obs = tr.update([obstacle(0.0, 4.0 - 0.15 * i), obstacle(2.0, 4.0)], i * FRAME_NS)
        assert obs[0].pedestrian and not obs[1].pedestrian


def test_one_stray_detection_does_not_label_a_track_for_good() -> None:
    tr = ObstacleTracker(gate_m=1.0, max_missed_frames=5, confirm_frames=2)
    assert tr.update([obstacle(1.0, 3.0, pedestrian=True)], 0)[0].pedestrian  # that frame: a pedestrian
    for i in range(1, 5):
        assert not tr.update([obstacle(1.0, 3.0)], i * FRAME_NS)[0].pedestrian


def test_a_fragment_inside_a_pedestrian_takes_the_label() -> None:
    tr = ObstacleTracker(gate_m=1.0, max_missed_frames=5, fragment_overlap=0.5)
    body = obstacle(0.0, 3.0, pedestrian=True)
    body.bbox = (280, 100, 80, 200)
    arm = obstacle(0.2, 3.0)
    arm.bbox = (330, 150, 20, 40)  # inside the body's box, same distance
    far = obstacle(0.2, 6.0)
    far.bbox = (330, 150, 20, 40)  # same pixels but 3 m behind: a different object
    tr.update([body, arm, far], 0)
    assert arm.pedestrian and not far.pedestrian


def test_a_walker_keeps_its_id_and_label_down_to_legs_only() -> None:
    """End to end on rendered stereo: a real person photo walks from 4.5 m to 1.8 m, next to a carton."""
    calib = oakd_calibration(640, 400)
    perception = Perception(Config(), calib)
    person = person_cutouts()[1]  # a vtest walker
    frames = []
    for i, dist in enumerate(np.linspace(4.5, 1.8, 10)):
        scene = Scene(
            [
                Billboard(float(dist), 0.0, 0.55, 1.75, texture=person, pedestrian=True, name="walker"),
                Box.at_distance(3.0, 1.3, 0.5, 0.4, 0.45, texture="cardboard", name="carton"),
            ],
            seed=i,
        )
        frames.append(render(scene, calib, supersample=1, index=i, timestamp_ns=i * FRAME_NS))
    walker_ids, carton_ids, legs_only_labelled = set(), set(), []
    for f in frames:
        r = perception.process(f)
        assert r.stop  # a person within 8 m all along: the mower stays stopped
        assert f.truth is not None
        walker_truth = next(t for t in f.truth.obstacles if t.name == "walker")
        near = [o for o in r.obstacles if abs(o.bearing_deg - walker_truth.bearing_deg) < 8]
        carton = [o for o in r.obstacles if abs(o.bearing_deg) > 15]
        assert near and carton
        walker_ids |= {o.id for o in near}
        carton_ids |= {o.id for o in carton}
        assert all(o.pedestrian for o in near) or f.index == 0
        assert not any(o.pedestrian for o in carton)
        if not walker_truth.head_visible:
            legs_only_labelled.append(all(o.pedestrian for o in near))
    assert len(carton_ids) == 1
    assert len(walker_ids) <= 2  # the walker's blob may split once (legs) but keeps its track
    assert legs_only_labelled and all(legs_only_labelled)


def _gate_run(frames: list[list[Obstacle]]) -> list[tuple[list[Obstacle], bool]]:
    """The tracking, stop and evidence stages of the production pipeline over frames of given obstacles:
    per frame the obstacles reported and the stop."""
    from camera.frames import StereoFrame
    from perception.pedestrians.stage import PedestrianStages
    from perception.pipeline import FrameContext

    calib = oakd_calibration()
    stages = PedestrianStages(Config(), calib, detector=None)
    img = np.zeros((calib.height, calib.width), np.uint8)
    out = []
    for i, obs in enumerate(frames):
        ctx = FrameContext(StereoFrame(i, i * FRAME_NS, img, img, calib), img, img, obstacles=list(obs))
        stages.stage_tracking(ctx)
        stages.stage_stop(ctx)
        stages.stage_evidence(ctx)
        out.append((ctx.obstacles, ctx.stop))
    return out


def _weak(x_m: float, y_m: float, confidence: float, pedestrian: bool = False) -> Obstacle:
    o = obstacle(x_m, y_m, pedestrian)
    o.confidence = confidence
    return o


def test_a_weak_blob_seen_once_is_never_reported_and_a_weak_real_one_within_two_frames() -> None:
    need = Config().obstacles.min_evidence
    weak = 0.6 * need  # a smear or an incoherent piece: not enough in one frame, enough in two
    once = _gate_run([[_weak(1.0, 4.0, weak)], [], [], []])
    assert all(not obs for obs, _ in once)
    again = _gate_run([[_weak(-0.5, 6.0, weak)], [_weak(-0.5, 5.95, weak)], [_weak(-0.5, 5.9, weak)]])
    assert [len(obs) for obs, _ in again] == [0, 1, 1]
    # a clear face (confidence ~1) is reported in its first frame
    clear = _gate_run([[_weak(0.0, 3.0, 0.97)]])
    assert len(clear[0][0]) == 1


def test_a_pedestrian_is_reported_and_stops_in_its_first_frame_whatever_its_evidence() -> None:
    (obs, stop), = _gate_run([[_weak(0.2, 4.0, 0.1, pedestrian=True)]])
    assert len(obs) == 1 and obs[0].pedestrian and stop
