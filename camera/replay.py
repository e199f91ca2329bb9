"""``ReplaySource``: frames of a recording folder (format in ``camera.recording``).

Everything that can be checked without decoding is checked when the source
is opened, before the first frame: ``calibration.json``, the pairing of
``left/`` and ``right/`` files, every PNG's header (size, 8-bit gray or
colour) against the calibration's ``image_size``, and ``frames.csv``.
``validate()`` additionally reads every PNG and checks its chunk CRCs
(``mowerd replay`` does this, so a damaged file is reported before any output).  Errors are
one-line ``RecordingError`` / ``CalibrationError`` naming the file and field.

A writer interrupted mid-frame leaves PNGs newer than the last ``frames.csv``
row; those trailing files are skipped with a warning.

With a ``depth/`` folder (the depth that ran live: 16-bit millimetres, 0 = unknown) every frame
carries that depth (``StereoFrame.depth_m``) and the perception uses it instead of matching the pair,
even where ``right/`` holds images; ``host_stereo`` ignores ``depth/`` and matches the pair.

Options: ``loop`` restarts at the end (indices and timestamps keep
increasing), ``pace`` delivers frames in real time at their recorded
timestamps, or at ``fps`` when given.  Unrectified recordings are rectified
on load; ``calibration`` is then the rectified one.
"""

from __future__ import annotations

import logging
import os
import re
import struct
import time
import urllib.parse
import zlib
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from camera.calibration import CALIBRATION_FILE, load_calibration
from camera.depth_units import mm16_to_depth_m
from camera.frames import Calibration, StereoFrame
from camera.recording import DEFAULT_FRAME_INTERVAL_NS, DEPTH_DIR, FRAMES_CSV, FRAMES_CSV_HEADER
from camera.rectify import Rectifier
from camera.source import FrameSource
from mowerd.errors import ConfigError, RecordingError

if TYPE_CHECKING:
    from mowerd.config import Config

log = logging.getLogger(__name__)

_FRAME_NAME = re.compile(r"^(\d+)\.png$")
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: PNG colour types we accept: 0 = gray, 2 = RGB (stored BGR by OpenCV)
_PNG_COLOR_TYPES = {0: "gray", 2: "colour"}


#: the decoded files of one frame: left, right (None: a depth frame recorded without it), colour, depth (mm)
_Images = tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]


@dataclass(frozen=True)
class FrameFile:
    index: int
    name: str
    timestamp_ns: int


def png_header(path: Path, rel: str) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from the IHDR chunk; RecordingError if not a PNG."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(33)
    except OSError as exc:
        raise RecordingError(f"{rel}: cannot read ({exc.strerror or exc})") from exc
    if len(head) < 33 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise RecordingError(f"{rel}: not a readable PNG image")
    width, height, depth, ctype = struct.unpack(">IIBB", head[16:26])
    return width, height, depth, ctype


def check_png_chunks(data: bytes, rel: str) -> None:
    """Walk the PNG's chunks and check their CRCs up to IEND, so a truncated or damaged file is
    reported here in one line (libpng would print its own complaint on stderr)."""
    if data[:8] != _PNG_SIGNATURE:
        raise RecordingError(f"{rel}: not a readable PNG image")
    pos = 8
    while True:
        if pos + 8 > len(data):
            raise RecordingError(f"{rel}: truncated PNG image (no IEND chunk)")
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        end = pos + 8 + length
        if end + 4 > len(data):
            raise RecordingError(f"{rel}: truncated PNG image ({kind.decode('latin-1')} chunk cut off)")
        (crc,) = struct.unpack(">I", data[end : end + 4])
        if zlib.crc32(data[pos + 4 : end]) != crc:
            raise RecordingError(f"{rel}: damaged PNG image (bad CRC in a {kind.decode('latin-1')} chunk)")
        if kind == b"IEND":
            return
        pos = end + 4


