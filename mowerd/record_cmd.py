"""``mowerd record --camera SOURCE --out DIR [--seconds N | --frames N]``: record frames for replay.

Writes the recording format (``camera.recording.RecordingWriter``: left/ and
right/ PNGs, optional color/, ``frames.csv`` timestamps, and the source's -
for an OAK the device's - ``calibration.json``), so a field session replays
bit-for-bit with ``mowerd replay DIR``.  Frames with depth (an OAK's on-device
StereoDepth, or its emulator ``?depth=device``) also get ``depth/`` and the
StereoDepth settings in ``stereo.json``: the replay runs on the depth that ran live.

* A non-empty ``DIR`` is refused before the camera is opened.
* ``--seconds N`` counts wall-clock time from the first frame for a live camera
  and the frames' timestamps for a recording or synthetic scene; ``--frames N``
  counts frames; without either, recording runs until the source ends,
  Ctrl-C (SIGINT) or SIGTERM, which stop cleanly (exit 0).
* A full disk (ENOSPC) stops the recording: the frames written so far stay
  readable (each ``frames.csv`` row is written only after its PNGs), and the
  command exits 2 with one line saying so.
* A live camera that delivers no first frame within
  ``camera.record_first_frame_timeout_s`` is an error (exit 2, the reason on one
  line); one lost mid-recording is waited for (the source reconnects), the gap
  shows in ``frames.csv``.
"""

from __future__ import annotations

import argparse
import errno
import logging
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

from camera.frames import StereoFrame
from camera.recording import RecordingWriter
from camera.source import FrameSource, open_source
from mowerd.config import Config
from mowerd.errors import CameraError, CameraLostError, RecordingError
from mowerd.progress import NO_BAR, bar

log = logging.getLogger(__name__)

#: one read waits at most this long, so a stop request (signal) is served promptly
_READ_TIMEOUT_S = 0.5
#: progress is logged every this many frames
_LOG_EVERY_FRAMES = 50
_DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


def _disk_full(exc: BaseException) -> bool:
    cur: BaseException | None = exc
    while cur is not None:
        if isinstance(cur, OSError) and cur.errno in _DISK_FULL:
            return True
        cur = cur.__cause__ or cur.__context__
    return False


def refuse_non_empty(out: Path) -> None:
    """Fail before the camera is opened (the writer checks again when it creates the folder)."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise RecordingError(f"{out}: exists and is not an empty folder (refusing to overwrite a recording)")


class Recorder:
    """Copies frames from a source into a recording folder until a limit, the end, or ``stop()``."""

    def __init__(
        self,
        source: FrameSource,
        out: Path,
        frames: int | None = None,
        seconds: float | None = None,
        first_frame_timeout_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.source = source
        self.out = out
        self.max_frames = frames
        self.max_seconds = seconds
        #: a live source with no first frame within this is not there (None = wait forever)
        self.first_frame_timeout_s = first_frame_timeout_s
        self.clock = clock
        self.writer: RecordingWriter | None = None
        self.count = 0
        self._bar: Any = NO_BAR  # a terminal bar while run() records
        self._stop = threading.Event()
        self._first_ts: int | None = None
        self._first_t: float | None = None

    def stop(self) -> None:
        self._stop.set()

    def _limit_reached(self, frame: StereoFrame | None) -> bool:
        if self.max_frames is not None and self.count >= self.max_frames:
            return True
        if self.max_seconds is None:
            return False
        if self.source.is_live:
            return self._first_t is not None and self.clock() - self._first_t >= self.max_seconds
        # a recording or a synthetic scene: its own timestamps are the time base (deterministic)
        return (
            frame is not None
            and self._first_ts is not None
            and frame.timestamp_ns - self._first_ts >= self.max_seconds * 1e9
        )

    def _write(self, frame: StereoFrame) -> None:
        if self.writer is None:
            self.writer = RecordingWriter(self.out, frame.calibration, stereo_settings=self.source.stereo_settings)
            log.info("recording into %s (%dx%d)", self.out, frame.calibration.width, frame.calibration.height)
        elif frame.calibration != self.writer.calibration:
            raise RecordingError(
                f"{self.out}: the camera's calibration changed at frame {self.count} (another device?); "
                f"the {self.count} frames before are readable"
            )
        try:
            self.writer.write(frame)
        except RecordingError as exc:
            if _disk_full(exc):
                raise RecordingError(
                    f"{self.out}: disk full after {self.count} frames; the recording of those frames is readable"
                ) from exc
            raise
        self.count += 1
        self._bar.update(1)
        if self.count % _LOG_EVERY_FRAMES == 0:
            log.info("%d frames recorded", self.count)

    def run(self) -> int:
        """Record; returns the number of frames written."""
        lost = False
        started = self.clock()
        last_problem = "no frame"
        self._bar = bar(self.max_frames, "record")
        try:
            while not self._stop.is_set():
                if (
                    self._first_t is None
                    and self.first_frame_timeout_s is not None
                    and self.clock() - started > self.first_frame_timeout_s
                ):
                    raise CameraError(
                        f"no frame from the camera within {self.first_frame_timeout_s:g} s ({last_problem}); "
                        f"nothing recorded"
                    )
                if self.max_frames is not None and self.count >= self.max_frames:
                    break
                if self.max_seconds is not None and self.source.is_live and self._limit_reached(None):
                    break
                try:
                    frame = self.source.read(timeout_s=_READ_TIMEOUT_S)
                except CameraLostError as exc:
                    if not lost:
                        log.warning("%s; waiting for the camera", exc)
                    lost = True
                    last_problem = str(exc)
                    continue
                if frame is None:
                    if self.source.is_live:
                        continue
                    break  # end of the recording / synthetic scene
                if lost:
                    log.info("camera back after a gap; recording continues at frame %d", self.count)
                    lost = False
                if self._first_ts is None:
                    self._first_ts, self._first_t = frame.timestamp_ns, self.clock()
                if self.max_seconds is not None and not self.source.is_live and self._limit_reached(frame):
                    break
                self._write(frame)
        finally:
            self._bar.close()
            if self.writer is not None:
                self.writer.close()
        return self.count


def _config_for(args: argparse.Namespace) -> Config:
    from mowerd.config_loader import apply_log_level, load_config, overrides_from_args

    overrides = overrides_from_args(args, {"log_level": "service.log_level"})
    overrides["camera.source"] = args.camera
    overrides["camera.drop_stale_frames"] = False  # a recording keeps every frame the host receives
    config = load_config(getattr(args, "config", None), overrides)
    apply_log_level(config)
    return config


def main(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if args.frames is not None and args.frames < 1:
        raise RecordingError(f"--frames: must be at least 1, got {args.frames}")
    if args.seconds is not None and not args.seconds > 0:
        raise RecordingError(f"--seconds: must be positive, got {args.seconds}")
    refuse_non_empty(out)
    config = _config_for(args)
    source = open_source(config.camera.source, config)
    recorder = Recorder(
        source, out, frames=args.frames, seconds=args.seconds,
        first_frame_timeout_s=config.camera.record_first_frame_timeout_s if source.is_live else None,
    )

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        log.info("%s: stopping the recording", signal.Signals(signum).name)
        recorder.stop()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        count = recorder.run()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        source.close()
    if count == 0:
        log.warning("no frame recorded into %s", out)
    else:
        log.info("recorded %d frames into %s", count, out)
    return 0
