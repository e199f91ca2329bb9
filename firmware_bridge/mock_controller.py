"""A simulated motor-controller firmware: the loopback peer of hardware-in-the-loop tests and the demo.

It behaves as the README (``firmware_bridge/README.md``) asks a real firmware to:

- sends its own HEARTBEAT at 1 Hz: a ground rover (``MAV_TYPE_GROUND_ROVER``,
  ArduPilot custom modes, starts in AUTO = 10);
- answers every ``COMMAND_LONG`` addressed to it with ``COMMAND_ACK``:
  ``MAV_CMD_DO_SET_MODE`` switches to ``param2`` (4 = HOLD stops the wheels),
  ``MAV_CMD_DO_PAUSE_CONTINUE`` holds (param1 = 0) or continues (param1 = 1);
  other commands are answered ``MAV_RESULT_UNSUPPORTED``;
- the fail-safe: the blades start only once a ``MOWER_PERCEPTION_STATUS`` with
  state OK and no stop arrived; when no status arrived for
  ``perception_timeout_ms`` (default 500 ms) it stops the blades and holds by
  itself; the blades stay off until statuses flow again with state OK and no stop;
- logs what it received, one line per message type per second.
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from firmware_bridge.connection import Connection
from firmware_bridge.link import open_link
from mowerd.errors import ConfigError
from protocol.codec import Codec

log = logging.getLogger(__name__)

#: ArduPilot Rover custom modes
MODE_MANUAL = 0
MODE_HOLD = 4
MODE_AUTO = 10
MODE_NAMES = {MODE_MANUAL: "MANUAL", MODE_HOLD: "HOLD", MODE_AUTO: "AUTO"}

#: the controller's own fail-safe and housekeeping rates
_TICK_S = 0.02
_HEARTBEAT_PERIOD_S = 1.0
_LOG_PERIOD_S = 1.0


@dataclass
class ControllerEvent:
    t: float
    what: str


@dataclass
class ControllerState:
    mode: int = MODE_AUTO
    #: off at boot: the blades start with the first good perception status
    blades_on: bool = False
    paused: bool = False
    #: True while the blades are kept off for want of a good perception status (also at boot)
    failsafe: bool = True
    #: message type -> count, since start
    received: Counter[str] = field(default_factory=Counter)
    #: message type -> the last message of that type
    last: dict[str, Any] = field(default_factory=dict)
    events: list[ControllerEvent] = field(default_factory=list)
    #: monotonic receive times of the COMMAND_LONGs and their command ids
    commands: list[tuple[float, int]] = field(default_factory=list)
    #: source (system, component) of every HEARTBEAT received
    heartbeat_sources: set[tuple[int, int]] = field(default_factory=set)


class MockController:
    """The firmware simulation on one port; use as a context manager or ``start()``/``close()``."""

    def __init__(
        self,
        port: str,
        baud: int = 115200,
        *,
        perception_timeout_ms: float = 500.0,
        system_id: int = 1,
        component_id: int = 1,
        initial_mode: int = MODE_AUTO,
        ack_commands: bool = True,
        ignore_first_commands: int = 0,
    ) -> None:
        self.codec = Codec(system_id, component_id)
        self.connection = Connection(open_link(port, baud), self.codec, on_message=self._on_message)
        self.perception_timeout_s = perception_timeout_ms / 1000.0
        #: answer commands at all (False: to test the daemon's retransmission)
        self.ack_commands = ack_commands
        #: do not answer the first N commands (as if they were lost on the wire)
        self.ignore_first_commands = ignore_first_commands
        self.state = ControllerState(mode=initial_mode)
        self._lock = threading.Lock()
        self._t0 = time.monotonic()
        self._last_status: float | None = None
        self._last_stop_flag: bool | None = None
        self._window: Counter[str] = Counter()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> MockController:
        self._t0 = time.monotonic()
        self.connection.start()
        self._thread = threading.Thread(target=self._tick_loop, name="mock-controller", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.connection.close(flush_timeout_s=0.2)

    def __enter__(self) -> MockController:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait_for(self, predicate: Any, timeout_s: float) -> bool:
        """Poll ``predicate(state)`` until it is true or ``timeout_s`` passed."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if predicate(self.state):
                    return True
            time.sleep(0.01)
        with self._lock:
            return bool(predicate(self.state))

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return {
                "mode": MODE_NAMES.get(self.state.mode, str(self.state.mode)),
                "blades_on": self.state.blades_on,
                "failsafe": self.state.failsafe,
                "received": dict(self.state.received),
                "events": [f"{e.t:6.2f}s {e.what}" for e in self.state.events],
                "garbage_bytes": self.codec.stats.garbage_bytes,
                "unknown_messages": self.codec.stats.unknown_messages,
            }

    # ------------------------------------------------------------------ behaviour

    def _event(self, what: str) -> None:
        t = time.monotonic() - self._t0
        self.state.events.append(ControllerEvent(t, what))
        log.info("controller: %s", what)

    def _set_mode(self, mode: int, why: str) -> None:
        if mode != self.state.mode:
            self._event(f"mode {MODE_NAMES.get(self.state.mode, self.state.mode)} -> {MODE_NAMES.get(mode, mode)} ({why})")
        self.state.mode = mode

    def _on_message(self, msg: Any) -> None:
        kind = msg.get_type()
        now = time.monotonic()
        with self._lock:
            self.state.received[kind] += 1
            self.state.last[kind] = msg
            self._window[kind] += 1
            if kind == "HEARTBEAT":
                self.state.heartbeat_sources.add((msg.get_srcSystem(), msg.get_srcComponent()))
            elif kind == "MOWER_PERCEPTION_STATUS":
                self._last_status = now
                if self._last_stop_flag is None or bool(msg.stop) != self._last_stop_flag:
                    self._last_stop_flag = bool(msg.stop)
                    self._event(f"perception stop flag {msg.stop} (state {msg.state}, reasons 0x{msg.stop_reason:02x})")
                if self.state.failsafe and msg.state == 0 and not msg.stop:
                    self.state.failsafe = False
                    self.state.blades_on = True
                    self._event("perception status ok: blades on")
            elif kind == "COMMAND_LONG" and msg.target_system == self.codec.system_id:
                self.state.commands.append((now, int(msg.command)))
                self._command(msg)

    def _command(self, msg: Any) -> None:
        d = self.codec.dialect
        if not self.ack_commands or len(self.state.commands) <= self.ignore_first_commands:
            return
        result = d.MAV_RESULT_ACCEPTED
        if msg.command == d.MAV_CMD_DO_SET_MODE:
            self._set_mode(int(msg.param2), "DO_SET_MODE")
            self.state.paused = int(msg.param2) == MODE_HOLD
        elif msg.command == d.MAV_CMD_DO_PAUSE_CONTINUE:
            if int(msg.param1) == 0:
                self.state.paused = True
                self._event("paused (DO_PAUSE_CONTINUE 0)")
            else:
                self.state.paused = False
                self._event("continue (DO_PAUSE_CONTINUE 1)")
        else:
            result = d.MAV_RESULT_UNSUPPORTED
        ack = self.codec.mav.command_ack_encode(
            int(msg.command), result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self.connection.send_priority("ack", ack)

    def _heartbeat(self) -> Any:
        d = self.codec.dialect
        base = d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | d.MAV_MODE_FLAG_SAFETY_ARMED
        return self.codec.mav.heartbeat_encode(
            d.MAV_TYPE_GROUND_ROVER, d.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.state.mode, d.MAV_STATE_ACTIVE
        )

    def _tick_loop(self) -> None:
        next_heartbeat = time.monotonic()
        next_log = time.monotonic() + _LOG_PERIOD_S
        while not self._stop.wait(_TICK_S):
            now = time.monotonic()
            with self._lock:
                since = now - self._last_status if self._last_status is not None else 0.0
                if since > self.perception_timeout_s and not self.state.failsafe:
                    self.state.failsafe = True
                    self.state.blades_on = False
                    self._event(f"FAIL-SAFE: no perception status for {since * 1000:.0f} ms: blades off")
                    self._set_mode(MODE_HOLD, "fail-safe")
                if now >= next_heartbeat:
                    self.connection.send(self._heartbeat())
                    next_heartbeat += _HEARTBEAT_PERIOD_S
                if now >= next_log:
                    self._log_window()
                    next_log += _LOG_PERIOD_S

    def _log_window(self) -> None:
        for kind, n in sorted(self._window.items()):
            log.info("controller received %-24s x%-3d last: %s", kind, n, _brief(self.state.last[kind]))
        self._window.clear()


def _brief(msg: Any) -> str:
    kind = msg.get_type()
    if kind == "MOWER_PERCEPTION_STATUS":
        return f"state={msg.state} stop={msg.stop} fps={msg.fps:.1f} latency={msg.latency:.0f}ms"
    if kind == "OBSTACLE_DISTANCE":
        near = min(msg.distances)
        return f"nearest sector {near} cm (max {msg.max_distance})"
    if kind == "DISTANCE_SENSOR":
        return f"current_distance={msg.current_distance} cm"
    if kind == "MOWER_OBSTACLE":
        return f"#{msg.track_id} {msg.distance:.2f} m at {msg.bearing:+.1f} deg, {msg.width:.2f} x {msg.height:.2f} m"
    if kind == "HEARTBEAT":
        return f"sys {msg.get_srcSystem()} comp {msg.get_srcComponent()} type {msg.type}"
    if kind == "COMMAND_LONG":
        return f"command {msg.command} p1={msg.param1:g} p2={msg.param2:g}"
    return ""


def main(args: argparse.Namespace) -> int:
    """``mowerd mock-controller --serial PORT [--perception-timeout-ms MS] [--duration S]``."""
    if args.baud <= 0:
        raise ConfigError(f"--baud: must be positive, got {args.baud}")
    if not args.perception_timeout_ms > 0:
        raise ConfigError(f"--perception-timeout-ms: must be positive, got {args.perception_timeout_ms:g}")
    if not args.duration >= 0:
        raise ConfigError(f"--duration: must be 0 (run until SIGTERM) or positive, got {args.duration:g}")
    ctl = MockController(args.serial, args.baud, perception_timeout_ms=args.perception_timeout_ms)
    import signal

    # the handler only notes the signal: setting an event that this thread waits on could wait for the lock
    # Event.wait holds around its checks (the handler runs on this thread, between two bytecodes)
    signalled: list[int] = []
    signal.signal(signal.SIGTERM, lambda signum, _frame: signalled.append(signum))
    end = time.monotonic() + args.duration if args.duration > 0 else math.inf
    with ctl:
        try:
            while not signalled and time.monotonic() < end:
                time.sleep(0.05)
        except KeyboardInterrupt:
            pass
    snap = ctl.snapshot()
    log.info("controller summary: mode %s, blades %s, received %s", snap["mode"],
             "on" if snap["blades_on"] else "off", snap["received"])
    return 0
