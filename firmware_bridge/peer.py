"""The far end of a serial cable that only listens: plain pyserial + the generated MAVLink parser.

What a controller that is not ours would see: every byte (``raw``), every decoded message (``msgs``)
with its monotonic arrival time (``times``), and the same per message type (``arrivals(kind)``).
The hardware-in-the-loop tests and ``bench/link.py`` use it on the other end of a pseudo-terminal.
Bytes are read as soon as the first one arrives (no waiting for a full buffer), so arrival times
are what the wire delivers.
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from types import TracebackType
from typing import Any

import serial

from protocol.codec import Codec

#: how long one read waits for the first byte, so ``close`` is served quickly
_READ_TIMEOUT_S = 0.02


class CablePeer:
    """Collect what arrives on ``port`` (a device, a pseudo-terminal or a pyserial URL)."""

    def __init__(self, port: str, signing_key: bytes | None = None, baud: int = 115200) -> None:
        self.ser = serial.serial_for_url(port, baud, timeout=_READ_TIMEOUT_S)
        self.codec = Codec(1, 1, signing_key)
        self.msgs: list[Any] = []
        #: monotonic arrival time of each message in ``msgs``
        self.times: list[float] = []
        #: every byte received, in order
        self.raw = bytearray()
        self._by_type: defaultdict[str, list[tuple[float, Any]]] = defaultdict(list)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cable-peer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.ser.read(1)
                if data and self.ser.in_waiting:
                    data += self.ser.read(self.ser.in_waiting)
            except (serial.SerialException, OSError, TypeError):
                return  # the cable was unplugged (or the port closed under us)
            if not data:
                continue
            now = time.monotonic()
            self.raw += data
            for msg in self.codec.parse(data):
                self.msgs.append(msg)
                self.times.append(now)
                self._by_type[msg.get_type()].append((now, msg))

    def arrivals(self, kind: str) -> list[tuple[float, Any]]:
        """``(arrival time, message)`` of every message of type ``kind`` so far."""
        return list(self._by_type.get(kind, ()))

    def of_type(self, kind: str) -> list[Any]:
        return [m for _, m in self.arrivals(kind)]

    def types(self) -> list[str]:
        return [m.get_type() for m in list(self.msgs)]

    def write(self, data: bytes) -> None:
        self.ser.write(data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.ser.close()

    def __enter__(self) -> CablePeer:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
