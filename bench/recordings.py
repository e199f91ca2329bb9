"""Recordings the long-running benchmarks (and the tests) replay: a pedestrian passing by an empty lawn.

``write_person_passing(out, width, height, clear, person)`` renders the "stop" scenario (a pedestrian walks
in from the right 5.5 m ahead) and writes, 100 ms apart: ``clear`` frames of empty lawn, ``person``
frames with the pedestrian in view, and ``clear`` empty frames again.  Replayed in a loop, every pass is
one stop (and, with ``stop.auto_resume``, one resume once the lawn has been clear long enough).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

from camera.frames import Calibration, SceneTruth, StereoFrame
from camera.recording import RecordingWriter
from camera.synthetic import SyntheticSource

#: the "stop" scenario: the pedestrian is in view (and seen by the SSD) from this frame on
PERSON_FIRST_FRAME = 5
#: the empty-lawn frames (before the pedestrian enters) rendered once and repeated
_EMPTY_FRAMES = PERSON_FIRST_FRAME - 1


def write_frames(out: Path, calibration: Calibration, frames: Iterable[StereoFrame]) -> list[SceneTruth]:
    """Write rendered ``frames`` into ``out`` (recording format); return their ground truth."""
    truths = []
    with RecordingWriter(out, calibration) as writer:
        for frame in frames:
            writer.write(frame)
            assert frame.truth is not None
            truths.append(frame.truth)
    return truths


def write_person_passing(out: Path, width: int = 640, height: int = 400, clear: int = 12,
                         person: int = 7) -> list[SceneTruth]:
    """Write the recording into ``out``; returns each frame's ground truth."""
    src = SyntheticSource("stop", frames=PERSON_FIRST_FRAME + person, width=width, height=height)
    rendered = list(src)
    empty, walking = rendered[:_EMPTY_FRAMES], rendered[PERSON_FIRST_FRAME:]
    order = [empty[i % len(empty)] for i in range(clear)] + walking + [empty[i % len(empty)] for i in range(clear)]
    retimed = (dataclasses.replace(f, index=i, timestamp_ns=i * 100_000_000) for i, f in enumerate(order))
    return write_frames(out, src.calibration, retimed)
