"""``mowerd run``: camera -> perception -> MAVLink 2 to the motor controller.

Three activities, each in its own thread, none waiting for another:

- the perception loop: read a frame, ``Perception.process``, queue
  OBSTACLE_DISTANCE + DISTANCE_SENSOR as soon as the frame's obstacles are known
  (before the person detector's result, which they do not need), then the stop
  the complete frame asks for and one MOWER_OBSTACLE per obstacle.  The
  calling thread only waits for it to end or for a stop request (SIGTERM): a
  slow frame or a long pacing sleep then does not hold up the exit;
- the ticker (20 Hz): HEARTBEAT at ``link.heartbeat_rate_hz``, MOWER_PERCEPTION_STATUS
  at ``link.status_rate_hz`` *even when no frame arrives* (so the controller sees
  "camera lost"), and the stop/resume state machine (``firmware_bridge.stop_command``);
- the link's reader and writer (``firmware_bridge.connection``): never block the
  perception, reopen a lost port with back-off, send a fresh status on reconnect.

The mower is asked to stop (status stop flag + the stop command) whenever the
perception decides so (pedestrian), is unsure (``FrameResult.confident`` false),
late (latency above ``service.max_latency_ms``; for a live camera counted from
the frame's capture, so a camera that delivers late makes the frame late),
failed on the last frame (an error, a wrong-size image, a timestamp not after
the previous frame's), or has had no frame for ``stop.camera_lost_after_ms``.
The telemetry of a late or failed frame is not sent: what the controller gets
as OBSTACLE_DISTANCE is never older than ``service.max_latency_ms``.

Before the first frame the status carries the stop flag too; the command
follows only once the start-up grace (``stop.startup_grace_ms``) is over without
a frame.  Inside the grace, until the first frame on time, a frame that is only
late (the warm-up of SGBM and the ONNX session) does not send the command
either; a pedestrian, a covered lens or a failed frame does.

Hooks for the service manager: the ``notifier`` (``mowerd.sdnotify.Notifier``
or anything with ``ready/status/stopping/watchdog_tick``) is told READY once
the source and the link are set up, WATCHDOG on perception progress, STATUS
on every state change and STOPPING at shutdown; ``on_frame`` sees each result.
``observers`` (``DaemonObserver``: the annotated pictures, the live page) see each frame with its
result and each message handed to the link; an observer that fails is logged, never the daemon's fault.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, TextIO

from camera.frames import StereoFrame
from camera.source import FrameSource, open_source
from firmware_bridge.connection import Connection
from firmware_bridge.link import Link, open_link
from firmware_bridge.stop_command import StopCommander
from mowerd.config import Config
from mowerd.errors import CameraError, CameraLostError
from perception.result import FrameResult
from protocol import encode
from protocol.codec import Codec, load_signing_key

log = logging.getLogger(__name__)

#: the ticker's period: fine enough for the 5 Hz command retry and >= 2 Hz status
_TICK_S = 0.05
#: frame rate is measured over this window
_FPS_WINDOW_S = 2.0
#: the perception loop waits at most this long in one read, so SIGTERM is served quickly
_READ_TIMEOUT_S = 0.5
#: back-off between attempts to (re)open a camera that is missing
_CAMERA_RETRY_S = 1.0
#: garbage on the link is reported at most this often
_LINK_REPORT_S = 10.0
#: how long the final status may take to leave at shutdown (the exit must happen within 2 s)
_FLUSH_S = 0.5
#: at shutdown, how long the current frame may take to finish before the daemon exits without it: longer
#: than one read timeout, so an idle camera is closed cleanly; with the flush the exit stays inside 2 s
_PERCEPTION_JOIN_S = _READ_TIMEOUT_S + 0.2

#: systemd's STATUS= (systemctl status) is refreshed this often with the frame rate, besides every state change
_NOTIFY_STATUS_REFRESH_S = 5.0

#: a perception step: frame, and what sees its obstacles before the frame is complete -> result
#: (``perception.pipeline.Perception.process``)
Processor = Callable[[StereoFrame, Callable[[FrameResult], None] | None], FrameResult]


class _NullNotifier:
    def ready(self, status: str | None = None) -> bool:
        return False

    def status(self, text: str) -> bool:
        return False

    def stopping(self, status: str | None = None) -> bool:
        return False

    def watchdog_tick(self) -> bool:
        return False


class DaemonObserver:
    """Sees what the daemon does; both calls come from the daemon's threads and must return quickly."""

    def frame_done(self, frame: StereoFrame, result: FrameResult | None) -> None:
        """A frame was processed (``result`` None: it failed)."""

    def message_sent(self, msg: Any) -> None:
        """A MAVLink message was handed to the link (telemetry or the priority lane)."""


