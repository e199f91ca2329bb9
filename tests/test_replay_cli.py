"""``mowerd replay`` as a user runs it (a real subprocess): bad input, JSON contract, accuracy, depth output."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import MOWERD

from camera.synthetic import Box, Scene, Stone

CONTRACT_KEYS = {"frame", "timestamp_ns", "obstacles", "nearest_m", "stop", "latency_ms"}
OBSTACLE_KEYS = {"id", "distance_m", "bearing_deg", "width_m", "height_m", "bbox", "pedestrian", "confidence"}


def replay(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([MOWERD, "replay", *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory) -> Path:
    """Two 320x200 frames of an empty lawn: cheap to copy and break."""
    from conftest import write_scene_recording

    from camera.synthetic import DEFAULT_MOUNT, oakd_calibration

    out = tmp_path_factory.mktemp("small") / "rec"
    write_scene_recording(out, Scene(mount=DEFAULT_MOUNT), frames=2, calib=oakd_calibration(320, 200))
    return out


def _broken(tmp_path: Path, src: Path, how: str) -> Path:
    rec = tmp_path / "rec"
    shutil.copytree(src, rec)
    left0, right0, left1 = rec / "left" / "000000.png", rec / "right" / "000000.png", rec / "left" / "000001.png"
    if how == "no-calibration":
        (rec / "calibration.json").unlink()
    elif how == "calibration-not-json":
        (rec / "calibration.json").write_text("{ fx: 441 }")
    elif how == "calibration-bad-field":
        data = json.loads((rec / "calibration.json").read_text())
        data["baseline_m"] = -0.075
        (rec / "calibration.json").write_text(json.dumps(data))
    elif how == "left-without-right":
        (rec / "right" / "000001.png").unlink()
    elif how == "right-without-left":
        left1.unlink()
    elif how == "sizes-differ":
        cv2.imwrite(str(right0), np.zeros((100, 160), np.uint8))
    elif how == "size-not-calibration":
        for p in (left0, right0):
            cv2.imwrite(str(p), np.zeros((400, 640), np.uint8))
    elif how == "not-a-png":
        left1.write_bytes(b"this is not an image at all, just text" * 10)
    elif how == "truncated-png":
        data = left1.read_bytes()
        left1.write_bytes(data[: len(data) // 2])
    elif how == "damaged-png":
        data = bytearray(left1.read_bytes())
        data[len(data) // 2] ^= 0xFF
        left1.write_bytes(bytes(data))
    elif how == "16-bit-png":
        cv2.imwrite(str(left0), np.zeros((200, 320), np.uint16))
    elif how == "bad-frames-csv":
        (rec / "frames.csv").write_text("index,timestamp_ns\n0,0\n1,soon\n")
    elif how == "empty-folder":
        shutil.rmtree(rec)
        rec.mkdir()
    elif how == "no-frames":
        for p in list((rec / "left").iterdir()) + list((rec / "right").iterdir()):
            p.unlink()
        (rec / "frames.csv").unlink()
    elif how == "missing-folder":
        shutil.rmtree(rec)
    return rec


BAD_INPUTS = [
    ("no-calibration", "calibration.json: file is missing"),
    ("calibration-not-json", "calibration.json: not valid JSON"),
    ("calibration-bad-field", "calibration.json: field 'baseline_m' must be a positive number"),
    ("left-without-right", "left/000001.png: has no matching"),
    ("right-without-left", "right/000001.png: has no matching"),
    ("sizes-differ", "right/000000.png: image size 160x100 differs from image_size 320x200"),
    ("size-not-calibration", "left/000000.png: image size 640x400 differs from image_size 320x200"),
    ("not-a-png", "left/000001.png: not a readable PNG image"),
    ("truncated-png", "left/000001.png: truncated PNG image"),
    ("damaged-png", "left/000001.png: damaged PNG image"),
    ("16-bit-png", "left/000000.png: must be an 8-bit gray or colour PNG"),
    ("bad-frames-csv", "frames.csv line 3: field 'timestamp_ns' must be a non-negative integer"),
    ("empty-folder", "empty folder"),
    ("no-frames", "empty recording"),
    ("missing-folder", "recording folder does not exist"),
]


@pytest.mark.parametrize(("how", "message"), BAD_INPUTS, ids=[h for h, _ in BAD_INPUTS])
def test_bad_input_exit_2_one_line(tmp_path, small_recording, how, message):
    rec = _broken(tmp_path, small_recording, how)
    r = replay(str(rec), "--json")
    assert r.returncode == 2, r.stderr
    assert r.stdout == ""  # nothing printed before the error
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert lines[0].startswith("mowerd replay: error: ") and message in lines[0]


def test_save_depth_into_a_file_is_refused(tmp_path, small_recording):
    target = tmp_path / "depth"
    target.write_text("not a folder")
    r = replay(str(small_recording), "--save-depth", str(target))
    assert r.returncode == 2 and r.stdout == "" and "--save-depth folder" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def _match(truth, obstacles):
    """The reported obstacle whose bounding box overlaps the truth's most."""
    tx, ty, tw, th = truth.bbox
    best, best_iou = None, 0.0
    for o in obstacles:
        x, y, w, h = o["bbox"]
        ix = max(0, min(tx + tw, x + w) - max(tx, x))
        iy = max(0, min(ty + th, y + h) - max(ty, y))
        inter = ix * iy
        iou = inter / float(tw * th + w * h - inter)
        if iou > best_iou:
            best, best_iou = o, iou
    assert best is not None and best_iou > 0.4, f"{truth.name} not found in {obstacles}"
    return best


