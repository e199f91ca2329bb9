"""``mowerd replay RECORDING [--json] [--save-depth DIR] [--host-stereo]``: the perception over a recording.

A recording with ``depth/`` replays on that depth (what ran live); ``--host-stereo`` matches the
pair with host SGBM instead.

With ``--json`` stdout carries exactly one JSON object per frame (the
``FrameResult.to_json()`` contract) and nothing else; logs go to stderr.
Without it, one readable line per frame.  The whole recording is validated
(every PNG header, chunk and CRC checked) before the first line, so bad input gives exit status 2
and a one-line message naming the file and field, with no partial output.
``--save-depth DIR`` writes the left view's depth per frame as a 16-bit PNG
in millimetres under the frame's file name, 0 where unknown.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import sys
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sized
from pathlib import Path
from typing import TextIO

import cv2
import numpy as np

from camera.calibration import CALIBRATION_FILE
from camera.depth_units import depth_to_mm16
from camera.frames import Calibration, StereoFrame
from camera.replay import ReplaySource
from camera.source import FrameSource
from mowerd.annotate import DEFAULT_VIDEO_FPS, AnnotationWriter, Annotator, prepare_dir
from mowerd.config import Config
from mowerd.errors import CalibrationError, DisparityRangeError, RecordingError
from mowerd.progress import progress
from perception.result import FrameResult

log = logging.getLogger(__name__)

def save_depth_png(path: Path, depth_m: np.ndarray) -> None:
    try:
        ok = cv2.imwrite(str(path), depth_to_mm16(depth_m))
    except cv2.error as exc:
        raise RecordingError(f"{path}: cannot write the depth PNG ({exc})") from exc
    if not ok:
        raise RecordingError(f"{path}: cannot write the depth PNG")


def format_result(result: FrameResult) -> str:
    """One readable line: frame, time, nearest distance, each obstacle."""
    head = f"frame {result.frame:4d}  t={result.timestamp_ns / 1e9:7.2f}s"
    nearest = result.nearest_m
    if nearest is None:
        body = "nothing in view"
    else:
        parts = []
        for o in sorted(result.obstacles, key=lambda o: o.distance_m):
            kind = "PEDESTRIAN " if o.pedestrian else ""
            parts.append(f"{kind}{o.distance_m:.2f} m {o.bearing_deg:+.0f} deg {o.width_m:.2f}x{o.height_m:.2f} m")
        body = f"{len(parts)} obstacle{'s' if len(parts) != 1 else ''}, nearest {nearest:5.2f} m: " + ", ".join(parts)
    flags = []
    if result.stop:
        flags.append("STOP")
    if not result.confident:
        flags.append("UNSURE")
    tail = f"  [{result.latency_ms:5.1f} ms]" + (" " + " ".join(flags) if flags else "")
    return f"{head}  {body}{tail}"


def prepare_depth_dir(path: str) -> Path:
    return prepare_dir(path, "--save-depth")


def run_replay(
    source: FrameSource,
    process_stream: Callable[[Iterable[StereoFrame]], Iterator[FrameResult]],
    out: TextIO,
    as_json: bool = False,
    depth_dir: Path | None = None,
    annotations: AnnotationWriter | None = None,
) -> list[FrameResult]:
    """Process every frame of ``source`` through ``process_stream`` (``Perception.process_stream``: the
    next frame's depth begun while this one finishes); write one line per frame to ``out`` (flushed)."""
    results = []
    total = len(source) if isinstance(source, Sized) else None
    #: the frames taken and not yet written, with their file names (the stream takes one ahead)
    taken: deque[tuple[StereoFrame, str]] = deque()

    def frames() -> Iterator[StereoFrame]:
        for frame in progress(source, total=total, desc="replay"):
            taken.append((frame, getattr(source, "last_name", None) or f"{frame.index:06d}.png"))
            yield frame

    for result in process_stream(frames()):
        frame, name = taken.popleft()
        if depth_dir is not None and result.depth_m is not None:
            save_depth_png(depth_dir / name, result.depth_m)
        if annotations is not None:
            annotations.write(frame, result, name)
        line = json.dumps(result.to_json()) if as_json else format_result(result)
        out.write(line + "\n")
        out.flush()
        results.append(result)
    return results


def summarize(results: list[FrameResult]) -> str:
    if not results:
        return "no frames"
    lat = np.array([r.latency_ms for r in results])
    found = sum(1 for r in results if r.obstacles)
    p99 = float(np.percentile(lat, 99))
    fps = 1000.0 / float(np.median(lat)) if np.median(lat) > 0 else math.inf
    return (
        f"{len(results)} frames, {found} with obstacles; latency median {np.median(lat):.1f} ms, "
        f"p99 {p99:.1f} ms ({fps:.1f} fps)"
    )


def annotation_writer(args: argparse.Namespace, config: Config, calibration: Calibration,
                      fps: float | None = None) -> AnnotationWriter | None:
    """The ``--annotate DIR`` / ``--video FILE`` writer of a command's arguments (None without either)."""
    out_dir, video = getattr(args, "annotate", None), getattr(args, "video", None)
    if not out_dir and not video:
        return None
    return AnnotationWriter(Annotator(config, calibration), out_dir, video, fps or DEFAULT_VIDEO_FPS)


def main(args: argparse.Namespace) -> int:
    from mowerd.config_loader import load_config, overrides_from_args

    config = load_config(getattr(args, "config", None), overrides_from_args(args))
    source = ReplaySource(args.recording, host_stereo=bool(getattr(args, "host_stereo", False)))
    source.validate(full=True)
    depth_dir = prepare_depth_dir(args.save_depth) if args.save_depth else None
    annotations = annotation_writer(args, config, source.calibration, source.fps)
    from perception.pipeline import Perception  # heavy (onnxruntime): only once the input is known good

    try:
        perception = Perception(config, source.calibration)
    except DisparityRangeError as exc:  # the recording's calibration asks for it
        raise CalibrationError(f"{Path(args.recording) / CALIBRATION_FILE}: {exc}") from exc
    try:
        with source, annotations or contextlib.nullcontext():
            results = run_replay(source, perception.process_stream, sys.stdout, as_json=args.json, depth_dir=depth_dir,
                                 annotations=annotations)
    finally:
        perception.close()  # its worker threads (the command is also run in-process, by the tests)
    log.info("%s: %s", args.recording, summarize(results))
    return 0
