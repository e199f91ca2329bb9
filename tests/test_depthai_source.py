"""The DepthAI backend: pipeline wiring, frame conversion and loss handling, driven by an injected fake.

The real depthai package cannot open a device here; ``depthai_fake`` stands
in for the OAK only (device, pipeline graph, calibration EEPROM) while the frames
travel as real ``dai.MessageGroup``/``dai.ImgFrame`` objects through a real
``dai.MessageQueue``; ``test_fake_matches_the_real_depthai_api`` keeps the fake
honest against the installed depthai 3.x.  One test uses a real device
(``MOWERD_DEVICE=1``).
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import time
from datetime import timedelta

import numpy as np
import pytest
from depthai_fake import (
    API_PATHS,
    CameraBoardSocket,
    CameraNode,
    DepthAlign,
    ImageAlignNode,
    ImgType,
    MedianFilter,
    PresetMode,
    StereoNode,
    SyncNode,
    World,
)

from camera.depthai_source import DepthAISource
from camera.frames import Mount
from camera.source import open_source
from camera.synthetic import DEFAULT_MOUNT
from mowerd.config import Config
from mowerd.errors import CameraLostError, ConfigError

W, H = 64, 40


def config(**camera: object) -> Config:
    cfg = Config()
    base: dict[str, object] = {
        "device_width_px": W, "device_height_px": H, "reconnect_min_s": 0.05, "reconnect_max_s": 0.2,
        "frame_timeout_s": 0.3, "mount_height_m": 0.4, "mount_pitch_deg": 10.0, "mount_roll_deg": -1.0,
    }
    base.update(camera)
    return dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, **base))  # type: ignore[arg-type]


def images(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    left = rng.integers(0, 256, (H, W), dtype=np.uint8)
    right = rng.integers(0, 256, (H, W), dtype=np.uint8)
    depth = rng.integers(0, 20000, (H, W), dtype=np.uint16)
    depth[:5] = 0  # unknown (sky, no match)
    return left, right, depth


def connect(src: DepthAISource, world: World, old_queue: object = None) -> None:
    """Read (connecting in the background, never blocking long) until a new pipeline runs."""
    deadline = time.monotonic() + 3
    while world.queue is old_queue or not src.connected:
        assert time.monotonic() < deadline, "no connection"
        try:
            assert src.read(timeout_s=0.02) is None  # connected, no frame yet
        except CameraLostError:
            pass  # still connecting or backing off


def read_frame(src: DepthAISource, timeout_s: float = 2.0):  # noqa: ANN201
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            frame = src.read(timeout_s=0.1)
        except CameraLostError:
            if time.monotonic() > deadline:
                raise
            continue
        if frame is not None or time.monotonic() > deadline:
            return frame


def test_fake_matches_the_real_depthai_api() -> None:
    dai = importlib.import_module("depthai")
    missing = []
    for path in API_PATHS:
        obj = dai
        for part in path.split("."):
            if not hasattr(obj, part):
                missing.append(path)
                break
            obj = getattr(obj, part)
    assert missing == []
    for name in PresetMode.__members__:
        assert hasattr(dai.node.StereoDepth.PresetMode, name)


def test_registered_as_depthai_backend() -> None:
    src = open_source("depthai:14442C10D13EABCE00", config())
    try:
        assert isinstance(src, DepthAISource) and src.device_id == "14442C10D13EABCE00" and src.is_live
    finally:
        src.close()


def test_pipeline_wiring() -> None:
    world = World()
    src = DepthAISource(config(fps=12.0, stereo_preset="robotics", stereo_median_px=5,
                               stereo_confidence_threshold=180, queue_frames=3, stereo_subpixel_bits=4,
                               stereo_extended_disparity=True, stereo_lr_threshold_px=6), dai=world.dai)
    connect(src, world)
    p = world.pipeline
    cams = p.of(CameraNode)
    assert [c.socket for c in cams] == [CameraBoardSocket.CAM_B, CameraBoardSocket.CAM_C]
    (stereo,) = p.of(StereoNode)
    assert stereo.left_in is cams[0].outputs[0] and stereo.right_in is cams[1].outputs[0]
    assert cams[0].outputs[0].params == {"size": (W, H), "type": None, "fps": 12.0}
    assert stereo.preset is PresetMode.ROBOTICS
    assert stereo.calls == {"subpixel": True, "subpixel_bits": 4, "extended": True, "lr_check": True, "fill": 0,
                            "align": DepthAlign.RECTIFIED_LEFT}
    assert stereo.initialConfig.median is MedianFilter.KERNEL_5x5
    assert stereo.initialConfig.confidence == 180 and stereo.initialConfig.lr_threshold == 6
    (sync,) = p.of(SyncNode)
    assert stereo.rectifiedLeft.links == [sync.inputs["left"]]
    assert stereo.rectifiedRight.links == [sync.inputs["right"]]
    assert stereo.depth.links == [sync.inputs["depth"]]
    assert sync.calls["threshold"] < timedelta(milliseconds=50)
    assert world.queue is not None and world.queue.getMaxSize() == 3 and world.queue.getBlocking() is False
    assert p.running and p.of(ImageAlignNode) == []
    src.close()
    assert not p.running and world.devices[0].closed


def test_pipeline_wiring_with_aligned_colour() -> None:
    world = World()
    src = DepthAISource(config(color=True), dai=world.dai)
    connect(src, world)
    p = world.pipeline
    cams = p.of(CameraNode)
    assert [c.socket for c in cams] == [CameraBoardSocket.CAM_B, CameraBoardSocket.CAM_C, CameraBoardSocket.CAM_A]
    (align,) = p.of(ImageAlignNode)
    (stereo,) = p.of(StereoNode)
    (sync,) = p.of(SyncNode)
    assert cams[2].outputs[0].params["type"] is ImgType.BGR888i
    assert cams[2].outputs[0].links == [align.input]
    assert align.inputAlignTo in stereo.depth.links
    assert align.outputAligned.links == [sync.inputs["color"]]
    assert align.calls["size"] == (W, H)
    left, right, depth = images(1)
    color = np.zeros((H, W, 3), np.uint8)
    color[..., 2] = 200
    world.emit(left, right, depth, 5_000, color=color)
    frame = read_frame(src)
    assert frame is not None and frame.color is not None and np.array_equal(frame.color, color)
    src.close()


def test_frame_conversion_and_device_calibration() -> None:
    world = World()
    src = DepthAISource(config(), dai=world.dai)
    connect(src, world)
    left, right, depth = images(2)
    world.emit(left, right, depth, ts_ns=123_456_789_000)
    frame = read_frame(src)
    assert frame is not None
    assert frame.index == 0 and frame.timestamp_ns == 123_456_789_000
    assert np.array_equal(frame.left, left) and np.array_equal(frame.right, right)
    assert frame.depth_m is not None and frame.depth_m.dtype == np.float32
    np.testing.assert_allclose(frame.depth_m, depth.astype(np.float64) / 1000.0, rtol=1e-6)
    assert np.all(frame.depth_m[:5] == 0)
    c = frame.calibration
    # rectified intrinsics are CAM_C's, scaled from 1280 to 64 px; baseline 7.5 cm -> 0.075 m
    assert world.intrinsics_requests[0] == (CameraBoardSocket.CAM_C, W, H)
    assert (c.width, c.height) == (W, H)
    assert c.fx == pytest.approx(882.5 * W / 1280) and c.cx == pytest.approx(641.0 * W / 1280)
    assert c.baseline_m == pytest.approx(0.075)
    assert c.mount == Mount(0.4, 10.0, -1.0) and c.rectified
    assert src.calibration == c and src.device_calibration == c
    world.emit(*images(3), ts_ns=223_456_789_000)
    second = read_frame(src)
    assert second is not None and second.index == 1
    src.close()


def test_unset_mount_falls_back_to_the_typical_mount(caplog: pytest.LogCaptureFixture) -> None:
    world = World()
    src = DepthAISource(config(mount_height_m=None, mount_pitch_deg=None, mount_roll_deg=None), dai=world.dai)
    assert src.mount == DEFAULT_MOUNT
    assert "mount_height_m, mount_pitch_deg, mount_roll_deg unset" in caplog.text
    src.close()


def test_newest_frame_wins_when_the_host_is_slow() -> None:
    world = World()
    src = DepthAISource(config(queue_frames=4), dai=world.dai)
    connect(src, world)
    for i in range(3):
        world.emit(*images(i), ts_ns=(i + 1) * 100_000_000)
    frame = read_frame(src)
    assert frame is not None and frame.timestamp_ns == 300_000_000
    src.close()

    world = World()
    src = DepthAISource(config(queue_frames=4, drop_stale_frames=False), dai=world.dai)
    connect(src, world)
    for i in range(3):
        world.emit(*images(i), ts_ns=(i + 1) * 100_000_000)
    got = [read_frame(src) for _ in range(3)]
    assert [f.timestamp_ns for f in got if f is not None] == [100_000_000, 200_000_000, 300_000_000]
    src.close()


def test_no_device_raises_camera_lost_and_never_blocks_long() -> None:
    world = World(plugged=[])
    src = DepthAISource(config(), dai=world.dai)
    messages = []
    t0 = time.monotonic()
    for _ in range(10):
        try:
            src.read(timeout_s=0.1)
        except CameraLostError as exc:
            messages.append(str(exc))
    elapsed = time.monotonic() - t0
    assert elapsed < 10 * 0.1 + 0.5  # each read returns within its timeout
    assert any("no OAK device found" in m for m in messages)
    assert world.opened == []  # dai.Device() (11 s without a device) was never called
    assert src.device_calibration is None
    nominal = src.calibration  # before any connection: the nominal OAK-D geometry, for building ahead
    assert (nominal.width, nominal.height, nominal.baseline_m) == (W, H, 0.075)
    src.close()


def test_retries_back_off_then_the_camera_comes_back() -> None:
    world = World(plugged=[])
    src = DepthAISource(config(reconnect_min_s=0.05, reconnect_max_s=0.2), dai=world.dai)
    t_end = time.monotonic() + 1.2
    while time.monotonic() < t_end:
        with pytest.raises(CameraLostError):
            src.read(timeout_s=0.02)
    gaps = np.diff(world.list_times)
    assert len(world.list_times) >= 5
    assert gaps[0] == pytest.approx(0.05, abs=0.04)
    assert gaps[1] == pytest.approx(0.1, abs=0.04)
    assert np.all(gaps[2:] == pytest.approx(0.2, abs=0.05))  # capped at reconnect_max_s
    world.plug()
    connect(src, world)
    world.emit(*images(4), ts_ns=1_000)
    frame = read_frame(src)
    assert frame is not None and src.connects == 1
    src.close()


def test_unplugged_mid_stream_then_reconnects() -> None:
    world = World()
    src = DepthAISource(config(), dai=world.dai)
    connect(src, world)
    world.emit(*images(5), ts_ns=1_000)
    assert read_frame(src) is not None
    first_queue = world.queue
    world.unplug()
    with pytest.raises(CameraLostError, match="lost|pipeline stopped"):
        src.read(timeout_s=0.5)
    assert not src.connected and world.devices[0].closed
    with pytest.raises(CameraLostError):
        src.read(timeout_s=0.1)  # still gone
    world.plug()
    connect(src, world, old_queue=first_queue)
    world.emit(*images(6), ts_ns=2_000)
    frame = read_frame(src)
    assert frame is not None and frame.index == 1 and src.connects == 2
    src.close()


def test_a_silent_camera_is_lost_after_frame_timeout() -> None:
    world = World()
    src = DepthAISource(config(frame_timeout_s=0.3), dai=world.dai)
    connect(src, world)
    world.emit(*images(7), ts_ns=1_000)
    assert read_frame(src) is not None
    t0 = time.monotonic()
    results = []
    with pytest.raises(CameraLostError, match="no frame for 0.3 s"):
        while True:
            results.append(src.read(timeout_s=0.1))  # None per read timeout, until the silence is too long
    assert 0.25 < time.monotonic() - t0 < 1.0
    assert results and all(r is None for r in results)
    assert world.pipelines[0].running is False
    src.close()


def test_a_failing_pipeline_start_is_retried() -> None:
    world = World()
    world.fail_start = "X_LINK_ERROR while booting"
    src = DepthAISource(config(), dai=world.dai)
    with pytest.raises(CameraLostError):
        src.read(timeout_s=0.0)
    msg = ""
    deadline = time.monotonic() + 2
    while "X_LINK_ERROR" not in msg and time.monotonic() < deadline:
        try:
            src.read(timeout_s=0.05)
        except CameraLostError as exc:
            msg = str(exc)
    assert "cannot start" in msg and "X_LINK_ERROR" in msg
    assert world.devices and world.devices[0].closed  # the half-opened device is released
    world.fail_start = ""
    connect(src, world)
    world.emit(*images(8), ts_ns=1_000)
    assert read_frame(src) is not None
    src.close()


def test_a_specific_device_id_and_a_missing_one() -> None:
    world = World(plugged=["AAAA", "BBBB"])
    src = DepthAISource(config(), device_id="BBBB", dai=world.dai)
    connect(src, world)
    assert world.opened == ["BBBB"]
    src.close()
    src = DepthAISource(config(), device_id="CCCC", dai=world.dai)
    with pytest.raises(CameraLostError):
        src.read(timeout_s=0.0)
    with pytest.raises(CameraLostError, match="not found \\(devices seen: AAAA, BBBB\\)"):
        src.read(timeout_s=0.5)
    src.close()


@pytest.mark.parametrize(
    "setting, message",
    [
        ({"stereo_preset": "SHARPEST"}, "stereo_preset: unknown value 'SHARPEST'"),
        ({"stereo_median_px": 4}, "stereo_median_px: expected 0, 3, 5 or 7, got 4"),
        ({"stereo_confidence_threshold": 300}, "stereo_confidence_threshold: expected 0..255"),
        ({"reconnect_min_s": 0.0}, "reconnect_min_s"),
        ({"queue_frames": 0}, "queue_frames"),
    ],
)
def test_bad_camera_settings_fail_at_open_not_retried(setting: dict, message: str) -> None:
    world = World()
    with pytest.raises(ConfigError, match=message):
        DepthAISource(config(**setting), dai=world.dai)
    assert world.list_times == []


@pytest.mark.device
@pytest.mark.skipif(os.environ.get("MOWERD_DEVICE") != "1", reason="needs a real OAK-D (MOWERD_DEVICE=1)")
def test_real_device_delivers_depth_frames() -> None:
    cfg = Config()
    cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, mount_height_m=0.35, mount_pitch_deg=8.0,
                                                              mount_roll_deg=0.0))
    src = open_source("depthai", cfg)
    try:
        frames = []
        deadline = time.monotonic() + 20
        while len(frames) < 5 and time.monotonic() < deadline:
            try:
                frame = src.read(timeout_s=1.0)
            except CameraLostError:
                continue
            if frame is not None:
                frames.append(frame)
        assert len(frames) == 5
        f = frames[-1]
        assert f.left.shape == (400, 640) and f.right is not None and f.depth_m is not None
        assert f.depth_m.dtype == np.float32 and float((f.depth_m > 0).mean()) > 0.2
        assert 0.05 < f.calibration.baseline_m < 0.1 and f.calibration.fx > 100
        assert all(b.timestamp_ns > a.timestamp_ns for a, b in zip(frames, frames[1:], strict=False))
    finally:
        src.close()


def test_one_log_line_per_reason_not_per_retry(caplog: pytest.LogCaptureFixture) -> None:
    world = World(plugged=[])
    src = DepthAISource(config(reconnect_min_s=0.02, reconnect_max_s=0.02), dai=world.dai)
    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:
        with pytest.raises(CameraLostError):
            src.read(timeout_s=0.02)
    assert len(world.list_times) >= 5
    lines = [r.getMessage() for r in caplog.records if "no OAK device found" in r.getMessage()]
    assert len(lines) == 1 and "retrying every" in lines[0]
    src.close()
