"""The OAK outdoors, through the injected fake device: exposure caps and IR off for the sun, the chip
temperature and X_LINK errors in the logs and the status message, and recovery from an X_LINK error."""

from __future__ import annotations

import logging
import threading
import time

import numpy as np
import pytest
from depthai_fake import CameraNode, World
from test_depthai_source import H, W, config, connect, images, read_frame

from camera.depthai_source import DepthAISource
from mowerd.daemon import Daemon
from mowerd.errors import CameraLostError, ConfigError
from protocol import encode


def test_exposure_caps_and_the_ir_emitters_off_by_default(caplog: pytest.LogCaptureFixture) -> None:
    world = World()
    src = DepthAISource(config(mono_ae_max_exposure_us=2000, mono_ae_max_iso=400), dai=world.dai)
    connect(src, world)
    cams = world.pipeline.of(CameraNode)
    assert [c.initialControl.calls for c in cams] == [{"ae_max_exposure_us": 2000, "ae_max_iso": 400}] * 2
    assert world.ir == {"projector": 0.0, "flood": 0.0}  # off unless asked for
    src.close()
    # a fixed exposure; an IR projector asked of an OAK without one is a warning, not a failure
    world = World()
    with caplog.at_level(logging.WARNING, logger="camera.depthai_pipeline"):
        src = DepthAISource(config(mono_manual_exposure_us=800, mono_manual_iso=200, ir_projector_intensity=0.5),
                            dai=world.dai)
        connect(src, world)
    assert [c.initialControl.calls for c in world.pipeline.of(CameraNode)] == [{"manual": (800, 200)}] * 2
    assert world.ir["projector"] == 0.5 and "IR dot projector: this OAK has none" in caplog.text
    src.close()
    with pytest.raises(ConfigError, match="mono_manual_exposure_us/mono_manual_iso: set both"):
        DepthAISource(config(mono_manual_exposure_us=800), dai=World().dai)
    with pytest.raises(ConfigError, match=r"ir_flood_intensity: expected 0..1"):
        DepthAISource(config(ir_flood_intensity=2.0), dai=World().dai)


def test_an_xlink_error_is_a_lost_camera_that_comes_back(caplog: pytest.LogCaptureFixture) -> None:
    world = World()
    world.temperature_c = 91.0
    src = DepthAISource(config(), dai=world.dai)
    with caplog.at_level(logging.INFO, logger="camera.depthai_source"):
        connect(src, world)
        left, right, depth = images(1)
        world.emit(left, right, depth, ts_ns=1_000_000_000)
        assert read_frame(src) is not None
        assert src.health.chip_temperature_c == 91.0 and src.health.link_errors == 0
        old_queue = world.queue
        world.xlink_error()
        with pytest.raises(CameraLostError, match="X_LINK_ERROR"):
            src.read(timeout_s=0.5)
        assert src.health.link_errors == 1 and not src.connected
        connect(src, world, old_queue)  # the device is still plugged: the source reconnects by itself
        world.emit(left, right, depth, ts_ns=2_000_000_000)
        frame = read_frame(src)
    assert frame is not None and np.array_equal(frame.left, left)
    assert src.connects == 2 and src.xlink_errors == 1
    assert "X_LINK error #1" in caplog.text
    assert "chip temperature 91.0 C (warning level 85 C)" in caplog.text
    src.close()


def test_the_status_message_carries_the_chip_temperature_and_the_link_errors() -> None:
    world = World()
    world.temperature_c = 63.25
    src = DepthAISource(config(), dai=world.dai)
    cfg = config()
    cfg.pedestrians.detector = "none"
    cfg.link.serial = ""  # no link: the status is looked at directly
    daemon = Daemon(cfg, source=src)
    assert daemon.status().camera_temperature_c is None  # not connected yet
    connect(src, world)
    feeder_stop = threading.Event()

    def camera() -> None:
        i = 0
        while not feeder_stop.is_set():
            if world.queue is not None:
                left, right, depth = images(i)
                try:
                    world.emit(left, right, np.full((H, W), 3000, np.uint16), ts_ns=(i + 1) * 100_000_000)
                except Exception:  # the queue closed (an X_LINK error): the next pipeline's queue comes
                    pass
            i += 1
            time.sleep(0.05)

    feeder = threading.Thread(target=camera, daemon=True)
    feeder.start()
    try:
        read_frame(src)
        status = daemon.status()
        assert status.camera_temperature_c == 63.25 and status.camera_link_errors == 0
        world.xlink_error()
        with pytest.raises(CameraLostError):
            for _ in range(20):
                src.read(timeout_s=0.1)
        status = daemon.status()
        assert status.camera_link_errors == 1
        msg = encode.status_message(daemon.mav, status)
        assert msg.camera_temperature == 6325 and msg.camera_link_errors == 1
        unknown = encode.status_message(daemon.mav, encode.PerceptionStatus())
        assert unknown.camera_temperature == encode.INT16_MAX
    finally:
        feeder_stop.set()
        feeder.join()
        src.close()
