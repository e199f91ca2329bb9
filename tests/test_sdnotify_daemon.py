"""The daemon speaks sd_notify: READY, WATCHDOG from the main loop, STATUS, STOPPING - on a real socket.

``mowerd run`` runs as a real process against a pty; the stuck-loop and camera-lost
cases run an in-process ``Daemon`` with an injected frame source (a stalling one,
a lost one) and the real ``Notifier``.
"""

from __future__ import annotations

import os
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import MOWERD
from pty_peer import Peer, terminate, wait_until

from camera.frames import StereoFrame
from camera.source import FrameSource
from camera.synthetic import SyntheticSource
from firmware_bridge.null_modem import NullModem
from mowerd.config import Config
from mowerd.daemon import Daemon
from mowerd.errors import CameraLostError
from mowerd.sdnotify import Notifier

SMALL = "width=160&height=100&supersample=1"


class Listener:
    """A bound AF_UNIX datagram socket (what systemd listens on), collecting (time, message)."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.1)
        self.got: list[tuple[float, str]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            for line in data.decode().splitlines():
                self.got.append((time.monotonic(), line))

    def times(self, prefix: str) -> list[float]:
        return [t for t, m in list(self.got) if m.startswith(prefix)]

    def messages(self, prefix: str) -> list[str]:
        return [m for _, m in list(self.got) if m.startswith(prefix)]

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()


@pytest.fixture
def listener(tmp_path: Path) -> Iterator[Listener]:
    lst = Listener(tmp_path / "notify.sock")
    yield lst
    lst.close()


def test_mowerd_run_sends_ready_watchdog_status_and_stopping(tmp_path: Path, listener: Listener) -> None:
    with NullModem(tmp_path / "dev") as modem:
        peer = Peer(modem.port_b)
        env = {**os.environ, "NOTIFY_SOCKET": listener.path, "WATCHDOG_USEC": "1000000",
               "MOWERD_PEDESTRIANS_DETECTOR": "none", "MOWERD_SERVICE_MAX_LATENCY_MS": "5000"}
        proc = subprocess.Popen(
            [MOWERD, "run", "--camera", f"synthetic:demo?{SMALL}&frames=0", "--serial", modem.port_a, "--fps", "10"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        try:
            assert wait_until(lambda: len(listener.times("WATCHDOG=1")) >= 6, 60.0), listener.got
            assert listener.messages("READY=1")
            assert listener.times("READY=1")[0] <= listener.times("WATCHDOG=1")[1]
            assert wait_until(lambda: any(" fps, " in m for m in listener.messages("STATUS=")), 10.0)
            pings = listener.times("WATCHDOG=1")
            gaps = np.diff(pings)
            # WATCHDOG_USEC = 1 s: a ping at least every half of it (two loaded cores: some slack)
            assert float(np.median(gaps)) <= 0.5 and float(gaps.max()) < 1.0, gaps
            assert peer.of_type("MOWER_PERCEPTION_STATUS")
            t_term = time.monotonic()
            _, err, took = terminate(proc, 5)
        finally:
            proc.kill()
            peer.close()
    assert proc.returncode == 0, err
    assert took < 2.0
    # the datagram was sent before the exit; the listener thread may not have read it yet
    assert wait_until(lambda: listener.messages("STOPPING=1"), 2.0), listener.got
    assert listener.times("STOPPING=1")[-1] >= t_term


class StallingSource(FrameSource):
    """Real synthetic frames, then a ``read`` that never returns (a hung driver) until released."""

    def __init__(self, frames_before_stall: int) -> None:
        self.inner = SyntheticSource.from_spec(f"demo?{SMALL}&frames=0&pace=1")
        self.calibration = self.inner.calibration
        self.left = frames_before_stall
        self.stalled_at: float | None = None
        self.release = threading.Event()

    @classmethod
    def from_spec(cls, arg: str, config: Config | None = None) -> StallingSource:
        raise NotImplementedError

    def read(self, timeout_s: float | None = None) -> StereoFrame | None:
        if self.left > 0:
            self.left -= 1
            return self.inner.read(timeout_s)
        self.stalled_at = time.monotonic()
        self.release.wait()
        raise CameraLostError("released")


class LostSource(FrameSource):
    """A camera that is not there: every read waits its timeout and raises CameraLostError."""

    calibration = SyntheticSource.from_spec(f"demo?{SMALL}").calibration

    @classmethod
    def from_spec(cls, arg: str, config: Config | None = None) -> LostSource:
        raise NotImplementedError

    @property
    def is_live(self) -> bool:
        return True

    def read(self, timeout_s: float | None = None) -> StereoFrame | None:
        time.sleep(timeout_s or 0.5)
        raise CameraLostError("OAK camera: no OAK device found")


def _daemon(source: FrameSource, listener: Listener, watchdog_usec: int) -> tuple[Daemon, threading.Thread]:
    cfg = Config()
    cfg.link.serial = ""  # no link: the notify protocol only
    cfg.pedestrians.detector = "none"
    cfg.service.max_latency_ms = 5000.0
    notifier = Notifier(environ={"NOTIFY_SOCKET": listener.path, "WATCHDOG_USEC": str(watchdog_usec)})
    daemon = Daemon(cfg, source=source, notifier=notifier)
    thread = threading.Thread(target=daemon.run, daemon=True)
    thread.start()
    return daemon, thread


def test_a_stuck_perception_loop_stops_the_watchdog(listener: Listener) -> None:
    source = StallingSource(frames_before_stall=8)
    daemon, thread = _daemon(source, listener, watchdog_usec=400_000)
    try:
        assert wait_until(lambda: source.stalled_at is not None, 60.0)
        assert len(listener.times("WATCHDOG=1")) >= 2  # pinged while frames flowed
        time.sleep(1.5)  # more than three watchdog intervals
        assert thread.is_alive()  # the process is still there, its ticker still runs ...
        assert source.stalled_at is not None
        late = [t for t in listener.times("WATCHDOG=1") if t > source.stalled_at + 0.05]
        assert late == []  # ... but nothing pings for the stuck loop: systemd would restart it
    finally:
        daemon.request_stop()
        source.release.set()
        thread.join(5)
    assert not thread.is_alive()
    assert wait_until(lambda: listener.messages("STOPPING=1"), 2.0), listener.got


def test_the_camera_lost_state_keeps_the_watchdog_alive(listener: Listener) -> None:
    daemon, thread = _daemon(LostSource(), listener, watchdog_usec=1_000_000)
    try:
        assert wait_until(lambda: len(listener.times("WATCHDOG=1")) >= 4, 10.0)
        assert listener.messages("READY=1")  # ready although the camera is retrying
        assert wait_until(lambda: any("camera lost" in m for m in listener.messages("STATUS=")), 5.0)
        gaps = np.diff(listener.times("WATCHDOG=1"))
        assert float(gaps.max()) <= 0.5 + 0.15, gaps
    finally:
        daemon.request_stop()
        thread.join(5)
    assert not thread.is_alive()
