"""The ``depthai`` frame source: a Luxonis OAK-D over USB or PoE (DepthAI 3.x), on-device stereo depth.

``open_source("depthai")`` takes the first OAK found, ``open_source("depthai:MXID_OR_IP")``
a given one.  Opening never fails for a missing camera: the connection is made
(and remade) in a background thread, and until a camera delivers frames
``read`` raises ``CameraLostError`` - the daemon reports "camera lost" (the
mower stops) and keeps calling ``read``.  After a loss (unplugged, USB reset,
no frame for ``camera.frame_timeout_s``) the source reconnects by itself with
a doubling back-off from ``camera.reconnect_min_s`` to ``camera.reconnect_max_s``.

The chip temperature is read every ``camera.temperature_period_s`` and X_LINK errors are counted
(``health``; the daemon's status message carries both, the log names each); an X_LINK error is a
lost camera: the source reconnects as after an unplug.

The ``dai`` module is a constructor parameter (default: ``import depthai``) so
tests drive the backend with a fake of the API surface in ``camera.depthai_pipeline``.
"""

from __future__ import annotations

import importlib
import logging
import re
import threading
import time
from collections.abc import Callable
from datetime import timedelta
from typing import Any

from camera.depthai_pipeline import (
    StereoPipeline,
    build_pipeline,
    check_camera_config,
    frame_from_group,
    read_calibration,
    set_ir,
    stereo_settings,
)
from camera.frames import Calibration, Mount, StereoFrame
from camera.source import CameraHealth, FrameSource
from mowerd.config import CameraConfig, Config
from mowerd.errors import CameraError, CameraLostError, ConfigError

log = logging.getLogger(__name__)

_IPV4 = re.compile(r"^\d{1,3}(\.\d{1,3}){3}$")
#: a single blocking queue wait is cut into slices of at most this, so close() is served quickly
_WAIT_SLICE_S = 0.25
#: close() waits this long for a connection attempt in progress (listing devices takes ~0.5 s); the
#: daemon must exit within 2 s of SIGTERM
_CLOSE_JOIN_S = 1.0
#: from pipeline start to the first frame (sensor start, auto-exposure) takes 1-2 s on an OAK-D;
#: until then the silence limit is this instead of camera.frame_timeout_s
_FIRST_FRAME_TIMEOUT_S = 5.0


def mount_from_config(cfg: CameraConfig) -> Mount:
    """The mount from ``camera.mount_*``; unset parts come from the typical mower mount (with a warning)."""
    from camera.synthetic import DEFAULT_MOUNT

    unset = [n for n in ("mount_height_m", "mount_pitch_deg", "mount_roll_deg") if getattr(cfg, n) is None]
    if unset:
        log.warning(
            "[camera] %s unset: assuming the typical mount (%.2f m high, %.1f deg down, %.1f deg roll); "
            "set them in the configuration for correct ground removal",
            ", ".join(unset), DEFAULT_MOUNT.height_m, DEFAULT_MOUNT.pitch_deg, DEFAULT_MOUNT.roll_deg,
        )
    return Mount(
        height_m=DEFAULT_MOUNT.height_m if cfg.mount_height_m is None else cfg.mount_height_m,
        pitch_deg=DEFAULT_MOUNT.pitch_deg if cfg.mount_pitch_deg is None else cfg.mount_pitch_deg,
        roll_deg=DEFAULT_MOUNT.roll_deg if cfg.mount_roll_deg is None else cfg.mount_roll_deg,
    )


class _Connection:
    """An open device with its started pipeline."""

    def __init__(self, device: Any, stereo: StereoPipeline, calibration: Calibration, device_id: str) -> None:
        self.device = device
        self.stereo = stereo
        self.calibration = calibration
        self.device_id = device_id

    def close(self) -> None:
        for what, call in (("pipeline", self.stereo.pipeline.stop), ("device", self.device.close)):
            try:
                call()
            except Exception as exc:  # a lost device fails to close too; nothing more to do
                log.debug("closing the OAK %s failed: %s", what, exc)


