"""The dialect on the firmware side: C headers from mavgen, a C parser loop fed with the daemon's bytes.

The bytes are captured from a real daemon run (real perception on a rendered
recording, over a real pty); the C program (firmware_bridge/c_example/mower_parser.c)
decodes them with ``mavlink_parse_char`` and prints every field; each line must
match what pymavlink decodes from the same bytes, field by field.
"""

from __future__ import annotations

import math
import shutil
import struct
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hil_recording import write_small_recording
from pty_peer import Peer, wait_until

from firmware_bridge.mock_controller import MODE_AUTO
from firmware_bridge.null_modem import NullModem
from mowerd.config import Config
from mowerd.daemon import Daemon
from protocol import build
from protocol.codec import Codec

C_SOURCE = Path(__file__).resolve().parents[1] / "firmware_bridge" / "c_example" / "mower_parser.c"

#: the C fields printed per message type, in the Python attribute names
FIELDS: dict[str, list[str]] = {
    "HEARTBEAT": ["type", "autopilot", "base_mode", "custom_mode", "system_status:status"],
    "OBSTACLE_DISTANCE": ["time_usec", "frame", "increment", "increment_f", "angle_offset", "min_distance",
                          "max_distance", "distances"],
    "DISTANCE_SENSOR": ["time_boot_ms", "current_distance", "min_distance", "max_distance", "orientation",
                        "horizontal_fov", "vertical_fov"],
    "MOWER_OBSTACLE": ["time_usec", "frame", "track_id", "index", "count", "obstacle_class", "distance", "bearing",
                       "bearing_min", "bearing_max", "width", "height", "confidence"],
    "MOWER_PERCEPTION_STATUS": ["time_usec", "frames", "errors", "fps", "latency", "nearest", "stop_reason",
                                "state", "stop", "obstacle_count"],
    "COMMAND_LONG": ["target_system", "target_component", "command", "confirmation", "param1", "param2"],
}


@pytest.fixture(scope="module")
def c_parser(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed (.ci/run installs it)")
    root = tmp_path_factory.mktemp("firmware")
    headers = build.generate(root / "mavlink-c", language="C")
    exe = root / "mower_parser"
    subprocess.run(
        ["gcc", "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-Wno-address-of-packed-member",
         "-I", str(headers), "-o", str(exe), str(C_SOURCE)],
        check=True, capture_output=True, text=True,
    )
    return exe


@pytest.fixture(scope="module")
def daemon_stream(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """Bytes a real daemon sent: frames with obstacles, statuses, heartbeats and a stop command."""
    root = tmp_path_factory.mktemp("capture")
    # a pedestrian walks into view (frame 5 on): obstacles, then the SSD's stop; production defaults
    write_small_recording(root / "rec", "stop", frames=8)
    cfg = Config()
    cfg.camera.source = f"replay:{root / 'rec'}?pace=1&loop=1&fps=10"
    with NullModem(root / "dev") as nm:
        cfg.link.serial = nm.port_b
        peer = Peer(nm.port_a)
        d = peer.codec.dialect
        peer.write(peer.codec.pack(peer.codec.mav.heartbeat_encode(
            d.MAV_TYPE_GROUND_ROVER, d.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, MODE_AUTO, d.MAV_STATE_ACTIVE)))
        daemon = Daemon(cfg)
        thread = threading.Thread(target=daemon.run, daemon=True)
        thread.start()
        try:
            # (a frame later than max_latency_ms sends no telemetry: on busy cores wait for enough on time)
            assert wait_until(lambda: len(peer.of_type("OBSTACLE_DISTANCE")) >= 5 and peer.of_type("COMMAND_LONG")
                              and peer.of_type("MOWER_OBSTACLE"), 30.0)
        finally:
            daemon.request_stop()
            thread.join(timeout=3.0)
        time.sleep(0.1)
        peer.close()
    return bytes(peer.raw)


def _as_c(value: Any, c_text: str) -> None:
    """Compare a pymavlink value with the C program's text for it."""
    if isinstance(value, list):
        assert [int(v) for v in c_text.split(",")] == value
    elif isinstance(value, float):
        f32 = struct.unpack("<f", struct.pack("<f", value))[0]
        c = float(c_text)
        assert (math.isnan(f32) and math.isnan(c)) or c == pytest.approx(f32, rel=1e-6, abs=1e-9), (value, c_text)
    else:
        assert int(c_text) == int(value)


def _parse_c_line(line: str) -> tuple[str, dict[str, str]]:
    kind, *pairs = line.split(" ")
    return kind, dict(p.split("=", 1) for p in pairs)


def test_c_firmware_parser_decodes_what_the_python_daemon_sent(c_parser: Path, daemon_stream: bytes) -> None:
    rng = np.random.default_rng(3)
    junk = bytes(b for b in rng.integers(0, 256, 500, dtype=np.uint8).tobytes() if b not in (0xFD, 0xFE))
    stream = junk + daemon_stream  # the firmware may start listening mid-garbage
    out = subprocess.run([str(c_parser)], input=stream, capture_output=True, check=True).stdout.decode()
    lines = out.splitlines()
    python = Codec(0, 0).parse(daemon_stream)
    kinds = {m.get_type() for m in python}
    assert {"HEARTBEAT", "OBSTACLE_DISTANCE", "DISTANCE_SENSOR", "MOWER_OBSTACLE", "MOWER_PERCEPTION_STATUS",
            "COMMAND_LONG"} <= kinds
    end_kind, end = _parse_c_line(lines[-1])
    assert end_kind == "END" and int(end["bytes"]) == len(stream) and int(end["messages"]) == len(python)
    assert len(lines) - 1 == len(python)
    for msg, line in zip(python, lines[:-1], strict=True):
        kind, fields = _parse_c_line(line)
        assert kind == msg.get_type(), line
        assert (int(fields["sys"]), int(fields["comp"]), int(fields["seq"])) == (
            msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq())
        for spec in FIELDS[kind]:
            attr, _, c_name = spec.partition(":")
            _as_c(getattr(msg, attr), fields[c_name or attr])
    # the stop command as the firmware sees it
    stop = next(_parse_c_line(ln)[1] for ln in lines if ln.startswith("COMMAND_LONG"))
    assert (int(stop["command"]), float(stop["param1"]), float(stop["param2"])) == (176, 1.0, 4.0)
