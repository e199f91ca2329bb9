"""The mock motor controller: heartbeat, command answers, the perception fail-safe, its log and CLI."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from pty_peer import Peer, wait_until

from firmware_bridge.mock_controller import MODE_AUTO, MODE_HOLD, MockController
from firmware_bridge.null_modem import NullModem
from protocol import encode


def _status(peer: Peer, **kw: object) -> bytes:
    return peer.codec.pack(encode.status_message(peer.codec.mav, encode.PerceptionStatus(**kw)))  # type: ignore[arg-type]


def test_heartbeat_is_a_ground_rover_with_its_mode(tmp_path: Path) -> None:
    with NullModem(tmp_path) as nm, MockController(nm.port_a) as ctl:
        peer = Peer(nm.port_b)
        assert wait_until(lambda: peer.of_type("HEARTBEAT"), 2.5)
        hb = peer.of_type("HEARTBEAT")[0]
        d = ctl.codec.dialect
        assert (hb.type, hb.custom_mode) == (d.MAV_TYPE_GROUND_ROVER, MODE_AUTO)
        assert hb.base_mode & d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
        peer.close()


def test_commands_are_answered_and_the_stop_puts_it_in_hold(tmp_path: Path) -> None:
    with NullModem(tmp_path) as nm, MockController(nm.port_a) as ctl:
        peer = Peer(nm.port_b)
        d = ctl.codec.dialect
        mav = peer.codec.mav
        peer.write(peer.codec.pack(mav.command_long_encode(1, 1, d.MAV_CMD_DO_SET_MODE, 0, 1, MODE_HOLD, 0, 0, 0, 0, 0)))
        assert wait_until(lambda: peer.of_type("COMMAND_ACK"))
        ack = peer.of_type("COMMAND_ACK")[0]
        assert (ack.command, ack.result) == (d.MAV_CMD_DO_SET_MODE, d.MAV_RESULT_ACCEPTED)
        assert (ack.target_system, ack.target_component) == (1, 1)  # peer's ids: Codec(1, 1)
        assert ctl.state.mode == MODE_HOLD
        peer.write(peer.codec.pack(mav.command_long_encode(1, 1, d.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0)))
        assert wait_until(lambda: len(peer.of_type("COMMAND_ACK")) == 2)
        assert peer.of_type("COMMAND_ACK")[1].result == d.MAV_RESULT_UNSUPPORTED
        # commands for another system are not ours to answer
        peer.write(peer.codec.pack(mav.command_long_encode(9, 1, d.MAV_CMD_DO_SET_MODE, 0, 1, 0, 0, 0, 0, 0, 0)))
        time.sleep(0.3)
        assert len(peer.of_type("COMMAND_ACK")) == 2 and ctl.state.mode == MODE_HOLD
        peer.close()


def test_fail_safe_stops_the_blades_when_the_status_stops_for_the_timeout(tmp_path: Path) -> None:
    with NullModem(tmp_path) as nm, MockController(nm.port_a, perception_timeout_ms=300) as ctl:
        peer = Peer(nm.port_b)
        # statuses at 5 Hz for a while: the blades run, no fail-safe
        for _ in range(8):
            peer.write(_status(peer))
            last = time.monotonic()
            time.sleep(0.2)
        assert ctl.state.blades_on and not ctl.state.failsafe
        assert ctl.wait_for(lambda s: s.failsafe, 2.0)
        waited = time.monotonic() - last
        assert 0.28 <= waited <= 0.8, waited  # 300 ms timeout, 20 ms tick, slack for a busy machine
        assert not ctl.state.blades_on and ctl.state.mode == MODE_HOLD
        # fresh statuses re-arm the blades (the mode stays HOLD until commanded)
        peer.write(_status(peer))
        assert ctl.wait_for(lambda s: s.blades_on, 1.0)
        assert ctl.state.mode == MODE_HOLD
        peer.close()
        assert any("FAIL-SAFE" in e for e in ctl.snapshot()["events"])


def test_cli_logs_one_line_per_message_type_per_second(tmp_path: Path) -> None:
    with NullModem(tmp_path) as nm:
        proc = subprocess.Popen(
            [sys.executable, "-m", "mowerd", "mock-controller", "--serial", nm.port_a, "--duration", "2.5"],
            stderr=subprocess.PIPE, text=True,
        )
        peer = Peer(nm.port_b)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:
            peer.write(_status(peer))  # 20 Hz
            time.sleep(0.05)
        _, err = proc.communicate(timeout=10)
        peer.close()
    assert proc.returncode == 0
    lines = [ln for ln in err.splitlines() if "received MOWER_PERCEPTION_STATUS" in ln]
    assert 1 <= len(lines) <= 3, err  # ~40 statuses, logged once per second
    assert "controller summary" in err
