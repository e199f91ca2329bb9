"""The stop/resume state machine on the wire.

When the perception requests a stop the controller is sent ``COMMAND_LONG``
``MAV_CMD_DO_SET_MODE`` (param1 = 1 custom mode enabled, param2 = 4 Rover HOLD)
or, with ``stop_command = "pause"``, ``MAV_CMD_DO_PAUSE_CONTINUE`` (param1 = 0),
repeated at ``command_retry_hz`` (5 Hz) through the priority lane until a
``COMMAND_ACK`` with ``MAV_RESULT_ACCEPTED`` for that command arrives.

Resuming happens only with ``auto_resume``: once the stop request has been
clear for ``resume_after_s`` and the stop was acknowledged, the mode last seen
in the controller's HEARTBEAT before the stop is restored (DO_SET_MODE with
that custom mode; DO_PAUSE_CONTINUE param1 = 1 for "pause"), repeated the same
way until acknowledged.  Without ``auto_resume`` the controller stays in HOLD
until its operator resumes it; a later stop request is sent again.

A new stop request always wins over a resume in flight.

The stop request is the OR of every reason (pedestrian, unsure, late, camera
lost, failed frame), and ``resume_after_s`` is counted here from the moment the
whole request clears.  The pedestrian reason arrives already held for
``resume_after_s`` by the stop decision (``perception/stop_decision.py``), so
after a pedestrian the resume comes about twice ``resume_after_s`` after the
last sighting: deliberately conservative, one timer for all reasons.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

from mowerd.config import LinkConfig, StopConfig

log = logging.getLogger(__name__)

#: ArduPilot Rover custom modes used here
ROVER_MODE_HOLD = 4
#: MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: param1 of DO_SET_MODE
CUSTOM_MODE_ENABLED = 1
#: priority-lane key of the stop/resume command (a re-send replaces the unsent copy)
COMMAND_KEY = "command"

CLEAR = "clear"
STOPPING = "stopping"
STOPPED = "stopped"
RESUMING = "resuming"


class StopCommander:
    """Drive the controller to HOLD while a stop is requested; optionally resume afterwards.

    ``send(key, msg)`` puts a message in the priority lane.  Call :meth:`update`
    regularly (at least at the retry rate) with the current stop request and
    :meth:`on_message` with every message received from the controller.
    """

    def __init__(
        self,
        mav: Any,
        send: Callable[[str, Any], None],
        stop: StopConfig,
        link: LinkConfig,
    ) -> None:
        self.mav = mav
        self.send = send
        self.stop_cfg = stop
        self.link_cfg = link
        self.dialect: Any = __import__(type(mav).__module__, fromlist=["MAVLink"])
        self.state = CLEAR
        self._lock = threading.Lock()
        self._last_sent = -1e9
        self._clear_since: float | None = None
        #: the controller's custom mode and base mode from its last HEARTBEAT
        self.controller_mode: int | None = None
        self.controller_base_mode: int | None = None
        #: the mode to restore when resuming (seen before the stop)
        self.resume_mode: int | None = None
        self.commands_sent = 0
        self.acks = 0

    @property
    def _command_id(self) -> int:
        d = self.dialect
        return int(d.MAV_CMD_DO_SET_MODE if self.stop_cfg.stop_command == "mode" else d.MAV_CMD_DO_PAUSE_CONTINUE)

    @property
    def stop_acknowledged(self) -> bool:
        return self.state == STOPPED

    def _command(self, resume: bool) -> Any:
        if self.stop_cfg.stop_command == "mode":
            mode = self.resume_mode if resume and self.resume_mode is not None else ROVER_MODE_HOLD
            params = (float(CUSTOM_MODE_ENABLED), float(mode), 0.0, 0.0, 0.0, 0.0, 0.0)
        else:
            params = (1.0 if resume else 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        return self.mav.command_long_encode(
            self.link_cfg.target_system, self.link_cfg.target_component, self._command_id, 0, *params
        )

    def _send(self, now: float, resume: bool) -> None:
        self.send(COMMAND_KEY, self._command(resume))
        self._last_sent = now
        self.commands_sent += 1

    def update(self, stop_requested: bool, now: float) -> None:
        period = 1.0 / self.stop_cfg.command_retry_hz
        with self._lock:
            if stop_requested:
                self._clear_since = None
                if self.state in (CLEAR, RESUMING):
                    if self.state == CLEAR:
                        self.resume_mode = self._mode_to_restore()
                    log.warning("stop requested: sending %s to the controller", self._describe(False))
                    self.state = STOPPING
                    self._send(now, resume=False)
                elif self.state == STOPPING and now - self._last_sent >= period:
                    self._send(now, resume=False)
                return
            if self.state == CLEAR:
                return
            if self._clear_since is None:
                self._clear_since = now
            if self.state == RESUMING:
                if now - self._last_sent >= period:
                    self._send(now, resume=True)
                return
            if self.state == STOPPING and now - self._last_sent >= period:
                # still not acknowledged: keep insisting until the resume condition is met
                self._send(now, resume=False)
            if now - self._clear_since < self.stop_cfg.resume_after_s:
                return
            if not self.stop_cfg.auto_resume or self.state != STOPPED:
                log.info(
                    "stop request clear for %.1f s; controller left in its mode (%s)",
                    self.stop_cfg.resume_after_s,
                    "auto_resume off" if not self.stop_cfg.auto_resume else "stop never acknowledged",
                )
                self.state = CLEAR
                return
            if self.stop_cfg.stop_command == "mode" and self.resume_mode is None:
                log.warning("stop clear but no controller mode was seen before the stop; not resuming")
                self.state = CLEAR
                return
            log.info("stop clear for %.1f s: sending %s", self.stop_cfg.resume_after_s, self._describe(True))
            self.state = RESUMING
            self._send(now, resume=True)

    def _mode_to_restore(self) -> int | None:
        if self.controller_mode is None or self.controller_mode == ROVER_MODE_HOLD:
            return None
        return self.controller_mode

    def _describe(self, resume: bool) -> str:
        if self.stop_cfg.stop_command == "pause":
            return "MAV_CMD_DO_PAUSE_CONTINUE " + ("continue" if resume else "pause")
        mode = self.resume_mode if resume else ROVER_MODE_HOLD
        return f"MAV_CMD_DO_SET_MODE custom mode {mode}"

    def on_message(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.get_srcSystem() != self.link_cfg.target_system or msg.get_srcComponent() != self.link_cfg.target_component:
                return
            with self._lock:
                self.controller_mode = int(msg.custom_mode)
                self.controller_base_mode = int(msg.base_mode)
                if self.state == STOPPING and self.resume_mode is None:
                    # the first heartbeat seen came after the stop was sent but before it was obeyed
                    self.resume_mode = self._mode_to_restore()
        elif kind == "COMMAND_ACK" and int(msg.command) == self._command_id:
            with self._lock:
                accepted = int(msg.result) == int(self.dialect.MAV_RESULT_ACCEPTED)
                if not accepted:
                    log.warning("controller answered %s with result %d; repeating", self._describe(self.state == RESUMING), msg.result)
                    return
                self.acks += 1
                if self.state == STOPPING:
                    log.info("controller acknowledged the stop")
                    self.state = STOPPED
                elif self.state == RESUMING:
                    log.info("controller acknowledged the resume")
                    self.state = CLEAR
