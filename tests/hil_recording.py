"""Test helper: a small synthetic recording (with the renderer's exact truth kept in memory)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from camera.frames import Calibration, SceneTruth, StereoFrame
from camera.recording import RecordingWriter
from camera.synthetic import SyntheticSource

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
