"""The field scenes' generator: exact truth under the nuisances, left and right really differ,
a seed names a recording, and the scenes that were there before render as before."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from stereo_truth import away_from_depth_edges, truth_disparity, warp_right_onto_left

from camera.frames import Mount
from camera.mount_geometry import camera_to_ground
from camera.sensor_model import CAMERA_FAULTS, SensorFaults, StereoFaults, draw_faults
from camera.synthetic import (
    AMBIENT,
    DIFFUSE,
    SCENARIOS,
    Box,
    Scene,
    SyntheticSource,
    get_scenario,
    oakd_calibration,
    render,
)

#: what every scene that existed before the field scenes rendered as (2 frames of seed 3 at 160x100, and
#: frame 0 of seed 1 at 640x400 for two of them): block means of the views, the truth's depth and the
#: truth's obstacles (tests/data/old_scene_signatures.json says how it was recorded).  Block means, not a
#: hash of the bytes: the CPU's SIMD paths (numpy's, OpenCV's) round a few pixels differently (the bytes'
#: sha256 recorded on one CI machine did not match on another with the same numpy and OpenCV)
OLD_SCENES = json.loads((Path(__file__).parent / "data" / "old_scene_signatures.json").read_text())
#: a view's block mean may move this much (grey levels) from rounding alone; an obstacle moved by a pixel
#: or a texture changed moves some block by more
VIEW_TOLERANCE = 0.5
DEPTH_TOLERANCE_M = 0.01
#: depth beyond this (the sky, the horizon) is not compared
DEPTH_CLIP_M = 50.0


def _blocks(img: np.ndarray, side: int) -> list[float]:
    h, w = img.shape[:2]
    a = img[: h - h % side, : w - w % side].astype(np.float64)
    a = a.reshape(h // side, side, w // side, side, -1).mean(axis=(1, 3))
    return [round(float(v), 3) for v in a.ravel()]


def _signature(src: SyntheticSource, with_truth: bool, side: int) -> list[dict]:
    frames = []
    for f in src:
        sig: dict = {"left": _blocks(f.left, side), "right": _blocks(f.right, side)}
        if with_truth:
            sig["depth"] = _blocks(np.clip(np.nan_to_num(f.truth.depth_m, posinf=DEPTH_CLIP_M), 0, DEPTH_CLIP_M), side)
            if f.color is not None:
                sig["color"] = _blocks(f.color, side)
            sig["obstacles"] = [[t.name, t.distance_m, t.bearing_deg, t.width_m, t.height_m, list(t.bbox), t.head_visible]
                                for t in f.truth.obstacles]
        frames.append(sig)
    return frames


def old_scene_signatures() -> dict:
    """The signatures as tests/data/old_scene_signatures.json holds them."""
    return {
        "small": {name: _signature(SyntheticSource(name, frames=2, seed=3, width=160, height=100), True, 10)
                  for name in SCENARIOS},
        "full": {name: _signature(SyntheticSource(name, frames=1, seed=1), False, 20) for name in ("demo", "stop")},
    }


def _same_frame(got: dict, want: dict, where: str) -> None:
    assert set(got) == set(want), where
    for key in ("left", "right", "color"):
        if key in want:
            diff = np.abs(np.asarray(got[key]) - np.asarray(want[key]))
            assert diff.max() <= VIEW_TOLERANCE, (where, key, float(diff.max()))
    if "depth" in want:
        diff = np.abs(np.asarray(got["depth"]) - np.asarray(want["depth"]))
        assert diff.max() <= DEPTH_TOLERANCE_M, (where, "depth", float(diff.max()))
    for g, w in zip(got.get("obstacles", []), want.get("obstacles", []), strict=True):
        name, *numbers, bbox, head = w
        assert g[0] == name and g[6] == head, (where, g, w)
        assert g[1:5] == pytest.approx(numbers, abs=1e-6), (where, g, w)
        assert np.abs(np.asarray(g[5]) - np.asarray(bbox)).max() <= 1, (where, g, w)  # a pixel's rounding


def test_the_scenes_from_before_render_as_before():
    assert set(OLD_SCENES["small"]) == set(SCENARIOS)  # a new scene goes into the field families, not here
    got = old_scene_signatures()
    for size in ("small", "full"):
        for name, frames in OLD_SCENES[size].items():
            assert len(got[size][name]) == len(frames)
            for i, (g, w) in enumerate(zip(got[size][name], frames, strict=True)):
                _same_frame(g, w, f"{size} {name} frame {i}")


def test_a_changed_scene_does_not_pass_as_before():
    # the tolerance is rounding's, not a scene's change: the demo scene's frame 0 with its objects 5 cm
    # further to the side
    src = SyntheticSource("demo", frames=1, seed=3, width=160, height=100)
    scene = src.scenario.scene_at(0, src.fps, 3)
    moved = dataclasses.replace(scene, objects=[dataclasses.replace(o, lateral_m=o.lateral_m + 0.05)
                                                if isinstance(o, Box) else o for o in scene.objects])
    want = OLD_SCENES["small"]["demo"][0]
    _same_frame({"left": _blocks(render(scene, src.calibration, index=0, timestamp_ns=0).left, 10)},
                {"left": want["left"]}, "unchanged")
    with pytest.raises(AssertionError):
        _same_frame({"left": _blocks(render(moved, src.calibration, index=0, timestamp_ns=0).left, 10)},
                    {"left": want["left"]}, "moved")


def _camera_point(mount: Mount, ground_xyz: np.ndarray) -> np.ndarray:
    """A ground-frame point in the left camera's frame (x right, y down, z ahead)."""
    return (ground_xyz - np.array([0.0, 0.0, mount.height_m])) @ camera_to_ground(mount)


