"""Obstacles on real street photographs with ground-truth disparity (issue 9): ``mowerd bench street --pairs DIR``.

The depth benchmark (``bench real``) asks whether the disparities are right; this one asks whether the
obstacle stage reports what stands there, on photographs no one here rendered: KITTI's street scenes
(parked cars, walls, poles, planters, kerbs), a camera 1.65 m above the road.  Each folder of DIR holds
``left.png``, ``right.png``, ``gt.png`` with ``gt_scale.txt`` (as for ``bench real``) and the recording
format's ``calibration.json`` (the rectified camera, the baseline, the declared mount).  The pairs are not
bundled: KITTI is licensed CC BY-NC-SA 3.0 (the README names public copies).

The truth comes from the ground-truth disparity alone: its points are placed with the calibration, the
road is the plane through the most of them below the horizon (RANSAC, then least squares), and

* a reported obstacle is **confirmed** when most of the truth's points in its hull, at its distance
  (within 25 % and 0.5 m), stand more than the height band (``ground.min_height_m``) above that road;
  **false** when they do not; **unknown** where the truth has too few points there;
* a **thing** is a connected region of the truth's points 0.3 m or more above the road within the
  obstacle range (``obstacles.max_distance_m``); it is **found** when a reported obstacle's bearings
  overlap its own and the distances agree (30 % and 0.5 m); the distance error is against the nearest of
  its points (their 5th percentile on the ground).

The perception runs with the production defaults; only the disparity search is set for the rig
(``depth.min_range_m`` from the truth's largest disparity with 15 % margin, as ``bench real`` sets both
matchers).  A single frame: obstacles that wait for a second sighting (weak ones) are not in it.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from bench import script
from bench.real import PAIR_LEFT, PAIR_PNG, PAIR_RIGHT, _read, folder_truth, pair_folders
from camera.calibration import load_calibration
from camera.frames import Calibration, StereoFrame
from mowerd.config_loader import load_config
from mowerd.errors import ConfigError
from perception.pipeline import Perception
from perception.result import Obstacle

CALIBRATION = "calibration.json"
#: the truth's points that may be road: below the horizon, nearer than this (m)
ROAD_FIT_M = 25.0
#: a road point is within this of the plane (m)
ROAD_TOL_M = 0.05
#: a thing stands this high above the road (m) and has this many truth points (after a 7 x 7 closing)
THING_HEIGHT_M, THING_MIN_PX = 0.3, 150
#: a reported obstacle's truth points: within this share of its distance, and this many at the least
NEAR_SHARE, NEAR_MARGIN_M, MIN_TRUTH_PX = 0.25, 0.5, 10


@dataclass
class StreetPair:
    name: str
    left: np.ndarray
    right: np.ndarray
    truth_px: np.ndarray  # float32, NaN unknown
    calibration: Calibration


@dataclass
class Thing:
    box: tuple[int, int, int, int]
    nearest_m: float
    bearing_lo_deg: float
    bearing_hi_deg: float


def street_pairs(root: Path) -> list[StreetPair]:
    pairs = []
    for d in pair_folders(root):
        if not (d / CALIBRATION).is_file():
            raise ConfigError(f"{d / CALIBRATION}: missing (the street bench needs the camera and its mount)")
        truth = folder_truth(d)
        left = _read(d / PAIR_LEFT, cv2.IMREAD_GRAYSCALE)
        calib = load_calibration(d / CALIBRATION)
        if (calib.width, calib.height) != (left.shape[1], left.shape[0]):
            raise ConfigError(f"{d / CALIBRATION}: image_size is not the pair's {left.shape[1]}x{left.shape[0]}")
        pairs.append(StreetPair(d.name, left, _read(d / PAIR_RIGHT, cv2.IMREAD_GRAYSCALE),
                                truth, calib))
    if not pairs:
        raise ConfigError(f"--pairs {root}: no folder with {PAIR_LEFT}, {PAIR_RIGHT}, {PAIR_PNG} and {CALIBRATION}")
    return pairs


def truth_points(truth_px: np.ndarray, fx: float, baseline_m: float, cx: float, cy: float) -> np.ndarray:
    """(H, W, 3) camera-frame points (x right, y down, z ahead) of the truth, NaN where unknown."""
    h, w = truth_px.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    z = fx * baseline_m / truth_px.astype(np.float64)
    return np.dstack([(uu - cx) * z / fx, (vv - cy) * z / fx, z])


def road_heights(points: np.ndarray, cy: float, seed: int = 0) -> np.ndarray:
    """Each truth point's height above the road (m, NaN unknown): the plane through the most points
    below the horizon and nearer than ``ROAD_FIT_M`` (RANSAC, then least squares on its inliers)."""
    h = points.shape[0]
    rows = np.arange(h)[:, None] > cy
    ok = np.isfinite(points[..., 2]) & rows & (points[..., 2] < ROAD_FIT_M)
    p = points[ok]
    if len(p) < 100:
        raise ConfigError("street bench: the ground truth has too few points on the road to fit it")
    rng = np.random.default_rng(seed)
    best: tuple[int, np.ndarray, float] | None = None
    for _ in range(500):
        tri = p[rng.choice(len(p), 3, replace=False)]
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        norm = float(np.linalg.norm(n))
        if norm < 1e-9:
            continue
        n = n / norm
        if n[1] > 0:
            n = -n  # up: towards the camera (y points down)
        if n[1] > -0.9:
            continue  # not a road a camera looks along
        off = -float(n @ tri[0])
        count = int((np.abs(p @ n + off) < ROAD_TOL_M).sum())
        if best is None or count > best[0]:
            best = (count, n, off)
    if best is None:
        raise ConfigError("street bench: no road plane fits the ground truth")
    _, n, off = best
    inl = p[np.abs(p @ n + off) < ROAD_TOL_M]
    # least squares y = a x + b z + c on the inliers: height = c + a x + b z - y
    a, b, c = np.linalg.lstsq(np.c_[inl[:, 0], inl[:, 2], np.ones(len(inl))], inl[:, 1], rcond=None)[0]
    return np.asarray(a * points[..., 0] + b * points[..., 2] + c - points[..., 1])


def things(ground: np.ndarray, height: np.ndarray, max_m: float, fx: float, cx: float) -> list[Thing]:
    """The truth's things (``ground``: each truth point's distance on the ground, ``height`` above the road)."""
    tall = np.nan_to_num(height, nan=-1.0) > THING_HEIGHT_M
    tall &= np.nan_to_num(ground, nan=np.inf) < max_m
    closed = cv2.morphologyEx(tall.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((7, 7), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(closed)
    found = []
    for i in range(1, count):
        sel = (labels == i) & tall
        if sel.sum() < THING_MIN_PX:
            continue
        x, y, w, h = (int(v) for v in stats[i, :4])
        found.append(Thing((x, y, w, h), float(np.percentile(ground[sel], 5)),
                           math.degrees(math.atan((x - cx) / fx)), math.degrees(math.atan((x + w - cx) / fx))))
    return found


def verdict(ob: Obstacle, ground: np.ndarray, height: np.ndarray, band_m: float) -> str:
    inside = np.zeros(height.shape, dtype=np.uint8)
    if ob.hull_px is not None and len(ob.hull_px) >= 3:
        cv2.fillConvexPoly(inside, np.asarray(ob.hull_px, dtype=np.int32).reshape(-1, 2), 1)
    else:
        x, y, w, h = ob.bbox
        inside[y : y + h, x : x + w] = 1
    near = (inside > 0) & np.isfinite(ground)
    near &= np.abs(np.nan_to_num(ground, nan=np.inf) - ob.distance_m) < NEAR_SHARE * ob.distance_m + NEAR_MARGIN_M
    if near.sum() < MIN_TRUTH_PX:
        return "unknown"
    above = height[near] > band_m
    return "confirmed" if above.mean() >= 0.5 else "false"


def _matches(ob: Obstacle, thing: Thing) -> bool:
    overlap = ob.bearing_min_deg - 2.0 <= thing.bearing_hi_deg and thing.bearing_lo_deg <= ob.bearing_max_deg + 2.0
    return overlap and abs(ob.distance_m - thing.nearest_m) < 0.3 * thing.nearest_m + 0.5


def run_pair(pair: StreetPair) -> tuple[list[tuple[Obstacle, str]], list[tuple[Thing, Obstacle | None]]]:
    calib = pair.calibration
    largest = float(np.nanmax(pair.truth_px)) * 1.15 + 2.0
    config = load_config(None, {"depth.min_range_m": calib.fx * calib.baseline_m / largest})
    perception = Perception(config, calib)
    try:
        result = perception.process(StereoFrame(0, 0, pair.left, pair.right, calib))
    finally:
        perception.close()
    points = truth_points(pair.truth_px, calib.fx, calib.baseline_m, calib.cx, calib.cy)
    height = road_heights(points, calib.cy)
    ground = np.hypot(points[..., 0], points[..., 2])
    reported = [(ob, verdict(ob, ground, height, config.ground.min_height_m)) for ob in result.obstacles]
    matched: list[tuple[Thing, Obstacle | None]] = []
    for thing in things(ground, height, config.obstacles.max_distance_m, calib.fx, calib.cx):
        hits = [ob for ob, _ in reported if _matches(ob, thing)]
        matched.append((thing, min(hits, key=lambda o: abs(o.distance_m - thing.nearest_m)) if hits else None))
    return reported, matched


def main(args: argparse.Namespace | None = None) -> int:
    more = getattr(args, "pairs", None)
    if not more:
        raise ConfigError("bench street: needs --pairs DIR (folders with left.png, right.png, gt.png, gt_scale.txt "
                          "and calibration.json)")
    pairs = street_pairs(Path(more))  # every folder checked before the table begins
    base = load_config(None)
    print("Obstacles on real street photographs: reported obstacles checked against the ground-truth disparity")
    print(f"(confirmed: most truth points in its hull stand > {100 * base.ground.min_height_m:.0f} cm above the road fitted "
          f"to the truth), things {THING_HEIGHT_M} m+ tall within {base.obstacles.max_distance_m:.0f} m")
    print(f"{'pair':<18} {'reported':>8} {'confirmed':>9} {'false':>5} {'unknown':>7} {'things':>6} {'found':>5}  "
          "distance error of the found (reported / nearest truth, m)")
    totals = np.zeros(6, dtype=int)
    for pair in pairs:
        reported, matched = run_pair(pair)
        kinds = [k for _, k in reported]
        row = [len(reported), kinds.count("confirmed"), kinds.count("false"), kinds.count("unknown"), len(matched),
               sum(ob is not None for _, ob in matched)]
        totals += row
        errs = " ".join(f"{ob.distance_m:.2f}/{t.nearest_m:.2f}" for t, ob in matched if ob is not None)
        print(f"{pair.name:<18} {row[0]:>8} {row[1]:>9} {row[2]:>5} {row[3]:>7} {row[4]:>6} {row[5]:>5}  {errs}")
        for rep, kind in reported:
            if kind == "false":
                print(f"{'':<18} false: {rep.distance_m:.2f} m, bearing {rep.bearing_deg:.1f} deg, "
                      f"{rep.width_m:.2f} x {rep.height_m:.2f} m, box {list(rep.bbox)}")
        for thing, hit in matched:
            if hit is None:
                print(f"{'':<18} missed: a thing {thing.nearest_m:.2f} m away, bearings "
                      f"{thing.bearing_lo_deg:.1f} to {thing.bearing_hi_deg:.1f} deg, box {list(thing.box)}")
    print(f"{'all':<18} {totals[0]:>8} {totals[1]:>9} {totals[2]:>5} {totals[3]:>7} {totals[4]:>6} {totals[5]:>5}")
    print(json.dumps({"reported": int(totals[0]), "confirmed": int(totals[1]), "false": int(totals[2]),
                      "things": int(totals[4]), "found": int(totals[5])}))
    return 0


if __name__ == "__main__":
    raise SystemExit(script(__doc__, main))
