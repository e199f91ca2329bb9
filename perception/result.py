"""What the perception emits for each frame (the ``mowerd replay --json`` objects)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Obstacle:
    id: int
    #: horizontal distance on the ground plane from the point under the camera to the obstacle's nearest point
    distance_m: float
    #: 0 straight ahead, positive to the right
    bearing_deg: float
    #: extent across the mower's heading
    width_m: float
    #: top of the obstacle above the ground
    height_m: float
    #: x, y, w, h in pixels of the left rectified image
    bbox: tuple[int, int, int, int]
    confidence: float
    pedestrian: bool = False
    #: angular span (left edge, right edge) in degrees, for OBSTACLE_DISTANCE sectors
    bearing_min_deg: float = 0.0
    bearing_max_deg: float = 0.0
    #: lateral offset of the obstacle's centre (metres, positive right), forward distance of its centre
    lateral_m: float = 0.0
    #: (K, 2) int32 (x, y) convex hull of the obstacle's pixels in the left rectified image (not serialized)
    hull_px: np.ndarray | None = field(default=None, repr=False, compare=False)

    def to_json(self) -> dict[str, Any]:
        x, y, w, h = self.bbox
        return {
            "id": self.id,
            "distance_m": round(float(self.distance_m), 3),
            "bearing_deg": round(float(self.bearing_deg), 2),
            "width_m": round(float(self.width_m), 3),
            "height_m": round(float(self.height_m), 3),
            "bbox": [int(x), int(y), int(w), int(h)],
            "pedestrian": bool(self.pedestrian),
            "confidence": round(float(self.confidence), 3),
        }


@dataclass
class FrameResult:
    frame: int
    timestamp_ns: int
    obstacles: list[Obstacle]
    stop: bool = False
    latency_ms: float = 0.0
    #: per-stage milliseconds (depth, ground, obstacles, pedestrians, ...)
    stage_ms: dict[str, float] = field(default_factory=dict)
    #: z-depth of the left rectified view in metres, 0 where unknown (not serialized)
    depth_m: np.ndarray | None = None
    #: False when the perception is unsure (e.g. too little valid depth); the mower should stop
    confident: bool = True
    #: the range out to which this frame resolves an obstacle from the ground: nothing seen means clear only
    #: up to here (perception.ground.GroundEstimator.resolvable_range_m)
    range_m: float = float("inf")
    #: (W,) bool image columns where something may be nearer than the minimum range, where depth is
    #: unknown (perception.near_zone; not serialized): their OBSTACLE_DISTANCE sectors are UINT16_MAX
    near_unknown: np.ndarray | None = None
    #: the right view was resampled onto the left view's rows by a vertical offset of this rms (px; 0: used
    #: as it came): a rig whose rectification has drifted (perception/vertical_alignment.py; not serialized:
    #: the JSON line's keys are a contract, the daemon's log says it)
    vertical_offset_px: float = 0.0

    @property
    def nearest_m(self) -> float | None:
        if not self.obstacles:
            return None
        return min(o.distance_m for o in self.obstacles)

    def to_json(self) -> dict[str, Any]:
        nearest = self.nearest_m
        return {
            "frame": int(self.frame),
            "timestamp_ns": int(self.timestamp_ns),
            "obstacles": [o.to_json() for o in self.obstacles],
            "nearest_m": None if nearest is None else round(float(nearest), 3),
            "stop": bool(self.stop),
            "latency_ms": round(float(self.latency_ms), 2),
        }
