"""The ``serial`` link backend: pyserial's ``serial_for_url`` (device paths, pseudo-terminals, socket:// URLs)."""

from __future__ import annotations

import logging
from typing import Any

import serial

from firmware_bridge.link import Link
from mowerd.errors import LinkError, LinkLostError

log = logging.getLogger(__name__)

#: read at most this many bytes at once (a few MAVLink packets)
_READ_CHUNK = 4096


class SerialLink(Link):
    def __init__(self, port: str, baud: int = 115200, write_timeout_s: float = 0.5) -> None:
        self.name = port
        self.port = port
        self.baud = baud
        self.write_timeout_s = write_timeout_s
        self._serial: Any = None

    def open(self) -> None:
        if self._serial is not None:
            return
        try:
            # exclusive: an flock on the device, so a second program on the same port (a second mowerd,
            # a terminal left open) fails to open it with a clear error instead of both stealing bytes
            self._serial = serial.serial_for_url(
                self.port, baudrate=self.baud, timeout=0, write_timeout=self.write_timeout_s,
                exclusive=True,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(f"serial port {self.port}: cannot open ({_reason(exc)})") from exc

    def close(self) -> None:
        ser, self._serial = self._serial, None
        if ser is not None:
            try:
                ser.close()
            except (serial.SerialException, OSError) as exc:
                log.debug("closing %s: %s", self.port, exc)

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    @property
    def bytes_per_s(self) -> float | None:
        # 8N1: a start bit, 8 data bits and a stop bit per byte.  A socket:// URL has no baud rate but
        # is paced all the same (it usually bridges to a UART further on).
        return self.baud / 10.0

    def _port(self) -> Any:
        if self._serial is None:
            raise LinkLostError(f"serial port {self.port}: not open")
        return self._serial

    def read(self, timeout_s: float) -> bytes:
        ser = self._port()
        try:
            if ser.timeout != timeout_s:
                ser.timeout = timeout_s  # reconfigures the port: done only when the timeout changes
            first = ser.read(1)
            if not first:
                return b""
            waiting = min(_READ_CHUNK, max(ser.in_waiting, 0))
            return bytes(first) + (bytes(ser.read(waiting)) if waiting else b"")
        except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
            # pyserial raises SerialException ("device reports readiness to read but returned no
            # data") when the other end of a pty or a USB adapter went away
            raise LinkLostError(f"serial port {self.port}: lost ({_reason(exc)})") from exc

    def write(self, data: bytes) -> None:
        ser = self._port()
        try:
            ser.write(data)
        except serial.SerialTimeoutException as exc:
            raise TimeoutError(f"serial port {self.port}: write timed out") from exc
        except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
            raise LinkLostError(f"serial port {self.port}: lost ({_reason(exc)})") from exc


    def discard_output(self) -> None:
        ser = self._serial
        if ser is None:
            return
        try:
            ser.reset_output_buffer()  # tcflush(TCOFLUSH): the bytes the far end has not taken yet
        except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
            log.debug("discarding the output of %s: %s", self.port, exc)


def _reason(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]
