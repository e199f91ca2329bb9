"""The generated dialect's ``MAVLink`` class, wrapped for a link shared by several threads.

Encoding and decoding use two separate generated ``MAVLink`` objects: the
encoder owns our system/component ids, the sequence number and the outgoing
signature; the decoder owns the parser state and runs in the reader thread.
``Codec.pack`` returns the bytes of one message instead of writing them, so the
writer can put a stop command in its priority lane and telemetry in its
bounded queue.  No ``mavutil``: no globals, no prints, no environment changes.
"""

from __future__ import annotations

import importlib
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from mowerd.errors import ConfigError, LinkError

#: MAVLink 2 signing timestamps count 10 microsecond units since 2015-01-01 00:00:00 UTC
_SIGNING_EPOCH_S = 1420070400
_SIGNING_KEY_BYTES = 32


def dialect() -> ModuleType:
    """The generated bindings (``protocol.generated.mower``); a clear error when not generated yet."""
    try:
        return importlib.import_module("protocol.generated.mower")
    except ImportError as exc:
        raise LinkError("MAVLink bindings protocol/generated/mower.py are missing: run `make generate`") from exc


def load_signing_key(path: str) -> bytes:
    """A 32-byte MAVLink 2 signing key from a file holding the raw bytes or 64 hex digits."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ConfigError(f"link.signing_key_file {path}: cannot read ({exc.strerror})") from exc
    if len(data) == _SIGNING_KEY_BYTES:
        return data
    text = data.strip()
    try:
        key = bytes.fromhex(text.decode("ascii"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"link.signing_key_file {path}: not 32 raw bytes nor 64 hex digits") from exc
    if len(key) != _SIGNING_KEY_BYTES:
        raise ConfigError(f"link.signing_key_file {path}: key is {len(key)} bytes, expected 32")
    return key


class _Capture:
    """The encoder's ``file``: holds the bytes of the message just packed."""

    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        self.data = bytes(data)


@dataclass
class ParseStats:
    """What the decoder saw: good messages, skipped garbage, messages of ids we do not know."""

    messages: int = 0
    garbage_bytes: int = 0
    bad_packets: int = 0
    unknown_messages: int = 0
    bytes_received: int = 0


class Codec:
    """Encoder and decoder of the mower dialect for one end of a link."""

    def __init__(self, system_id: int, component_id: int, signing_key: bytes | None = None) -> None:
        self.dialect = dialect()
        self._capture = _Capture()
        self._lock = threading.Lock()
        #: the encoder; use its ``*_encode`` methods to build messages, then :meth:`pack`
        self.mav: Any = self.dialect.MAVLink(self._capture, system_id, component_id)
        self._parser: Any = self.dialect.MAVLink(None, system_id, component_id)
        self._parser.robust_parsing = True
        self.stats = ParseStats()
        if signing_key is not None:
            stamp = int((time.time() - _SIGNING_EPOCH_S) * 100_000)
            for mav in (self.mav, self._parser):
                mav.signing.secret_key = signing_key
                mav.signing.link_id = 0
                mav.signing.timestamp = stamp
            self.mav.signing.sign_outgoing = True

    @property
    def system_id(self) -> int:
        return int(self.mav.srcSystem)

    @property
    def component_id(self) -> int:
        return int(self.mav.srcComponent)

    def pack(self, msg: Any) -> bytes:
        """The wire bytes of ``msg`` (next sequence number, signed when a key is set)."""
        with self._lock:
            self.mav.send(msg)
            return self._capture.data

    def parse(self, data: bytes) -> list[Any]:
        """Feed received bytes; returns the complete, valid, known messages.

        Garbage bytes, packets with a bad CRC or signature and messages of
        unknown ids are counted in :attr:`stats` and skipped.
        """
        self.stats.bytes_received += len(data)
        out: list[Any] = []
        msgs = self._parser.parse_buffer(data) or []
        for msg in msgs:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                if msg.reason == "Bad prefix":
                    self.stats.garbage_bytes += len(msg.data)
                else:
                    self.stats.bad_packets += 1
                    self.stats.garbage_bytes += len(msg.data)
            elif kind.startswith("UNKNOWN_"):
                self.stats.unknown_messages += 1
            else:
                self.stats.messages += 1
                out.append(msg)
        return out
