"""Fusion of person detections with stereo obstacles, by image overlap.

An obstacle is a pedestrian when most of its image box lies inside a person
box, or most of the person box lies inside it (a person merged with what they
stand next to); ``overlap = intersection / min(area_obstacle, area_person)``.
The box must also be person-sized at the obstacle's distance (its height in
metres, ``h_px * distance / fy``, within ``person_height_m``); a box cut by the
top of the image (legs only) is at least that tall, so only the upper bound holds.  A person box that no obstacle
explains (depth missing, or beyond the obstacle range) is still reported with a distance read from the depth map, so the stop
logic can act on it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from camera.frames import Calibration
from perception.pedestrians.base import PersonBox, box_intersection
from perception.result import Obstacle


@dataclass(frozen=True)
class PersonSighting:
    """One detected person and where it is: the obstacles it was fused with, or a depth estimate."""

    box: PersonBox
    obstacle_indices: tuple[int, ...]
    #: horizontal distance; from the fused obstacles, else from the depth map, else flat-ground geometry;
    #: None when nothing tells (the stop logic treats that as within range)
    distance_m: float | None


def overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> float:
    """Intersection over the smaller of the two boxes' areas (1 when one box holds the other)."""
    smaller = min(a[2] * a[3], b[2] * b[3])
    return box_intersection(a, b) / smaller if smaller > 0 else 0.0


#: a box whose top is this close to the image's top edge is cut off (legs only): its height says nothing
TOP_EDGE_PX = 3


def person_sized(box: tuple[int, int, int, int], distance_m: float, fy: float, height_m: tuple[float, float]) -> bool:
    """Whether a box is as tall as a person would be at ``distance_m``.  A box cut by the image's top
    (legs only) is at least as tall as what is in view: it is person-sized unless that alone is taller
    than a person (a detection over trees and sky down to an obstacle far below them)."""
    h = box[3] * distance_m / fy
    if box[1] <= TOP_EDGE_PX:
        return h <= height_m[1]
    return height_m[0] <= h <= height_m[1]


def associate(
    persons: Sequence[PersonBox],
    obstacles: Sequence[Obstacle],
    min_overlap: float,
    fy: float | None = None,
    person_height_m: tuple[float, float] = (0.0, math.inf),
) -> list[tuple[int, ...]]:
    """For each person box, the indices of the obstacles it overlaps by at least ``min_overlap``
    (and at whose distance it is person-sized, when ``fy`` is given)."""
    return [
        tuple(
            i for i, o in enumerate(obstacles)
            if overlap(p.bbox, o.bbox) >= min_overlap
            and (fy is None or person_sized(p.bbox, o.distance_m, fy, person_height_m))
        )
        for p in persons
    ]


def distance_from_depth(
    box: tuple[int, int, int, int], depth_m: np.ndarray | None, calibration: Calibration
) -> float | None:
    """Horizontal distance of a person box without an obstacle: median z-depth in the box, else its foot row
    on a flat ground (the mount's height and pitch), else None."""
    x, y, w, h = box
    if depth_m is not None and w > 0 and h > 0:
        patch = depth_m[max(0, y) : y + h, max(0, x) : x + w]
        valid = patch[patch > 0]
        if valid.size >= max(10, patch.size // 20):
            return float(np.median(valid))
    mount = calibration.mount
    foot_row = y + h
    angle = math.radians(mount.pitch_deg) + math.atan2(foot_row - calibration.cy, calibration.fy)
    if angle <= math.radians(0.5):  # the foot is at or above the horizon: no ground intersection
        return None
    return mount.height_m / math.tan(angle)


def fuse(
    persons: Sequence[PersonBox],
    obstacles: list[Obstacle],
    min_overlap: float,
    depth_m: np.ndarray | None,
    calibration: Calibration,
    score_threshold: float = 0.0,
    fused_score_threshold: float = 0.0,
    person_height_m: tuple[float, float] = (0.0, math.inf),
) -> list[PersonSighting]:
    """Label the obstacles that are people (``Obstacle.pedestrian = True``) and return every sighting.

    A person box fused with an obstacle counts from ``fused_score_threshold``; one that no obstacle
    confirms needs ``score_threshold``.
    """
    sightings = []
    matches = associate(persons, obstacles, min_overlap, calibration.fy, person_height_m)
    for person, idx in zip(persons, matches, strict=True):
        if person.score < (fused_score_threshold if idx else score_threshold):
            continue
        for i in idx:
            obstacles[i].pedestrian = True
        if idx:
            dist: float | None = min(obstacles[i].distance_m for i in idx)
        else:
            dist = distance_from_depth(person.bbox, depth_m, calibration)
        sightings.append(PersonSighting(person, idx, dist))
    return sightings