def _front_m(o: dict) -> float:
    """The box's front face (ground Y) from the truth: bearing = atan2(x_m, front)."""
    return o["distance_m"] if abs(o["bearing_deg"]) < 0.01 else o["x_m"] / np.tan(np.radians(o["bearing_deg"]))


def test_a_box_shows_the_disparity_of_its_truth_distance_through_the_nuisances():
    """The paper's box on the ladder (seed 0 frame 0: the near rung), rendered with its random camera
    (gains, vignetting, defocus, noise, gamma): the shift that best aligns its front face between the
    views is the disparity the truth's distance and lateral position give."""
    src = SyntheticSource("field_ladder", frames=1, seed=0)
    frame = src.read()
    cal = src.calibration
    (box,) = frame.truth.obstacles
    assert box.name == "paper box" and 2.4 < box.distance_m < 2.8
    assert get_scenario("field_ladder").scene_at(0, 10.0, 0).faults is not None
    front = _front_m(box.to_json())
    assert box.distance_m == pytest.approx(np.hypot(max(abs(box.x_m) - box.width_m / 2, 0.0), front))
    centre = np.array([box.x_m, front, box.height_m / 2])  # the front face's centre (flat lawn)
    cam = _camera_point(cal.mount, centre)
    expected_disp = cal.fx * cal.baseline_m / cam[2]
    u = cal.fx * cam[0] / cam[2] + cal.cx
    v = cal.fy * cam[1] / cam[2] + cal.cy
    x, y, w, h = box.bbox
    assert x < u < x + w and y < v < y + h  # the truth's position projects onto the rendered box
    half = min(w, h) // 2 - 4
    patch = frame.left[int(v) - half : int(v) + half, int(u) - half : int(u) + half].astype(np.float32)
    strip = frame.right[int(v) - half : int(v) + half].astype(np.float32)
    score = cv2.matchTemplate(strip, patch, cv2.TM_CCOEFF_NORMED)[0]
    best = int(np.argmax(score))
    a, b, c = score[best - 1], score[best], score[best + 1]
    measured = (int(u) - half) - (best + 0.5 * (a - c) / (a - 2 * b + c))
    assert measured == pytest.approx(expected_disp, abs=0.3)


def test_truth_depth_holds_under_the_nuisances_and_the_backdrop_is_not_an_obstacle():
    """A garden (a wall and hedges 14-19 m ahead): warping the clean render's right view by the truth
    depth gives the left view; the backdrop has depth but is no obstacle of the truth."""
    scene = get_scenario("field_garden").scene_at(0, 10.0, 4)
    cal = oakd_calibration(mount=get_scenario("field_garden").mount_at(4))
    clean = render(dataclasses.replace(scene, faults=None, noise_sigma=0.0), cal)
    noisy = render(scene, cal)
    assert np.array_equal(clean.truth.depth_m, noisy.truth.depth_m)
    assert clean.truth.obstacles == [] and noisy.truth.obstacles == []
    assert any(o.scenery for o in scene.objects)
    d = clean.truth.depth_m
    assert np.count_nonzero((d > 13.0) & (d < 21.0)) > 2000  # the backdrop is in view
    disp = truth_disparity(d, cal)
    errors = []
    for off in (0.0, 1.0):
        warped, mx = warp_right_onto_left(clean.right, disp, off)
        valid = (d > 0) & (mx > 2) & away_from_depth_edges(disp, 1.0)
        errors.append(float(np.abs(warped - clean.left)[valid].mean()))
    assert errors[0] < 1.0 and errors[1] > 2.5 * errors[0]


