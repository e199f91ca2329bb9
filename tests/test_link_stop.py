"""The stop/resume state machine: what goes on the wire and when (time is passed in, not slept)."""

from __future__ import annotations

from typing import Any

import pytest

from firmware_bridge.stop_command import CLEAR, RESUMING, ROVER_MODE_HOLD, STOPPED, STOPPING, StopCommander
from mowerd.config import LinkConfig, StopConfig
from protocol.codec import Codec

AUTO = 10


class Wire:
    """Our encoder on one side, the controller's decoder on the other: real bytes in between."""

    def __init__(self) -> None:
        self.ours = Codec(1, 196)
        self.controller = Codec(1, 1)
        self.sent: list[tuple[str, Any]] = []

    def send(self, key: str, msg: Any) -> None:
        (decoded,) = self.controller.parse(self.ours.pack(msg))
        self.sent.append((key, decoded))

    def heartbeat(self, mode: int) -> Any:
        d = self.controller.dialect
        hb = self.controller.mav.heartbeat_encode(d.MAV_TYPE_GROUND_ROVER, d.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                  d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode, d.MAV_STATE_ACTIVE)
        (decoded,) = self.ours.parse(self.controller.pack(hb))
        return decoded

    def ack(self, command: int, result: int = 0) -> Any:
        ack = self.controller.mav.command_ack_encode(command, result, 0, 0, 1, 196)
        (decoded,) = self.ours.parse(self.controller.pack(ack))
        return decoded


def _commander(**stop: Any) -> tuple[StopCommander, Wire]:
    wire = Wire()
    return StopCommander(wire.ours.mav, wire.send, StopConfig(**stop), LinkConfig()), wire


def test_stop_is_do_set_mode_hold_repeated_at_5_hz_until_accepted() -> None:
    sc, wire = _commander()
    d = wire.ours.dialect
    sc.on_message(wire.heartbeat(AUTO))
    t = 100.0
    while t < 101.0:  # 1 s of ticks every 50 ms
        sc.update(True, t)
        t += 0.05
    assert sc.state == STOPPING
    assert len(wire.sent) == 5  # 5 Hz
    for key, msg in wire.sent:
        assert key == "command"
        assert (msg.command, msg.param1, msg.param2) == (d.MAV_CMD_DO_SET_MODE, 1.0, float(ROVER_MODE_HOLD))
        assert (msg.target_system, msg.target_component) == (1, 1)
    sc.on_message(wire.ack(d.MAV_CMD_DO_SET_MODE, d.MAV_RESULT_TEMPORARILY_REJECTED))
    assert sc.state == STOPPING  # not accepted: keep repeating
    sc.on_message(wire.ack(d.MAV_CMD_DO_SET_MODE, d.MAV_RESULT_ACCEPTED))
    assert sc.state == STOPPED
    for _ in range(20):
        sc.update(True, t)
        t += 0.05
    assert len(wire.sent) == 5  # acknowledged: silence


def test_without_auto_resume_the_controller_is_left_in_hold() -> None:
    sc, wire = _commander(resume_after_s=1.0, auto_resume=False)
    d = wire.ours.dialect
    sc.on_message(wire.heartbeat(AUTO))
    sc.update(True, 0.0)
    sc.on_message(wire.ack(d.MAV_CMD_DO_SET_MODE))
    for i in range(60):
        sc.update(False, 0.1 + i * 0.05)
    assert sc.state == CLEAR and len(wire.sent) == 1
    sc.update(True, 10.0)  # a new stop request is sent again
    assert sc.state == STOPPING and len(wire.sent) == 2


def test_auto_resume_restores_the_mode_seen_before_the_stop_after_resume_after_s() -> None:
    sc, wire = _commander(resume_after_s=2.0, auto_resume=True)
    d = wire.ours.dialect
    sc.on_message(wire.heartbeat(AUTO))
    sc.update(True, 0.0)
    sc.on_message(wire.heartbeat(ROVER_MODE_HOLD))  # the controller obeyed
    sc.on_message(wire.ack(d.MAV_CMD_DO_SET_MODE))
    sc.update(False, 1.0)  # clear since t = 1
    sc.update(False, 2.9)
    assert sc.state == STOPPED and len(wire.sent) == 1
    sc.update(False, 3.05)
    assert sc.state == RESUMING
    _, resume = wire.sent[-1]
    assert (resume.command, resume.param1, resume.param2) == (d.MAV_CMD_DO_SET_MODE, 1.0, float(AUTO))
    sc.update(False, 3.3)  # repeated until acknowledged
    assert len(wire.sent) == 3
    sc.on_message(wire.ack(d.MAV_CMD_DO_SET_MODE))
    assert sc.state == CLEAR


def test_a_new_stop_request_wins_over_a_resume_in_flight() -> None:
    sc, wire = _commander(resume_after_s=0.5, auto_resume=True)
    d = wire.ours.dialect
    sc.on_message(wire.heartbeat(AUTO))
    sc.update(True, 0.0)
    sc.on_message(wire.ack(d.MAV_CMD_DO_SET_MODE))
    sc.update(False, 0.1)
    sc.update(False, 0.7)
    assert sc.state == RESUMING
    sc.update(True, 0.75)
    assert sc.state == STOPPING
    assert wire.sent[-1][1].param2 == float(ROVER_MODE_HOLD)


def test_pause_variant_sends_do_pause_continue() -> None:
    sc, wire = _commander(stop_command="pause", resume_after_s=0.5, auto_resume=True)
    d = wire.ours.dialect
    sc.update(True, 0.0)
    _, msg = wire.sent[-1]
    assert (msg.command, msg.param1) == (d.MAV_CMD_DO_PAUSE_CONTINUE, 0.0)
    sc.on_message(wire.ack(d.MAV_CMD_DO_SET_MODE))  # an ack for another command does not count
    assert sc.state == STOPPING
    sc.on_message(wire.ack(d.MAV_CMD_DO_PAUSE_CONTINUE))
    sc.update(False, 0.1)
    sc.update(False, 0.7)
    _, msg = wire.sent[-1]
    assert (msg.command, msg.param1) == (d.MAV_CMD_DO_PAUSE_CONTINUE, 1.0)


@pytest.mark.parametrize("bad", [{"stop_command": "brake"}, {"command_retry_hz": 0.0}])
def test_unknown_stop_command_is_a_config_error(bad: dict[str, Any]) -> None:
    # StopConfig checks itself; from a file the loader turns this into a ConfigError naming file and key
    with pytest.raises(ValueError, match=next(iter(bad))):
        _commander(**bad)
