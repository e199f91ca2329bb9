"""One interface for every frame source, backends looked up by name and imported lazily.

Modelled on python-can's ``BusABC``: ``open_source("replay:/data/run1")``,
``open_source("synthetic:demo")`` and ``open_source("depthai")`` all return a
``FrameSource``; a backend module is imported only when its name is used, so
``depthai`` is never imported unless the DepthAI backend is asked for.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from types import TracebackType
from typing import TYPE_CHECKING

from camera.frames import Calibration, StereoFrame
from mowerd.errors import ConfigError
from mowerd.lazy_import import load

if TYPE_CHECKING:
    from mowerd.config import Config

#: backend name -> "module:Class"; the module is imported on first use.
BACKENDS: dict[str, str] = {
    "replay": "camera.replay:ReplaySource",
    "synthetic": "camera.synthetic:SyntheticSource",
    "depthai": "camera.depthai_source:DepthAISource",
}


class FrameSource(ABC):
    """A source of synchronized, rectified stereo frames."""

    #: the calibration of the frames this source delivers
    calibration: Calibration

    @classmethod
    @abstractmethod
    def from_spec(cls, arg: str, config: Config | None = None) -> FrameSource:
        """Build the source from the part of the spec after ``name:``."""

    @abstractmethod
    def read(self, timeout_s: float | None = None) -> StereoFrame | None:
        """Return the next frame, or ``None`` at the end of a finite source.

        Raises ``CameraLostError`` when a live camera went away (the caller may
        call ``read`` again later: the source reconnects by itself) and
        ``RecordingError`` on a bad file.
        """

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the device or files."""

    @property
    def is_live(self) -> bool:
        """True for a camera, False for a recording or a synthetic scene."""
        return False

    def __iter__(self) -> Iterator[StereoFrame]:
        while True:
            frame = self.read()
            if frame is None:
                return
            yield frame

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def register_source(name: str, target: str) -> None:
    """Register a backend ``module:Class`` under ``name`` (for plug-ins and tests)."""
    BACKENDS[name] = target


def resolve_backend(name: str) -> type[FrameSource]:
    try:
        target = BACKENDS[name]
    except KeyError:
        known = ", ".join(sorted(BACKENDS))
        raise ConfigError(f"camera source '{name}': unknown backend (known: {known})") from None
    cls: type[FrameSource] = load(target)
    return cls


def open_source(spec: str, config: Config | None = None) -> FrameSource:
    """Open a frame source from a spec such as ``replay:PATH``, ``synthetic:demo`` or ``depthai:MXID``."""
    name, _, arg = spec.partition(":")
    return resolve_backend(name.strip().lower()).from_spec(arg, config)