def test_json_replay_against_ground_truth(make_recording, tmp_path):
    scene = Scene(
        [
            Box.at_distance(2.5, 0.0, 0.589, 0.40, 0.558, texture="cardboard", name="paper box"),
            Stone(3.6, -0.9, 0.32, 0.28, 0.22, name="stone"),
            Box(5.5, 1.3, 0.5, 0.5, 1.1, texture="brick", name="bin"),
        ]
    )
    rec, truths = make_recording(scene, frames=3, seed=11)
    depth_dir = tmp_path / "depth"
    r = replay(str(rec), "--json", "--save-depth", str(depth_dir))
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 3
    for i, (line, truth) in enumerate(zip(lines, truths, strict=True)):
        obj = json.loads(line)
        assert set(obj) == CONTRACT_KEYS
        assert obj["frame"] == i and obj["timestamp_ns"] == i * 100_000_000
        assert obj["stop"] is False and obj["latency_ms"] > 0
        assert len(obj["obstacles"]) == len(truth.obstacles)
        assert obj["nearest_m"] == pytest.approx(min(o["distance_m"] for o in obj["obstacles"]))
        ids = [o["id"] for o in obj["obstacles"]]
        assert len(set(ids)) == len(ids)
        for t in truth.obstacles:
            o = _match(t, obj["obstacles"])
            assert set(o) == OBSTACLE_KEYS and o["pedestrian"] is False and 0 <= o["confidence"] <= 1
            assert o["distance_m"] == pytest.approx(t.distance_m, rel=0.03), t.name
            assert o["bearing_deg"] == pytest.approx(t.bearing_deg, abs=1.5), t.name
            assert o["width_m"] == pytest.approx(t.width_m, abs=0.1), t.name
            assert o["height_m"] == pytest.approx(t.height_m, abs=0.08), t.name

    # --save-depth: 16-bit millimetres under the frame's file name, 0 where unknown, close to the truth
    names = sorted(p.name for p in depth_dir.iterdir())
    assert names == ["000000.png", "000001.png", "000002.png"]
    depth = cv2.imread(str(depth_dir / "000001.png"), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and depth.shape == (400, 640)
    true_mm = truths[1].depth_m * 1000.0
    # an honest 0 in the textureless sky (beyond a margin along silhouettes, where stereo fattens edges)
    solid = (truths[1].depth_m > 0).astype(np.uint8)
    open_sky = cv2.dilate(solid, np.ones((31, 31), np.uint8)) == 0
    assert open_sky.sum() > 10_000 and np.mean(depth[open_sky] > 0) < 1e-3
    near = (depth > 0) & (true_mm > 0) & (true_mm < 6000)
    assert near.mean() > 0.3
    rel = np.abs(depth[near] / true_mm[near] - 1.0)
    assert np.median(rel) < 0.02


def test_empty_flat_lawn_gives_no_obstacles(empty_recording):
    r = replay(str(empty_recording), "--json")
    assert r.returncode == 0, r.stderr
    objs = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(objs) == 3 and all(o["obstacles"] == [] and o["nearest_m"] is None for o in objs), r.stdout


@pytest.mark.parametrize("scenario", ["slope10", "pitch_err+2", "pitch_err-2"])
def test_sloped_lawn_and_pitch_error_give_no_obstacles(make_recording, scenario):
    rec, _ = make_recording(scenario, frames=2)
    r = replay(str(rec), "--json")
    assert r.returncode == 0, r.stderr
    objs = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(objs) == 2 and all(o["obstacles"] == [] and o["nearest_m"] is None for o in objs), r.stdout


def test_mowable_clutter_is_ignored_but_the_stone_is_not(make_recording):
    rec, truths = make_recording("clutter", frames=2)
    r = replay(str(rec), "--json")
    assert r.returncode == 0, r.stderr
    for line, truth in zip(r.stdout.splitlines(), truths, strict=True):
        obj = json.loads(line)
        (stone,) = [t for t in truth.obstacles if t.name == "stone"]
        assert len(obj["obstacles"]) == 1, obj  # no tuft or twig
        o = _match(stone, obj["obstacles"])
        assert o["distance_m"] == pytest.approx(stone.distance_m, rel=0.03)
        assert o["height_m"] == pytest.approx(stone.height_m, abs=0.05)


def test_readable_output_one_line_per_frame(demo_recording):
    r = replay(str(demo_recording))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 3
    assert all(line.startswith(f"frame {i:4d}") for i, line in enumerate(lines))
    assert all("obstacles, nearest" in line for line in lines)
    with pytest.raises(json.JSONDecodeError):
        json.loads(lines[0])
    first = float(lines[0].split("nearest")[1].split("m:")[0])
    assert math.isfinite(first) and 1.0 < first < 10.0



def test_demo_recording_is_generated_atomically_then_reused(tmp_path, caplog):
    from mowerd.demo import ensure_recording

    rec = tmp_path / "var" / "demo-recording"
    with caplog.at_level("INFO", logger="mowerd.demo"):
        assert ensure_recording(rec, frames=2) == rec
    assert "rendering 2 frames" in caplog.text
    assert sorted(p.name for p in rec.iterdir()) == ["calibration.json", "frames.csv", "left", "right", "truth.json"]
    assert not [p for p in rec.parent.iterdir() if p.name.startswith(".")]  # no temporary left behind
    stamp = (rec / "left" / "000000.png").stat().st_mtime_ns
    caplog.clear()
    with caplog.at_level("INFO", logger="mowerd.demo"):
        ensure_recording(rec, frames=2)
    assert "reusing the recording" in caplog.text
    assert (rec / "left" / "000000.png").stat().st_mtime_ns == stamp
    r = replay(str(rec), "--json")
    assert r.returncode == 0 and len(r.stdout.splitlines()) == 2
