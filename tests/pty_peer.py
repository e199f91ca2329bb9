"""Test helpers: waiting for a condition, stopping a daemon process as systemd does, and the far end of a
pseudo-terminal cable (firmware_bridge.peer)."""

from __future__ import annotations

import signal
import subprocess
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


def terminate(proc: subprocess.Popen[str], timeout_s: float = 10.0) -> tuple[str, str, float]:
    """SIGTERM to ``proc``, then its stdout, its stderr and the seconds it took to exit."""
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()  # the test fails, and leaves no daemon behind to load the machine for the tests after it
        proc.communicate()
        raise
    return out or "", err or "", time.monotonic() - t0


#: the far end of the cable, as the daemon's tests use it
Peer = CablePeer
