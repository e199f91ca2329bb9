"""Stand-ins for the live camera (the DepthAI device is the hardware this machine lacks), injected into the
daemon as its ``source``: a real recording's frames, delivered as a live camera delivers them (paced,
stamped with the host's monotonic clock at capture), with the faults a USB camera shows in the field.

``ScriptedCamera(recording, script)`` calls ``script(n)`` for the ``n``-th frame it captures; the answer
names what happens to that frame (``None`` = nothing):

* ``"stall"`` - the camera delivers nothing for ``stall_s`` (then goes on);
* ``"late"`` - the frame is captured, then delivered ``late_s`` later (a USB backlog);
* ``"repeat"`` - the frame carries the previous frame's timestamp; ``"old"`` - a timestamp 1 s in the past;
* ``"torn"`` - the left image is cut in half (a torn transfer); ``"wrong_size"`` - both views are of a
  different size than the calibration;
* ``"noise"`` - both views are random noise (a corrupt transfer that decodes);
* ``"dark"`` - both views uniformly dark (a covered lens);
* ``"lost"`` - ``CameraLostError`` for ``lost_s`` (the device went away and comes back).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from camera.frames import StereoFrame
from camera.replay import ReplaySource
from camera.source import FrameSource
from mowerd.errors import CameraLostError

Script = Callable[[int], str | None]


class ScriptedCamera(FrameSource):
    monotonic_timestamps = True

    def __init__(self, recording: Path, script: Script | None = None, fps: float = 10.0, stall_s: float = 1.5,
                 late_s: float = 0.45, lost_s: float = 1.5) -> None:
        self.replay = ReplaySource(str(recording), loop=True)
        self.calibration = self.replay.calibration
        self.script: Script = script or (lambda n: None)
        self.period_s = 1.0 / fps
        self.stall_s, self.late_s, self.lost_s = stall_s, late_s, lost_s
        self.n = 0
        self._next = time.monotonic()
        self._last_ts = 0
        self._lost_until: float | None = None
        self.rng = np.random.default_rng(5)
        #: (n, fault, timestamp_ns) of every frame delivered
        self.delivered: list[tuple[int, str | None, int]] = []

    @classmethod
    def from_spec(cls, arg: str, config: Any = None) -> ScriptedCamera:
        raise NotImplementedError("injected by the tests")

    @property
    def is_live(self) -> bool:
        return True

    def read(self, timeout_s: float | None = None) -> StereoFrame | None:
        if self._lost_until is not None:
            if time.monotonic() < self._lost_until:
                time.sleep(0.05)
                raise CameraLostError("OAK-D 1844301021: device lost (X_LINK_ERROR)")
            self._lost_until = None
            self._next = time.monotonic()
        fault = self.script(self.n)
        if fault == "lost":
            self.n += 1
            self._lost_until = time.monotonic() + self.lost_s
            raise CameraLostError("OAK-D 1844301021: device lost (X_LINK_ERROR)")
        if fault == "stall":
            self._next += self.stall_s
        delay = self._next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        self._next = max(self._next + self.period_s, time.monotonic())
        frame = self.replay.read()
        assert frame is not None
        ts = time.monotonic_ns()
        if fault == "late":
            time.sleep(self.late_s)
        elif fault == "repeat":
            ts = self._last_ts
        elif fault == "old":
            ts = self._last_ts - 1_000_000_000
        elif fault == "torn":
            frame.left = frame.left[: frame.left.shape[0] // 2]
        elif fault == "wrong_size":
            frame.left, frame.right = frame.left[:, :-16], frame.right[:, :-16]  # type: ignore[index]
        elif fault == "noise":
            frame.left = self.rng.integers(0, 256, frame.left.shape, dtype=np.uint8)
            frame.right = self.rng.integers(0, 256, frame.left.shape, dtype=np.uint8)
        elif fault == "dark":
            frame.left = np.full(frame.left.shape[:2], 12, np.uint8)
            frame.right = frame.left.copy()
        frame.index = self.n
        frame.timestamp_ns = ts
        self._last_ts = max(self._last_ts, ts)
        self.delivered.append((self.n, fault, ts))
        self.n += 1
        return frame

    def close(self) -> None:
        self.replay.close()