def test_the_faulty_rig_differs_between_left_and_right_as_specified():
    """``field_faults``: the right view, warped onto the left by the truth disparity, is 12 % brighter
    in the middle and relatively darker in the corners (its vignetting is stronger); the noise is
    sigma 4 (the residual of the two views against the clean render)."""
    fam = get_scenario("field_faults")
    scene = fam.scene_at(1, 10.0, 2)
    assert scene.faults == CAMERA_FAULTS
    cal = oakd_calibration(mount=fam.mount_at(2))
    linear = dataclasses.replace(scene, faults=dataclasses.replace(CAMERA_FAULTS, noise_sigma_dn=0.0), seed=1)
    f = render(linear, cal)
    d = f.truth.depth_m
    hgt, wid = d.shape
    warped, mx = warp_right_onto_left(f.right, truth_disparity(d, cal))
    ratio = cv2.blur(warped, (15, 15)) / np.maximum(cv2.blur(f.left.astype(np.float32), (15, 15)), 1.0)
    ok = (d > 0) & (mx > 20)
    middle = ok.copy()
    middle[: hgt // 3] = middle[2 * hgt // 3 :] = False
    middle[:, : wid // 3] = middle[:, 2 * wid // 3 :] = False
    corner = ok.copy()
    corner[: 2 * hgt // 3] = False
    corner[:, wid // 5 : 4 * wid // 5] = False
    assert np.median(ratio[middle]) == pytest.approx(1.12, abs=0.03)
    assert np.median(ratio[corner]) < np.median(ratio[middle]) - 0.08
    noisy = render(dataclasses.replace(scene, seed=1), cal)
    residual = noisy.left.astype(np.float32) - f.left.astype(np.float32)
    assert float(np.std(residual[hgt // 2 :])) == pytest.approx(4.0, rel=0.15)


def test_drawn_cameras_differ_left_to_right_and_cover_the_ranges():
    cams = [draw_faults(np.random.default_rng(k)) for k in range(200)]
    for c in cams:
        assert c.left != c.right
        assert 0.85 <= c.left.gain <= 1.15 and 0.85 <= c.right.gain <= 1.15
        assert 0.5 <= c.noise_sigma_dn <= 6.0
    sigmas = [c.noise_sigma_dn for c in cams]
    assert min(sigmas) < 1.0 and max(sigmas) > 5.5
    assert any(c.jpeg_quality for c in cams) and any(not c.jpeg_quality for c in cams)
    assert any(c.motion_blur_px >= 1 for c in cams) and any(c.gamma < 0.9 for c in cams)


def test_sensor_noise_is_shot_plus_read_and_the_pipeline_steps_show():
    rng = np.random.default_rng(0)
    flat = np.full((200, 300), 128.0, np.float32)
    cam = StereoFaults(noise_sigma_dn=3.0, read_share=0.25)
    assert float(cam.apply(flat, 0, rng).std()) == pytest.approx(3.0, rel=0.05)
    dark = float(cam.apply(flat / 4, 0, rng).std())
    bright = float(cam.apply(flat * 1.5, 0, rng).std())
    assert dark < 2.2 < 3.3 < bright  # shot noise grows with the light
    texture = cv2.resize(rng.uniform(40, 200, (50, 75)).astype(np.float32), (300, 200))
    plain = StereoFaults(noise_sigma_dn=0.0).apply(texture, 0, rng).astype(np.float32)
    jpeg = StereoFaults(noise_sigma_dn=0.0, jpeg_quality=20).apply(texture, 0, rng).astype(np.float32)
    assert 0.5 < float(np.abs(jpeg - plain).mean()) < 10.0
    soft = StereoFaults(right=SensorFaults(defocus_px=1.5), noise_sigma_dn=0.0)
    sharp_l, soft_r = soft.apply(texture, 0, rng), soft.apply(texture, 1, rng)
    lap = [float(cv2.Laplacian(im.astype(np.float32), cv2.CV_32F).std()) for im in (sharp_l, soft_r)]
    assert lap[1] < 0.6 * lap[0]
    gamma = StereoFaults(noise_sigma_dn=0.0, gamma=2.0).apply(flat, 0, rng)
    assert int(gamma[0, 0]) == round(255 * (128 / 255) ** 0.5)


def test_a_seed_names_a_recording():
    a = list(SyntheticSource("field_terrain", frames=2, seed=7))
    b = list(SyntheticSource("field_terrain", frames=2, seed=7))
    c = SyntheticSource("field_terrain", frames=2, seed=8)
    for fa, fb in zip(a, b, strict=True):
        assert np.array_equal(fa.left, fb.left) and np.array_equal(fa.right, fb.right)
        assert fa.truth.obstacles == fb.truth.obstacles
    assert a[1].truth.obstacles and a[1].truth.obstacles[0].name == "carton"
    assert not np.array_equal(a[0].left, c.read().left)
    assert get_scenario("field_terrain").mount_at(7) != get_scenario("field_terrain").mount_at(8)


def test_cast_shadows_darken_only_the_ground_away_from_the_sun():
    cal = oakd_calibration(mount=Mount(0.35, 8.0))
    box = Box.at_distance(3.0, 0.0, 0.6, 0.4, 0.6)
    sun = np.array([-0.6, -0.3, 0.5]) / np.linalg.norm([-0.6, -0.3, 0.5])  # low, behind and left
    lit = render(Scene([box], noise_sigma=0.0, sun_direction=tuple(sun)), cal)
    shaded = render(Scene([box], noise_sigma=0.0, sun_direction=tuple(sun), shadows=True), cal)
    assert np.array_equal(lit.truth.depth_m, shaded.truth.depth_m)
    assert lit.truth.obstacles == shaded.truth.obstacles
    darker = shaded.left.astype(int) < lit.left.astype(int) - 3
    x, y, w, h = lit.truth.obstacles[0].bbox
    assert not darker[y : y + int(0.7 * h), x : x + w].any()  # the box itself is shaded as before
    ys, xs = np.nonzero(darker)
    assert len(xs) > 400
    assert np.median(xs) > x + w  # the shadow falls to the right, away from the sun
    assert not darker[:, : x + w // 2].any()
    ratio = np.median(shaded.left[darker] / np.maximum(lit.left[darker], 1))
    assert ratio == pytest.approx(AMBIENT / (AMBIENT + DIFFUSE * sun[2]), abs=0.03)


def test_make_recording_writes_the_truth_in_the_foreign_renders_format(tmp_path):
    from mowerd.cli import main

    out = tmp_path / "ladder"
    assert main(["make-recording", str(out), "--scene", "field_ladder", "--frames", "2", "--seed", "3"]) == 0
    truth = json.loads((out / "truth.json").read_text())
    assert len(truth) == 2 and len(list((out / "left").iterdir())) == 2
    direct = list(SyntheticSource("field_ladder", frames=2, seed=3))
    for frame_truth, frame in zip(truth, direct, strict=True):
        assert [set(o) for o in frame_truth] == [
            {"distance_m", "width_m", "height_m", "x_m", "bearing_deg", "pedestrian"}
        ]
        (o,) = frame_truth
        assert o["distance_m"] == pytest.approx(frame.truth.obstacles[0].distance_m)
        assert o["width_m"] == pytest.approx(0.589) and o["height_m"] == pytest.approx(0.558)
        # the distance is to the footprint's nearest point, the bearing to its front edge's middle
        assert o["distance_m"] == pytest.approx(np.hypot(max(abs(o["x_m"]) - o["width_m"] / 2, 0.0), _front_m(o)))
    cal = json.loads((out / "calibration.json").read_text())
    assert cal["mount"]["pitch_deg"] == get_scenario("field_ladder").mount_at(3).pitch_deg


def test_the_field_scenes_are_frame_sources_too():
    from camera.source import open_source

    src = open_source("synthetic:field_empty?frames=1&seed=2&width=160&height=100")
    frame = src.read()
    assert frame is not None and frame.left.shape == (100, 160) and frame.truth.obstacles == []
    assert frame.calibration.mount == get_scenario("field_empty").mount_at(2)
    assert src.read() is None
