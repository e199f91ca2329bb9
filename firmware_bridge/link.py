"""One interface for every link to the motor controller, backends looked up by name and imported lazily.

Modelled on python-can's ``BusABC``: ``open_link("/dev/ttyACM0")``,
``open_link("/dev/pts/7")``, ``open_link("socket://host:5760")`` and
``open_link("serial:/dev/serial/by-id/...")`` all return a ``Link``.  A spec
with a known ``name:`` prefix picks that backend; anything else (a device path,
a pyserial URL) goes to the ``serial`` backend, which uses pyserial's
``serial_for_url``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

from mowerd.errors import ConfigError
from mowerd.lazy_import import load

#: backend name -> "module:Class"; the module is imported on first use
BACKENDS: dict[str, str] = {
    "serial": "firmware_bridge.serial_link:SerialLink",
}


class Link(ABC):
    """A byte pipe to the controller that can be (re)opened.

    ``open`` raises ``LinkError`` when the port cannot be opened; ``read`` and
    ``write`` raise ``LinkLostError`` when the port went away (the owner closes
    it and calls ``open`` again later).
    """

    #: what to call the link in log lines (the port name)
    name: str = ""

    @abstractmethod
    def open(self) -> None:
        """Open the port."""

    @abstractmethod
    def close(self) -> None:
        """Close the port (idempotent)."""

    @property
    @abstractmethod
    def is_open(self) -> bool:
        """True between a successful ``open`` and ``close``."""

    @abstractmethod
    def read(self, timeout_s: float) -> bytes:
        """Bytes received, waiting at most ``timeout_s`` for the first; ``b""`` when none arrived."""

    @property
    def bytes_per_s(self) -> float | None:
        """What the wire carries (None = as fast as the writer goes); the writer paces telemetry to it."""
        return None

    def discard_output(self) -> None:  # noqa: B027 - optional: a link without OS buffers has nothing to drop
        """Drop the bytes written but not yet sent (the OS and adapter buffers), if the link can."""

    @abstractmethod
    def write(self, data: bytes) -> None:
        """Send all of ``data``; raises ``LinkLostError`` on a lost port, ``TimeoutError`` on back-pressure."""


def register_link(name: str, target: str) -> None:
    """Register a backend ``module:Class`` under ``name`` (for plug-ins)."""
    BACKENDS[name] = target


def open_link(spec: str, baud: int = 115200, **options: Any) -> Link:
    """Build (not open) the link for ``spec``: ``[backend:]PORT``; a bare path or URL means ``serial``."""
    if not spec:
        raise ConfigError("link.serial: empty port")
    name, sep, rest = spec.partition(":")
    if sep and name in BACKENDS and not rest.startswith("//"):
        backend, port = name, rest
    else:
        backend, port = "serial", spec
    cls: Any = load(BACKENDS[backend])
    link: Link = cls(port, baud=baud, **options)
    return link
