"""Test helper: a small synthetic recording (with the renderer's exact truth kept in memory)."""

from __future__ import annotations

from pathlib import Path

from camera.frames import SceneTruth
from camera.recording import RecordingWriter
from camera.synthetic import SyntheticSource

#: small frames keep the HIL tests fast on two shared cores (the perception runs in ~50 ms per frame)
WIDTH, HEIGHT = 320, 200


def write_small_recording(out: Path, scenario: str = "demo", frames: int = 8) -> list[SceneTruth]:
    src = SyntheticSource(scenario, frames=frames, width=WIDTH, height=HEIGHT)
    truths = []
    with RecordingWriter(out, src.calibration) as writer:
        for frame in src:
            writer.write(frame)
            assert frame.truth is not None
            truths.append(frame.truth)
    return truths
