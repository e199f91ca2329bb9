"""The systemd notify protocol (sd_notify(3)), spoken by the daemon itself.

Datagrams such as ``READY=1``, ``WATCHDOG=1``, ``STATUS=...`` and
``STOPPING=1`` go to the ``AF_UNIX`` datagram socket named by
``NOTIFY_SOCKET`` (a path, or an abstract name starting with ``@``).  Without
``NOTIFY_SOCKET`` (not started by systemd) every call is a no-op.

The watchdog (sd_watchdog_enabled(3)): ``WATCHDOG_USEC`` is the interval,
``WATCHDOG_PID`` (if set) must be our pid; we ping at least every half of it.
There is deliberately no timer thread: :meth:`Notifier.watchdog_tick` is called
by the main loop each time it made progress (a frame processed, or a pass of
the deliberate camera-lost state), so a stuck perception loop stops the pings
and systemd restarts the service.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from collections.abc import Callable, Mapping

log = logging.getLogger(__name__)

#: sd_watchdog_enabled(3) asks for a ping at least every half of WATCHDOG_USEC; the main loop's ticks
#: are rate-limited to one ping per quarter, so any loop that progresses at least every quarter
#: interval pings within the half (and a 10 fps loop does not send 10 datagrams a second)
WATCHDOG_MIN_GAP_FRACTION = 0.25


def watchdog_interval_s(environ: Mapping[str, str] | None = None, pid: int | None = None) -> float | None:
    """The watchdog interval in seconds from ``WATCHDOG_USEC``/``WATCHDOG_PID``, or ``None`` when disabled."""
    env = os.environ if environ is None else environ
    usec = env.get("WATCHDOG_USEC", "").strip()
    if not usec:
        return None
    try:
        value = int(usec)
    except ValueError:
        log.warning("ignoring WATCHDOG_USEC=%r: not an integer", usec)
        return None
    if value <= 0:
        return None
    wpid = env.get("WATCHDOG_PID", "").strip()
    if wpid:
        try:
            if int(wpid) != (os.getpid() if pid is None else pid):
                return None  # the watchdog is meant for another process
        except ValueError:
            log.warning("ignoring WATCHDOG_PID=%r: not an integer", wpid)
            return None
    return value / 1e6


def _socket_address(name: str) -> str | bytes:
    if name.startswith("@"):
        return b"\0" + name[1:].encode()  # abstract namespace (Linux)
    return name


class Notifier:
    """Sends sd_notify datagrams; a no-op without ``NOTIFY_SOCKET``."""

    def __init__(
        self,
        environ: Mapping[str, str] | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        pid: int | None = None,
    ) -> None:
        env = os.environ if environ is None else environ
        self._clock = clock
        self._address: str | bytes | None = None
        self._sock: socket.socket | None = None
        name = env.get("NOTIFY_SOCKET", "")
        if name:
            self._address = _socket_address(name)
            try:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            except OSError as exc:
                log.warning("cannot create the notify socket: %s", exc)
                self._address = None
        self.watchdog_s = watchdog_interval_s(env, pid)
        self._last_ping: float | None = None
        self._warned = False

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    @property
    def watchdog_enabled(self) -> bool:
        return self.enabled and self.watchdog_s is not None

    def notify(self, *assignments: str) -> bool:
        """Send ``VAR=value`` lines in one datagram; True when it was sent."""
        if self._sock is None or self._address is None:
            return False
        payload = "\n".join(a.replace("\n", " ") for a in assignments).encode()
        try:
            # non-blocking: a full receive queue must never stall the perception loop
            self._sock.sendto(payload, socket.MSG_DONTWAIT, self._address)
        except OSError as exc:
            if not self._warned:  # systemd gone or socket full: never let it take the daemon down
                log.warning("sd_notify to %r failed: %s", self._address, exc)
                self._warned = True
            return False
        return True

    def ready(self, status: str | None = None) -> bool:
        return self.notify("READY=1", *([f"STATUS={status}"] if status else []))

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={text}")

    def stopping(self, status: str | None = None) -> bool:
        return self.notify("STOPPING=1", *([f"STATUS={status}"] if status else []))

    def watchdog(self) -> bool:
        """Ping the watchdog now (unconditionally)."""
        self._last_ping = self._clock()
        return self.notify("WATCHDOG=1")

    def watchdog_tick(self) -> bool:
        """Called by the main loop on progress; pings unless the last ping is under a quarter interval old."""
        if not self.watchdog_enabled or self.watchdog_s is None:
            return False
        now = self._clock()
        if self._last_ping is not None and now - self._last_ping < self.watchdog_s * WATCHDOG_MIN_GAP_FRACTION:
            return False
        return self.watchdog()

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> Notifier:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
