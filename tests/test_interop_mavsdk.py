"""Interop with an independent MAVLink stack: MAVSDK's C++ library (PyPI ``mavsdk`` 4.x, in-process, its
``libcmavsdk.so`` ships in the wheel) plays the motor controller on a real pty, as system 1, component 1.

Its ``MavlinkDirectServer`` plugin, with ``protocol/mower.xml`` loaded by ``load_custom_xml``, decodes what
the daemon sends (production defaults: a pedestrian walks into view, the SSD stops the mower) into JSON;
it must decode every message type the daemon sends, with the daemon's ids, and the COMMAND_ACK it sends
back (through MAVSDK's own encoder) must end the stop command's repetition.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from hil_recording import write_small_recording
from pty_peer import wait_until
from running import Running

from firmware_bridge.null_modem import NullModem
from mowerd.config import Config
from mowerd.daemon import Daemon
from protocol import encode

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.mavlink_direct_server import MavlinkDirectServer, MavlinkMessage  # noqa: E402

MOWER_XML = Path(__file__).resolve().parent.parent / "protocol" / "mower.xml"
#: every message type the daemon sends (README, "MAVLink 2 on the wire")
DAEMON_SENDS = {"HEARTBEAT", "OBSTACLE_DISTANCE", "DISTANCE_SENSOR", "MOWER_OBSTACLE", "MOWER_PERCEPTION_STATUS",
                "COMMAND_LONG"}
MAV_CMD_DO_SET_MODE = 176
MAV_RESULT_ACCEPTED = 0


def test_mavsdk_as_the_controller_decodes_everything_and_its_ack_ends_the_stop(tmp_path: Path) -> None:
    write_small_recording(tmp_path / "rec", "stop", frames=12)  # the pedestrian is in view from frame 5
    with NullModem(tmp_path / "dev") as modem:
        sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_manual(1, 1, True))
        try:
            assert sdk.add_any_connection(f"serial://{modem.port_a}:115200") == mavsdk.ConnectionResult.SUCCESS
            server = MavlinkDirectServer(sdk.server_component(0))
            server.load_custom_xml(MOWER_XML.read_text())
            lock = threading.Lock()
            got: dict[str, list[Any]] = {}
            commands: list[dict[str, Any]] = []

            def on_message(msg: Any, _ud: Any) -> None:
                with lock:
                    got.setdefault(msg.message_name, []).append(
                        (msg.system_id, msg.component_id, json.loads(msg.fields_json)))

            def on_command(msg: Any, _ud: Any) -> None:
                fields = json.loads(msg.fields_json)
                with lock:
                    commands.append(fields)
                server.send_message(MavlinkMessage(
                    "COMMAND_ACK", 1, 1, msg.system_id, msg.component_id,
                    json.dumps({"command": fields["command"], "result": MAV_RESULT_ACCEPTED, "progress": 0,
                                "result_param2": 0, "target_system": msg.system_id,
                                "target_component": msg.component_id})))

            server.subscribe_message("", on_message)
            server.subscribe_command(MAV_CMD_DO_SET_MODE, on_command)

            cfg = Config()
            cfg.link.serial = modem.port_b
            cfg.camera.source = f"replay:{tmp_path / 'rec'}?pace=1&loop=1&fps=10"
            run = Running(Daemon(cfg))
            assert wait_until(lambda: DAEMON_SENDS <= set(got), 40.0), sorted(got)
            assert wait_until(lambda: run.daemon.commander.stop_acknowledged, 5.0)  # MAVSDK's ack ended it
            sent = run.daemon.commander.commands_sent
            time.sleep(1.0)
            assert run.daemon.commander.commands_sent == sent  # no more copies once acknowledged
            assert run.stop() == 0
        finally:
            sdk.destroy()
    with lock:
        seen = {k: list(v) for k, v in got.items()}
    for kind in DAEMON_SENDS:
        assert {(s, c) for s, c, _ in seen[kind]} == {(1, 196)}, kind
    assert commands and commands[0]["command"] == MAV_CMD_DO_SET_MODE and commands[0]["param2"] == 4.0
    od = seen["OBSTACLE_DISTANCE"][-1][2]
    assert len(od["distances"]) == 72 and od["frame"] == 12
    assert cfg.link.min_distance_cm < od["max_distance"] <= cfg.link.max_distance_cm  # the frame's resolvable range
    status = [f for _, _, f in seen["MOWER_PERCEPTION_STATUS"]]
    assert any(f["stop"] == 1 and f["stop_reason"] & encode.REASON_PEDESTRIAN for f in status)
    peds = [f for _, _, f in seen["MOWER_OBSTACLE"] if f["obstacle_class"] == encode.CLASS_PEDESTRIAN]
    assert peds and all(3.0 < f["distance"] < 8.0 for f in peds)  # the pedestrian walks in 5.5-7 m ahead
    hb = seen["HEARTBEAT"][-1][2]
    assert (hb["type"], hb["autopilot"]) == (18, 8)
