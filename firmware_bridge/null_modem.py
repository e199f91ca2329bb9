"""A null-modem cable between two pseudo-terminals, for hardware-in-the-loop tests and the demo.

Two ``os.openpty`` pairs; a thread copies bytes between the two master ends.
Each side is reached through a stable symlink (like ``/dev/serial/by-id/...``)
pointing at its ``/dev/pts/N``, so both ends are opened with pyserial by path.
:meth:`unplug` closes one side's pty (the program on it sees the port vanish:
read/write errors, then "no such file"), :meth:`replug` creates a fresh pty and
points the symlink at it again, as a USB adapter that comes back does.
"""

from __future__ import annotations

import logging
import os
import select
import threading
import time
import tty
from pathlib import Path

log = logging.getLogger(__name__)

_CHUNK = 4096
#: with a baud rate, bytes cross in small chunks so a byte waits only for those ahead of it
_PACED_CHUNK = 32
#: how long the cable waits for a side that does not read before it drops bytes
_STALL_S = 1.0
#: a paced line idle for longer than this restarts its schedule
_IDLE_S = 0.1


class _Side:
    def __init__(self, link_path: Path) -> None:
        self.link_path = link_path
        self.master = -1
        self.slave = -1
        self.plug()

    def plug(self) -> None:
        self.master, self.slave = os.openpty()
        # raw mode at once: no echo, no line discipline, even before the program opens the port
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        tmp = self.link_path.with_name(self.link_path.name + ".new")
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        tmp.symlink_to(os.ttyname(self.slave))
        tmp.replace(self.link_path)

    def unplug(self) -> None:
        if self.link_path.is_symlink():
            self.link_path.unlink()
        for fd in (self.master, self.slave):
            if fd >= 0:
                os.close(fd)
        self.master = self.slave = -1

    @property
    def plugged(self) -> bool:
        return self.master >= 0


class NullModem:
    """Two serial ports, ``port_a`` and ``port_b`` (symlink paths), wired to each other.

    Pseudo-terminals have no baud rate; with ``baud`` the cable carries bytes no
    faster than a real 8N1 UART at that rate (``baud / 10`` bytes per second), so
    a sender sees real back-pressure once the kernel's buffers are full.
    """

    def __init__(self, directory: str | os.PathLike[str], baud: int | None = None) -> None:
        self._bytes_per_s = baud / 10.0 if baud else None
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        self._sides = {"a": _Side(d / "ttyA"), "b": _Side(d / "ttyB")}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        #: bytes carried a -> b and b -> a
        self.carried = {"a": 0, "b": 0}
        self._wire_free = {"a": 0.0, "b": 0.0}
        self._thread = threading.Thread(target=self._run, name="null-modem", daemon=True)
        self._thread.start()

    @property
    def port_a(self) -> str:
        return str(self._sides["a"].link_path)

    @property
    def port_b(self) -> str:
        return str(self._sides["b"].link_path)

    def unplug(self, side: str) -> None:
        with self._lock:
            self._sides[side].unplug()
        os.write(self._wake_w, b"x")

    def replug(self, side: str) -> None:
        with self._lock:
            if not self._sides[side].plugged:
                self._sides[side].plug()
        os.write(self._wake_w, b"x")

    def close(self) -> None:
        self._stop.set()
        os.write(self._wake_w, b"x")
        self._thread.join(timeout=2.0)
        for side in self._sides.values():
            if side.plugged:
                side.unplug()
        os.close(self._wake_r)
        os.close(self._wake_w)

    def __enter__(self) -> NullModem:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                fds = {name: s.master for name, s in self._sides.items() if s.plugged}
            readable, _, _ = select.select([*fds.values(), self._wake_r], [], [], 0.5)
            if self._wake_r in readable:
                os.read(self._wake_r, 64)
            with self._lock:
                for name, fd in fds.items():
                    if fd not in readable or self._sides[name].master != fd:
                        continue
                    other = self._sides["b" if name == "a" else "a"]
                    try:
                        data = os.read(fd, _CHUNK if self._bytes_per_s is None else _PACED_CHUNK)
                    except (BlockingIOError, OSError):
                        continue
                    if self._bytes_per_s is not None:
                        # the bytes' time on the wire, on an absolute schedule: a UART's clock does not
                        # slow down when this thread is late (it catches up), only an idle line restarts it
                        now = time.monotonic()
                        start = self._wire_free[name] if self._wire_free[name] > now - _IDLE_S else now
                        due = start + len(data) / self._bytes_per_s
                        self._wire_free[name] = due
                        if due > now:
                            time.sleep(due - now)
                    if other.plugged and data:
                        self.carried[name] += _write_all(other.master, data)


def _write_all(fd: int, data: bytes) -> int:
    """Write ``data``, waiting up to ``_STALL_S`` for a slow reader (as hardware flow control would);
    what still does not fit is dropped, as a UART without flow control drops it.  Returns bytes written."""
    view = memoryview(data)
    written = 0
    while written < len(view):
        try:
            written += os.write(fd, view[written:])
        except BlockingIOError:
            _, writable, _ = select.select([], [fd], [], _STALL_S)
            if not writable:
                log.debug("null modem: reader stalled, %d bytes dropped", len(view) - written)
                break
        except OSError:
            break
    return written
