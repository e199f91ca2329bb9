"""Obstacles on rendered scenes against the renderer's exact ground truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bench.accuracy import match
from bench.foreign import paper_error
from camera.frames import Calibration, Mount, StereoFrame
from camera.synthetic import Box, Scene, SceneObject, Stone, get_scenario, oakd_calibration, render
from mowerd.config import Config
from perception.depth import DepthMap, FaceFit, PlaneModel, StereoDepth
from perception.depth_jumps import discontinuities, far_side_of_jumps
from perception.face_spans import span_matches_pair, spans_one_face
from perception.geometry import GroundPlane, back_project
from perception.ground_contact import foot_disparity, forward_per_depth, ground_disparity
from perception.noise import noise_sigma
from perception.obstacles import (
    ObstacleExtractor,
    face_silhouette,
    inner_edge_at_own_depth,
    obstacle_mask,
    slant_field,
)
from perception.pipeline import Perception
from perception.result import FrameResult

MOUNT = Mount(0.35, 8.0, 0.0)


def _run(objects: tuple[SceneObject, ...], seed: int, mount: Mount = MOUNT, **scene: object):  # type: ignore[no-untyped-def]
    calib = oakd_calibration(mount=mount)
    frame = render(Scene(objects, seed=seed, **scene), calib)  # type: ignore[arg-type]
    res: FrameResult = Perception(Config(), calib).process(frame)
    assert frame.truth is not None
    return frame.truth.obstacles, res


@pytest.mark.parametrize("distance,lateral", [(2.154, 0.0), (4.088, -0.6), (6.021, 0.45)])
def test_paper_box_distance_size_and_bearing(distance: float, lateral: float) -> None:
    truths, res = _run((Box.at_distance(distance, lateral, 0.589, 0.4, 0.558, texture="cardboard"),), seed=5)
    ob = match(res.obstacles, truths[0])
    assert ob is not None
    t = truths[0]
    # well inside the paper's floor (distance error < 5 %, size error < 6 cm); bench/accuracy.py has the rest
    assert abs(ob.distance_m - t.distance_m) / t.distance_m < 0.015
    assert abs(ob.width_m - t.width_m) < 0.04
    assert abs(ob.height_m - t.height_m) < 0.04
    assert ob.bearing_deg == pytest.approx(t.bearing_deg, abs=1.0)
    assert ob.bearing_min_deg < t.bearing_deg < ob.bearing_max_deg
    assert 0.0 < ob.confidence <= 1.0
    assert len(res.obstacles) == 1


@pytest.mark.parametrize("texture", ["cardboard", "brick", "flat"])
@pytest.mark.parametrize("distance,lateral", [(3.5, -1.0), (3.5, 1.0), (5.0, -1.3)])
def test_a_box_off_to_one_side_is_as_wide_as_its_front_face(texture: str, distance: float, lateral: float) -> None:
    # 15-16 degrees off the heading the camera sees the box's side that faces the heading, 0.4 m deep behind
    # its front face; measured at the front face's depth that side's far end lies nearer the heading than
    # it is, and the box came out 5-9 cm too wide (on the field scenes' tuning seeds, the width error's
    # median grew from +1 cm within 4 degrees of the heading to +6 cm beyond 10)
    tex = _flat(90) if texture == "flat" else texture
    truths, res = _run((Box.at_distance(distance, lateral, 0.589, 0.4, 0.558, texture=tex),), seed=3)
    ob = match(res.obstacles, truths[0])
    assert ob is not None and len(res.obstacles) == 1
    assert abs(ob.width_m - 0.589) < 0.03
    assert ob.lateral_m == pytest.approx(lateral, rel=0.04)  # the paper's distance error at most


def test_only_the_inner_edge_of_a_thing_to_one_side_moves_to_its_own_depth() -> None:
    # left of the heading the inner edge is the right one; a reading 10 % farther puts it 10 % farther out
    assert inner_edge_at_own_depth(-1.6, -0.9, 6.6, 6.0) == (-1.6, pytest.approx(-0.99))
    assert inner_edge_at_own_depth(0.9, 1.6, 6.6, 6.0) == (pytest.approx(0.99), 1.6)
    # a reading nearer than the face's moves nothing (a side is never nearer than the front), nor does
    # anything move on a thing across the heading, whose sides the camera cannot see
    assert inner_edge_at_own_depth(-1.6, -0.9, 6.6, 7.0) == (-1.6, -0.9)
    assert inner_edge_at_own_depth(-0.3, 0.3, 6.6, 6.0) == (-0.3, 0.3)


@pytest.mark.parametrize("texture", ["hedge", "cardboard"])
def test_a_wall_along_the_path_is_an_obstacle_at_its_nearest_point(texture: str) -> None:
    # a wall 1 m tall beside the path (1 m to the right, 2 m ahead, 8 m long), seen along its side: its
    # disparity falls across the view, so no one reading matches all of it; at its median reading the
    # images matched no better than elsewhere, and the wall was dropped as a mismatch (so were a parked
    # car and a noise barrier on real KITTI street photographs); its readings' local means (slant_field)
    # are what the images match
    wall = Box(6.0, 1.0, 0.2, 8.0, 1.0, texture=texture, name="wall")
    truths, res = _run((wall,), seed=3, mount=Mount(0.35, 8.0, 0.0))
    t = truths[0]
    found = [ob for ob in res.obstacles if ob.bearing_min_deg - 6.0 < t.bearing_deg and ob.bearing_deg > 5.0]
    assert len(found) == 1, res.obstacles
    ob = found[0]
    # its near end: within the paper's error on the far side (the safe side is nearer: SGBM's window
    # fattens the end against the lawn behind it)
    assert -0.08 < (ob.distance_m - t.distance_m) / t.distance_m < 0.02
    assert abs(ob.height_m - t.height_m) < 0.06
    assert ob.confidence >= 0.9


_SLANT_HALF = 16  # half of obstacles._SLANT_WINDOW_PX (31) and a pixel


def test_the_slant_field_is_a_slanted_blobs_readings_without_their_noise() -> None:
    rng = np.random.default_rng(4)
    h, w = 60, 200
    ramp = np.tile(np.linspace(40.0, 12.0, w), (h, 1))  # a wall along the path: 40 px near, 12 px far
    noisy = (ramp + rng.normal(0.0, 0.4, (h, w))).astype(np.float32)
    ok = np.ones((h, w), dtype=bool)
    ok[:, 90:95] = False  # a few columns without a reading
    field = slant_field(noisy, ok)
    assert field is not None
    inner = (slice(20, 40), slice(40, 160))  # a window inside the blob: the local means follow the ramp
    away = np.abs(np.arange(40, 160) - 92) > _SLANT_HALF
    assert np.abs(field[inner][:, away] - ramp[inner][:, away]).max() < 0.1
    # beside the columns without a reading the window's mean leans to the side that has them
    assert np.abs(field[inner] - ramp[inner]).max() < 0.5
    # a face across the view (one reading and its noise) and a blob narrower than two windows are not slanted
    flat = (25.0 + rng.normal(0.0, 0.4, (h, w))).astype(np.float32)
    assert slant_field(flat, ok) is None
    assert slant_field(noisy[:, :50], ok[:, :50]) is None


def test_twenty_centimetre_stone_and_trash_can_are_found() -> None:
    stone = Stone(3.5, -0.5, 0.30, 0.30, 0.20, name="stone")
    can = Box.at_distance(8.0, 1.2, 0.5, 0.5, 1.1, texture="plastic", name="trash can")
    truths, res = _run((stone, can), seed=6)
    assert len(truths) == 2
    for t in truths:
        ob = match(res.obstacles, t)
        assert ob is not None, t.name
        assert abs(ob.distance_m - t.distance_m) / t.distance_m < 0.05, t.name
        assert abs(ob.height_m - t.height_m) < 0.15 * t.height_m, t.name


def test_overlapping_objects_at_different_ranges_are_split() -> None:
    near = Box.at_distance(2.5, -0.25, 0.5, 0.3, 0.4, texture="cardboard", name="near")
    far = Box.at_distance(5.0, 0.15, 0.8, 0.3, 0.8, texture="brick", name="far")
    truths, res = _run((near, far), seed=7)
    found = {t.name: match(res.obstacles, t) for t in truths}
    assert found["near"] is not None and found["far"] is not None
    assert found["near"] is not found["far"]
    assert found["near"].distance_m == pytest.approx(2.5, rel=0.03)
    assert found["far"].distance_m == pytest.approx(5.0, rel=0.05)


def _flat(grey: int) -> np.ndarray:
    """A painted surface: one grey level (the renderer's noise is all its texture)."""
    return np.full((32, 32), grey, np.uint8)


@pytest.mark.parametrize("grey,distance", [(90, 2.5), (90, 5.0), (160, 2.5), (160, 5.0)])
def test_a_flat_painted_box_is_one_obstacle(grey: int, distance: float) -> None:
    # SGBM matches only the flat face's two vertical edges; measured apart they were two thin obstacles
    # (4-6 cm wide) 7-17 % too near; joined (spans_one_face), the face refinement sees the whole face
    box = Box.at_distance(distance, 0.3, 0.589, 0.4, 0.558, texture=_flat(grey))
    truths, res = _run((box,), seed=2)
    assert len(res.obstacles) == 1
    ob = match(res.obstacles, truths[0])
    assert ob is not None
    assert abs(ob.width_m - 0.589) < 0.06
    assert abs(ob.distance_m - truths[0].distance_m) / truths[0].distance_m < 0.05


@pytest.mark.parametrize("grey", [90, 160])
def test_two_flat_posts_with_the_lawn_between_stay_two_obstacles(grey: int) -> None:
    posts = (Box.at_distance(3.0, -0.4, 0.1, 0.1, 0.558, texture=_flat(grey), name="left"),
             Box.at_distance(3.0, 0.4, 0.1, 0.1, 0.558, texture=_flat(grey), name="right"))
    truths, res = _run(posts, seed=4)
    found = [match(res.obstacles, t) for t in truths]
    assert found[0] is not None and found[1] is not None and found[0] is not found[1]
    assert all(o.width_m < 0.2 for o in res.obstacles)


def _rendered(family: str, seed: int, frame: int) -> tuple[Calibration, StereoFrame]:
    """A field scene's frame as ``bench field`` renders it, and the calibration its seed declares."""
    scenario = get_scenario(family)
    calib = oakd_calibration(mount=scenario.mount_at(seed))
    return calib, render(scenario.scene_at(frame, 10.0, seed), calib, 2)


@pytest.mark.parametrize("family,seed,frame", [("field_empty", 6, 4), ("field_empty", 6, 1), ("field_terrain", 2, 2)])
def test_a_backdrop_matched_too_near_needs_more_evidence(family: str, seed: int, frame: int) -> None:
    # field scenes of tuning seeds (bench/splits.py) with nothing on the lawn, where a hedge or a wall behind
    # it, matched at a wrong disparity, hovered 5-10 m in front of the mower as an obstacle of confidence
    # 0.95-0.99, reported in its first frame; a farther disparity matches those pixels as well
    # (ObstacleExtractor._matched_farther), so its depth is suspect: half the confidence, and one frame is
    # no longer enough evidence (obstacles.min_evidence)
    calib, f = _rendered(family, seed, frame)
    assert f.truth is not None and f.truth.obstacles == []
    assert Perception(Config(), calib).process(f).obstacles == []


@pytest.mark.parametrize("family,seed,frame", [("field_ladder", 34, 0), ("field_garden", 55, 5)])
def test_a_box_standing_on_the_lawn_does_not_hover_and_is_reported_in_its_first_frame(
    family: str, seed: int, frame: int
) -> None:
    # field scenes of seeds in neither split (found when the right view's order was checked on seeds 30-59):
    # a box 2.7 m ahead on a quiet camera (sigma 0.8-3.8), in the resolved range. Its refined face is the
    # blob's interior eroded by 7 px, so the face's lowest points were 9.7 cm above the ground, over the
    # 8.9 cm its height error and SGBM's window allow at 2.7 m: it "hovered", a farther disparity matched it
    # as well, its confidence was halved and it waited for a second sighting. The erosion's depth is allowed
    # for now (ObstacleExtractor._hovers): reported at once, at full confidence
    truth, found, _ = _the_truth_as_found(family, seed, frame)
    assert 2.6 < truth.distance_m < 2.8
    assert found is not None and found.confidence > 0.9
    assert abs(found.distance_m - truth.distance_m) < 0.05


@pytest.mark.parametrize("family,seed,frame", [("field_terrain", 18, 1), ("field_ladder", 3, 1), ("field_ladder", 20, 2),
                                               ("field_ladder", 8, 2)])
def test_a_face_the_photometric_silhouette_cannot_separate_is_as_wide_as_its_edges(
    family: str, seed: int, frame: int
) -> None:
    # field scenes of tuning seeds: a refined face whose photometric silhouette is not decisive beside its
    # background (a weak texture, a soft camera) took its width from SGBM's mask, 12-26 cm too wide; its
    # silhouette edges, found about the fitted face's disparity, now give its columns
    truth, found, _ = _the_truth_as_found(family, seed, frame)
    assert abs(found.width_m - truth.width_m) <= 0.06, found.width_m
    assert abs(found.height_m - truth.height_m) <= 0.08, found.height_m


@pytest.mark.parametrize("sigma", [2.0, 4.0, 6.0])
def test_noise_alone_puts_almost_none_of_a_uniform_background_on_a_face(sigma: float) -> None:
    # a uniform sky seen by both views with the frame's noise, and a face's reading of 6.5 px (5 m) over it:
    # the face and the sky match every pixel alike, so the pixels the silhouette gives the face are the
    # noise's doing. With the margin at 3 sd of the difference noise makes of the two errors, 1.3-1.9 % of
    # them (the frame's estimate reads this noise 16 % low); a fixed margin of 1 grey level gave the face
    # 10-13 % at sigma 2, 25-36 % at 4 and 30-47 % at 6
    calib = oakd_calibration(mount=MOUNT)
    rng = np.random.default_rng(7)
    left, right = (np.clip(np.rint(170.0 + rng.normal(0.0, sigma, (calib.height, calib.width))), 0, 255).astype(np.uint8)
                   for _ in range(2))
    fit = FaceFit(PlaneModel(320.0, 30.0), np.array([0.0, 0.0, 6.5]), 320.0, 30.0, rms=0.0, inliers=0)
    region = (200, 5, 440, 60)  # above the horizon of the camera pitched 8 degrees: the background is the sky
    sil_l, sil_r, _ = face_silhouette(left, right, fit, GroundPlane.from_mount(calib.mount), calib, region, 0.0,
                                      noise_sigma(left))
    assert sil_l.mean() < 0.025 and sil_r.mean() < 0.025, (sil_l.mean(), sil_r.mean())


@pytest.mark.parametrize("family,seed,frame", [("field_faults", 6, 3), ("field_faults", 4, 3)])
def test_a_face_before_a_uniform_background_in_a_noisy_camera_is_as_wide_as_the_face(
    family: str, seed: int, frame: int
) -> None:
    # field scenes of tuning seeds: the paper's box 5.3-5.5 m ahead of the faulty rig (noise 4, right gain
    # +12 %, a soft lens), before the sky and a shadowed lawn.  There the face and the background match a
    # pixel about as well, and a fixed margin of 1 grey level between the two errors left the pixels beside
    # the face to the noise: 7-8 cm too wide.  The margin is now 3 sd of what the frame's own noise makes of
    # the errors' difference (face_silhouette)
    truth, found, _ = _the_truth_as_found(family, seed, frame)
    assert abs(found.width_m - truth.width_m) < 0.045, found.width_m
    assert abs(found.height_m - truth.height_m) < 0.04, found.height_m


@pytest.mark.parametrize("family,seed,frame", [("field_faults", 17, 1), ("field_empty", 13, 1), ("field_empty", 25, 2)])
def test_a_repetitive_backdrop_matched_a_period_too_near_is_no_obstacle(family: str, seed: int, frame: int) -> None:
    # field scenes of tuning seeds (bench/splits.py): a picket fence or a lattice panel 14-19 m behind the lawn
    # was matched a period too near and reported 1.8-6.9 m away, hovering level with the camera (confidence
    # 0.9-1.0, in every frame of the recording); its cost curve has another minimum as deep as SGBM's
    # (perception/cost_curve.py distinctness 0.0-0.25), so nothing in the images places it there, and its
    # geometry says it cannot stand there.  (Farther readings of the same backdrop, 5.6-9.8 m away, whose
    # minimum is more distinct, are judged by where they meet the ground: the test below)
    calib, f = _rendered(family, seed, frame)
    assert f.truth is not None
    found = Perception(Config(), calib).process(f).obstacles
    false = [o for o in found if all(match([o], t) is None for t in f.truth.obstacles)]
    assert [o for o in false if o.distance_m < 5.0] == []


@pytest.mark.parametrize("family,seed,frame", [("field_faults", 17, 2), ("field_empty", 13, 2), ("field_terrain", 14, 0)])
def test_a_backdrop_matched_too_near_beyond_the_resolved_range_floats_and_is_no_obstacle(
    family: str, seed: int, frame: int
) -> None:
    # field scenes of tuning seeds (bench/splits.py): a fence, a hedge or a wall 14-19 m behind the lawn,
    # matched too near, was reported 5.6-10.6 m away, beyond the range the frame resolves the height band to
    # (2-5.2 m), where the hover test's height error lets any blob stand and SGBM left the lawn below it
    # unmatched.  Its lowest rows meet the ground 4.8-11 depth jumps farther than its reading
    # (ObstacleExtractor._floats_beyond_range); the faulty rig's box in the same frame is still found
    _only_the_truth_is_found(family, seed, frame)


def test_a_box_seen_only_by_its_top_beyond_the_resolved_range_is_still_found() -> None:
    # a field scene of seed 42 (in neither split; looked at when the rule was made): a box 7.4 m ahead in a
    # garden, beyond the range the frame resolves (4.5 m).  SGBM matched only its top 13 rows; its lower part
    # is as grey as its top (56 and 55 grey levels, noise 2.2), so the image below the blob continues its
    # face, and the blob that floats 8 jumps above its foot is kept (ObstacleExtractor._floats_beyond_range).
    # The recording's frames in turn, as bench field runs them: the frame's ground fit and range follow the
    # frames before it
    perception = None
    for i in range(6):
        calib, f = _rendered("field_garden", 42, i)
        perception = perception or Perception(Config(), calib)
        found = perception.process(f).obstacles
    assert f.truth is not None
    (truth,) = f.truth.obstacles
    assert match(found, truth) is not None


def test_a_floating_edge_strip_of_a_standing_box_stays_part_of_it() -> None:
    # a field scene of a tuning seed: the paper's box 4.25 m ahead, 1.3 m to the left, beyond the range the
    # frame resolves (2 m).  Its lower part is as grey as the lawn, so its right edge strip ends above the
    # horizon and floats (ObstacleExtractor._floats_beyond_range), while the rest of the box reaches lower:
    # the strip is a fragment of a standing obstacle (fragments_of_standing), and the box keeps its width
    # (without the strip 0.52 m of 0.589)
    truth, found, _ = _the_truth_as_found("field_ladder", 28, 2)
    assert abs(found.width_m - truth.width_m) < 0.04, found.width_m


@pytest.mark.parametrize("family,seed,frame", [("field_ladder", 1, 3), ("field_ladder", 11, 3), ("field_faults", 9, 3),
                                               ("field_ladder", 13, 4)])
def test_a_flat_face_whose_fit_misses_its_silhouette_edges_stands_at_the_nearer_edge(
    family: str, seed: int, frame: int
) -> None:
    # field scenes of tuning seeds: the paper's box 9.4-10.8 m ahead, its face too flat for SGBM's windows, so
    # its silhouette edges were located (perception.silhouette_edges).  The face's fit read it 5.7-10.9 % off,
    # outside the edges' two readings, and the edges' middle did not place it either (SGBM's own reading did
    # not side with them).  A face's disparity lies between its edges': the nearer edge's reading places it
    # within the paper's error at its distance, and its width within 6 cm
    truth, found, _ = _the_truth_as_found(family, seed, frame)
    assert abs(found.distance_m - truth.distance_m) <= paper_error(truth.distance_m) * truth.distance_m, found.distance_m
    assert abs(found.width_m - truth.width_m) <= 0.06, found.width_m


def test_the_foot_disparity_is_where_a_blob_would_stand_with_its_lowest_points_in_the_height_band() -> None:
    # a blob whose lowest rows end on the ground row of 4 m (level camera 0.4 m up): with no blur allowed
    # its foot is the ground's disparity there, raised by the band (a point 5 cm up on that ray stands at
    # h / (h - 0.05) of the ground's disparity); a few columns reaching 6 rows lower (the 90th percentile
    # of the columns) set it, a column that ends higher does not
    calib = oakd_calibration(mount=Mount(0.4, 0.0, 0.0))
    plane = GroundPlane.from_mount(calib.mount)
    fb = calib.fx * calib.baseline_m
    row = calib.cy + calib.fy * 0.4 / 4.0
    sub = np.zeros((80, 40), dtype=bool)
    y0 = int(round(row)) - 79
    sub[:, :] = True
    sub[60:, :10] = False  # a column whose foot has no depth ends 20 rows higher
    box = (300, y0, 40, 80)
    g = float(ground_disparity(np.array([320.0]), np.array([y0 + 79 + 0.5]), plane, calib, 0.0)[0])
    assert g == pytest.approx(fb / 4.0, rel=0.02)
    assert foot_disparity(sub, box, plane, calib, 0.0, 0.05) == pytest.approx(g * 0.4 / 0.35, rel=0.01)
    deeper = np.vstack([sub, np.zeros((6, 40), dtype=bool)])
    deeper[80:, 32:] = True  # a fifth of the columns reach 6 rows lower
    lower = float(ground_disparity(np.array([320.0]), np.array([y0 + 85 + 0.5]), plane, calib, 0.0)[0])
    assert foot_disparity(deeper, (300, y0, 40, 86), plane, calib, 0.0, 0.05) == pytest.approx(lower * 0.4 / 0.35, rel=0.02)
    # above the horizon there is no ground to stand on
    assert foot_disparity(sub, (300, 20, 40, 80), plane, calib, 0.0, 0.05) == 0.0


def _depth_with(
    calib: Calibration, plane: GroundPlane, distance_m: float, parts: list[tuple[int, int, float, float]]
) -> DepthMap:
    """A depth map of the flat ground with a fronto-parallel face ``distance_m`` ahead made of ``parts``
    (column range, heights above the ground from .. to, metres)."""
    h, w = calib.height, calib.width
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    disp = ground_disparity(uu, vv, plane, calib, 0.0)
    disp[~np.isfinite(disp)] = 0.0
    d_o = calib.fx * calib.baseline_m / distance_m
    contact = calib.cy + calib.fy * calib.mount.height_m / distance_m  # level camera: the row of its foot
    for x0, x1, lo, hi in parts:
        top, bottom = int(contact - calib.fy * hi / distance_m), int(contact - calib.fy * lo / distance_m)
        disp[top:bottom, x0:x1] = d_o
    disp = disp.astype(np.float32)
    z = np.where(disp > 0, calib.fx * calib.baseline_m / np.maximum(disp, 1e-6), 0.0).astype(np.float32)
    return DepthMap(disp, z)


def test_a_thing_wider_above_than_at_its_foot_stands_where_a_floating_one_does_not() -> None:
    # a post under a traffic light or a sign (KITTI 2015 frame 46: a pole 7.2 m away under its lights was
    # dropped): the ground behind shows below the wide head, but the post's columns reach down to where
    # the ground is at the thing's own reading; the same head with no post floats, a mismatch
    calib = oakd_calibration(mount=Mount(0.4, 0.0, 0.0))
    plane = GroundPlane.from_mount(calib.mount)
    cfg = Config()
    extractor = ObstacleExtractor(cfg.obstacles, cfg.ground, cfg.depth, calib)
    post, head = (316, 326, 0.0, 1.2), (260, 380, 1.2, 1.7)
    standing = extractor.extract(_depth_with(calib, plane, 4.0, [post, head]), plane)
    assert len(standing) == 1 and standing[0].distance_m == pytest.approx(4.0, rel=0.03)
    assert extractor.extract(_depth_with(calib, plane, 4.0, [head]), plane) == []


@pytest.mark.parametrize("family,seed,frame", [("field_empty", 13, 3), ("field_empty", 47, 4), ("field_ladder", 38, 3)])
def test_a_blob_whose_foot_stands_at_a_farther_reading_the_images_match_as_well_is_no_obstacle(
    family: str, seed: int, frame: int
) -> None:
    # field scenes, of a tuning seed (13, bench/splits.py) and of seeds in neither split (47, 38): a hedge or
    # a picket fence behind the lawn matched a period too near, 9.2-11.9 m away, beyond the range the frame
    # resolves (3.8-6 m), where the frame's height error lets any blob "stand"; but the blob's lowest columns
    # meet the ground at a disparity 1.4-2.3 px farther than its reading, and a reading there matches within
    # a seventh of its own margin (ObstacleExtractor._stands_farther): no obstacle (each was reported in
    # its first frame before)
    f, found = _field_frame(family, seed, frame)
    false = [o for o in found if all(match([o], t) is None for t in f.truth.obstacles)]
    assert false == []


@pytest.mark.parametrize("texture,distance_m,mount", [("brick", 2.0, Mount(1.2, 0.0, 0.0)),
                                                     ("cardboard", 2.0, Mount(1.2, 0.0, 0.0)),
                                                     ("brick", 2.5, Mount(1.5, 0.0, 0.0))])
def test_a_box_cut_off_by_the_lower_edge_of_a_high_camera_is_reported(
    texture: str, distance_m: float, mount: Mount
) -> None:
    # a camera 1.2-1.5 m up and level (a street rig's geometry: the real KITTI photographs of bench street)
    # sees the ground from 2.6-3.3 m on, so a box 0.8 x 1.0 m (0.6 x 0.56) standing 2-2.5 m ahead fills the
    # image's lower edge and its foot is out of view. The ground seen below its ragged side columns (beside
    # it, farther) made it "float" (ObstacleExtractor._floats), and it was dropped: a box 2 m ahead not
    # reported. Where the foot is out of view the ground-contact tests have nothing to say
    width, height = (0.8, 1.0) if distance_m < 2.2 else (0.6, 0.56)
    truth, found = _found_alone(mount, Box.at_distance(distance_m, 0.0, width, 0.5, height, texture=texture), seed=1)
    assert truth.bbox[1] + truth.bbox[3] >= _IMAGE_ROWS  # cut off by the lower edge
    assert abs(found.distance_m - distance_m) / distance_m < 0.02
    assert abs(found.width_m - width) < 0.06


@pytest.mark.parametrize("distance_m,mount", [(0.6, Mount(0.35, 0.0, 0.0)), (0.52, MOUNT)])
def test_a_close_brick_face_is_as_wide_as_its_sides_not_its_mortar_lines(distance_m: float, mount: Mount) -> None:
    # a brick box 0.6 m wide half a metre ahead fills most of the view: its middle is as flat as the
    # texture veto calls flat (whole bricks), so its silhouette edges were looked for, and two vertical
    # mortar lines 0.23-0.29 m apart, as clear a step in both views as its sides, were taken for them: the
    # box measured 0.23-0.29 m wide. SGBM matched the face well past those lines (ObstacleExtractor._bounding)
    truth, found = _found_alone(mount, Box.at_distance(distance_m, 0.0, 0.6, 0.5, 0.56, texture="brick"), seed=1)
    assert abs(found.distance_m - distance_m) < 0.02
    assert abs(found.width_m - 0.6) < 0.06


@pytest.mark.parametrize("mount", [MOUNT, Mount(0.5, 15.0, 0.0)])
def test_a_dark_flat_box_close_ahead_of_a_pitched_camera_stands_on_its_foot(mount: Mount) -> None:
    # a dark plastic box (hardly any texture: SGBM matches its sides and a few lines of its reflection) 0.9 m
    # ahead of a camera pitched down 8-15 degrees: its face reads 33.3 px at its foot and 38.7 at its top
    # (the 15 degree mount), so at its median reading (37) its contact row lay 25 rows below its foot, the
    # lawn in front of it showed "through" there (ObstacleExtractor._ground_shows_through) and it was
    # dropped: nothing reported 0.9 m ahead. The contact gap is now that of an upright face at the blob's
    # forward distance (contact_gap, forward_per_depth)
    truth, found = _found_alone(mount, Box.at_distance(0.9, 0.0, 0.6, 0.4, 0.56, texture="plastic"), seed=3)
    assert abs(found.distance_m - 0.9) / 0.9 < 0.03
    assert abs(found.width_m - 0.6) < 0.06


def test_a_thin_flat_post_ahead_of_a_level_camera_is_not_taken_for_something_overhead() -> None:
    # a plastic post (8 cm square, 1 m tall, hardly any texture) 2.5 m ahead of a level camera 0.35 m up: its
    # refined face was a patch of its middle, 0.63-0.77 m up, and its lowest point, taken there, put it above
    # the mower's top: dropped as overhead, nothing reported. The points that agree with its face's model
    # reach 8 cm above the lawn
    truth, found = _found_alone(Mount(0.35, 0.0, 0.0), Box.at_distance(2.5, 0.0, 0.08, 0.08, 1.0, texture="plastic"), seed=5)
    assert abs(found.distance_m - truth.distance_m) / truth.distance_m < 0.02
    assert abs(found.width_m - truth.width_m) < 0.06


@pytest.mark.parametrize("family,seed,frame", [("field_empty", 28, 0), ("field_terrain", 14, 3)])
def test_a_backdrop_beyond_the_resolved_range_is_overhead_by_its_refined_face(family: str, seed: int, frame: int) -> None:
    # field scenes of tuning seeds (bench/splits.py): a backdrop matched too near, 9.1 and 10.7 m away in
    # frames that resolve the height band to 3 and 2.75 m, whose refined face is above the mower's top; the
    # points that agree with its face's model reach 0.45 and 0.23 m by their height error alone, so the
    # overhead test takes them only within the range the frame resolves (with them it was reported)
    _only_the_truth_is_found(family, seed, frame)


def test_a_flat_box_seen_by_its_side_face_close_ahead_of_a_level_camera_is_reported() -> None:
    # a plastic box (30 cm wide, 40 deep, 56 tall, hardly any texture) 1.2 m ahead and 0.4 m to the right of a
    # level camera: SGBM matched its side face (20.5-27.6 px over 30 columns) and one 6 px strip of its front
    # face's far side; at one disparity the images match the side face no better than anywhere else, so it was
    # dropped, the strip too small for the area threshold: nothing reported 1.2 m ahead. The upright face its
    # readings fit is supported (ObstacleExtractor._angled_readings): the box is reported 1.36 m away (its
    # nearest corner 1.23 m; the side face's far end is 1.62 m)
    truth, found = _found_alone(Mount(0.35, 0.0, 0.0), Box.at_distance(1.2, 0.4, 0.3, 0.4, 0.56, texture="plastic"), seed=3)
    assert truth.distance_m <= found.distance_m < 1.15 * truth.distance_m


def test_an_upright_face_reads_less_at_its_foot_than_at_its_top_under_a_pitched_camera() -> None:
    # forward_per_depth: the face 0.9 m ahead of a camera 0.5 m up pitched 15 degrees, its foot on the ground
    # and its top 0.56 m up, read as the pinhole geometry says (z = forward cos p + drop sin p)
    calib = oakd_calibration(mount=Mount(0.5, 15.0, 0.0))
    plane = GroundPlane.from_mount(calib.mount)
    fb = calib.fx * calib.baseline_m
    p = np.radians(15.0)
    for drop in (0.5, 0.5 - 0.56):  # below the camera: the foot, then the top
        z = 0.9 * np.cos(p) + drop * np.sin(p)
        v = calib.cy + calib.fy * (drop * np.cos(p) - 0.9 * np.sin(p)) / z
        got = fb / 0.9 * float(forward_per_depth(np.array([calib.cx]), np.array([v]), plane, calib)[0])
        assert got == pytest.approx(fb / z, rel=1e-6)


def test_a_thin_post_of_no_texture_close_ahead_is_reported() -> None:
    # a dark plastic post 8 cm wide 0.8 m ahead: SGBM matches its two silhouette edges, which are joined as
    # one flat face, but the blob's core (the strips eroded by SGBM's fattening) is the post's flat interior,
    # whose cost curve matches every disparity alike: "no support", and the post was dropped. A flat face's
    # evidence is at its edges (ObstacleExtractor._edges_support), for this test as for the support test
    truth, found = _found_alone(MOUNT, Box.at_distance(0.8, 0.0, 0.08, 0.08, 1.0, texture="plastic"), seed=5)
    assert abs(found.distance_m - 0.8) / 0.8 < 0.03
    assert abs(found.width_m - 0.08) < 0.03


def test_a_low_flat_box_close_ahead_passes_the_area_threshold_by_its_outline() -> None:
    # a dark plastic box 40 x 15 cm, 0.8 m ahead and 0.3 m to the left: SGBM matches its two vertical edges,
    # joined as one face, whose own pixels cover 0.004 m^2 of its 0.06: under the 0.01 m^2 threshold, it was
    # dropped. The threshold is on the blob's convex hull, as the paper has it
    truth, found = _found_alone(MOUNT, Box.at_distance(0.8, -0.3, 0.4, 0.3, 0.15, texture="plastic"), seed=5)
    assert abs(found.distance_m - truth.distance_m) / truth.distance_m < 0.03
    assert abs(found.width_m - 0.4) < 0.06


_IMAGE_ROWS = oakd_calibration().image_size[1]


def _found_alone(mount: Mount, obj: SceneObject, seed: int):  # type: ignore[no-untyped-def]
    """One object rendered alone for a camera on ``mount``: (its truth, the obstacle found for it, which must
    be found)."""
    calib = oakd_calibration(mount=mount)
    frame = render(Scene((obj,), seed=seed), calib)
    assert frame.truth is not None
    (truth,) = frame.truth.obstacles
    found = match(Perception(Config(), calib).process(frame).obstacles, truth)
    assert found is not None
    return truth, found


def _field_frame(family: str, seed: int, frame: int):  # type: ignore[no-untyped-def]
    calib, f = _rendered(family, seed, frame)
    assert f.truth is not None
    return f, Perception(Config(), calib).process(f).obstacles


def _only_the_truth_is_found(family: str, seed: int, frame: int) -> None:
    """A field frame's obstacles: every one in the truth found, no other."""
    f, found = _field_frame(family, seed, frame)
    false = [o for o in found if all(match([o], t) is None for t in f.truth.obstacles)]
    assert false == []
    assert all(match(found, t) is not None for t in f.truth.obstacles)


def _the_truth_as_found(family: str, seed: int, frame: int):  # type: ignore[no-untyped-def]
    """A field frame with one obstacle in the truth: (the truth, the obstacle found for it, every obstacle
    found); the truth must be found."""
    f, found = _field_frame(family, seed, frame)
    (truth,) = f.truth.obstacles
    ob = match(found, truth)
    assert ob is not None
    return truth, ob, found


@pytest.mark.parametrize("family,seed,frame", [("field_terrain", 29, 1), ("field_terrain", 29, 3), ("field_terrain", 2, 3)])
def test_a_blob_whose_foot_shows_the_lawn_behind_it_is_no_obstacle(family: str, seed: int, frame: int) -> None:
    # field scenes of tuning seeds (bench/splits.py): a hedge or a wall behind the lawn matched too near was
    # reported 1.9-5.1 m away (confidence 0.96-1.0), hovering, with no depth below it; between its lowest
    # pixels and the row where the ground reaches its range the images match the lawn's own disparity, row
    # by row, better than the blob's (ObstacleExtractor._ground_shows_through)
    _only_the_truth_is_found(family, seed, frame)


@pytest.mark.parametrize("family,seed,frame", [("field_empty", 15, 0), ("field_garden", 4, 2), ("field_ladder", 21, 3)])
def test_compression_blocks_matched_in_a_flat_sky_are_no_obstacle(family: str, seed: int, frame: int) -> None:
    # field scenes of tuning seeds (bench/splits.py) from JPEG cameras (quality 36 and 73): the sky's and a
    # backdrop's compression blocks, different in the two views, were matched into blobs reported 6 m
    # away (confidence 0.75-0.89); at their reading the images match barely better than at a typical
    # disparity (CostCurve.support 0.9-0.95, where every box standing on the tuning lawns is under 0.65);
    # in ladder 21 frame 3 (JPEG 52) a 1 m blob of the sky and a tree 8.7 m away whose noise steps passed as a
    # flat face's silhouette edges: at those edges too the images barely prefer its reading
    _only_the_truth_is_found(family, seed, frame)


def test_a_slanted_faint_face_seen_only_at_its_edges_is_one_obstacle() -> None:
    # a tuning field scene (ladder seed 24, frame 0, noise sigma 5): the paper's box turned to the camera at
    # 2.64 m, its face too faint for SGBM but for its two edges, which stand at two depths (2.74 and 2.93 m);
    # measured apart they were two thin obstacles, one of them a false one; the images match the span between
    # them as the slanted surface joining them (span_matches_pair), so they are one face
    truth, ob, found = _the_truth_as_found("field_ladder", 24, 0)
    assert len(found) == 1
    assert abs(ob.distance_m - truth.distance_m) / truth.distance_m < 0.03
    assert abs(ob.width_m - truth.width_m) < 0.1


@pytest.mark.parametrize("family,seed,frame", [("field_faults", 21, 1), ("field_faults", 19, 3), ("field_ladder", 24, 4)])
def test_a_lone_edge_strip_without_a_face_model_is_placed_where_the_images_match_it(family: str, seed: int, frame: int) -> None:
    # tuning field scenes (noise sigma 4-5, the faulty rig in two): the paper's box seen only along one edge,
    # a strip a few SGBM windows wide that no face model fits; its distance was the 2nd percentile of SGBM's
    # per-pixel distances, their noise: 23 %, 14 % and 19 % too near (5.62 m for 7.32). Its cost curve's
    # minimum places it (CostCurve.own_px), and the median of its pixels, moved there, is its distance
    truth, ob, _ = _the_truth_as_found(family, seed, frame)
    assert abs(ob.distance_m - truth.distance_m) / truth.distance_m < 0.08


@pytest.mark.parametrize("family,seed,frame", [("field_terrain", 14, 1), ("field_terrain", 23, 3)])
def test_the_lawn_far_beyond_the_resolved_range_does_not_widen_an_obstacle(family: str, seed: int, frame: int) -> None:
    # tuning field scenes (sloped lawns, cartons at 3.5 and 4.4 m): the lawn beside the carton, where its
    # own height scatter reaches into the band, joined the carton's mask and widened it by 49 and 44 cm; a
    # pixel now joins the mask only 2 sd of the frame's height error at its range above the ground
    # (ground.mask_floor_sigmas, obstacle_mask)
    truth, ob, _ = _the_truth_as_found(family, seed, frame)
    assert abs(ob.width_m - truth.width_m) < 0.3
    assert abs(ob.distance_m - truth.distance_m) / truth.distance_m < 0.05


def test_a_span_matches_the_pair_only_where_the_images_show_the_surface_joining_them() -> None:
    rng = np.random.default_rng(5)
    h, w, d = 80, 200, 10.0
    left = np.full((h, w), 200.0)
    left[10:70, 40:60] = left[10:70, 140:160] = 60.0  # two posts, their insides flat
    face = left.copy()  # ... or one board, its face with a faint texture of its own
    face[10:70, 40:160] = 90.0 + 6.0 * cv2.GaussianBlur(rng.normal(0.0, 4.0, (60, 120)), (0, 0), 1.0)
    disparity = np.zeros((h, w), np.float32)
    disparity[10:70, 40:60] = disparity[10:70, 140:160] = d
    a, b = (40, 10, 20, 60), (140, 10, 20, 60)

    def views(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xs = np.arange(w, dtype=np.float64)
        right = np.stack([np.interp(xs + d, xs, row) for row in img])  # everything at the posts' disparity
        return (np.clip(img + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8),
                np.clip(right + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8))

    def no_ground(ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
        return np.zeros(ys.shape)

    board_l, board_r = views(face)
    assert span_matches_pair(board_l, board_r, disparity, a, b, d, d, 40, no_ground)
    posts_l, posts_r = views(left)  # a flat sky between them matches every disparity alike
    assert not span_matches_pair(posts_l, posts_r, disparity, a, b, d, d, 40, no_ground)


def test_spans_one_face_needs_a_flat_span_unlike_the_background_and_at_no_other_depth() -> None:
    rng = np.random.default_rng(0)
    gray = np.clip(rng.normal(200.0, 2.0, (60, 100)), 0, 255).astype(np.uint8)  # a flat sky
    disparity = np.zeros((60, 100), np.float32)
    a, b = (30, 10, 5, 40), (65, 10, 5, 40)  # two edges, 30 px apart, the same rows
    disparity[10:50, 30:35] = disparity[10:50, 65:70] = 8.0
    # the sky seen between two posts looks like their outside: two objects
    assert not spans_one_face(gray, disparity, a, b, 8.0, 0.5, 2.0)
    # a face of its own between them (another grey level, as flat as the noise): one face
    face = gray.copy()
    face[10:50, 35:65] = np.clip(rng.normal(120.0, 2.0, (40, 30)), 0, 255).astype(np.uint8)
    assert spans_one_face(face, disparity, a, b, 8.0, 0.5, 2.0)
    # ... unless something is seen between them at another depth
    behind = disparity.copy()
    behind[10:50, 40:60] = 3.0
    assert not spans_one_face(face, behind, a, b, 8.0, 0.5, 2.0)
    # ... or the span is textured (a hedge or a trunk, not a flat face)
    textured = face.copy()
    textured[10:50, 35:65] = rng.integers(60, 180, (40, 30)).astype(np.uint8)
    assert not spans_one_face(textured, disparity, a, b, 8.0, 0.5, 2.0)
    # ... or the two share too few rows to be the edges of one face
    assert not spans_one_face(face, disparity, a, (65, 35, 5, 15), 8.0, 0.5, 2.0)


def test_a_textured_face_is_one_where_both_views_show_its_outer_silhouette_edges() -> None:
    # a box with mortar lines (its span is not flat) against a bright sky, 8 px of disparity, the right
    # camera's gain 12 % higher: SGBM matched only the two edge strips, at 7.6 and 8.4 px
    rng = np.random.default_rng(2)
    sky = np.full((60, 120), 200.0)

    def face_at(shift: int, gain: float) -> np.ndarray:
        img = sky.copy()
        img[10:50, 40 - shift : 80 - shift] = 100.0
        for line in (42, 43):  # mortar lines, two columns in every four
            img[10:50, line - shift : 80 - shift : 4] = 75.0
        return np.clip(gain * img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)

    left, right = face_at(0, 1.0), face_at(8, 1.12)
    disparity = np.zeros((60, 120), np.float32)
    a, b = (40, 10, 6, 40), (74, 10, 6, 40)
    disparity[10:50, 40:46], disparity[10:50, 74:80] = 7.6, 8.4
    # the left view alone cannot tell the textured span from a hedge seen between two posts
    assert not spans_one_face(left, disparity, a, b, 8.0, 0.9, 2.0)
    # the two views show the face's two silhouette edges at the pair's outer sides: one face
    assert spans_one_face(left, disparity, a, b, 8.0, 0.9, 2.0, right)
    # ... unless what is seen between them stands at another depth (a hedge behind two posts)
    behind = disparity.copy()
    behind[10:50, 50:70] = 3.0
    assert not spans_one_face(left, behind, a, b, 8.0, 0.9, 2.0, right)
    # ... or the right view shows no such edges where the left one has them (a mismatch)
    assert not spans_one_face(left, disparity, a, b, 8.0, 0.9, 2.0, np.full_like(right, 200))


def test_a_face_like_the_background_beside_it_is_closed_by_its_top_edge() -> None:
    rng = np.random.default_rng(1)

    def noisy(img: np.ndarray) -> np.ndarray:
        return np.clip(img + rng.normal(0, 3.0, img.shape), 0, 255).astype(np.uint8)

    scene = np.full((60, 100), 200.0)  # a bright sky down to row 20, a dark lawn below
    scene[20:] = 60.0
    disparity = np.zeros((60, 100), np.float32)
    a, b = (30, 10, 5, 40), (65, 10, 5, 40)  # two edges, rows 10-50
    disparity[10:50, 30:35] = disparity[10:50, 65:70] = 8.0
    face = scene.copy()
    face[10:50, 30:70] = 60.0  # a dark face as dark as the lawn beside it, its top against the sky
    # the lawn beside the pair looks like the span, but the face's top edge runs across the span and
    # stops with it: one face
    assert spans_one_face(noisy(face), disparity, a, b, 8.0, 0.5, 3.0)
    # ... also when one edge's strip is cut short below (its lower part as dark as the lawn beside it):
    # the two share the face's top
    assert spans_one_face(noisy(face), disparity, (30, 10, 5, 22), b, 8.0, 0.5, 3.0)
    # two posts with the sky and the lawn seen between them: the sky's edge lies 10 rows below their tops
    posts = scene.copy()
    posts[10:50, 30:35] = posts[10:50, 65:70] = 60.0
    assert not spans_one_face(noisy(posts), disparity, a, b, 8.0, 0.5, 3.0)
    # two posts whose tops meet the horizon: the edge between them runs on beside them
    level = np.full((60, 100), 200.0)
    level[10:] = 60.0
    assert not spans_one_face(noisy(level), disparity, a, b, 8.0, 0.5, 3.0)
    # a slanted crest behind two lawn blobs: the edge runs on beside them a row or two lower
    crest = np.full((60, 100), 200.0)
    for x in range(100):
        crest[10 + x // 25 :, x] = 60.0
    assert not spans_one_face(noisy(crest), disparity, a, b, 8.0, 0.5, 3.0)


def test_a_face_whose_edge_strip_is_cut_short_above_is_one_where_both_views_show_its_outer_edges() -> None:
    # a flat dark face (grey 60) with a dark hedge beside its upper left (as dark as the face), a bright
    # wall beside its upper right, a lawn (150) below row 35, 8 px of disparity: SGBM matched the left
    # edge only where the lawn is beside it (rows 35-50) and the right edge all the way up (held-out
    # field_faults seed 107 frame 0: the box was reported as its 6 cm right strip, 59 cm wide)
    rng = np.random.default_rng(3)

    def view(shift: int) -> np.ndarray:
        img = np.full((60, 120), 150.0)
        img[:35, : 70 - shift] = 60.0  # the hedge, left of the face's right edge
        img[:35, 70 - shift :] = 200.0  # the wall, right of it
        img[10:50, 30 - shift : 70 - shift] = 60.0
        return np.clip(img + rng.normal(0, 3.0, img.shape), 0, 255).astype(np.uint8)

    left, right = view(0), view(8)
    disparity = np.zeros((60, 120), np.float32)
    a, b = (30, 35, 5, 15), (65, 10, 5, 40)
    disparity[35:50, 30:35] = disparity[10:50, 65:70] = 8.0
    # the two meet the lawn in one row, the span between them is flat and unlike the lawn beside the
    # pair, and both views show the face's silhouette edges at the pair's outer sides: one face
    assert spans_one_face(left, disparity, a, b, 8.0, 0.5, 3.0, right)
    # ... not with the left view alone (a fragment at a thing's foot shares its row too)
    assert not spans_one_face(left, disparity, a, b, 8.0, 0.5, 3.0)
    # ... nor where the right view shows no such edges (a mismatch)
    assert not spans_one_face(left, disparity, a, b, 8.0, 0.5, 3.0, np.full_like(right, 150))
    # two posts with the lawn seen between them in the rows they share: the span looks like their outside
    posts_l, posts_r = left.copy(), right.copy()
    posts_l[35:50, 36:64] = posts_r[35:50, 28:56] = 150
    assert not spans_one_face(posts_l, disparity, a, b, 8.0, 0.5, 3.0, posts_r)
    # ... and two strips whose feet are rows apart (one hovering above the other's foot) share no foot
    assert not spans_one_face(left, disparity, (30, 25, 5, 15), b, 8.0, 0.5, 3.0, right)


def test_a_dark_box_whose_left_edge_shows_only_against_the_lawn_is_one_obstacle() -> None:
    # a field scene of a tuning seed (bench/splits.py), a noisy camera (sigma 3.2) resolving 2 m: a dark box
    # before a dark hedge, its left edge matched only where the lawn is beside it, its lit right edge all
    # the way up; it was the 2 cm right strip (7.34 m) and a false 6 cm one at 7.02 m
    truth, ob, found = _the_truth_as_found("field_faults", 29, 1)
    assert len(found) == 1
    assert abs(ob.width_m - truth.width_m) < 0.06
    assert abs(ob.distance_m - truth.distance_m) / truth.distance_m < 0.05


@pytest.mark.parametrize("family,seed,frame", [("field_faults", 26, 3), ("field_faults", 25, 0)])
def test_a_dark_box_before_a_dark_background_is_one_obstacle(family: str, seed: int, frame: int) -> None:
    # field scenes of tuning seeds (bench/splits.py), noisy faulty rigs (sigma 4): SGBM matched only the
    # flat dark box's two vertical edges, and the background beside it (a shadowed lawn, a dark brick wall)
    # looked like its face, so the two edges were two thin obstacles (6-10 cm wide; in 25 f0 the edges read
    # 6.04 and 6.22 m); the box's top edge against the sky closes the span (top_edge_closes)
    f, found = _field_frame(family, seed, frame)
    (truth,) = f.truth.obstacles
    assert len(found) == 1
    assert abs(found[0].width_m - truth.width_m) < 0.06
    assert abs(found[0].distance_m - truth.distance_m) / truth.distance_m < 0.05


@pytest.mark.parametrize(
    "name,scene,true_mount",
    [
        ("flat", {}, MOUNT),
        ("slope 5", {"ground_slope_deg": 5.0}, MOUNT),
        ("slope 10", {"ground_slope_deg": 10.0}, MOUNT),
        ("side slope 5", {"ground_slope_deg": 5.0, "ground_slope_dir_deg": 90.0}, MOUNT),
        ("pitch +2", {}, Mount(0.35, 10.0)),
        ("pitch -2", {}, Mount(0.35, 6.0)),
    ],
)
def test_empty_lawn_gives_no_obstacles(name: str, scene: dict[str, float], true_mount: Mount) -> None:
    calib = oakd_calibration(mount=MOUNT)  # the mount the perception believes
    frame = render(Scene((), mount=true_mount, seed=len(name), **scene), calib)  # type: ignore[arg-type]
    res = Perception(Config(), calib).process(frame)
    assert res.obstacles == [], name
    assert res.confident


@pytest.mark.parametrize("mount", [Mount(0.25, 0.0), Mount(0.5, 15.0)])
def test_other_mounts_empty_and_with_a_box(mount: Mount) -> None:
    truths, res = _run((Box.at_distance(3.0, 0.2, 0.4, 0.3, 0.3, texture="cardboard"),), seed=8, mount=mount)
    assert len(res.obstacles) == 1
    ob = match(res.obstacles, truths[0])
    assert ob is not None and ob.distance_m == pytest.approx(truths[0].distance_m, rel=0.02)


def test_cuts_at_the_mask_pixels_are_those_of_the_full_image() -> None:
    rng = np.random.default_rng(4)
    d = rng.uniform(3.0, 30.0, (60, 80)).astype(np.float32)
    d[rng.random(d.shape) < 0.2] = 0.0
    full = discontinuities(d, 0.08, 0.5)
    assert 0 < full.sum() < full.size  # random disparities: many jumps, not everywhere
    ys, xs = np.nonzero(rng.random(d.shape) < 0.3)
    np.testing.assert_array_equal(far_side_of_jumps(d, ys, xs, 0.08, 0.5), full[ys, xs])
    # the border counts as unknown: a pixel there is cut only by its real neighbours
    edge = np.zeros((1, 3), dtype=np.float32) + np.array([[9.0, 5.0, 5.0]], dtype=np.float32)
    assert discontinuities(edge, 0.08, 0.5).tolist() == [[False, True, False]]


def test_obstacle_mask_from_depth_matches_the_points_height_band() -> None:
    calib = oakd_calibration(mount=MOUNT)
    frame = render(Scene((Box(3.0, 0.2, 0.6, 0.4, 0.5), Stone(6.0, -0.8, 0.3, 0.3, 0.2)), seed=5), calib)
    assert frame.right_gray is not None
    cfg = Config()
    depth = StereoDepth(cfg.depth, calib).compute(frame.left_gray, frame.right_gray)
    plane = GroundPlane.from_mount(MOUNT)
    fwd, right, h = plane.ground_coordinates(back_project(depth.depth_m, calib))
    want = depth.valid & (h > cfg.ground.min_height_m) & (h < cfg.ground.max_height_m)
    want &= (fwd > 0) & (np.hypot(fwd, right) < cfg.obstacles.max_distance_m)
    got = obstacle_mask(depth, plane, calib, cfg.ground, cfg.obstacles).astype(bool)
    assert want.sum() > 500  # the box and the stone stand in the band
    # float32 rounding may flip a pixel lying exactly on a band edge, no more
    assert (got != want).sum() <= max(2, want.sum() // 1000)


def test_discontinuities_mark_the_far_side() -> None:
    d = np.full((5, 8), 10.0, dtype=np.float32)
    d[:, 4:] = 5.0  # a jump of 50 %
    d[0, 0] = 0.0  # unknown: never a cut
    cut = discontinuities(d, 0.08, 0.5)
    assert cut[:, 4].all() and not cut[:, 3].any() and cut.sum() == 5
    smooth = np.tile(np.linspace(10, 9, 8, dtype=np.float32), (5, 1))
    assert not discontinuities(smooth, 0.08, 0.5).any()


def test_1280x800_with_half_size_sgbm_measures_a_far_box() -> None:
    cfg = Config()
    cfg.depth.sgbm_downscale = 2
    calib = oakd_calibration(1280, 800, mount=MOUNT)
    frame = render(Scene((Box.at_distance(9.084, 0.3, 0.589, 0.4, 0.558, texture="cardboard"),), seed=9), calib)
    res = Perception(cfg, calib).process(frame)
    assert frame.truth is not None
    t = frame.truth.obstacles[0]
    ob = match(res.obstacles, t)
    assert ob is not None
    assert abs(ob.distance_m - t.distance_m) / t.distance_m < 0.019  # the moonshot at 5 m holds at 9 m
    assert abs(ob.width_m - t.width_m) < 0.05 and abs(ob.height_m - t.height_m) < 0.05


@pytest.mark.parametrize("family,seed,frame", [("field_ladder", 6, 3), ("field_faults", 21, 1), ("field_terrain", 27, 3)])
def test_a_flat_face_matched_at_one_side_only_is_as_wide_as_its_two_sides(family: str, seed: int, frame: int) -> None:
    # field scenes of tuning seeds (bench/splits.py): a box of no texture against a backdrop about as dark
    # as it, where SGBM matched one vertical side only (or each side as its own blob), was reported 0.12-0.19
    # m wide (0.5-0.59 m in the truth), and the second strip as a false obstacle beside it; across the flat
    # face, both views show its other side at the strip's disparity (silhouette_edges.lone_edge_face): the
    # width spans the two, and so does the image box, which joins the strips into one obstacle
    truth, ob, found = _the_truth_as_found(family, seed, frame)
    assert ob.width_m == pytest.approx(truth.width_m, abs=0.06)
    assert len(found) == 1
