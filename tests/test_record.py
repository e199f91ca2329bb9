"""``mowerd record``: the recording replays bit-for-bit; refuses a non-empty folder; SIGINT and a full disk stop cleanly."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import MOWERD
from depthai_fake import World

from camera.depthai_source import DepthAISource
from camera.replay import ReplaySource
from camera.source import open_source
from camera.synthetic import SyntheticSource
from mowerd.config import Config
from mowerd.record_cmd import Recorder

SMALL = "width=160&height=100&supersample=1"


def run(*argv: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([MOWERD, *argv], capture_output=True, text=True, timeout=timeout)


def rows(rec: Path) -> list[str]:
    return (rec / "frames.csv").read_text().splitlines()[1:]


def test_record_synthetic_then_replay_is_bit_for_bit(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    r = run("record", "--camera", f"synthetic:demo?{SMALL}&seed=3", "--out", str(out), "--frames", "4")
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""
    original = list(SyntheticSource.from_spec(f"demo?{SMALL}&seed=3"))[:4]
    replayed = list(ReplaySource(out))
    assert len(replayed) == 4
    for a, b in zip(original, replayed, strict=True):
        assert a.timestamp_ns == b.timestamp_ns
        assert a.left.dtype == b.left.dtype and np.array_equal(a.left, b.left)
        assert b.right is not None and np.array_equal(a.right, b.right)
    assert replayed[0].calibration == original[0].calibration
    # and the command line reads it: one JSON object per frame, with the recorded timestamps
    r = run("replay", str(out), "--json")
    assert r.returncode == 0, r.stderr
    objs = [json.loads(line) for line in r.stdout.splitlines()]
    assert [o["timestamp_ns"] for o in objs] == [f.timestamp_ns for f in original]


def test_seconds_counts_the_source_timestamps(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    r = run("record", "--camera", f"synthetic:empty?{SMALL}&fps=10", "--out", str(out), "--seconds", "0.5")
    assert r.returncode == 0, r.stderr
    assert [row.split(",")[1] for row in rows(out)] == [str(i * 100_000_000) for i in range(5)]


def test_refuses_a_non_empty_folder(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    out.mkdir()
    (out / "notes.txt").write_text("field day 1\n")
    r = run("record", "--camera", f"synthetic:demo?{SMALL}", "--out", str(out), "--frames", "1")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"mowerd record: error: {out}: exists and is not an empty folder (refusing to overwrite a recording)"
    ]
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_sigint_stops_cleanly_and_the_recording_replays(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    proc = subprocess.Popen(
        [MOWERD, "record", "--camera", f"synthetic:demo?{SMALL}&frames=0", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not ((out / "frames.csv").exists() and len(rows(out)) >= 3):
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=5)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "SIGINT: stopping the recording" in err
    n = len(rows(out))
    assert n >= 3 and len(list(ReplaySource(out))) == n


@pytest.mark.skipif(shutil.which("unshare") is None, reason="needs unshare(1)")
def test_a_full_disk_stops_with_the_frames_written_readable(tmp_path: Path) -> None:
    """A real full disk: a 1 MiB tmpfs in a private mount namespace (unshare -rm, no root needed)."""
    probe = subprocess.run(["unshare", "-rm", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"no user/mount namespaces here: {probe.stderr.decode().strip()}")
    mnt = tmp_path / "small"
    mnt.mkdir()
    script = (
        f"mount -t tmpfs -o size=1m tmpfs {mnt} || exit 99\n"
        f"{MOWERD} record --camera 'synthetic:demo?width=320&height=200&supersample=1&frames=0' "
        f"--out {mnt}/rec\n"
        "echo \"record-rc=$?\"\n"
        f"{sys.executable} -c 'import sys; from camera.replay import ReplaySource; "
        f"print(\"replayed\", len(list(ReplaySource(sys.argv[1]))))' {mnt}/rec\n"
        f"tail -n +2 {mnt}/rec/frames.csv | wc -l | sed 's/^/rows /'\n"
    )
    r = subprocess.run(["unshare", "-rm", "sh", "-c", script], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    if "record-rc" not in r.stdout and r.returncode == 99:
        pytest.skip("cannot mount a tmpfs in the namespace")
    assert "record-rc=2" in r.stdout, r.stdout + r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("mowerd record: error:")]
    assert len(errors) == 1 and "disk full after" in errors[0] and "readable" in errors[0]
    written = int(errors[0].split("disk full after ")[1].split()[0])
    assert written >= 1
    assert f"replayed {written}" in r.stdout and f"rows {written}" in r.stdout


def test_record_from_the_oak_backend_keeps_the_device_calibration(tmp_path: Path) -> None:
    """The DepthAI source (fake device) -> Recorder -> replay: device intrinsics and every frame survive."""
    cfg = Config()
    cfg = dataclasses.replace(cfg, camera=dataclasses.replace(
        cfg.camera, device_width_px=64, device_height_px=40, mount_height_m=0.3, mount_pitch_deg=6.0,
        mount_roll_deg=0.0, drop_stale_frames=False, queue_frames=8, reconnect_min_s=0.05, frame_timeout_s=2.0))
    world = World()
    src = DepthAISource(cfg, dai=world.dai)
    out = tmp_path / "field"
    recorder = Recorder(src, out, frames=5)
    rng = np.random.default_rng(7)
    sent = [(rng.integers(0, 256, (40, 64), dtype=np.uint8), rng.integers(0, 256, (40, 64), dtype=np.uint8))
            for _ in range(5)]

    def camera() -> None:
        deadline = time.monotonic() + 10
        while world.queue is None and time.monotonic() < deadline:
            time.sleep(0.01)
        for i, (left, right) in enumerate(sent):
            world.emit(left, right, np.full((40, 64), 1500, np.uint16), ts_ns=5_000_000_000 + i * 100_000_000)
            time.sleep(0.02)

    t = threading.Thread(target=camera, daemon=True)
    t.start()
    assert recorder.run() == 5
    t.join()
    src.close()
    replayed = list(open_source(f"replay:{out}"))
    assert [f.timestamp_ns for f in replayed] == [5_000_000_000 + i * 100_000_000 for i in range(5)]
    for (left, right), f in zip(sent, replayed, strict=True):
        assert np.array_equal(f.left, left) and f.right is not None and np.array_equal(f.right, right)
    c = replayed[0].calibration
    assert c.fx == pytest.approx(882.5 * 64 / 1280) and c.baseline_m == pytest.approx(0.075)
    assert (c.mount.height_m, c.mount.pitch_deg) == (0.3, 6.0)


def test_record_without_a_camera_fails_cleanly_after_the_first_frame_timeout(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    env = {**os.environ, "MOWERD_CAMERA_RECORD_FIRST_FRAME_TIMEOUT_S": "2"}
    if env.get("MOWERD_DEVICE") == "1":
        pytest.skip("an OAK is attached")
    t0 = time.monotonic()
    r = subprocess.run([MOWERD, "record", "--camera", "depthai", "--out", str(out), "--frames", "3"],
                       capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 2, r.stderr
    assert time.monotonic() - t0 < 15
    errors = [line for line in r.stderr.splitlines() if line.startswith("mowerd record: error:")]
    assert len(errors) == 1 and "no frame from the camera within 2 s" in errors[0]
    assert "no OAK device found" in errors[0]
    assert "terminate called" not in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