class DepthAISource(FrameSource):
    """Frames from an OAK camera: rectified left and right, depth in metres, optional colour."""

    def __init__(
        self,
        config: Config | None = None,
        device_id: str = "",
        dai: Any = None,
    ) -> None:
        self.config = config or Config()
        self.cam = self.config.camera
        self.device_id = device_id.strip()
        if dai is None:
            try:
                dai = importlib.import_module("depthai")
            except ImportError as exc:
                raise CameraError(f"camera source 'depthai': the depthai package is not installed ({exc})") from exc
        check_camera_config(dai, self.cam)  # a bad setting fails now, it does not heal by retrying
        self.dai = dai
        self._clock: Callable[[], float] = time.monotonic
        self.mount = mount_from_config(self.cam)
        self._lock = threading.Lock()
        self._conn: _Connection | None = None
        self._attempt: threading.Thread | None = None
        self._attempt_done = threading.Event()
        self._attempt_result: _Connection | BaseException | None = None
        self._closed = False
        self._backoff_s = self.cam.reconnect_min_s
        self._next_attempt = 0.0  # connect at the first read
        self._last_error = "not connected yet"
        self._last_frame_t: float | None = None
        self._silence_limit_s = max(self.cam.frame_timeout_s, _FIRST_FRAME_TIMEOUT_S)
        self._index = 0
        self._calibration: Calibration | None = None
        self.connects = 0  # successful connections (1 + reconnects)
        #: X_LINK errors (the USB/PoE link to the device failed) since the source was opened
        self.xlink_errors = 0
        self.chip_temperature_c: float | None = None
        self._next_temperature_t = 0.0
        self._temperature_logged: float | None = None

    @classmethod
    def from_spec(cls, arg: str, config: Config | None = None) -> DepthAISource:
        return cls(config=config, device_id=arg)

    @property
    def is_live(self) -> bool:
        return True

    #: DepthAI stamps messages with dai::Clock, the host's steady (monotonic) clock
    monotonic_timestamps = True

    @property
    def stereo_settings(self) -> dict[str, object] | None:
        return stereo_settings(self.cam)

    @property
    def health(self) -> CameraHealth:
        return CameraHealth(self.chip_temperature_c, self.xlink_errors)

    @property
    def name(self) -> str:
        return f"OAK camera {self.device_id}" if self.device_id else "OAK camera"

    @property
    def calibration(self) -> Calibration:  # type: ignore[override]
        """The connected device's calibration; before the first connection the nominal OAK-D one.

        The nominal calibration (``camera.synthetic.oakd_calibration`` at the configured size and
        mount) lets the daemon build its perception ahead of the camera; every frame carries the
        device's own calibration, which is what the perception and ``mowerd record`` use.
        """
        if self._calibration is None:
            from camera.synthetic import oakd_calibration

            return oakd_calibration(self.cam.device_width_px, self.cam.device_height_px, self.mount)
        return self._calibration

    @property
    def device_calibration(self) -> Calibration | None:
        """The calibration read from the device, ``None`` until a camera was connected."""
        return self._calibration

    @property
    def connected(self) -> bool:
        return self._conn is not None

    # ------------------------------------------------------------------ connecting

    def _find_device_info(self) -> Any:
        """The DeviceInfo to open, or raise CameraLostError when no matching OAK is visible.

        ``getAllAvailableDevices`` takes ~0.5 s; ``dai.Device()`` with no device blocks ~11 s,
        so it is only called for a device that is there (or a PoE address that may be unlisted).
        """
        dai = self.dai
        available = list(dai.Device.getAllAvailableDevices())
        if not self.device_id:
            if not available:
                raise CameraLostError(f"{self.name}: no OAK device found (USB vendor 03e7; check cable and udev rule)")
            return available[0]
        for info in available:
            if self.device_id in (getattr(info, "deviceId", None), getattr(info, "name", None)):
                return info
        if _IPV4.match(self.device_id):
            return dai.DeviceInfo(self.device_id)  # PoE on another subnet is not discovered: try it directly
        seen = ", ".join(str(getattr(i, "deviceId", i)) for i in available) or "none"
        raise CameraLostError(f"{self.name}: not found (devices seen: {seen})")

    def _connect(self) -> _Connection:
        dai = self.dai
        info = self._find_device_info()
        device = dai.Device(info)
        try:
            calib = read_calibration(dai, device, self.cam.device_width_px, self.cam.device_height_px, self.mount)
            set_ir(device, self.cam)
            stereo = build_pipeline(dai, device, self.cam)
            device_id = str(device.getDeviceId())
        except BaseException:
            try:
                device.close()
            except Exception as exc:
                log.debug("closing the OAK device failed: %s", exc)
            raise
        return _Connection(device, stereo, calib, device_id)

    def _attempt_worker(self) -> None:
        try:
            result: _Connection | BaseException = self._connect()
        except BaseException as exc:  # noqa: BLE001 - every failure is reported to read()
            result = exc
        with self._lock:
            if self._closed and isinstance(result, _Connection):
                result.close()
                result = CameraLostError(f"{self.name}: source closed")
            self._attempt_result = result
        self._attempt_done.set()

    def _start_attempt(self) -> None:
        self._attempt_done.clear()
        self._attempt_result = None
        # not a daemon thread: Python kills daemon threads at exit inside depthai's C++ calls, which aborts
        # the process (std::terminate); a normal thread is waited for, and close() joins it
        self._attempt = threading.Thread(target=self._attempt_worker, name="oak-connect")
        self._attempt.start()

    def _lost(self, message: str) -> CameraLostError:
        """Schedule the next attempt with back-off and return the error to raise."""
        now = self._clock()
        self._next_attempt = now + self._backoff_s
        retry_in = self._backoff_s
        self._backoff_s = min(self._backoff_s * 2.0, self.cam.reconnect_max_s)
        if message != self._last_error:  # one clear line per new reason, not one per retry
            log.warning("%s; retrying every %.1f-%.1f s", message, self.cam.reconnect_min_s, self.cam.reconnect_max_s)
        self._last_error = message
        return CameraLostError(f"{message}; retrying in {retry_in:.1f} s")

    def _is_xlink(self, exc: BaseException) -> bool:
        """A failure of the link to the device (depthai raises XLinkError, or names X_LINK in its message)."""
        kind = getattr(self.dai, "XLinkError", None)
        return (isinstance(kind, type) and isinstance(exc, kind)) or "X_LINK" in str(exc)

    def _link_failed(self, exc: BaseException) -> CameraLostError:
        """The device went away mid-stream: count an X_LINK error, drop the connection, reconnect later."""
        if self._is_xlink(exc):
            self.xlink_errors += 1
            log.warning("%s: X_LINK error #%d: %s", self.name, self.xlink_errors, exc)
        return self._disconnect(f"{self.name}: lost ({type(exc).__name__}: {exc})")

    def _read_temperature(self, conn: _Connection) -> None:
        """Every ``camera.temperature_period_s``: the chip temperature, logged when it moved or is high."""
        now = self._clock()
        if now < self._next_temperature_t:
            return
        self._next_temperature_t = now + self.cam.temperature_period_s
        t = float(conn.device.getChipTemperature().average)
        self.chip_temperature_c = t
        if t >= self.cam.chip_temperature_warn_c:
            log.warning("%s: chip temperature %.1f C (warning level %.0f C)", self.name, t, self.cam.chip_temperature_warn_c)
        elif self._temperature_logged is None or abs(t - self._temperature_logged) >= 5.0:
            log.info("%s: chip temperature %.1f C", self.name, t)
        else:
            return
        self._temperature_logged = t

    def _disconnect(self, message: str) -> CameraLostError:
        conn, self._conn = self._conn, None
        if conn is not None:
            conn.close()
        self._last_frame_t = None
        return self._lost(message)

    def _wait_until(self, deadline: float | None) -> None:
        if deadline is None:
            return
        remaining = deadline - self._clock()
        if remaining > 0:
            time.sleep(remaining)

    def _ensure_connected(self, deadline: float | None) -> _Connection:
        if self._conn is not None:
            return self._conn
        if self._closed:
            raise CameraLostError(f"{self.name}: source closed")
        if self._attempt is None:
            now = self._clock()
            if now < self._next_attempt:
                # back-off: wait out the read's timeout (not a busy loop for the caller), then report
                wait_to = self._next_attempt if deadline is None else min(deadline, self._next_attempt)
                self._wait_until(wait_to)
                if self._clock() < self._next_attempt:
                    raise CameraLostError(
                        f"{self._last_error}; retrying in {self._next_attempt - self._clock():.1f} s"
                    )
            self._start_attempt()
        timeout = None if deadline is None else max(0.0, deadline - self._clock())
        if not self._attempt_done.wait(timeout):
            known = self._last_error not in ("not connected yet", "connected")
            raise CameraLostError(f"{self._last_error}; connecting again" if known else f"{self.name}: connecting")
        self._attempt = None
        result = self._attempt_result
        if isinstance(result, _Connection):
            self._conn = result
            self._next_temperature_t = 0.0  # read it at once
            self._calibration = result.calibration
            self._backoff_s = self.cam.reconnect_min_s
            self._last_error = "connected"  # so the next loss is logged, even for the same reason
            self._last_frame_t = self._clock()
            self._silence_limit_s = max(self.cam.frame_timeout_s, _FIRST_FRAME_TIMEOUT_S)
            self.connects += 1
            c = result.calibration
            log.info(
                "%s connected (device %s): %dx%d, fx %.1f px, baseline %.1f mm",
                self.name, result.device_id, c.width, c.height, c.fx, c.baseline_m * 1000,
            )
            return result
        if isinstance(result, CameraLostError):
            raise self._lost(str(result)) from result
        if isinstance(result, ConfigError):
            raise result  # a bad [camera] setting does not heal by retrying
        message = f"{self.name}: cannot start ({type(result).__name__}: {result})"
        raise self._lost(message) from result

    # ------------------------------------------------------------------ frames

    def read(self, timeout_s: float | None = None) -> StereoFrame | None:
        """The next synchronized frame; ``None`` if none arrived within ``timeout_s``.

        Raises ``CameraLostError`` while there is no camera (reconnecting in the
        background) and when the camera was lost or silent for ``camera.frame_timeout_s``.
        """
        deadline = None if timeout_s is None else self._clock() + timeout_s
        conn = self._ensure_connected(deadline)
        while True:
            now = self._clock()
            silence_left = (self._last_frame_t or now) + self._silence_limit_s - now
            wait = silence_left if deadline is None else min(silence_left, deadline - now)
            wait = max(0.0, min(wait, _WAIT_SLICE_S))
            try:
                if not conn.stereo.pipeline.isRunning():
                    raise self._disconnect(f"{self.name}: the pipeline stopped (device lost?)")
                self._read_temperature(conn)
                group = conn.stereo.queue.get(timedelta(seconds=wait)) if wait > 0 else conn.stereo.queue.tryGet()
                if group is not None and self.cam.drop_stale_frames:
                    while (newer := conn.stereo.queue.tryGet()) is not None:
                        group = newer
            except CameraLostError:
                raise
            except Exception as exc:  # XLink errors, closed queues: the device went away
                raise self._link_failed(exc) from exc
            now = self._clock()
            if group is not None:
                self._last_frame_t = now
                self._silence_limit_s = self.cam.frame_timeout_s
                try:
                    frame = frame_from_group(group, self._index, conn.calibration, conn.stereo.with_color)
                except CameraError as exc:  # a malformed frame: the mower must stop, not the daemon crash
                    raise self._disconnect(str(exc)) from exc
                self._index += 1
                return frame
            if self._last_frame_t is not None and now - self._last_frame_t >= self._silence_limit_s:
                raise self._disconnect(f"{self.name}: no frame for {self._silence_limit_s:.1f} s")
            if deadline is not None and now >= deadline:
                return None

    def close(self) -> None:
        with self._lock:
            self._closed = True
            conn, self._conn = self._conn, None
            attempt = self._attempt
        if conn is not None:
            conn.close()
        if attempt is not None and attempt.is_alive():
            attempt.join(_CLOSE_JOIN_S)  # the worker closes a late connection itself
            if attempt.is_alive():
                log.warning("%s: a connection attempt is still running; exit waits for it", self.name)