class Daemon:
    """The perception daemon; ``run()`` returns the exit code."""

    def __init__(
        self,
        config: Config,
        *,
        source: FrameSource | None = None,
        source_spec: str | None = None,
        link: Link | None = None,
        processor_factory: Callable[[Config, Any], Processor] | None = None,
        loop: bool = False,
        json_out: TextIO | None = None,
        notifier: Any = None,
        on_frame: Callable[[FrameResult], None] | None = None,
        observers: Sequence[DaemonObserver] = (),
    ) -> None:
        self.config = config
        self.source = source
        self.source_spec = source_spec or config.camera.source
        self.loop = loop
        self.json_out = json_out
        self.notifier = notifier if notifier is not None else _NullNotifier()
        self.on_frame = on_frame
        self.observers = list(observers)
        self._processor_factory = processor_factory or _default_processor
        self._processor: Processor | None = None
        self._processor_calibration: Any = None

        key = load_signing_key(config.link.signing_key_file) if config.link.signing_key_file else None
        self.codec = Codec(config.link.system_id, config.link.component_id, key)
        self.mav = self.codec.mav
        if link is None and config.link.serial:
            link = open_link(config.link.serial, config.link.baud, write_timeout_s=config.link.write_timeout_s)
        self.connection: Connection | None = None
        if link is not None:
            self.connection = Connection(
                link,
                self.codec,
                telemetry_queue_messages=config.link.telemetry_queue_messages,
                initial_backoff_s=config.link.reconnect_initial_backoff_s,
                max_backoff_s=config.link.reconnect_max_backoff_s,
                on_connect=self._on_connect,
                on_message=self._on_message,
                paced_backlog_s=config.link.paced_backlog_ms / 1000.0,
            )
        self.commander = StopCommander(self.mav, self._send_priority, config.stop, config.link)
        self.classified = config.pedestrians.detector != "none"

        self._lock = threading.Lock()
        self._stopping = threading.Event()
        #: the signal that asked the daemon to stop (``signal_stop``); ``run``'s loop turns it into ``_stopping``
        self._signalled: int | None = None
        self._t0 = time.monotonic()
        #: the start-up grace counts from when the source and the perception are ready
        self._grace_from = self._t0
        self._last_frame_t: float | None = None
        self._frame_times: deque[float] = deque()
        self._camera_lost = False
        self._frame_reasons = encode.REASON_UNSURE  # no frame yet: the perception knows nothing
        self._frame_degraded = True
        #: a frame arrived in time since the start (ends the start-up grace for a late first frame)
        self._on_time = False
        #: the timestamp of the last frame taken from the source (frames must move forward in time)
        self._last_timestamp_ns: int | None = None
        #: frames rejected before the perception (timestamp not after the previous one)
        self.rejected = 0
        self.frames = 0
        self.errors = 0
        self._last_latency_ms = 0.0
        self._last_nearest: float | None = None
        self._last_count = 0
        self._last_state_name = ""
        self._last_notify_status_t = 0.0
        self._received: dict[str, int] = {}
        self._link_skipped = (0, 0, 0)
        self._link_reported_at = -1e9

    # ------------------------------------------------------------------ state

    def status(self, now: float | None = None) -> encode.PerceptionStatus:
        """The current health snapshot (what MOWER_PERCEPTION_STATUS carries)."""
        now = time.monotonic() if now is None else now
        with self._lock:
            if self._last_frame_t is not None:
                lost = now - self._last_frame_t > self.config.stop.camera_lost_after_ms / 1000.0
            else:  # no frame yet: warming up ("degraded") until the start-up grace is over
                lost = now - self._grace_from > self.config.stop.startup_grace_ms / 1000.0
            lost = lost or self._camera_lost
            reasons = self._frame_reasons
            if lost:
                reasons |= encode.REASON_CAMERA_LOST
                state = encode.STATE_CAMERA_LOST
            elif self._frame_degraded:
                state = encode.STATE_DEGRADED
            else:
                state = encode.STATE_OK
            while self._frame_times and now - self._frame_times[0] > _FPS_WINDOW_S:
                self._frame_times.popleft()
            fps = len(self._frame_times) / _FPS_WINDOW_S
            source = self.source
            health = source.health if source is not None else None
            return encode.PerceptionStatus(
                state=state,
                stop=reasons != 0,
                stop_reason=reasons,
                fps=fps,
                latency_ms=self._last_latency_ms,
                nearest_m=self._last_nearest,
                frames=self.frames,
                errors=self.errors,
                obstacle_count=self._last_count,
                uptime_us=int((now - self._t0) * 1e6),
                camera_temperature_c=None if health is None else health.chip_temperature_c,
                camera_link_errors=0 if health is None else health.link_errors,
            )

    def _stop_commanded(self, status: encode.PerceptionStatus, now: float) -> bool:
        """Whether the status's stop request sends the stop command (the start-up grace may hold it back).

        Within ``stop.startup_grace_ms`` and before the first frame on time the status already carries
        the stop flag (the perception is blind or warming up), but the *command* waits, so a daemon
        restart does not put a mower in HOLD whose controller already holds by its fail-safe (no status
        for 500 ms) and would then need an operator.  A reason other than "late" (a pedestrian, a covered
        lens, a failed frame) is sent at once, grace or not.
        """
        if not status.stop:
            return False
        with self._lock:
            in_grace = not self._on_time and not self._camera_lost and (
                now - self._grace_from < self.config.stop.startup_grace_ms / 1000.0
            )
            if not in_grace:
                return True
            if self._last_frame_t is None:
                return False  # no frame yet
            return bool(self._frame_reasons & ~encode.REASON_LATE)

    def request_stop(self) -> None:
        """Ask ``run`` to finish: the loop ends after the current frame (from any thread; from a signal
        handler, ``signal_stop``)."""
        self._stopping.set()

    def signal_stop(self, signum: int) -> None:
        """``request_stop`` for a signal handler (SIGTERM, SIGINT): it only notes the signal, and ``run``'s
        loop stops within a tick. A handler runs on the main thread between two bytecodes, possibly while
        that thread holds the lock of the event ``run`` waits on (inside ``Event.wait``): setting the event,
        or logging, from the handler would wait for that lock forever (a daemon seen still perceiving
        minutes after "signal 15")."""
        self._signalled = signum

    # ------------------------------------------------------------------ link

    def _send_priority(self, key: str, msg: Any, first: bool = False) -> None:
        if self.connection is not None:
            self.connection.send_priority(key, msg, first=first)
        self._notify("message_sent", msg)

    def _send(self, msg: Any) -> None:
        if self.connection is not None:
            self.connection.send(msg)
        self._notify("message_sent", msg)

    def _notify(self, event: str, *args: Any) -> None:
        for observer in self.observers:
            try:
                getattr(observer, event)(*args)
            except Exception:  # an observer (a picture, a web page) never takes the daemon down
                log.exception("observer %s failed on %s", type(observer).__name__, event)

    def _send_status(self, status: encode.PerceptionStatus | None = None) -> None:
        self._send_priority("status", encode.status_message(self.mav, status or self.status()))

    def _on_connect(self) -> None:
        """The link is (back) up: a fresh status goes out before anything else."""
        self._send_priority("status", encode.status_message(self.mav, self.status()), first=True)

    def _on_message(self, msg: Any) -> None:
        kind = msg.get_type()
        self._received[kind] = self._received.get(kind, 0) + 1
        self.commander.on_message(msg)

    # ------------------------------------------------------------------ threads

    def _tick_loop(self) -> None:
        status_period = 1.0 / self.config.link.status_rate_hz
        heartbeat_period = 1.0 / self.config.link.heartbeat_rate_hz
        next_status = next_heartbeat = time.monotonic()
        while not self._stopping.is_set():
            now = time.monotonic()
            status = self.status(now)
            self.commander.update(self._stop_commanded(status, now), now)
            if now >= next_heartbeat:
                self._send_priority("heartbeat", encode.heartbeat(self.mav))
                next_heartbeat = max(next_heartbeat + heartbeat_period, now)
            if now >= next_status:
                self._send_status(status)
                next_status = max(next_status + status_period, now)
            try:
                self._report_state(status)
                self._report_link(now)
            except Exception:  # a reporting hook must never silence the status and the stop command
                log.exception("state report failed")
            self._stopping.wait(_TICK_S)

    def _report_link(self, now: float) -> None:
        """One warning (at most every ``_LINK_REPORT_S``) when the controller's stream has garbage in it."""
        stats = self.codec.stats
        skipped = (stats.garbage_bytes, stats.bad_packets, stats.unknown_messages)
        if skipped != self._link_skipped and now - self._link_reported_at >= _LINK_REPORT_S:
            self._link_skipped = skipped
            self._link_reported_at = now
            log.warning("link: skipped %d garbage bytes, %d bad packets (CRC/signature), %d unknown messages so far",
                        *skipped)

    def _report_state(self, status: encode.PerceptionStatus) -> None:
        name = status.state_name + (" stop" if status.stop else "")
        changed = name != self._last_state_name
        if changed:
            self._last_state_name = name
            (log.warning if status.stop else log.info)(
                "perception %s (reasons 0x%02x, %d frames, %d errors)", name, status.stop_reason, status.frames,
                status.errors,
            )
        now = time.monotonic()
        if changed or now - self._last_notify_status_t >= _NOTIFY_STATUS_REFRESH_S:
            self._last_notify_status_t = now
            self.notifier.status(f"{name}; {status.fps:.1f} fps, {status.frames} frames, {status.errors} errors")

    # ------------------------------------------------------------------ perception

    def _open_source(self) -> FrameSource | None:
        """Open the frame source; a missing live camera is retried (recordings fail at once)."""
        try:
            return open_source(self.source_spec, self.config)
        except CameraError as exc:
            if not (isinstance(exc, CameraLostError) or self.source_spec.startswith("depthai")):
                raise
            log.warning("%s; retrying in %.0f s", exc, _CAMERA_RETRY_S)
        with self._lock:
            self._camera_lost = True
        self._stopping.wait(_CAMERA_RETRY_S)
        return None

    def _processor_for_calibration(self, calibration: Any) -> Processor:
        if self._processor is None or not _same_calibration(calibration, self._processor_calibration):
            self._processor = self._processor_factory(self.config, calibration)
            self._processor_calibration = calibration
        return self._processor

    def _command_now(self, now: float) -> None:
        """A frame asks for a stop: the command leaves from the perception thread at once, ahead of the
        frame's telemetry, not at the ticker's next tick (up to ``_TICK_S`` later; the ticker then repeats
        it until the controller acknowledges)."""
        self.commander.update(self._stop_commanded(self.status(now), now), now)

    def _fail_frame(self, index: int, why: str, exc: BaseException | None = None) -> None:
        """A frame that gives no result: counted, the status says degraded and stop (REASON_ERROR)."""
        now = time.monotonic()
        with self._lock:
            self.errors += 1
            self._last_frame_t = now
            self._camera_lost = False
            self._frame_reasons = encode.REASON_ERROR
            self._frame_degraded = True
        self._command_now(now)
        # the first failure with its traceback (to diagnose), later ones in one line each
        log.error("frame %d %s", index, why,
                  exc_info=exc is not None and (self.errors == 1 or log.isEnabledFor(logging.DEBUG)))

    def _accept(self, frame: StereoFrame) -> bool:
        """A frame must match its calibration's size and be newer than the last one (else a camera fault)."""
        size = frame.calibration.image_size
        shapes = [img.shape[1::-1] for img in (frame.left, frame.right, frame.depth_m) if img is not None]
        if any(tuple(s) != size for s in shapes):
            self.rejected += 1
            self._fail_frame(frame.index, "rejected: image size {} differs from the calibration's {}x{}".format(
                "/".join(f"{w}x{h}" for w, h in shapes), *size))
            return False
        last, self._last_timestamp_ns = self._last_timestamp_ns, frame.timestamp_ns
        if last is None or frame.timestamp_ns > last:
            return True
        self._last_timestamp_ns = last  # the newest time seen stays the bar
        self.rejected += 1
        self._fail_frame(frame.index, f"rejected: timestamp {frame.timestamp_ns} ns is not after the previous "
                                      f"frame's {last} ns (out of order or repeated)")
        return False

    def _latency_ms(self, result: FrameResult, frame: StereoFrame, started: float, now: float,
                    monotonic_timestamps: bool) -> float:
        """The latency of a (partial) result: the perception's own, and for a live camera (monotonic
        timestamps) at least the frame's age since its capture."""
        latency = result.latency_ms if result.latency_ms > 0 else (now - started) * 1000.0
        if monotonic_timestamps:
            latency = max(latency, (time.monotonic_ns() - frame.timestamp_ns) / 1e6)
        return latency

    def _reasons(self, result: FrameResult, latency_ms: float) -> int:
        """The stop reasons a (partial) result gives: unsure, something in the near zone, late (and a
        pedestrian, once the frame is complete)."""
        reasons = encode.REASON_PEDESTRIAN if result.stop else 0
        if not result.confident:
            reasons |= encode.REASON_UNSURE
        if result.near_unknown is not None and bool(result.near_unknown.any()):
            reasons |= encode.REASON_NEAR_UNKNOWN
        if latency_ms > self.config.service.max_latency_ms:
            reasons |= encode.REASON_LATE
        return reasons

    def _send_obstacle_view(self, result: FrameResult, now: float) -> None:
        """OBSTACLE_DISTANCE and DISTANCE_SENSOR of a frame: they need its obstacles, not their classes."""
        calib = self._processor_calibration
        self._send(encode.obstacle_distance(self.mav, result, calib, self.config.link))
        self._send(encode.distance_sensor(self.mav, result, calib, self.config.link, int((now - self._t0) * 1000)))

    def _obstacles_ready(self, frame: StereoFrame, partial: FrameResult, started: float,
                         monotonic_timestamps: bool) -> bool:
        """The perception has the frame's reported obstacles while the person detector still runs: a
        stop reason they give (unsure, near zone, late) asks for the stop at once (the status keeps the
        previous frame's reasons besides, until the frame is complete); the frame's OBSTACLE_DISTANCE and
        DISTANCE_SENSOR leave now unless it is late already.  Returns whether they were sent."""
        now = time.monotonic()
        latency = self._latency_ms(partial, frame, started, now, monotonic_timestamps)
        reasons = self._reasons(partial, latency)
        if reasons:
            with self._lock:
                # the previous frame's reasons stay besides; before the first frame there is none, and
                # the "no frame yet" unsure must not make a late first frame's stop look like another reason
                # (the start-up grace lets a late one wait)
                first = self._last_frame_t is None
                self._last_frame_t = now
                self._camera_lost = False
                self._frame_reasons = reasons if first else self._frame_reasons | reasons
                self._frame_degraded = True
            self._command_now(now)
        if reasons & encode.REASON_LATE:
            return False
        self._send_obstacle_view(partial, now)
        return True

    def process(self, frame: StereoFrame, monotonic_timestamps: bool = False) -> FrameResult | None:
        """Process one frame and queue its telemetry; ``None`` when the frame failed (counted).

        OBSTACLE_DISTANCE and DISTANCE_SENSOR leave as soon as the perception has the frame's obstacles
        (``_obstacles_ready``, while the person detector finishes), else with the whole frame; the stop the
        complete frame asks for leaves ahead of its MOWER_OBSTACLE messages.  With
        ``monotonic_timestamps`` (a live camera) the latency counts from the frame's capture.
        """
        started = time.monotonic()
        early: list[bool] = []

        def obstacles_ready(partial: FrameResult) -> None:
            early.append(self._obstacles_ready(frame, partial, started, monotonic_timestamps))

        try:
            result = self._processor_for_calibration(frame.calibration)(frame, obstacles_ready)
        except Exception as exc:  # a bad frame must not take the daemon down
            self._fail_frame(frame.index, f"failed to process: {exc}", exc)
            return None
        now = time.monotonic()
        latency = self._latency_ms(result, frame, started, now, monotonic_timestamps)
        result.latency_ms = latency
        reasons = self._reasons(result, latency)
        late = bool(reasons & encode.REASON_LATE)
        with self._lock:
            self.frames += 1
            self._frame_times.append(now)
            self._last_frame_t = now
            self._camera_lost = False
            self._frame_reasons = reasons
            self._frame_degraded = bool(reasons & ~encode.REASON_PEDESTRIAN)
            self._on_time = self._on_time or not late
            self._last_latency_ms = latency
            self._last_nearest = result.nearest_m
            self._last_count = len(result.obstacles)
        if reasons:
            self._command_now(now)
        if late:  # stale: the controller must not take it for the view now (the status says late)
            log.debug("frame %d late (%.0f ms): its telemetry is not sent", frame.index, latency)
            return result
        if not early:
            self._send_obstacle_view(result, now)
        for msg in encode.obstacle_messages(self.mav, result, self.classified, self.config.link.max_obstacle_messages):
            self._send(msg)
        return result

    def _perceive(self) -> None:
        ready_sent = False
        while not self._stopping.is_set():
            if self.source is None:
                self.source = self._open_source()
                if self.source is None:
                    self.notifier.watchdog_tick()
                    continue
            if not ready_sent:
                # build the perception now (model loading, SGBM set-up), not inside the first frame's latency
                self._processor_for_calibration(self.source.calibration)
                with self._lock:
                    self._grace_from = time.monotonic()
                self.notifier.ready("perceiving")
                ready_sent = True
            try:
                frame = self.source.read(timeout_s=_READ_TIMEOUT_S)
            except CameraLostError as exc:
                with self._lock:
                    if not self._camera_lost:
                        log.warning("%s; retrying", exc)
                    self._camera_lost = True
                self.notifier.watchdog_tick()
                self._stopping.wait(0.1)
                continue
            if frame is None:
                if self.source.is_live:
                    continue  # a read timeout of a live camera: the ticker judges the silence
                if self.loop:
                    self.source.close()
                    self.source = None
                    self._last_timestamp_ns = None  # the source starts over in time
                    continue
                log.info("end of the recording after %d frames", self.frames)
                return
            if not self._accept(frame):
                self.notifier.watchdog_tick()
                continue
            result = self.process(frame, self.source.monotonic_timestamps)
            self.notifier.watchdog_tick()
            self._notify("frame_done", frame, result)
            if result is not None:
                if self.json_out is not None:
                    self.json_out.write(json.dumps(result.to_json()) + "\n")
                    self.json_out.flush()
                if self.on_frame is not None:
                    self.on_frame(result)

    def run(self) -> int:
        self._t0 = time.monotonic()
        if self.connection is not None:
            self.connection.start()
        else:
            log.warning("no serial link configured (link.serial empty): perceiving only")
        ticker = threading.Thread(target=self._tick_loop, name="daemon-ticker", daemon=True)
        ticker.start()
        failure: list[BaseException] = []

        def perceive() -> None:
            try:
                self._perceive()
            except BaseException as exc:  # handed to the calling thread, which raises it after the shutdown
                failure.append(exc)

        worker = threading.Thread(target=perceive, name="daemon-perception", daemon=True)
        worker.start()
        try:
            while worker.is_alive() and self._signalled is None and not self._stopping.wait(_TICK_S):
                pass
            if self._signalled is not None:
                log.info("signal %d: stopping", self._signalled)
        finally:
            self._stopping.set()
            self.notifier.stopping("shutting down")  # first: the service manager learns it at once
            ticker.join(timeout=1.0)
            last = self.status()
            final = dataclasses.replace(
                last,
                stop=True,
                stop_reason=last.stop_reason | encode.REASON_SHUTDOWN,
                state=encode.STATE_DEGRADED if last.state == encode.STATE_OK else last.state,
            )
            if self.connection is not None:
                self._send_status(final)  # at once: the controller learns it before the frame in progress ends
            worker.join(timeout=_PERCEPTION_JOIN_S)
            if self.connection is not None:
                self.connection.close(flush_timeout_s=_FLUSH_S)
            if worker.is_alive():  # still inside a frame: the process exit releases the source
                log.info("perception still busy with a frame: exiting without waiting for it")
            elif self.source is not None:
                self.source.close()
            if self.connection is not None:
                ls, ps = self.connection.stats, self.codec.stats
                log.info("link: %d messages sent (%d bytes), %d telemetry dropped, %d reconnects; received %d "
                         "messages, skipped %d garbage bytes, %d bad packets, %d unknown", ls.sent_messages,
                         ls.sent_bytes, self.connection.queue.dropped_telemetry, max(ls.connects - 1, 0),
                         ps.messages, ps.garbage_bytes, ps.bad_packets, ps.unknown_messages)
            log.info("stopped after %d frames (%d errors)", self.frames, self.errors)
        if failure:
            raise failure[0]
        return 0


