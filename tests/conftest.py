"""Shared fixtures: OAK-D calibration, synthetic recordings written in the real recording format.

* ``oakd_calib`` - the rectified OAK-D geometry at 640x400 (fx 441.25, baseline 7.5 cm).
* ``make_recording(scene_or_name, frames=3, seed=0)`` - writes a recording into a fresh
  folder under ``tmp_path`` and returns ``(path, truths)``; ``scene_or_name`` is a
  ``camera.synthetic.SCENARIOS`` name or a ``Scene`` (static, rendered ``frames`` times
  with different noise); ``truths`` is the list of per-frame ``SceneTruth``.
* ``demo_recording`` / ``empty_recording`` - session-wide 3-frame recordings of the
  ``demo`` and ``empty`` scenarios (treat them as read-only).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from hil_recording import write_frames
from running import stop_all

from camera.frames import Calibration, SceneTruth
from camera.synthetic import DEFAULT_MOUNT, Scene, SyntheticSource, oakd_calibration, render

#: the console script of the project's venv (tests run the real command, as a user would)
MOWERD = str(Path(sys.executable).with_name("mowerd"))

RecordingFactory = Callable[..., tuple[Path, list[SceneTruth]]]


def write_scene_recording(
    out: Path, scene: Scene | str, frames: int = 3, seed: int = 0, calib: Calibration | None = None
) -> list[SceneTruth]:
    """Render ``frames`` frames into ``out`` (recording format); return their ground truth."""
    if isinstance(scene, str):
        src = SyntheticSource(scene, frames=frames, seed=seed)
        return write_frames(out, src.calibration, src)
    cal = calib or oakd_calibration(mount=scene.mount or DEFAULT_MOUNT)
    rendered = (
        render(dataclasses.replace(scene, seed=seed * 1000 + i), cal, index=i, timestamp_ns=i * 100_000_000)
        for i in range(frames)
    )
    return write_frames(out, cal, rendered)


@pytest.fixture(autouse=True)
def stop_daemons() -> Iterator[None]:
    """A failed assertion must not leave an in-process daemon (tests/running.py) running into the next test."""
    yield
    stop_all()


@pytest.fixture
def oakd_calib() -> Calibration:
    return oakd_calibration()


@pytest.fixture
def make_recording(tmp_path: Path) -> RecordingFactory:
    counter = iter(range(10_000))

    def make(scene: Scene | str = "demo", frames: int = 3, seed: int = 0,
             calib: Calibration | None = None) -> tuple[Path, list[SceneTruth]]:
        out = tmp_path / f"recording{next(counter)}"
        return out, write_scene_recording(out, scene, frames, seed, calib)

    return make


@pytest.fixture(scope="session")
def demo_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demo") / "recording"
    write_scene_recording(out, "demo", frames=3)
    return out


@pytest.fixture(scope="session")
def empty_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("empty") / "recording"
    write_scene_recording(out, "empty", frames=3)
    return out
