"""Depth frames recorded and replayed as they ran: the recording's optional ``depth/`` folder.

The live run is the DepthAI backend on the injected fake device (``depthai_fake``), streaming
rendered pairs with the StereoDepth emulator's depth; the replay is the real ``mowerd replay``.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import MOWERD
from depthai_fake import World

from camera.depthai_source import DepthAISource
from camera.device_depth import DeviceDepthEmulator, StereoDepthSettings
from camera.replay import ReplaySource
from camera.source import open_source
from camera.synthetic import SCENARIOS, render
from mowerd.config import Config
from mowerd.record_cmd import Recorder
from perception.pipeline import Perception

FRAMES = 3


def run(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([MOWERD, *argv], capture_output=True, text=True, timeout=180)


def oak_config() -> Config:
    cfg = Config()
    return dataclasses.replace(cfg, camera=dataclasses.replace(
        cfg.camera, mount_height_m=0.35, mount_pitch_deg=8.0, mount_roll_deg=0.0, drop_stale_frames=False,
        queue_frames=8, reconnect_min_s=0.05, frame_timeout_s=3.0))


def without_latency(objs: list[dict[str, object]]) -> list[dict[str, object]]:
    return [{k: v for k, v in o.items() if k != "latency_ms"} for o in objs]


def device_frames(cfg: Config) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """What the (fake) OAK streams: the demo scene's rectified pairs and the emulated device depth."""
    world = World()
    src = DepthAISource(cfg, dai=world.dai)
    calib = src.calibration  # the nominal one: the fake's intrinsics differ, so render with the device's
    src.close()
    fx = 882.5 * cfg.camera.device_width_px / world.native_width
    calib = dataclasses.replace(calib, fx=fx, fy=fx, cx=641.0 / 2, cy=402.0 / 2)
    emulator = DeviceDepthEmulator(StereoDepthSettings.from_camera_config(cfg.camera), calib)
    out = []
    for i in range(FRAMES):
        f = render(SCENARIOS["demo"].scene_at(i, 10.0, 0), calib, index=i)
        out.append((f.left, f.right, emulator.depth_mm(f.left, f.right)))
    return out


def stream(world: World, frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> threading.Thread:
    def camera() -> None:
        deadline = time.monotonic() + 10
        while world.queue is None and time.monotonic() < deadline:
            time.sleep(0.01)
        for i, (left, right, depth) in enumerate(frames):
            world.emit(left, right, depth, ts_ns=7_000_000_000 + i * 100_000_000)
            time.sleep(0.05)

    t = threading.Thread(target=camera, daemon=True)
    t.start()
    return t


@pytest.fixture(scope="module")
def live_and_recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[dict[str, object]], Path]:
    cfg = oak_config()
    frames = device_frames(cfg)
    # the live run: the daemon's perception on the frames as the OAK backend delivers them
    world = World()
    src = DepthAISource(cfg, dai=world.dai)
    feeder = stream(world, frames)
    live = []
    perception = None
    deadline = time.monotonic() + 20
    while len(live) < FRAMES and time.monotonic() < deadline:
        try:
            frame = src.read(timeout_s=0.2)
        except Exception:  # connecting
            continue
        if frame is None:
            continue
        assert frame.depth_m is not None and frame.right is not None
        perception = perception or Perception(cfg, frame.calibration)
        live.append(perception.process(frame).to_json())
    feeder.join()
    src.close()
    # the same stream recorded by `mowerd record`'s recorder
    out = tmp_path_factory.mktemp("field") / "rec"
    world = World()
    src = DepthAISource(cfg, dai=world.dai)
    feeder = stream(world, frames)
    assert Recorder(src, out, frames=FRAMES).run() == FRAMES
    feeder.join()
    src.close()
    return live, out


def test_record_then_replay_prints_what_the_live_run_printed(live_and_recorded: tuple[list[dict[str, object]], Path]) -> None:
    live, rec = live_and_recorded
    assert len(live) == FRAMES and any(o["obstacles"] for o in live)
    assert sorted(p.name for p in (rec / "depth").iterdir()) == [f"{i:06d}.png" for i in range(FRAMES)]
    stereo = json.loads((rec / "stereo.json").read_text())
    assert stereo["emulated"] is False and stereo["median_px"] == 7 and stereo["subpixel_bits"] == 3
    r = run("replay", str(rec), "--json")
    assert r.returncode == 0, r.stderr
    replayed = [json.loads(line) for line in r.stdout.splitlines()]
    assert without_latency(replayed) == without_latency(live)
    # --host-stereo matches the recorded pair instead: another depth, other numbers
    r = run("replay", str(rec), "--json", "--host-stereo")
    assert r.returncode == 0, r.stderr
    host = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(host) == FRAMES and without_latency(host) != without_latency(live)


def test_depth_frames_need_no_right_image(live_and_recorded: tuple[list[dict[str, object]], Path], tmp_path: Path) -> None:
    live, rec = live_and_recorded
    copy = tmp_path / "rec"
    shutil.copytree(rec, copy)
    shutil.rmtree(copy / "right")
    r = run("replay", str(copy), "--json")
    assert r.returncode == 0, r.stderr
    assert len(r.stdout.splitlines()) == FRAMES
    r = run("replay", str(copy), "--host-stereo")
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [f"mowerd replay: error: {copy / 'right'}: folder is missing"]


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("8bit", "depth/000001.png: depth must be a 16-bit gray PNG in millimetres (bit depth 8, colour type 0)"),
        ("missing", "left/000001.png: has no matching {rec}/depth/000001.png"),
        ("size", "depth/000001.png: image size 32x20 differs from image_size 640x400"),
    ],
)
def test_bad_depth_files_are_one_line_errors(
    live_and_recorded: tuple[list[dict[str, object]], Path], tmp_path: Path, damage: str, message: str
) -> None:
    _, rec = live_and_recorded
    copy = tmp_path / "rec"
    shutil.copytree(rec, copy)
    target = copy / "depth" / "000001.png"
    if damage == "8bit":
        cv2.imwrite(str(target), np.zeros((400, 640), np.uint8))
    elif damage == "missing":
        target.unlink()
    else:
        cv2.imwrite(str(target), np.zeros((20, 32), np.uint16))
    r = run("replay", str(copy), "--json")
    assert r.returncode == 2 and r.stdout == ""
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("mowerd replay: error: ") and message.format(rec=copy) in line


def test_emulated_device_frames_record_and_replay_bit_for_bit(tmp_path: Path) -> None:
    """`mowerd record --camera synthetic:...?depth=device` keeps the emulated depth; the replay reads it back."""
    spec = "synthetic:demo?width=160&height=100&supersample=1&frames=2&depth=device"
    out = tmp_path / "rec"
    r = run("record", "--camera", spec, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "stereo.json").read_text())["emulated"] is True
    live = list(open_source(spec))
    replayed = list(ReplaySource(out))
    for a, b in zip(live, replayed, strict=True):
        assert a.depth_m is not None and b.depth_m is not None and np.array_equal(a.depth_m, b.depth_m)