def _same_calibration(a: Any, b: Any) -> bool:
    """Same intrinsics, baseline and mount (not ``==``: a raw calibration holds numpy arrays)."""
    if a is b:
        return True
    fields = ("width", "height", "fx", "fy", "cx", "cy", "baseline_m", "mount")
    return all(getattr(a, f, None) == getattr(b, f, None) for f in fields)


def _default_processor(config: Config, calibration: Any) -> Processor:
    from perception.pipeline import Perception

    return Perception(config, calibration).process


def _source_spec(spec: str, loop: bool, fps: float | None) -> str:
    """Add the daemon's pacing/loop options to a replay or synthetic spec."""
    name, _, rest = spec.partition(":")
    if name not in ("replay", "synthetic"):
        return spec
    params = ["pace=1"]
    if loop:
        params.append("loop=1")
    if fps is not None:
        params.append(f"fps={fps:g}")
    return f"{spec}{'&' if '?' in rest else '?'}{'&'.join(params)}"


def main(args: argparse.Namespace) -> int:
    """``mowerd run [--config FILE] [--camera SOURCE] [--serial PORT] [--baud N] [--fps N] [--loop] [--json]``."""
    from mowerd.cli import json_stdout
    from mowerd.config_loader import apply_log_level, load_config, overrides_from_args

    config = load_config(getattr(args, "config", None), overrides_from_args(args))
    apply_log_level(config)  # service.log_level from the file or MOWERD_SERVICE_LOG_LEVEL, or --log-level
    spec = _source_spec(config.camera.source, bool(args.loop), args.fps)
    try:
        from mowerd.sdnotify import Notifier

        notifier: Any = Notifier()
    except ImportError:
        notifier = None
    observers = _observers(args, config)
    daemon = Daemon(
        config, source_spec=spec, loop=bool(args.loop), json_out=json_stdout() if args.json else None, notifier=notifier,
        observers=observers,
    )
    for observer in observers:
        attach = getattr(observer, "attach", None)
        if attach is not None:  # the live page shows the daemon's status: it starts serving now
            attach(daemon)

    install_stop_signals(daemon)
    try:
        return daemon.run()
    finally:
        for observer in observers:
            observer.close()


def install_stop_signals(daemon: Daemon) -> None:
    """SIGTERM (the service manager's stop) and SIGINT end ``daemon.run`` after the current frame."""

    def _terminate(signum: int, _frame: Any) -> None:
        daemon.signal_stop(signum)

    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, _terminate)


def _observers(args: argparse.Namespace, config: Config) -> list[Any]:
    """The field tools asked for (``--annotate``, ``--video``, ``--http`` / ``[http] listen``)."""
    observers: list[Any] = []
    if getattr(args, "annotate", None) or getattr(args, "video", None):
        from mowerd.annotate import AnnotatingObserver

        observers.append(AnnotatingObserver(config, args.annotate, args.video, args.fps or config.camera.fps))
    if config.http.listen:  # --http HOST:PORT or [http] listen
        from mowerd.live import LiveServer

        observers.append(LiveServer(config))
    return observers
