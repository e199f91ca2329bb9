"""The outgoing queue: a bounded telemetry lane and a priority lane that is never dropped.

Telemetry (OBSTACLE_DISTANCE, DISTANCE_SENSOR, MOWER_OBSTACLE, HEARTBEAT) goes
to a bounded FIFO; when the port cannot keep up the oldest telemetry is
dropped (and counted), never the newest.  Stop/resume commands and the
perception status go to the priority lane, which the writer always empties
first, so a stop command waits at most for the one packet being written.
The writer paces telemetry to what the wire carries (see ``Connection``), so
the bytes a stop command waits behind in OS buffers stay a few milliseconds.
Priority items carry a key: a newer item with the same key replaces the
pending one (a re-sent stop command supersedes the unsent copy, the newest
status supersedes an older one), so the lane cannot grow while the port is
down, yet the newest command of each kind is always kept.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass

TELEMETRY = "telemetry"
PRIORITY = "priority"


@dataclass(frozen=True)
class Outgoing:
    lane: str
    key: str
    data: bytes


class OutboundQueue:
    """Thread-safe two-lane queue; :meth:`get` returns priority items before telemetry."""

    def __init__(self, telemetry_max: int) -> None:
        if telemetry_max < 1:
            raise ValueError("telemetry_max must be >= 1")
        self._telemetry: deque[bytes] = deque()
        self._telemetry_max = telemetry_max
        self._priority: OrderedDict[str, bytes] = OrderedDict()
        self._cond = threading.Condition()
        #: telemetry messages dropped because the queue was full (oldest first)
        self.dropped_telemetry = 0

    def put_telemetry(self, data: bytes) -> None:
        with self._cond:
            if len(self._telemetry) >= self._telemetry_max:
                self._telemetry.popleft()
                self.dropped_telemetry += 1
            self._telemetry.append(data)
            self._cond.notify()

    def put_priority(self, key: str, data: bytes, first: bool = False) -> None:
        """Queue ``data`` under ``key`` (replacing a pending item with that key); ``first`` puts it in front."""
        with self._cond:
            self._priority[key] = data
            if first:
                self._priority.move_to_end(key, last=False)
            self._cond.notify()

    def requeue_priority(self, item: Outgoing) -> None:
        """Put back a priority item whose write failed (in front, unless a newer copy is pending)."""
        with self._cond:
            if item.key not in self._priority:
                self._priority[item.key] = item.data
                self._priority.move_to_end(item.key, last=False)
            self._cond.notify()

    def get(self, timeout_s: float, telemetry: bool = True) -> Outgoing | None:
        """The next item, priority first; with ``telemetry=False`` only a priority item is returned."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not self._priority and not (telemetry and self._telemetry):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)
            if self._priority:
                key, data = self._priority.popitem(last=False)
                return Outgoing(PRIORITY, key, data)
            return Outgoing(TELEMETRY, "", self._telemetry.popleft())

    def clear_telemetry(self) -> int:
        """Forget queued telemetry (stale after a reconnect); returns how many were dropped."""
        with self._cond:
            n = len(self._telemetry)
            self._telemetry.clear()
            return n

    def pending(self) -> tuple[int, int]:
        """(priority, telemetry) items waiting."""
        with self._cond:
            return len(self._priority), len(self._telemetry)
