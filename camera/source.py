"""One interface for every frame source, backends looked up by name and imported lazily.

Modelled on python-can's ``BusABC``: ``open_source("replay:/data/run1")``,
``open_source("synthetic:demo")`` and ``open_source("depthai")`` all return a
``FrameSource``; a backend module is imported only when its name is used, so
``depthai`` is never imported unless the DepthAI backend is asked for.
"""

from __future__ import annotations

import urllib.parse
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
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


@dataclass(frozen=True)
class CameraHealth:
    """What a live camera reports about itself (the status message and the logs carry it)."""

    #: chip temperature in degrees C (None: not read yet)
    chip_temperature_c: float | None = None
    #: link errors since the source was opened (each one a reconnect)
    link_errors: int = 0


class FrameSource(ABC):
    """A source of synchronized, rectified stereo frames."""

    #: the calibration of the frames this source delivers
    calibration: Calibration
    #: True when ``timestamp_ns`` is the host's monotonic clock at capture (a live camera): the daemon
    #: then counts a frame's latency from its capture, so a camera that delivers frames late makes them late
    monotonic_timestamps: bool = False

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
    def stereo_settings(self) -> dict[str, object] | None:
        """The StereoDepth settings of a source whose frames carry depth (``mowerd record`` writes them
        into ``stereo.json``); ``None`` for a source of stereo pairs only."""
        return None

    @property
    def health(self) -> CameraHealth | None:
        """A live camera's health; ``None`` for a recording or a synthetic scene."""
        return None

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


#: ``depth=`` values of a source spec: ``device`` computes each pair's depth as the OAK's StereoDepth
#: would (``camera.device_depth``); ``host`` (the default) leaves the pairs to the host's matcher
DEPTH_OPTIONS = ("device", "host")


def split_depth_option(arg: str) -> tuple[str, str]:
    """``(the spec without its depth= parameter, the depth option)`` of a spec's argument."""
    if "?" not in arg:
        return arg, "host"
    head, _, query = arg.rpartition("?")
    params = urllib.parse.parse_qsl(query, keep_blank_values=True)
    values = [v for k, v in params if k == "depth"]
    if not values:
        return arg, "host"
    if values[-1] not in DEPTH_OPTIONS:
        raise ConfigError(f"camera source: parameter 'depth' must be one of {', '.join(DEPTH_OPTIONS)}, got '{values[-1]}'")
    rest = [(k, v) for k, v in params if k != "depth"]
    return (head + "?" + urllib.parse.urlencode(rest) if rest else head), values[-1]


def open_source(spec: str, config: Config | None = None) -> FrameSource:
    """Open a frame source from a spec such as ``replay:PATH``, ``synthetic:demo`` or ``depthai:MXID``.

    ``?depth=device`` on a source of pairs (``synthetic:demo?depth=device``, ``replay:PATH?depth=device``)
    gives its frames the depth the OAK's StereoDepth would compute (``camera.device_depth``), with the
    ``[camera] stereo_*`` settings.
    """
    name, _, arg = spec.partition(":")
    name = name.strip().lower()
    arg, depth = split_depth_option(arg)
    if depth == "device" and name == "depthai":
        raise ConfigError("camera source 'depthai': its depth is the device's already (no depth= parameter)")
    source = resolve_backend(name).from_spec(arg, config)
    if depth != "device":
        return source
    from camera.device_depth import EmulatedDeviceSource, StereoDepthSettings
    from mowerd.config import Config as _Config

    return EmulatedDeviceSource(source, StereoDepthSettings.from_camera_config((config or _Config()).camera))
