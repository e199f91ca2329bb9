"""Test helpers: small synthetic recordings (with the renderer's exact truth kept in memory): a lawn scene,
a pedestrian passing by, a covered lens."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from camera.frames import Calibration, SceneTruth, StereoFrame
from camera.recording import RecordingWriter
from camera.synthetic import SyntheticSource, oakd_calibration

#: small frames keep the HIL tests fast on two shared cores (the perception runs in ~50 ms per frame)
WIDTH, HEIGHT = 320, 200


def write_frames(out: Path, calibration: Calibration, frames: Iterable[StereoFrame]) -> list[SceneTruth]:
    """Write rendered ``frames`` into ``out`` (recording format); return their ground truth."""
    truths = []
    with RecordingWriter(out, calibration) as writer:
        for frame in frames:
            writer.write(frame)
            assert frame.truth is not None
            truths.append(frame.truth)
    return truths


def write_small_recording(out: Path, scenario: str = "demo", frames: int = 8) -> list[SceneTruth]:
    src = SyntheticSource(scenario, frames=frames, width=WIDTH, height=HEIGHT)
    return write_frames(out, src.calibration, src)


#: the "stop" scenario at WIDTH x HEIGHT: the pedestrian is in view (and seen by the SSD) from frame 5 on
PERSON_FIRST_FRAME = 5


def write_person_passing_recording(out: Path, clear: int = 12, person: int = 7) -> list[SceneTruth]:
    """A pedestrian passes: ``clear`` frames of empty lawn, ``person`` frames with the pedestrian in view,
    then ``clear`` empty frames again (the "stop" scenario's frames, re-timed 100 ms apart)."""
    src = SyntheticSource("stop", frames=PERSON_FIRST_FRAME + person, width=WIDTH, height=HEIGHT)
    rendered = list(src)
    empty, walking = rendered[:PERSON_FIRST_FRAME - 1], rendered[PERSON_FIRST_FRAME:]
    order = [empty[i % len(empty)] for i in range(clear)] + walking + [empty[i % len(empty)] for i in range(clear)]
    frames = (dataclasses.replace(f, index=i, timestamp_ns=i * 100_000_000) for i, f in enumerate(order))
    return write_frames(out, src.calibration, frames)


def write_covered_lens_recording(out: Path, frames: int = 4, level: int = 14) -> None:
    """A covered lens: both views an almost black, uniform image (no texture, so no depth)."""
    calib = oakd_calibration(WIDTH, HEIGHT)
    rng = np.random.default_rng(3)
    with RecordingWriter(out, calib) as writer:
        for i in range(frames):
            # a little sensor noise, as a real covered sensor gives; still no matchable texture
            img = np.clip(level + rng.normal(0, 0.6, (HEIGHT, WIDTH)), 0, 255).astype(np.uint8)
            writer.write(StereoFrame(index=i, timestamp_ns=i * 100_000_000, left=img, right=img.copy(),
                                     calibration=calib))
