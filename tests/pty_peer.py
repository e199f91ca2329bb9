"""Test helpers: waiting for a condition, and the far end of a pseudo-terminal cable (firmware_bridge.peer)."""

from __future__ import annotations

import time
from typing import Any

from firmware_bridge.peer import CablePeer


def wait_until(predicate: Any, timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return bool(predicate())


#: the far end of the cable, as the daemon's tests use it
Peer = CablePeer
