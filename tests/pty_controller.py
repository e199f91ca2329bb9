"""Test helper: a controller end that holds the master side of a real pseudo-terminal and can stop reading.

The daemon opens the slave (``port``) with pyserial, as it opens a USB adapter.  While ``paused`` nothing
reads the master, so the kernel's pty buffer (~18 KB on Linux) fills and the daemon's writes block and
time out, as they do when a controller's UART stops taking bytes.  What is read is parsed by the generated
MAVLink parser; each message is kept with its arrival time and the byte offset it ended at.
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from typing import Any

from protocol.codec import Codec


class PtyController:
    def __init__(self) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self.codec = Codec(1, 1)
        #: (arrival time, bytes received so far, message)
        self.arrivals: list[tuple[float, int, Any]] = []
        self.received_bytes = 0
        self.reading = threading.Event()
        self.reading.set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pty-controller", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            if not self.reading.wait(0.02):
                continue
            ready, _, _ = select.select([self.master], [], [], 0.02)
            if not ready or not self.reading.is_set():
                continue
            try:
                data = os.read(self.master, 65536)
            except OSError:
                return
            now = time.monotonic()
            self.received_bytes += len(data)
            for msg in self.codec.parse(data):
                self.arrivals.append((now, self.received_bytes, msg))

    def of_type(self, kind: str, since: float = 0.0) -> list[tuple[float, int, Any]]:
        return [a for a in list(self.arrivals) if a[2].get_type() == kind and a[0] >= since]

    def write(self, data: bytes) -> None:
        os.write(self.master, data)

    def close(self) -> None:
        self._stop.set()
        self.reading.set()
        self._thread.join(timeout=2.0)
        os.close(self.master)
        os.close(self._slave)

    def __enter__(self) -> PtyController:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
