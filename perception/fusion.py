"""Fusion of person detections with stereo obstacles, by image overlap.

An obstacle is a pedestrian when most of its image box lies inside a person
box, or most of the person box lies inside it (a person merged with what they
stand next to); ``overlap = intersection / min(area_obstacle, area_person)``.
The box must also be person-sized at the obstacle's distance (its height in
metres, ``h_px * distance / fy``, within ``person_height_m``); a box cut by the
top of the image (legs only) is at least that tall, so only the upper bound holds.  A person box that no obstacle
explains (depth missing, or beyond the obstacle range) is still reported with a distance read from the depth map, so the stop
logic can act on it, unless its box is smaller than a person in any pose at the farthest distance the
frame gives it (``person_extent_possible``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from camera.frames import Calibration
from perception.geometry import GroundPlane
from perception.pedestrians.base import PersonBox, box_intersection
from perception.result import Obstacle

log = logging.getLogger(__name__)

#: a foot row less than this below the ground's horizon meets no ground the frame can place (rad)
_MIN_DEPRESSION_RAD = math.radians(0.5)


@dataclass(frozen=True)
class PersonSighting:
    """One detected person and where it is: the obstacles it was fused with, or a depth estimate."""

    box: PersonBox
    obstacle_indices: tuple[int, ...]
    #: horizontal distance; from the fused obstacles, else from the depth map, else from where its foot
    #: meets the ground (inf where its foot is at or above the horizon); None when nothing tells (the stop
    #: logic treats that as within range)
    distance_m: float | None


def overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> float:
    """Intersection over the smaller of the two boxes' areas (1 when one box holds the other)."""
    smaller = min(a[2] * a[3], b[2] * b[3])
    return box_intersection(a, b) / smaller if smaller > 0 else 0.0


#: a box this close to an image edge is cut by it (at the top: legs only): its extent there says nothing
CUT_EDGE_PX = 3
#: a person box's foot may lie this share of its height below the ground where it stands: a detector's box
#: is loose by a tenth of it or so
FOOT_SLACK = 0.2


def person_sized(box: tuple[int, int, int, int], distance_m: float, fy: float, height_m: tuple[float, float]) -> bool:
    """Whether a box is as tall as a person would be at ``distance_m``.  A box cut by the image's top
    (legs only) is at least as tall as what is in view: it is person-sized unless that alone is taller
    than a person (a detection over trees and sky down to an obstacle far below them)."""
    h = box[3] * distance_m / fy
    if box[1] <= CUT_EDGE_PX:
        return h <= height_m[1]
    return height_m[0] <= h <= height_m[1]


def stands_at(box: tuple[int, int, int, int], distance_m: float, calibration: Calibration, plane: GroundPlane) -> bool:
    """Whether a box could be a person standing ``distance_m`` away: its foot row at that distance lies
    no more than ``FOOT_SLACK`` of the box's own height below the ground.  A person stands where the
    obstacle they are fused with stands; a box reaching far below that (onto the lawn in front of it)
    frames something else (a tree's crown and trunk with a box at its foot and the lawn before it)."""
    x, y, w, h = box
    ray = np.array([(x + 0.5 * w - calibration.cx) / calibration.fx, (y + h - calibration.cy) / calibration.fy, 1.0])
    foot_height_m = float(plane.normal @ (ray * distance_m)) + plane.offset_m
    return foot_height_m >= -FOOT_SLACK * h * distance_m / calibration.fy


def associate(
    persons: Sequence[PersonBox],
    obstacles: Sequence[Obstacle],
    min_overlap: float,
    fy: float | None = None,
    person_height_m: tuple[float, float] = (0.0, math.inf),
    calibration: Calibration | None = None,
    plane: GroundPlane | None = None,
) -> list[tuple[int, ...]]:
    """For each person box, the indices of the obstacles it overlaps by at least ``min_overlap``
    (and at whose distance it is person-sized, when ``fy`` is given, and stands, ``stands_at``, when a
    ``calibration`` is given: on ``plane``, else on the mount's flat ground)."""
    ground = plane if plane is not None or calibration is None else GroundPlane.from_mount(calibration.mount)
    return [
        tuple(
            i for i, o in enumerate(obstacles)
            if overlap(p.bbox, o.bbox) >= min_overlap
            and (fy is None or person_sized(p.bbox, o.distance_m, fy, person_height_m))
            and (calibration is None or ground is None or stands_at(p.bbox, o.distance_m, calibration, ground))
        )
        for p in persons
    ]


