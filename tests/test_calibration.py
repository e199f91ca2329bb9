"""calibration.json parsing (every bad field), saving, and rectification of an unrectified pair."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from camera.calibration import calibration_to_json, load_calibration, save_calibration
from camera.frames import Calibration, Mount, RawStereoCalibration
from camera.mount_geometry import camera_to_ground, mount_from_rotation
from camera.recording import RecordingWriter
from camera.rectify import Rectifier, stereo_rectify
from camera.replay import ReplaySource
from camera.synthetic import Box, Scene, oakd_calibration, render
from mowerd.errors import CalibrationError

RECTIFIED = {
    "image_size": [640, 400],
    "fx": 441.25,
    "fy": 441.25,
    "cx": 319.5,
    "cy": 199.5,
    "baseline_m": 0.075,
    "rectified": True,
    "mount": {"height_m": 0.35, "pitch_deg": 8.0, "roll_deg": -1.5},
}


def _raw_calibration() -> RawStereoCalibration:
    """An OAK-D-like pair with real lens distortion and a slightly rotated right camera."""
    k1 = np.array([[452.0, 0.0, 322.0], [0.0, 451.0, 197.0], [0.0, 0.0, 1.0]])
    k2 = np.array([[449.0, 0.0, 316.0], [0.0, 450.0, 203.0], [0.0, 0.0, 1.0]])
    d1 = np.array([-0.08, 0.03, 0.001, -0.0005, 0.0])
    d2 = np.array([-0.07, 0.025, -0.0008, 0.0004, 0.0])
    r, _ = cv2.Rodrigues(np.array([0.004, -0.012, 0.006]))
    t = np.array([-0.0751, 0.0009, 0.0006])
    return RawStereoCalibration(k1, d1, k2, d2, r, t)


RAW = {
    "image_size": [640, 400],
    "rectified": False,
    "left": {"K": _raw_calibration().left_K.tolist(), "D": _raw_calibration().left_D.tolist()},
    "right": {"K": _raw_calibration().right_K.tolist(), "D": _raw_calibration().right_D.tolist()},
    "R": _raw_calibration().R.tolist(),
    "T": _raw_calibration().T.tolist(),
    "mount": {"height_m": 0.3, "pitch_deg": 10.0, "roll_deg": 0.0},
}


def _write(tmp_path: Path, data: object) -> Path:
    p = tmp_path / "calibration.json"
    p.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return p


def test_rectified_round_trip(tmp_path):
    cal = load_calibration(_write(tmp_path, RECTIFIED))
    assert cal.rectified and cal.image_size == (640, 400)
    assert (cal.fx, cal.fy, cal.cx, cal.cy, cal.baseline_m) == (441.25, 441.25, 319.5, 199.5, 0.075)
    assert cal.mount == Mount(0.35, 8.0, -1.5)
    out = tmp_path / "again.json"
    save_calibration(cal, out)
    assert json.loads(out.read_text()) == RECTIFIED
    assert load_calibration(out) == cal


def test_unrectified_round_trip_gives_rectified_intrinsics(tmp_path):
    cal = load_calibration(_write(tmp_path, RAW))
    assert not cal.rectified and cal.raw is not None
    rect = stereo_rectify(cal.raw, (640, 400))
    assert cal.fx == pytest.approx(rect.fx) and cal.cx == pytest.approx(rect.cx)
    assert cal.baseline_m == pytest.approx(float(np.linalg.norm(RAW["T"])), rel=1e-6)
    out = tmp_path / "again.json"
    save_calibration(cal, out)
    back = json.loads(out.read_text())
    assert back["rectified"] is False and "fx" not in back
    assert np.allclose(back["R"], RAW["R"]) and np.allclose(back["left"]["D"], RAW["left"]["D"])
    again = load_calibration(out)
    assert again.fx == pytest.approx(cal.fx) and again.baseline_m == pytest.approx(cal.baseline_m)


def _set(data: dict, dotted: str, value: object) -> dict:
    d = copy.deepcopy(data)
    keys = dotted.split(".")
    node = d
    for k in keys[:-1]:
        node = node[k]
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return d


_DELETE = object()

BAD_RECTIFIED = [
    ("image_size", _DELETE, "field 'image_size' is missing"),
    ("image_size", [640], "field 'image_size' must be [width, height]"),
    ("image_size", [640, -400], "field 'image_size' must be [width, height]"),
    ("image_size", [640.5, 400], "field 'image_size' must be [width, height]"),
    ("image_size", "640x400", "field 'image_size' must be [width, height]"),
    ("fx", _DELETE, "field 'fx' is missing"),
    ("fx", -441.0, "field 'fx' must be a positive number"),
    ("fx", 0, "field 'fx' must be a positive number"),
    ("fx", "441", "field 'fx' must be a positive number"),
    ("fx", True, "field 'fx' must be a positive number"),
    ("fy", None, "field 'fy' must be a positive number"),
    ("cx", _DELETE, "field 'cx' is missing"),
    ("cx", 700.0, "field 'cx' must lie inside the image"),
    ("cy", "middle", "field 'cy' must be a number"),
    ("cy", -3.0, "field 'cy' must lie inside the image"),
    ("baseline_m", _DELETE, "field 'baseline_m' is missing"),
    ("baseline_m", 0.0, "field 'baseline_m' must be a positive number"),
    ("baseline_m", [0.075], "field 'baseline_m' must be a positive number"),
    ("rectified", "yes", "field 'rectified' must be true or false"),
    ("mount", _DELETE, "field 'mount' is missing"),
    ("mount", [0.35, 8, 0], "field 'mount' must be a JSON object"),
    ("mount.height_m", _DELETE, "field 'mount.height_m' is missing"),
    ("mount.height_m", -0.3, "field 'mount.height_m' must be a positive number"),
    ("mount.pitch_deg", _DELETE, "field 'mount.pitch_deg' is missing"),
    ("mount.pitch_deg", "down", "field 'mount.pitch_deg' must be a number"),
    ("mount.pitch_deg", 95.0, "field 'mount.pitch_deg' must be within"),
    ("mount.roll_deg", None, "field 'mount.roll_deg' must be a number"),
]


@pytest.mark.parametrize(("field", "value", "message"), BAD_RECTIFIED, ids=[f"{f}={v!r}" for f, v, _ in BAD_RECTIFIED])
def test_bad_rectified_fields(tmp_path, field, value, message):
    path = _write(tmp_path, _set(RECTIFIED, field, value))
    with pytest.raises(CalibrationError) as info:
        load_calibration(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and message in text and "\n" not in text


BAD_RAW = [
    ("left", _DELETE, "field 'left' is missing"),
    ("left.K", _DELETE, "field 'left.K' is missing"),
    ("left.K", [[452, 0, 322], [0, 451, 197]], "field 'left.K' must be a 3x3 array of numbers"),
    ("left.K", [[-452, 0, 322], [0, 451, 197], [0, 0, 1]], "field 'left.K' must be a camera matrix"),
    ("right.K", [[452, 0, 322], [0, 451, 197], [0, 0, "1"]], "field 'right.K' must be a 3x3 array of numbers"),
    ("left.D", [0.1, 0.2], "field 'left.D' must be a list of 4 or 5 or 8 or 12 or 14 numbers"),
    ("right.D", _DELETE, "field 'right.D' is missing"),
    ("R", _DELETE, "field 'R' is missing"),
    ("R", [[1, 0, 0], [0, 2, 0], [0, 0, 1]], "field 'R' must be a rotation matrix"),
    ("R", [[1, 0, 0], [0, 1, 0], [0, 0, -1]], "field 'R' must be a rotation matrix"),
    ("T", [0.075, 0, 0], "field 'T' must put the right camera to the right"),
    ("T", [0, 0, 0], "field 'T' must be a non-zero translation"),
    ("T", [-0.075, 0], "field 'T' must be a list of 3 numbers"),
    ("mount.height_m", 0, "field 'mount.height_m' must be a positive number"),
]


@pytest.mark.parametrize(("field", "value", "message"), BAD_RAW, ids=[f"{f}={v!r}" for f, v, _ in BAD_RAW])
def test_bad_unrectified_fields(tmp_path, field, value, message):
    path = _write(tmp_path, _set(RAW, field, value))
    with pytest.raises(CalibrationError) as info:
        load_calibration(path)
    assert str(info.value).startswith(f"{path}: ") and message in str(info.value)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "file is missing"),
        ("{\"fx\": 441,", r"not valid JSON \(line 1"),
        ("[1, 2, 3]", "the top level must be a JSON object"),
        ("", "not valid JSON"),
    ],
)
def test_missing_and_malformed_files(tmp_path, content, message):
    path = tmp_path / "calibration.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(CalibrationError, match=message):
        load_calibration(path)


def _unrectify(img: np.ndarray, k: np.ndarray, d: np.ndarray, r: np.ndarray, p: np.ndarray) -> np.ndarray:
    """What the raw (distorted, unrotated) camera saw, given its rectified image."""
    h, w = img.shape[:2]
    grid = np.stack(np.meshgrid(np.arange(w), np.arange(h)), axis=-1).reshape(-1, 1, 2).astype(np.float64)
    rect_pts = cv2.undistortPoints(grid, k, d, R=r, P=p).reshape(h, w, 2).astype(np.float32)
    return cv2.remap(img, rect_pts[..., 0], rect_pts[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def test_rectifier_recovers_a_distorted_rotated_pair(tmp_path):
    raw = _raw_calibration()
    size = (640, 400)
    rect = stereo_rectify(raw, size)
    mount = Mount(0.3, 10.0, 0.0)
    ideal_cal = Calibration(640, 400, rect.fx, rect.fy, rect.cx, rect.cy, rect.baseline_m, mount)
    scene = Scene([Box.at_distance(2.0, 0.0, 0.6, 0.4, 0.55, texture="brick")], noise_sigma=0.0)
    ideal = render(scene, ideal_cal)
    raw_left = _unrectify(ideal.left, raw.left_K, raw.left_D, rect.R1, rect.P1)
    raw_right = _unrectify(ideal.right, raw.right_K, raw.right_D, rect.R2, rect.P2)

    # the raw left camera is the rectified one turned back by R1: its mount differs a little
    raw_mount, _yaw = mount_from_rotation(camera_to_ground(mount) @ rect.R1, mount.height_m)
    assert abs(raw_mount.pitch_deg - mount.pitch_deg) > 0.1
    cal = Calibration(640, 400, rect.fx, rect.fy, rect.cx, rect.cy, rect.baseline_m, raw_mount, raw)
    rectifier = Rectifier(cal)
    left, right = rectifier.rectify(raw_left, raw_right)
    assert rectifier.rectified_calibration.rectified
    got_mount = rectifier.rectified_calibration.mount
    assert got_mount.pitch_deg == pytest.approx(mount.pitch_deg, abs=0.05)
    assert got_mount.roll_deg == pytest.approx(mount.roll_deg, abs=0.05)
    inner = (slice(40, 360), slice(60, 580))
    blur = lambda img: cv2.GaussianBlur(img.astype(np.float32), (0, 0), 1.0)[inner]  # noqa: E731
    for got, want, before in ((left, ideal.left, raw_left), (right, ideal.right, raw_right)):
        # compared slightly blurred: two bilinear resamplings soften the sharp texture a little
        err = np.abs(blur(got) - blur(want)).mean()
        moved = np.abs(blur(before) - blur(want)).mean()
        assert err < 1.5 and moved > 5 * err
    # the box's rows agree between the views again (epipolar lines are horizontal): same top edge
    x, y, w, h = ideal.truth.obstacles[0].bbox
    prof_l = left[:, x + w // 2].astype(float)
    prof_r = right[:, x + w // 2 - int(round(rect.fx * rect.baseline_m / 2.0))].astype(float)
    assert np.argmax(np.abs(np.diff(prof_l[y - 10 : y + 10]))) == pytest.approx(
        np.argmax(np.abs(np.diff(prof_r[y - 10 : y + 10]))), abs=1
    )

    # the same through a recording: written unrectified, replayed rectified
    out = tmp_path / "raw-recording"
    with RecordingWriter(out, cal) as writer:
        writer.write(type(ideal)(0, 0, raw_left, raw_right, cal))
    assert json.loads((out / "calibration.json").read_text())["rectified"] is False
    src = ReplaySource(out)
    assert src.calibration.rectified
    assert src.calibration.fx == pytest.approx(rect.fx) and src.calibration.baseline_m == pytest.approx(0.0751, abs=2e-4)
    frame = src.read()
    assert frame is not None and frame.calibration.rectified
    assert np.array_equal(frame.left, left) and np.array_equal(frame.right, right)


def test_calibration_json_has_contract_keys():
    cal = oakd_calibration()
    data = calibration_to_json(cal)
    assert set(data) == {"image_size", "fx", "fy", "cx", "cy", "baseline_m", "rectified", "mount"}
    assert set(data["mount"]) == {"height_m", "pitch_deg", "roll_deg"}
    assert math.isclose(data["fx"], 441.25)
