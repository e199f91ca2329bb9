"""Perception results -> MAVLink messages (pure functions over the generated dialect).

- ``OBSTACLE_DISTANCE``: 72 sectors spanning the camera's horizontal field of
  view, left to right: sector ``k`` covers bearings
  ``[angle_offset + k * increment_f, angle_offset + (k + 1) * increment_f]`` with
  ``angle_offset = -HFOV/2`` and ``increment_f = HFOV/72`` (positive = right,
  ``MAV_FRAME_BODY_FRD``).  A sector holds the distance (cm) of the nearest
  obstacle whose bearing span touches it, ``max_distance + 1`` when clear and
  ``UINT16_MAX`` when unknown (too little valid depth in its image columns, something may be
  nearer than the minimum range there (``perception.near_zone``), or the perception is unsure
  of the frame).  Distances are clamped to
  ``[min_distance, max_distance]`` so a very close obstacle is never ignored.
- ``DISTANCE_SENSOR``: the nearest obstacle, orientation forward.
- ``MOWER_OBSTACLE`` (our dialect): one per obstacle with its sizes and class.
- ``MOWER_PERCEPTION_STATUS`` (our dialect): health, rate, latency, stop flag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from camera.frames import Calibration
from mowerd.config import LinkConfig
from perception.result import FrameResult, Obstacle

SECTORS = 72
UINT16_MAX = 65535
INT16_MAX = 32767

# mirrors of the dialect's enums (checked against the generated code by the tests)
STATE_OK = 0
STATE_DEGRADED = 1
STATE_CAMERA_LOST = 2
STATE_NAMES = {STATE_OK: "ok", STATE_DEGRADED: "degraded", STATE_CAMERA_LOST: "camera lost"}

REASON_PEDESTRIAN = 1
REASON_UNSURE = 2
REASON_LATE = 4
REASON_CAMERA_LOST = 8
REASON_ERROR = 16
REASON_SHUTDOWN = 32
REASON_NEAR_UNKNOWN = 64

CLASS_UNKNOWN = 0
CLASS_STATIC = 1
CLASS_PEDESTRIAN = 2


def sector_geometry(hfov_deg: float) -> tuple[float, float]:
    """(angle_offset, increment) in degrees of the 72 sectors spanning ``hfov_deg``."""
    return -hfov_deg / 2.0, hfov_deg / SECTORS


def obstacle_span_deg(obstacle: Obstacle) -> tuple[float, float]:
    """The bearings (left edge, right edge) an obstacle covers, in degrees."""
    lo, hi = float(obstacle.bearing_min_deg), float(obstacle.bearing_max_deg)
    if hi > lo:
        return lo, hi
    # no angular span given: derive it from the width at the distance
    half = math.degrees(math.atan2(max(obstacle.width_m, 0.0) / 2.0, max(obstacle.distance_m, 1e-3)))
    return obstacle.bearing_deg - half, obstacle.bearing_deg + half


def sectors_of_span(lo_deg: float, hi_deg: float, hfov_deg: float) -> range:
    """Indices of the sectors that the bearing interval ``[lo_deg, hi_deg]`` touches."""
    offset, inc = sector_geometry(hfov_deg)
    first = math.floor((lo_deg - offset) / inc)
    last = max(first, math.ceil((hi_deg - offset) / inc) - 1)
    return range(max(first, 0), min(last, SECTORS - 1) + 1)


def sector_columns(calibration: Calibration, width: int) -> list[tuple[int, int]]:
    """Per sector, the image columns [u0, u1) it spans (empty where it lies outside the image)."""
    offset, inc = sector_geometry(calibration.hfov_deg)
    spans = []
    for k in range(SECTORS):
        a = math.radians(offset + k * inc)
        b = math.radians(offset + (k + 1) * inc)
        u0 = int(math.floor(calibration.cx + calibration.fx * math.tan(a)))
        u1 = int(math.ceil(calibration.cx + calibration.fx * math.tan(b)))
        spans.append((max(u0, 0), min(u1, width)))
    return spans


def sector_known(depth_m: np.ndarray | None, calibration: Calibration, min_valid_fraction: float) -> np.ndarray:
    """Per sector: does at least ``min_valid_fraction`` of its image columns' pixels have depth?"""
    if depth_m is None:
        return np.ones(SECTORS, dtype=bool)
    valid_per_column = (np.asarray(depth_m) > 0).mean(axis=0)
    known = np.zeros(SECTORS, dtype=bool)
    for k, (u0, u1) in enumerate(sector_columns(calibration, valid_per_column.shape[0])):
        if u1 > u0:
            known[k] = float(valid_per_column[u0:u1].mean()) >= min_valid_fraction
    return known