def median_depth(box: tuple[int, int, int, int], depth_m: np.ndarray | None) -> float | None:
    """Median z-depth of the valid pixels in a box; None when under 5 % of it (or 10 px) is valid."""
    x, y, w, h = box
    if depth_m is None or w <= 0 or h <= 0:
        return None
    patch = depth_m[max(0, y) : y + h, max(0, x) : x + w]
    valid = patch[patch > 0]
    return float(np.median(valid)) if valid.size >= max(10, patch.size // 20) else None


def ground_distance(
    box: tuple[int, int, int, int], calibration: Calibration, plane: GroundPlane | None = None
) -> float:
    """Forward distance of where a box's foot row (at its middle column) meets the ground: the frame's
    fitted ``plane``, else a flat ground at the mount's height and pitch.  ``inf`` when the foot is at or
    above that ground's horizon (within 0.5 deg): no point of the ground is seen there, so a person whose
    foot it is stands farther than any of it, or on something above it that the stereo sees (and then
    their box has depth of its own)."""
    foot_row = float(box[1] + box[3])
    if plane is None:
        mount = calibration.mount
        angle = math.radians(mount.pitch_deg) + math.atan2(foot_row - calibration.cy, calibration.fy)
        return mount.height_m / math.tan(angle) if angle > _MIN_DEPRESSION_RAD else math.inf
    ray = np.array([(box[0] + 0.5 * box[2] - calibration.cx) / calibration.fx,
                    (foot_row - calibration.cy) / calibration.fy, 1.0])
    down = -float(plane.normal @ ray)  # the ray's drop towards the ground per unit of z
    if down <= math.sin(_MIN_DEPRESSION_RAD) * float(np.linalg.norm(ray)):
        return math.inf
    forward, _, _ = plane.ground_coordinates(ray * (plane.offset_m / down))
    return float(forward)


def distance_from_depth(
    box: tuple[int, int, int, int], depth_m: np.ndarray | None, calibration: Calibration,
    plane: GroundPlane | None = None,
) -> float:
    """Horizontal distance of a person box without an obstacle: median z-depth in the box, else where its
    foot meets the ground (``ground_distance``)."""
    d = median_depth(box, depth_m)
    return d if d is not None else ground_distance(box, calibration, plane)


def person_extent_possible(
    box: tuple[int, int, int, int], depth_m: np.ndarray | None, calibration: Calibration, min_extent_m: float,
    plane: GroundPlane | None = None,
) -> bool:
    """Whether a box can hold a person in any pose (standing, crouching, sitting, lying across the view):
    its larger side, in metres at the farther of the box's median depth and its foot's ground distance,
    is at least ``min_extent_m``.  A box the image cuts (within ``CUT_EDGE_PX`` of an edge) may go on
    beyond it and cannot refute; nor can a box whose foot is above the horizon.  The farther distance is the
    safe one: a box's median depth may be the background behind a person (farther, larger), and a foot
    hidden behind something nearer sits higher in the image (farther, larger)."""
    x, y, w, h = box
    e = CUT_EDGE_PX
    if x <= e or y <= e or x + w >= calibration.width - e or y + h >= calibration.height - e:
        return True
    candidates = [d for d in (median_depth(box, depth_m), ground_distance(box, calibration, plane)) if d is not None]
    distance = max(candidates)
    return max(h * distance / calibration.fy, w * distance / calibration.fx) >= min_extent_m


def fuse(
    persons: Sequence[PersonBox],
    obstacles: list[Obstacle],
    min_overlap: float,
    depth_m: np.ndarray | None,
    calibration: Calibration,
    score_threshold: float = 0.0,
    fused_score_threshold: float = 0.0,
    person_height_m: tuple[float, float] = (0.0, math.inf),
    min_extent_m: float = 0.0,
    plane: GroundPlane | None = None,
) -> list[PersonSighting]:
    """Label the obstacles that are people (``Obstacle.pedestrian = True``) and return every sighting.

    A person box fused with an obstacle counts from ``fused_score_threshold``; one that no obstacle
    confirms needs ``score_threshold`` and a side of at least ``min_extent_m`` (``person_extent_possible``).
    """
    sightings = []
    matches = associate(persons, obstacles, min_overlap, calibration.fy, person_height_m, calibration, plane)
    for person, idx in zip(persons, matches, strict=True):
        if person.score < (fused_score_threshold if idx else score_threshold):
            continue
        if not idx and not person_extent_possible(person.bbox, depth_m, calibration, min_extent_m, plane):
            log.debug("person box %s (score %.2f) is smaller than a person in any pose: not a person",
                      person.bbox, person.score)
            continue
        for i in idx:
            obstacles[i].pedestrian = True
        if idx:
            dist: float | None = min(obstacles[i].distance_m for i in idx)
        else:
            dist = distance_from_depth(person.bbox, depth_m, calibration, plane)
        sightings.append(PersonSighting(person, idx, dist))
    return sightings
