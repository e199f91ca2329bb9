"""Obstacles that are fragments of one face: merged into one (``merge_fragments``), or kept where they are
fragments of one that stands (``fragments_of_standing``).  Weak texture splits a face's mask into pieces
at one range; two things one behind the other are a depth jump apart."""

from __future__ import annotations

import cv2
import numpy as np

from perception.result import Obstacle


def boxes_touch(a: tuple[int, int, int, int], b: tuple[int, int, int, int], gap_px: int) -> bool:
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    return ax <= bx + bw + gap_px and bx <= ax + aw + gap_px and ay <= by + bh + gap_px and by <= ay + ah + gap_px


def _merged(a: Obstacle, b: Obstacle) -> Obstacle:
    """One obstacle from two fragments of it: the nearer distance, the union of the lateral extents,
    bearings and boxes, the higher top."""
    lo = min(a.lateral_m - 0.5 * a.width_m, b.lateral_m - 0.5 * b.width_m)
    hi = max(a.lateral_m + 0.5 * a.width_m, b.lateral_m + 0.5 * b.width_m)
    x0, y0 = min(a.bbox[0], b.bbox[0]), min(a.bbox[1], b.bbox[1])
    x1 = max(a.bbox[0] + a.bbox[2], b.bbox[0] + b.bbox[2])
    y1 = max(a.bbox[1] + a.bbox[3], b.bbox[1] + b.bbox[3])
    b_lo, b_hi = min(a.bearing_min_deg, b.bearing_min_deg), max(a.bearing_max_deg, b.bearing_max_deg)
    return Obstacle(
        id=0,
        distance_m=min(a.distance_m, b.distance_m),
        bearing_deg=0.5 * (b_lo + b_hi),
        width_m=hi - lo,
        height_m=max(a.height_m, b.height_m),
        bbox=(x0, y0, x1 - x0, y1 - y0),
        confidence=max(a.confidence, b.confidence),
        pedestrian=a.pedestrian or b.pedestrian,
        bearing_min_deg=b_lo,
        bearing_max_deg=b_hi,
        lateral_m=0.5 * (lo + hi),
        hull_px=_union_hull(a.hull_px, b.hull_px),
    )


def _union_hull(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
    """The convex hull (K, 2) of two hulls' vertices (either may be missing)."""
    parts = [h for h in (a, b) if h is not None and len(h)]
    if not parts:
        return None
    return cv2.convexHull(np.concatenate(parts).astype(np.int32)).reshape(-1, 2)


def _fragments_of_one(a: Obstacle, b: Obstacle, gap_px: int, depth_ratio: float) -> bool:
    """Are two obstacles fragments of one face (``merge_fragments``'s test)?"""
    near, far = sorted((a.distance_m, b.distance_m))
    return boxes_touch(a.bbox, b.bbox, gap_px) and far <= (1.0 + depth_ratio) * near


def merge_fragments(obstacles: list[Obstacle], gap_px: int, depth_ratio: float) -> list[Obstacle]:
    """Join the fragments of one face: obstacles whose image boxes overlap or lie within ``gap_px``
    (the mask's closing, which would have joined them) and whose distances differ by less than a depth
    jump (``depth_ratio``, as the cuts define it).  Weak texture leaves holes that split a face's mask;
    the pieces stand at one range, while two objects behind each other are a jump apart."""
    out = list(obstacles)
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                a, b = out[i], out[j]
                if _fragments_of_one(a, b, gap_px, depth_ratio):
                    out[i] = _merged(a, b)
                    del out[j]
                    merged = True
                    break
            if merged:
                break
    return out


def fragments_of_standing(
    standing: list[Obstacle], floating: list[Obstacle], gap_px: int, depth_ratio: float
) -> list[Obstacle]:
    """The ``floating`` obstacles that are fragments of a standing one (``merge_fragments``'s test,
    directly or through other such fragments): a face's upper part or one edge strip ends above its
    foot where its lower part is as grey as the lawn, while another part of it reaches down."""
    kept: list[Obstacle] = []
    anchors = list(standing)
    rest = list(floating)
    while True:
        joined = [f for f in rest if any(_fragments_of_one(f, a, gap_px, depth_ratio) for a in anchors)]
        if not joined:
            return kept
        kept += joined
        anchors += joined
        rest = [f for f in rest if not any(f is j for j in joined)]
