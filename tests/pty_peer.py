"""Test helper: the far end of a pseudo-terminal cable, plain pyserial + the generated MAVLink parser."""

from __future__ import annotations

import threading
import time
from typing import Any

import serial

from protocol.codec import Codec


def wait_until(predicate: Any, timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return bool(predicate())


class Peer:
    """The far end of the cable: plain pyserial + the generated parser, collecting what arrives."""

    def __init__(self, port: str, signing_key: bytes | None = None) -> None:
        self.ser = serial.Serial(port, 115200, timeout=0.05)
        self.codec = Codec(1, 1, signing_key)
        self.msgs: list = []
        #: monotonic arrival time of each message
        self.times: list[float] = []
        #: every byte received, in order
        self.raw = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.ser.read(4096)
            except serial.SerialException:
                return  # the cable was unplugged
            if data:
                self.raw += data
                for msg in self.codec.parse(data):
                    self.msgs.append(msg)
                    self.times.append(time.monotonic())

    def of_type(self, kind: str) -> list:
        return [m for m in list(self.msgs) if m.get_type() == kind]

    def write(self, data: bytes) -> None:
        self.ser.write(data)

    def types(self) -> list[str]:
        return [m.get_type() for m in self.msgs]

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.ser.close()


