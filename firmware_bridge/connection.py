"""A MAVLink connection over a ``Link``: a writer thread, a reader thread, reopening with back-off.

The reader thread owns the port: it opens it (retrying with a back-off that
doubles up to a cap, 1 s by default), reads and parses what the controller
sends, and closes it when it is lost.  The writer thread empties the
``OutboundQueue`` (priority lane first) while the port is open.  Neither ever
blocks the caller: :meth:`send` and :meth:`send_priority` only enqueue.

Telemetry is paced to the wire (``Link.bytes_per_s``): it is handed to the OS
only while less than ``paced_backlog_s`` of earlier bytes are still in flight, so
the kernel and adapter buffers never hold more than a few milliseconds of
telemetry for a stop command to wait behind.

On every (re)connection queued telemetry is discarded (it is stale) and
``on_connect`` is called, so the owner can send a fresh status at once.

A write that times out (the far end stopped reading: the OS buffers are full)
is counted; a priority item is put back in front of the lane, and the bytes
stuck in the OS output buffer are discarded (``Link.discard_output``): they are
old telemetry, and a stop command must not wait behind them once the far end
reads again.  For ``_STALL_HOLD_S`` after a timeout only priority items are
written (the status, the heartbeat, a stop command: a few hundred bytes a second
that a stalled buffer takes for many seconds); telemetry waits in its bounded
queue, oldest dropped first, then is tried again.  (A pty cannot tell whether
the far end reads: its output queue always reads as empty.)

Discarding the output buffer, like losing the port, can cut a frame: the far end
holds its first bytes, and a MAVLink parser (pymavlink's, the C library's) takes
as many following bytes as the cut header announced before it checks the CRC, so
the next frame (a stop command) would be eaten with it.  The first write after a
discard or a reconnection is therefore preceded by ``RESYNC_PAD``: zero bytes
enough to complete the longest frame, which the far end then drops as garbage
(a zero is no MAVLink start byte).  At 115200 baud it costs 24 ms once.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from firmware_bridge.link import Link
from firmware_bridge.writer import PRIORITY, OutboundQueue, Outgoing
from mowerd.errors import LinkError, LinkLostError
from protocol.codec import Codec

log = logging.getLogger(__name__)

#: how long the reader waits for bytes before looking at its flags again
_READ_POLL_S = 0.05
#: after a write timeout, telemetry waits this long (only priority items are written meanwhile)
_STALL_HOLD_S = 1.0
#: the longest MAVLink 2 frame: 10 header bytes, 255 payload, 2 CRC, 13 signature
MAX_FRAME_BYTES = 280
#: written before the first item after a discard or a reconnection (see the module's docstring)
RESYNC_PAD = bytes(MAX_FRAME_BYTES)


@dataclass
class LinkStats:
    connects: int = 0
    losses: int = 0
    open_failures: int = 0
    sent_messages: int = 0
    sent_bytes: int = 0
    write_timeouts: int = 0
    #: priority items put back after a failed write (sent again, never dropped)
    requeued_priority: int = 0
    #: times the OS output buffer was discarded after a write timeout
    output_discards: int = 0
    #: resync pads written (after a discard or a reconnection, before the next item)
    resync_pads: int = 0


class Connection:
    def __init__(
        self,
        link: Link,
        codec: Codec,
        *,
        telemetry_queue_messages: int = 64,
        initial_backoff_s: float = 0.1,
        max_backoff_s: float = 1.0,
        on_connect: Callable[[], None] | None = None,
        on_message: Callable[[Any], None] | None = None,
        paced_backlog_s: float = 0.02,
    ) -> None:
        self.link = link
        #: telemetry is written only while less than this much (seconds of wire time) is still in flight
        self.paced_backlog_s = paced_backlog_s
        self._wire_free_at = 0.0
        #: after a write timeout: only priority items are written until then (monotonic seconds)
        self._stalled_until = 0.0
        #: a frame may have been cut on the wire: pad before the next item
        self._resync = False
        self.codec = codec
        self.queue = OutboundQueue(telemetry_queue_messages)
        self.initial_backoff_s = initial_backoff_s
        self.max_backoff_s = max_backoff_s
        self.on_connect = on_connect
        self.on_message = on_message
        self.stats = LinkStats()
        self._connected = threading.Event()
        self._lost = threading.Event()
        self._closing = threading.Event()
        self._flush_deadline = 0.0
        self._threads: list[threading.Thread] = []

    # ------------------------------------------------------------------ API

    def start(self) -> Connection:
        for target, name in ((self._read_loop, "link-reader"), (self._write_loop, "link-writer")):
            t = threading.Thread(target=target, name=f"{name}:{self.link.name}", daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def send(self, msg: Any) -> None:
        """Queue a telemetry message (may be dropped oldest-first under back-pressure)."""
        self.queue.put_telemetry(self.codec.pack(msg))

    def send_priority(self, key: str, msg: Any, first: bool = False) -> None:
        """Queue a message ahead of all telemetry; never dropped (a newer one with the same key replaces it).

        ``first`` puts it ahead of the other priority items too (the fresh status after a reconnect).
        """
        self.queue.put_priority(key, self.codec.pack(msg), first=first)

    @property
    def connected(self) -> bool:
        return self._connected.is_set()

    def wait_connected(self, timeout_s: float) -> bool:
        return self._connected.wait(timeout_s)

    def close(self, flush_timeout_s: float = 0.5) -> None:
        """Send what is queued, priority first (for at most ``flush_timeout_s``), then close the port."""
        self._flush_deadline = time.monotonic() + flush_timeout_s
        self._closing.set()
        for t in self._threads:
            t.join(timeout=flush_timeout_s + 1.0)
        self._threads.clear()
        self.link.close()
        self._connected.clear()

    def __enter__(self) -> Connection:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ threads

    def _mark_lost(self, exc: BaseException) -> None:
        if self._connected.is_set():
            self._connected.clear()
            self.stats.losses += 1
            log.warning("%s; reopening (back-off up to %.1f s)", exc, self.max_backoff_s)
        self._lost.set()

    def _open(self, backoff_s: float, failures: int) -> float:
        """Try to open the port; returns the next back-off."""
        try:
            self.link.open()
        except LinkError as exc:
            self.stats.open_failures += 1
            if failures == 0:
                log.warning("%s; retrying every %.1f s at most", exc, self.max_backoff_s)
            else:
                log.debug("%s (attempt %d)", exc, failures + 1)
            self._closing.wait(backoff_s)
            return min(backoff_s * 2.0, self.max_backoff_s)
        self._lost.clear()
        self._stalled_until = 0.0
        self._resync = self.stats.connects > 0  # the far end may hold the start of a frame cut by the loss
        dropped = self.queue.clear_telemetry()
        self.stats.connects += 1
        log.info("link %s open%s", self.link.name, f" ({dropped} stale telemetry dropped)" if dropped else "")
        self._connected.set()
        if self.on_connect is not None:
            try:
                self.on_connect()
            except Exception:
                log.exception("on_connect hook failed")
        return self.initial_backoff_s

    def _read_loop(self) -> None:
        backoff = self.initial_backoff_s
        failures = 0
        while not self._closing.is_set():
            if self._lost.is_set() and self.link.is_open:
                self.link.close()
            if not self.link.is_open:
                next_backoff = self._open(backoff, failures)
                failures = 0 if self.link.is_open else failures + 1
                backoff = next_backoff
                continue
            try:
                data = self.link.read(_READ_POLL_S)
            except LinkLostError as exc:
                self._mark_lost(exc)
                self.link.close()
                continue
            if not data:
                continue
            for msg in self.codec.parse(data):
                if self.on_message is not None:
                    try:
                        self.on_message(msg)
                    except Exception:
                        log.exception("on_message hook failed on %s", msg.get_type())

    def _write_loop(self) -> None:
        while True:
            if self._closing.is_set():
                if time.monotonic() > self._flush_deadline or self.queue.pending() == (0, 0):
                    return
            if not self._connected.wait(0.05):
                continue
            # pacing: while more than paced_backlog_s of bytes are still on their way out of the OS
            # buffers, only a priority item may be written (it then waits behind that little only)
            backlog = self._wire_free_at - time.monotonic()
            telemetry_ok = backlog <= self.paced_backlog_s and time.monotonic() >= self._stalled_until
            wait = 0.05 if telemetry_ok else min(0.05, backlog - self.paced_backlog_s)
            item = self.queue.get(wait, telemetry=telemetry_ok)
            if item is None:
                continue
            self._write(item)

    def _write(self, item: Outgoing) -> None:
        padded = self._resync
        data = RESYNC_PAD + item.data if padded else item.data
        try:
            self.link.write(data)
        except TimeoutError:
            self.stats.write_timeouts += 1
            if self.stats.write_timeouts == 1:
                log.warning("link %s: a write timed out (the far end does not read); unsent telemetry is "
                            "discarded, the priority lane retries", self.link.name)
            self.link.discard_output()
            self.stats.output_discards += 1
            self._resync = True
            self._wire_free_at = 0.0
            self._stalled_until = time.monotonic() + _STALL_HOLD_S
            self._requeue(item)
            return
        except LinkLostError as exc:
            self._requeue(item)
            self._mark_lost(exc)
            return
        if padded:
            self._resync = False
            self.stats.resync_pads += 1
        self.stats.sent_messages += 1
        self.stats.sent_bytes += len(data)
        rate = self.link.bytes_per_s
        if rate:
            now = time.monotonic()
            self._wire_free_at = max(now, self._wire_free_at) + len(data) / rate

    def _requeue(self, item: Outgoing) -> None:
        if item.lane == PRIORITY:
            self.stats.requeued_priority += 1
            self.queue.requeue_priority(item)
