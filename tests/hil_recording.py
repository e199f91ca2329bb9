"""Test helpers: small synthetic recordings (with the renderer's exact truth kept in memory): a lawn scene,
a pedestrian passing by, a covered lens."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.recordings import write_frames, write_person_passing
from camera.frames import SceneTruth, StereoFrame
from camera.recording import RecordingWriter
from camera.synthetic import SyntheticSource, oakd_calibration

#: small frames keep the HIL tests fast on two shared cores (the perception runs in ~50 ms per frame)
WIDTH, HEIGHT = 320, 200


def write_small_recording(out: Path, scenario: str = "demo", frames: int = 8) -> list[SceneTruth]:
    src = SyntheticSource(scenario, frames=frames, width=WIDTH, height=HEIGHT)
    return write_frames(out, src.calibration, src)


def write_person_passing_recording(out: Path, clear: int = 12, person: int = 7) -> list[SceneTruth]:
    """A pedestrian passes (bench.recordings): ``clear`` empty frames, ``person`` with the pedestrian, ``clear``."""
    return write_person_passing(out, WIDTH, HEIGHT, clear, person)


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
