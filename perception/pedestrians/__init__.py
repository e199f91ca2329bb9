"""Person detectors, looked up by name and imported lazily (like python-can's interfaces).

``make_detector("ssd", config)`` builds the SSD on onnxruntime; "hog" and
"cascade" are the paper's classic branch (OpenCV).  onnxruntime is imported
only when the SSD is asked for.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mowerd.errors import ConfigError
from mowerd.lazy_import import load
from perception.pedestrians.base import PersonBox, PersonDetector

if TYPE_CHECKING:
    from mowerd.config import PedestrianConfig

__all__ = ["DETECTORS", "PersonBox", "PersonDetector", "make_detector", "register_detector", "resolve_detector"]

#: detector name -> "module:Class"; the module is imported on first use
DETECTORS: dict[str, str] = {
    "ssd": "perception.pedestrians.ssd:SSDDetector",
    "hog": "perception.pedestrians.hog:HOGDetector",
    "cascade": "perception.pedestrians.cascade:CascadeDetector",
}


def register_detector(name: str, target: str) -> None:
    """Register a detector ``module:Class`` under ``name`` (for plug-ins)."""
    DETECTORS[name] = target


def resolve_detector(name: str) -> type[PersonDetector]:
    try:
        target = DETECTORS[name]
    except KeyError:
        known = ", ".join(sorted([*DETECTORS, "none"]))
        raise ConfigError(f"pedestrians.detector '{name}': unknown detector (known: {known})") from None
    cls: type[PersonDetector] = load(target)
    return cls


def make_detector(name: str, config: PedestrianConfig) -> PersonDetector | None:
    """The detector called ``name`` built from ``config``; ``None`` for "none" (no pedestrian detection)."""
    key = name.strip().lower()
    if key in ("none", ""):
        return None
    return resolve_detector(key).from_config(config)
