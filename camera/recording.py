"""Writing a recording folder (the format is read by ``camera.replay``).

Layout::

    DIR/calibration.json      see camera.calibration
    DIR/left/000000.png       8-bit gray or BGR, lossless
    DIR/right/000000.png
    DIR/color/000000.png      optional: the colour camera's frame, when the source has one
    DIR/depth/000000.png      optional: the depth that ran live (on-device StereoDepth or its emulator),
                              16-bit millimetres, 0 = unknown, in the rectified left view
    DIR/stereo.json           with depth/: the StereoDepth settings that made it
    DIR/frames.csv            index,timestamp_ns - one row per frame

A frame with depth may come without its right image (``right/`` then lacks that file); a frame
without depth needs both views.

Each frame's row is appended to ``frames.csv`` (and flushed) only after both
PNGs are completely on disk, so a writer stopped at any moment (disk full,
power cut, Ctrl-C) leaves a readable recording of the frames before.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from types import TracebackType
from typing import IO

import cv2
import numpy as np

from camera.calibration import CALIBRATION_FILE, save_calibration
from camera.depth_units import depth_to_mm16
from camera.frames import Calibration, StereoFrame
from mowerd.errors import RecordingError

log = logging.getLogger(__name__)

FRAMES_CSV = "frames.csv"
#: the optional folder of the depth that ran live, and the file of the StereoDepth settings that made it
DEPTH_DIR = "depth"
STEREO_SETTINGS_FILE = "stereo.json"
FRAMES_CSV_HEADER = "index,timestamp_ns"
#: file names are the frame number, zero-padded to this many digits
NAME_DIGITS = 6
#: the timestamp spacing of a recording without frames.csv (the contract: 100 ms)
DEFAULT_FRAME_INTERVAL_NS = 100_000_000
#: zlib level for the PNGs: 1 is ~3x faster than the default 3 for ~10 % more bytes (recording runs live)
PNG_COMPRESSION = 1


def frame_name(index: int) -> str:
    return f"{index:0{NAME_DIGITS}d}.png"


class RecordingWriter:
    """Write frames into a new (or empty) folder in the recording format."""

    def __init__(
        self,
        out_dir: str | os.PathLike[str],
        calibration: Calibration,
        fsync: bool = False,
        stereo_settings: dict[str, object] | None = None,
    ) -> None:
        self.root = Path(out_dir)
        self.calibration = calibration
        self.fsync = fsync
        #: written into stereo.json with the first frame that carries depth
        self.stereo_settings = stereo_settings
        self.count = 0
        self._last_ts: int | None = None
        if self.root.exists():
            if not self.root.is_dir():
                raise RecordingError(f"{self.root}: exists and is not a folder")
            if any(self.root.iterdir()):
                raise RecordingError(f"{self.root}: folder is not empty (refusing to overwrite a recording)")
        try:
            for sub in ("left", "right"):
                (self.root / sub).mkdir(parents=True, exist_ok=True)
            save_calibration(calibration, self.root / CALIBRATION_FILE)
            self._csv: IO[str] | None = open(self.root / FRAMES_CSV, "w", encoding="ascii")
            self._csv.write(FRAMES_CSV_HEADER + "\n")
            self._csv.flush()
        except OSError as exc:
            raise RecordingError(f"{self.root}: cannot create the recording ({exc.strerror or exc})") from exc

    def _check(self, name: str, img: np.ndarray) -> None:
        if name.startswith(DEPTH_DIR):
            if img.dtype != np.uint16 or img.ndim != 2:
                raise RecordingError(f"{name}: depth must be 16-bit gray millimetres, got {img.dtype} {img.shape}")
        elif img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
            raise RecordingError(f"{name}: image must be 8-bit gray or BGR, got {img.dtype} {img.shape}")
        h, w = img.shape[:2]
        if (w, h) != self.calibration.image_size and not name.startswith("color"):
            raise RecordingError(
                f"{name}: image size {w}x{h} differs from the calibration's image_size "
                f"{self.calibration.width}x{self.calibration.height}"
            )

    def _write_png(self, rel: str, img: np.ndarray) -> None:
        path = self.root / rel
        tmp = path.with_name(path.stem + ".tmp.png")
        try:
            ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])
            if not ok:
                raise RecordingError(f"{path}: PNG encoding failed")
            with open(tmp, "wb") as fh:
                fh.write(buf.tobytes())
                if self.fsync:
                    fh.flush()
                    os.fsync(fh.fileno())
            os.replace(tmp, path)
        except OSError as exc:
            raise RecordingError(f"{path}: cannot write ({exc.strerror or exc})") from exc

    def _write_stereo_settings(self) -> None:
        path = self.root / STEREO_SETTINGS_FILE
        try:
            path.write_text(json.dumps(self.stereo_settings or {}, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        except OSError as exc:
            raise RecordingError(f"{path}: cannot write ({exc.strerror or exc})") from exc

    def write(self, frame: StereoFrame) -> str:
        """Append one frame; returns its file name.  Needs the right view, the depth, or both."""
        if self._csv is None:
            raise RecordingError(f"{self.root}: recording is closed")
        if frame.right is None and frame.depth_m is None:
            raise RecordingError(f"{self.root}: frame {frame.index} has neither a right image nor depth")
        name = frame_name(self.count)
        ts = int(frame.timestamp_ns)
        if self._last_ts is not None and ts <= self._last_ts:
            raise RecordingError(
                f"{self.root / FRAMES_CSV}: frame {self.count}: timestamp_ns must increase ({ts} after {self._last_ts})"
            )
        depth_mm = None if frame.depth_m is None else depth_to_mm16(frame.depth_m)
        self._check(f"left/{name}", frame.left)
        if frame.right is not None:
            self._check(f"right/{name}", frame.right)
        if depth_mm is not None:
            self._check(f"{DEPTH_DIR}/{name}", depth_mm)
        self._write_png(f"left/{name}", frame.left)
        if frame.right is not None:
            self._write_png(f"right/{name}", frame.right)
        if depth_mm is not None:
            if not (self.root / DEPTH_DIR).is_dir():
                try:
                    (self.root / DEPTH_DIR).mkdir()
                except OSError as exc:
                    raise RecordingError(f"{self.root / DEPTH_DIR}: cannot create ({exc.strerror or exc})") from exc
                self._write_stereo_settings()
            self._write_png(f"{DEPTH_DIR}/{name}", depth_mm)
        if frame.color is not None:
            (self.root / "color").mkdir(exist_ok=True)
            self._check(f"color/{name}", frame.color)
            self._write_png(f"color/{name}", frame.color)
        try:
            self._csv.write(f"{self.count},{ts}\n")
            self._csv.flush()
            if self.fsync:
                os.fsync(self._csv.fileno())
        except OSError as exc:
            raise RecordingError(f"{self.root / FRAMES_CSV}: cannot write ({exc.strerror or exc})") from exc
        self.count += 1
        self._last_ts = ts
        return name

    def close(self) -> None:
        if self._csv is not None:
            try:
                self._csv.close()
            except OSError as exc:
                log.warning("%s: closing frames.csv failed: %s", self.root, exc)
            self._csv = None

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