class ReplaySource(FrameSource):
    """Frames of a recording folder, validated up front."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        loop: bool = False,
        pace: bool = False,
        fps: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        host_stereo: bool = False,
    ) -> None:
        self.root = Path(path)
        self.loop = loop
        self.pace = pace
        if fps is not None and fps <= 0:
            raise ConfigError(f"replay: fps must be positive, got {fps}")
        self.fps = fps
        self._clock = clock
        self._sleep = sleep
        if not str(path):
            raise RecordingError("replay: no recording folder given (replay:PATH)")
        if self.root.exists() and not self.root.is_dir():
            raise RecordingError(f"{self.root}: not a folder (a recording is a folder with calibration.json, left/, right/)")
        if not self.root.is_dir():
            raise RecordingError(f"{self.root}: recording folder does not exist")
        if not any(self.root.iterdir()):
            raise RecordingError(f"{self.root}: empty folder (a recording has calibration.json, left/, right/)")
        raw_calib = load_calibration(self.root / CALIBRATION_FILE)
        self.raw_calibration = raw_calib
        self._rectifier = Rectifier(raw_calib) if raw_calib.raw is not None else None
        self.calibration: Calibration = (
            self._rectifier.rectified_calibration if self._rectifier is not None else raw_calib
        )
        #: the frames carry the recorded depth (a depth/ folder, unless host stereo is asked for)
        self.has_depth = (self.root / DEPTH_DIR).is_dir() and not host_stereo
        if self.has_depth and self._rectifier is not None:
            raise RecordingError(
                f"{self._rel(CALIBRATION_FILE)}: field 'rectified' must be true in a recording with "
                f"{DEPTH_DIR}/ (the depth is in the rectified left view)"
            )
        self.files = self._list_frames()
        self.has_color = (self.root / "color").is_dir()
        #: file name of the frame ``read`` returned last (``--save-depth`` names its output after it)
        self.last_name: str | None = None
        self._pos = 0
        self._loops = 0
        self._t0: float | None = None
        #: the next frame, decoded on a thread while the caller processes this one (imdecode releases the GIL)
        self._reader: ThreadPoolExecutor | None = None
        self._ahead: tuple[int, Future[_Images]] | None = None
        self._n = 0
        ts = [f.timestamp_ns for f in self.files]
        self._period_ns = int(np.median(np.diff(ts))) if len(ts) > 1 else DEFAULT_FRAME_INTERVAL_NS
        self._span_ns = ts[-1] - ts[0] + self._period_ns
        self._index_span = self.files[-1].index + 1

    # ------------------------------------------------------------------ spec

    @classmethod
    def from_spec(cls, arg: str, config: Config | None = None) -> ReplaySource:
        """``PATH`` or ``PATH?loop=1&pace=1&fps=N&host_stereo=1`` (the query only if PATH itself is not a folder)."""
        path, query = arg, ""
        if not Path(arg).is_dir() and "?" in arg:
            path, _, query = arg.rpartition("?")
        params = dict(urllib.parse.parse_qsl(query, keep_blank_values=True))
        known = {"loop", "pace", "fps", "host_stereo"}
        for key in params:
            if key not in known:
                raise ConfigError(f"replay source: unknown parameter '{key}' (known: {', '.join(sorted(known))})")
        try:
            fps = float(params["fps"]) if "fps" in params else None
        except ValueError as exc:
            raise ConfigError(f"replay source '{arg}': fps must be a number") from exc
        flag = {k: params.get(k, "0") not in ("0", "", "false") for k in ("loop", "pace", "host_stereo")}
        return cls(path, loop=flag["loop"], pace=flag["pace"] or fps is not None, fps=fps, host_stereo=flag["host_stereo"])

    # ------------------------------------------------------------------ validation

    def _rel(self, *parts: str) -> str:
        return str(self.root.joinpath(*parts))

    def _numbered(self, sub: str, optional: bool = False) -> dict[int, str]:
        folder = self.root / sub
        if not folder.is_dir():
            if optional:
                return {}
            raise RecordingError(f"{self._rel(sub)}: folder is missing")
        out: dict[int, str] = {}
        for entry in os.scandir(folder):
            m = _FRAME_NAME.match(entry.name)
            if m is None:
                continue
            idx = int(m.group(1))
            if idx in out:
                raise RecordingError(f"{self._rel(sub, entry.name)}: frame number {idx} appears twice ({out[idx]})")
            out[idx] = entry.name
        return out

    def _list_frames(self) -> list[FrameFile]:
        left = self._numbered("left")
        # with the recorded depth a frame needs no right image (the perception does not match the pair)
        right = self._numbered("right", optional=self.has_depth)
        depth = self._numbered(DEPTH_DIR) if self.has_depth else {}
        self.right_names = right
        if not left and not right:
            raise RecordingError(f"{self.root}: empty recording (no frames named like left/000000.png)")
        stamps = self._read_frames_csv()
        if stamps is not None:
            last = max(stamps) if stamps else -1
            for side, names in (("left", left), ("right", right), (DEPTH_DIR, depth)):
                trailing = sorted(i for i in names if i > last)
                if trailing:
                    log.warning(
                        "%s: skipping %d %s frame(s) after the last frames.csv row (an interrupted recording)",
                        self.root, len(trailing), side,
                    )
                    for i in trailing:
                        del names[i]
        pairs = [("right", "left", right, left)]
        pairs += [("left", DEPTH_DIR, left, depth), (DEPTH_DIR, "left", depth, left)] if self.has_depth else [("left", "right", left, right)]
        for a, b, names_a, names_b in pairs:
            for idx in sorted(names_a):
                if names_b.get(idx) != names_a[idx]:
                    raise RecordingError(f"{self._rel(a, names_a[idx])}: has no matching {self._rel(b, names_a[idx])}")
        if not left:
            raise RecordingError(f"{self.root}: empty recording (frames.csv lists no frames)")
        if stamps is not None:
            for idx in sorted(left):
                if idx not in stamps:
                    raise RecordingError(f"{self._rel(FRAMES_CSV)}: no row for frame {self._rel('left', left[idx])}")
            for idx in sorted(stamps):
                if idx not in left:
                    raise RecordingError(
                        f"{self._rel(FRAMES_CSV)}: row for frame {idx} but {self._rel('left', f'{idx:06d}.png')} is missing"
                    )
        w, h = self.raw_calibration.image_size
        files = []
        for idx in sorted(left):
            sides = ["left"] + (["right"] if idx in right else []) + ([DEPTH_DIR] if self.has_depth else [])
            for side in sides:
                rel = self._rel(side, left[idx])
                pw, ph, bits, ctype = png_header(self.root / side / left[idx], rel)
                if side == DEPTH_DIR:
                    if bits != 16 or ctype != 0:
                        raise RecordingError(
                            f"{rel}: depth must be a 16-bit gray PNG in millimetres (bit depth {bits}, colour type {ctype})"
                        )
                elif bits != 8 or ctype not in _PNG_COLOR_TYPES:
                    raise RecordingError(f"{rel}: must be an 8-bit gray or colour PNG (bit depth {bits}, colour type {ctype})")
                if (pw, ph) != (w, h):
                    raise RecordingError(
                        f"{rel}: image size {pw}x{ph} differs from image_size {w}x{h} in {self._rel(CALIBRATION_FILE)}"
                    )
            ts = stamps[idx] if stamps is not None else idx * DEFAULT_FRAME_INTERVAL_NS
            files.append(FrameFile(idx, left[idx], ts))
        for prev, cur in zip(files, files[1:], strict=False):
            if cur.timestamp_ns <= prev.timestamp_ns:
                raise RecordingError(
                    f"{self._rel(FRAMES_CSV)}: field 'timestamp_ns' of frame {cur.index} must increase "
                    f"({cur.timestamp_ns} after {prev.timestamp_ns})"
                )
        return files

    def _read_frames_csv(self) -> dict[int, int] | None:
        path = self.root / FRAMES_CSV
        rel = self._rel(FRAMES_CSV)
        if not path.exists():
            return None
        try:
            lines = path.read_text(encoding="ascii").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            raise RecordingError(f"{rel}: cannot read ({exc})") from exc
        stamps: dict[int, int] = {}
        for lineno, line in enumerate(lines, start=1):
            text = line.strip()
            if not text:
                continue
            if lineno == 1 and not text[0].isdigit():
                if text.replace(" ", "") != FRAMES_CSV_HEADER:
                    raise RecordingError(f"{rel} line 1: header must be '{FRAMES_CSV_HEADER}', got '{text[:40]}'")
                continue
            cols = [c.strip() for c in text.split(",")]
            if len(cols) != 2:
                raise RecordingError(f"{rel} line {lineno}: expected 2 fields 'index,timestamp_ns', got {len(cols)}")
            for name, val in zip(("index", "timestamp_ns"), cols, strict=True):
                if not val.isdigit():
                    raise RecordingError(f"{rel} line {lineno}: field '{name}' must be a non-negative integer, got '{val[:20]}'")
            idx, ts = int(cols[0]), int(cols[1])
            if idx in stamps:
                raise RecordingError(f"{rel} line {lineno}: field 'index' {idx} appears twice")
            stamps[idx] = ts
        return stamps

    def validate(self, full: bool = True, decode: bool = False) -> None:
        """Check every PNG now, so a damaged file is an error before any output.

        ``full`` walks each file's chunks and checks their CRCs (reads the bytes, ~0.2 ms a
        frame); ``decode`` also decodes every image (several ms a frame).
        """
        if not (full or decode):
            return
        sides = ["left", "right"] + (["color"] if self.has_color else []) + ([DEPTH_DIR] if self.has_depth else [])
        for f in self.files:
            if decode:
                self._load(f)
                continue
            for side in sides:
                path = self.root / side / f.name
                if side == "color" and not path.exists() or side == "right" and f.index not in self.right_names:
                    continue
                rel = self._rel(side, f.name)
                try:
                    data = path.read_bytes()
                except OSError as exc:
                    raise RecordingError(f"{rel}: cannot read ({exc.strerror or exc})") from exc
                check_png_chunks(data, rel)

    # ------------------------------------------------------------------ reading

    def __len__(self) -> int:
        return len(self.files)

    def _imread(self, side: str, name: str) -> np.ndarray:
        rel = self._rel(side, name)
        try:
            data = (self.root / side / name).read_bytes()
        except OSError as exc:
            raise RecordingError(f"{rel}: cannot read ({exc.strerror or exc})") from exc
        check_png_chunks(data, rel)
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if side == DEPTH_DIR:
            if img is None or img.dtype != np.uint16 or img.ndim != 2:
                raise RecordingError(f"{rel}: not a readable 16-bit gray depth PNG")
            return img
        if img is None or img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
            raise RecordingError(f"{rel}: not a readable 8-bit gray or colour PNG image")
        return img

    def _load(self, f: FrameFile) -> _Images:
        left = self._imread("left", f.name)
        right = self._imread("right", f.name) if f.index in self.right_names else None
        if right is not None and left.shape[:2] != right.shape[:2]:
            raise RecordingError(f"{self._rel('right', f.name)}: size differs from {self._rel('left', f.name)}")
        color = None
        if self.has_color and (self.root / "color" / f.name).exists():
            color = self._imread("color", f.name)
        depth = self._imread(DEPTH_DIR, f.name) if self.has_depth else None
        return left, right, color, depth

    def _load_rectified(self, f: FrameFile) -> _Images:
        left, right, color, depth = self._load(f)
        if self._rectifier is not None and right is not None:  # (no depth/: __init__ refuses it unrectified)
            left, right = self._rectifier.rectify(left, right)
        return left, right, color, depth

    def _next_position(self) -> int | None:
        """Where the frame after the current position is, or None at the end of a recording without loop."""
        if self._pos + 1 < len(self.files):
            return self._pos + 1
        return 0 if self.loop else None

    def read(self, timeout_s: float | None = None) -> StereoFrame | None:
        if self._pos >= len(self.files):
            if not self.loop:
                return None
            self._pos = 0
            self._loops += 1
        f = self.files[self._pos]
        ahead, self._ahead = self._ahead, None
        # the frame read ahead (decoded while the caller processed the last one), or this one now
        left, right, color, depth = ahead[1].result() if ahead is not None and ahead[0] == self._pos else self._load_rectified(f)
        nxt = self._next_position()
        if nxt is not None:
            if self._reader is None:
                self._reader = ThreadPoolExecutor(1, thread_name_prefix="replay-read-ahead")
            self._ahead = (nxt, self._reader.submit(self._load_rectified, self.files[nxt]))
        ts = f.timestamp_ns + self._loops * self._span_ns
        if self.pace:
            self._wait(ts)
        self._pos += 1
        self._n += 1
        self.last_name = f.name
        return StereoFrame(
            index=f.index + self._loops * self._index_span,
            timestamp_ns=ts,
            left=left,
            right=right,
            calibration=self.calibration,
            depth_m=None if depth is None else mm16_to_depth_m(depth),
            color=color,
        )

    def close(self) -> None:
        self._ahead = None
        if self._reader is not None:
            self._reader.shutdown(wait=True)
            self._reader = None

    def _wait(self, ts: int) -> None:
        now = self._clock()
        if self._t0 is None:
            self._t0 = now
            self._ts0 = ts
            return
        if self.fps:
            due = self._t0 + (self._n) / self.fps
        else:
            due = self._t0 + (ts - self._ts0) / 1e9
        if due > now:
            self._sleep(due - now)