def sector_near_unknown(near_unknown: np.ndarray | None, calibration: Calibration) -> np.ndarray:
    """Per sector: does it span an image column where something may be nearer than the minimum range?"""
    out = np.zeros(SECTORS, dtype=bool)
    if near_unknown is None or not near_unknown.any():
        return out
    for k, (u0, u1) in enumerate(sector_columns(calibration, near_unknown.shape[0])):
        out[k] = u1 > u0 and bool(near_unknown[u0:u1].any())
    return out


def _cm(distance_m: float, link: LinkConfig) -> int:
    return int(min(max(round(distance_m * 100.0), link.min_distance_cm), link.max_distance_cm))


def obstacle_sectors_cm(result: FrameResult, calibration: Calibration, link: LinkConfig) -> list[int]:
    """The 72 ``OBSTACLE_DISTANCE.distances`` values of a frame: clear (``max_distance + 1``) means clear up
    to ``max_distance_cm``, the link's or the frame's resolvable range if nearer."""
    limit = max_distance_cm(result, link)
    clear = limit + 1
    known = sector_known(result.depth_m, calibration, link.sector_min_valid_fraction)
    if not result.confident:
        known[:] = False
    distances = [clear if k else UINT16_MAX for k in known]
    for ob in result.obstacles:
        if ob.distance_m * 100.0 > limit:
            continue
        cm = _cm(ob.distance_m, link)
        lo, hi = obstacle_span_deg(ob)
        for k in sectors_of_span(lo, hi, calibration.hfov_deg):
            if distances[k] in (clear, UINT16_MAX) or cm < distances[k]:
                distances[k] = cm
    # nearer than the minimum range the depth is unknown (random on the OAK): neither clear nor a distance
    for k in np.flatnonzero(sector_near_unknown(result.near_unknown, calibration)).tolist():
        distances[k] = UINT16_MAX
    return distances


def max_distance_cm(result: FrameResult, link: LinkConfig) -> int:
    """OBSTACLE_DISTANCE's max_distance: the link's, or nearer where the frame resolves a low obstacle only
    to ``result.range_m`` (a sector without an obstacle is clear up to there, no farther), but never
    nearer than the farthest obstacle reported (a tall one beyond that range is still seen)."""
    if not math.isfinite(result.range_m):
        return link.max_distance_cm
    reach = max([result.range_m, *(o.distance_m for o in result.obstacles)])
    return int(max(link.min_distance_cm + 1, min(link.max_distance_cm, math.floor(reach * 100.0))))


def obstacle_distance(codec_mav: Any, result: FrameResult, calibration: Calibration, link: LinkConfig) -> Any:
    """OBSTACLE_DISTANCE of a frame (``codec_mav`` is the generated MAVLink encoder object)."""
    offset, inc = sector_geometry(calibration.hfov_deg)
    m = _dialect_of(codec_mav)
    return codec_mav.obstacle_distance_encode(
        time_usec=result.timestamp_ns // 1000,
        sensor_type=m.MAV_DISTANCE_SENSOR_UNKNOWN,
        distances=obstacle_sectors_cm(result, calibration, link),
        increment=max(1, min(255, round(inc))),
        min_distance=link.min_distance_cm,
        max_distance=max_distance_cm(result, link),
        increment_f=inc,
        angle_offset=offset,
        frame=m.MAV_FRAME_BODY_FRD,
    )


