"""``mowerd calibrate-mount`` as a user runs it, on recordings of rendered lawns with a known mount."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest
from conftest import MOWERD
from hil_recording import write_frames

from camera.frames import Mount
from camera.synthetic import Scene, oakd_calibration, render

DATA = Path(__file__).parent / "data"
JSON_KEYS = {"height_m", "pitch_deg", "roll_deg", "frames_used", "spread"}


def _mowerd(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([MOWERD, *args], capture_output=True, text=True, timeout=timeout)


def _calibrate(*args: str) -> subprocess.CompletedProcess[str]:
    return _mowerd("calibrate-mount", *args)


def _assert_mount(found: dict, true: Mount) -> None:
    assert abs(found["height_m"] - true.height_m) <= 0.01
    assert abs(found["pitch_deg"] - true.pitch_deg) <= 0.3
    assert abs(found["roll_deg"] - true.roll_deg) <= 0.3


@pytest.fixture(scope="module")
def misdeclared(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Mount]:
    """An empty lawn seen from 0.45 m, 12 deg down, rolled -1.5 deg; calibration.json says 0.35 m, 8 deg, 0."""
    out = tmp_path_factory.mktemp("mount") / "rec"
    proc = _mowerd("make-recording", str(out), "--scene", "empty", "--frames", "3", "--mount", "0.45,12,-1.5",
                   "--declared-mount", "0.35,8,0")
    assert proc.returncode == 0, proc.stderr
    return out, Mount(0.45, 12.0, -1.5)


def test_json_recovers_the_true_mount_not_the_declared_one(misdeclared):
    rec, true = misdeclared
    assert json.loads((rec / "calibration.json").read_text())["mount"]["pitch_deg"] == 8.0
    proc = _calibrate(str(rec), "--json")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 1
    found = json.loads(lines[0])
    assert set(found) == JSON_KEYS and set(found["spread"]) == {"height_m", "pitch_deg", "roll_deg"}
    assert found["frames_used"] == 3
    _assert_mount(found, true)
    assert all(0 <= v < 0.3 for v in found["spread"].values())


def test_readable_output_names_the_mount_and_the_spread(misdeclared):
    rec, true = misdeclared
    proc = _calibrate(str(rec))
    assert proc.returncode == 0, proc.stderr
    m = re.match(r"height ([\d.]+) m \(spread [\d.]+ cm\), pitch ([-\d.]+) deg \(spread [\d.]+\), "
                 r"roll ([-+\d.]+) deg \(spread [\d.]+\); 3 of 3 frames", proc.stdout)
    assert m, proc.stdout
    _assert_mount({"height_m": float(m[1]), "pitch_deg": float(m[2]), "roll_deg": float(m[3])}, true)


def test_independent_renderer_agrees_with_its_exact_declared_mount():
    proc = _calibrate(str(DATA / "foreign_renders" / "lawn"), "--json")
    assert proc.returncode == 0, proc.stderr
    _assert_mount(json.loads(proc.stdout), Mount(0.32, 9.0, 0.0))


def test_write_config_updates_the_mount_and_keeps_the_comments(misdeclared, tmp_path: Path):
    rec, true = misdeclared
    example = Path(__file__).parents[1] / "systemd" / "mowerd.toml.example"
    cfg = tmp_path / "mowerd.toml"
    shutil.copy(example, cfg)
    proc = _calibrate(str(rec), "--write-config", str(cfg), "--json")
    assert proc.returncode == 0, proc.stderr
    text = cfg.read_text()
    before = example.read_text()
    comments = [line for line in before.splitlines() if line.lstrip().startswith("#")]
    assert comments and all(c in text for c in comments)
    data = tomllib.loads(text)
    cam = data["camera"]
    _assert_mount({"height_m": cam["mount_height_m"], "pitch_deg": cam["mount_pitch_deg"],
                   "roll_deg": cam["mount_roll_deg"]}, true)
    old = tomllib.loads(before)
    assert data["link"] == old["link"] and cam["source"] == old["camera"]["source"]
    # only the three mount lines changed
    changed = [(a, b) for a, b in zip(before.splitlines(), text.splitlines(), strict=True) if a != b]
    assert len(changed) == 3 and all(a.startswith("mount_") for a, _ in changed)
    assert _mowerd("config", "check", str(cfg)).returncode == 0


def test_write_config_creates_a_missing_file(misdeclared, tmp_path: Path):
    rec, true = misdeclared
    cfg = tmp_path / "new.toml"
    assert _calibrate(str(rec), "--write-config", str(cfg)).returncode == 0
    assert abs(tomllib.loads(cfg.read_text())["camera"]["mount_pitch_deg"] - true.pitch_deg) <= 0.3


def _one_line_exit_2(proc: subprocess.CompletedProcess[str], *words: str) -> None:
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert all(w in err[0] for w in words), err[0]


def test_refuses_a_lawn_with_obstacles(demo_recording: Path):
    _one_line_exit_2(_calibrate(str(demo_recording), "--json", "--log-level", "WARNING"), "obstacle", "ground")


def test_refuses_frames_that_disagree(tmp_path: Path):
    """The mount moves between frames (a loose bracket): 0.30 m then 0.40 m high."""
    cal = oakd_calibration(mount=Mount(0.35, 8.0, 0.0))
    mounts = [Mount(0.30, 8.0, 0.0), Mount(0.40, 8.0, 0.0)] * 2
    frames = (render(Scene((), mount=m, seed=i), cal, index=i, timestamp_ns=i * 100_000_000)
              for i, m in enumerate(mounts))
    rec = tmp_path / "loose"
    write_frames(rec, cal, frames)
    _one_line_exit_2(_calibrate(str(rec), "--log-level", "WARNING"), "disagree", "height")


def test_bad_config_file_fails_before_the_fit(misdeclared, tmp_path: Path):
    rec, _ = misdeclared
    cfg = tmp_path / "broken.toml"
    cfg.write_text("[camera\nmount_height_m = 0.3\n")
    _one_line_exit_2(_calibrate(str(rec), "--write-config", str(cfg), "--log-level", "WARNING"), str(cfg), "TOML")
    assert cfg.read_text() == "[camera\nmount_height_m = 0.3\n"


def test_bench_mount_quick_prints_its_table():
    proc = _mowerd("bench", "mount", "--quick", "--log-level", "WARNING")
    assert proc.returncode == 0, proc.stderr
    rows = [line for line in proc.stdout.splitlines() if line.startswith("| 0.")]
    assert len(rows) == 2
    assert "within the targets" in proc.stdout