def distance_sensor(
    codec_mav: Any, result: FrameResult, calibration: Calibration, link: LinkConfig, time_boot_ms: int
) -> Any:
    """The nearest obstacle as a forward DISTANCE_SENSOR (max_distance + 1 when clear, UINT16_MAX when unsure)."""
    m = _dialect_of(codec_mav)
    nearest = result.nearest_m
    if nearest is not None and nearest * 100.0 <= link.max_distance_cm:
        current = _cm(nearest, link)
    else:
        current = link.max_distance_cm + 1 if result.confident else UINT16_MAX
    return codec_mav.distance_sensor_encode(
        time_boot_ms=time_boot_ms & 0xFFFFFFFF,
        min_distance=link.min_distance_cm,
        max_distance=link.max_distance_cm,
        current_distance=current,
        type=m.MAV_DISTANCE_SENSOR_UNKNOWN,
        id=0,
        orientation=m.MAV_SENSOR_ROTATION_NONE,
        covariance=255,  # unknown
        horizontal_fov=math.radians(calibration.hfov_deg),
        vertical_fov=math.radians(calibration.vfov_deg),
        quaternion=[0.0, 0.0, 0.0, 0.0],
        signal_quality=0 if result.confident else 1,  # 0 = unknown, 1 = invalid
    )


def obstacle_messages(codec_mav: Any, result: FrameResult, classified: bool, limit: int = 255) -> list[Any]:
    """One MOWER_OBSTACLE per obstacle, nearest first, at most ``limit`` (<= 255) per frame.

    ``count`` is the number of messages of this frame (the nearest ``limit``
    obstacles); DISTANCE_SENSOR and OBSTACLE_DISTANCE always cover all of them.
    """
    ordered = sorted(result.obstacles, key=lambda o: o.distance_m)[: max(0, min(limit, 255))]
    msgs = []
    for index, ob in enumerate(ordered):
        lo, hi = obstacle_span_deg(ob)
        if ob.pedestrian:
            cls = CLASS_PEDESTRIAN
        else:
            cls = CLASS_STATIC if classified else CLASS_UNKNOWN
        msgs.append(
            codec_mav.mower_obstacle_encode(
                time_usec=result.timestamp_ns // 1000,
                frame=result.frame & 0xFFFFFFFF,
                track_id=ob.id & 0xFFFF,
                index=index,
                count=len(ordered),
                obstacle_class=cls,
                distance=float(ob.distance_m),
                bearing=float(ob.bearing_deg),
                bearing_min=lo,
                bearing_max=hi,
                width=float(ob.width_m),
                height=float(ob.height_m),
                confidence=float(ob.confidence),
            )
        )
    return msgs


@dataclass(frozen=True)
class PerceptionStatus:
    """A snapshot of the daemon's health, as carried by MOWER_PERCEPTION_STATUS."""

    state: int = STATE_OK
    stop: bool = False
    stop_reason: int = 0
    fps: float = 0.0
    latency_ms: float = 0.0
    nearest_m: float | None = None
    frames: int = 0
    errors: int = 0
    obstacle_count: int = 0
    uptime_us: int = 0
    #: the camera's chip temperature (degrees C; None = unknown) and its link errors since start
    camera_temperature_c: float | None = None
    camera_link_errors: int = 0

    @property
    def state_name(self) -> str:
        return STATE_NAMES.get(self.state, str(self.state))


def status_message(codec_mav: Any, status: PerceptionStatus) -> Any:
    return codec_mav.mower_perception_status_encode(
        time_usec=status.uptime_us,
        frames=status.frames & 0xFFFFFFFF,
        errors=status.errors & 0xFFFFFFFF,
        fps=float(status.fps),
        latency=float(status.latency_ms),
        nearest=float("nan") if status.nearest_m is None else float(status.nearest_m),
        stop_reason=status.stop_reason & 0xFFFF,
        state=status.state,
        stop=1 if status.stop else 0,
        obstacle_count=min(status.obstacle_count, 255),
        camera_temperature=INT16_MAX if status.camera_temperature_c is None
        else int(max(-32768, min(32766, round(status.camera_temperature_c * 100.0)))),
        camera_link_errors=status.camera_link_errors & 0xFFFFFFFF,
    )


def heartbeat(codec_mav: Any) -> Any:
    """Our HEARTBEAT: an onboard controller (MAV_AUTOPILOT_INVALID), active."""
    m = _dialect_of(codec_mav)
    return codec_mav.heartbeat_encode(
        type=m.MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot=m.MAV_AUTOPILOT_INVALID,
        base_mode=0,
        custom_mode=0,
        system_status=m.MAV_STATE_ACTIVE,
    )


def _dialect_of(codec_mav: Any) -> Any:
    import sys

    return sys.modules[type(codec_mav).__module__]
