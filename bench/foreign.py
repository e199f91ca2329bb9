"""Obstacles on another renderer's lawns, against its ground truth (issue 9).

``mowerd bench foreign [--shared DIR]`` replays recordings made by a ray-cast renderer independent of
this project's (other grass, sky, noise, tints and layouts; bundled in ``tests/data/foreign_renders``,
provenance there) through the perception with the production defaults (the same code as ``mowerd
replay --json``), matches each true obstacle to the reported one nearest in bearing (within 6
degrees), and prints the distance error against the paper's Table I at that distance, the width and
height errors, the misses and the obstacles reported where there is none.  With ``--shared DIR`` the
recordings under ``DIR/foreign-renders`` that are not bundled are added.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bench import script
from camera.replay import ReplaySource
from mowerd.config import Config
from mowerd.config_loader import load_config
from perception.pipeline import Perception
from perception.result import Obstacle

log = logging.getLogger(__name__)

BUNDLED = Path(__file__).resolve().parents[1] / "tests" / "data" / "foreign_renders"
#: the paper's Table I: true distances (m) and the distance error rates measured at them
PAPER_TABLE_I_M = (1.342, 2.229, 3.728, 4.568, 5.108, 6.223, 7.018, 8.466, 9.643, 10.556)
PAPER_TABLE_I_ERR = (0.0171, 0.0188, 0.0215, 0.0291, 0.0372, 0.0374, 0.0390, 0.0396, 0.0410, 0.0461)
#: the paper's size error bound (m)
PAPER_SIZE_ERROR_M = 0.06


#: a reported obstacle is the true one when their bearings are this close (degrees)
MATCH_BEARING_DEG = 6.0
Json = dict[str, Any]


def match_frame(truth: Sequence[Json], detections: Sequence[Json]) -> tuple[list[tuple[Json, Json | None]], list[Json]]:
    """(truth obstacle, its detection or None) pairs by bearing within ``MATCH_BEARING_DEG``,
    one-to-one, the closest bearings first; and the detections left over (false obstacles)."""
    candidates = sorted(
        (abs(float(t["bearing_deg"]) - float(d["bearing_deg"])), i, j)
        for i, t in enumerate(truth)
        for j, d in enumerate(detections)
        if abs(float(t["bearing_deg"]) - float(d["bearing_deg"])) <= MATCH_BEARING_DEG
    )
    got: dict[int, int] = {}
    used: set[int] = set()
    for _, i, j in candidates:
        if i not in got and j not in used:
            got[i] = j
            used.add(j)
    pairs = [(t, detections[got[i]] if i in got else None) for i, t in enumerate(truth)]
    return pairs, [d for j, d in enumerate(detections) if j not in used]


def paper_error(distance_m: float) -> float:
    """The paper's distance error rate at ``distance_m`` (interpolated in Table I)."""
    return float(np.interp(distance_m, PAPER_TABLE_I_M, PAPER_TABLE_I_ERR))


@dataclass
class Match:
    recording: str
    frame: int
    truth: dict[str, float]
    found: Obstacle | None

    @property
    def distance_error(self) -> float:
        assert self.found is not None
        return (self.found.distance_m - self.truth["distance_m"]) / self.truth["distance_m"]

    @property
    def x_paper(self) -> float:
        return abs(self.distance_error) / paper_error(self.truth["distance_m"])


@dataclass
class Evaluation:
    matches: list[Match] = field(default_factory=list)
    false: list[tuple[str, int, Obstacle]] = field(default_factory=list)
    frames: int = 0
    empty_frames: int = 0
    false_on_empty: int = 0


def evaluate(folder: Path, config: Config | None = None, into: Evaluation | None = None) -> Evaluation:
    """Replay one recording with truth.json through the perception and score it."""
    ev = Evaluation() if into is None else into
    truth = json.loads((folder / "truth.json").read_text())
    source = ReplaySource(str(folder))
    perception = Perception(load_config() if config is None else config, source.calibration)
    try:
        with source:
            for frame in source:
                objs = truth[frame.index] if frame.index < len(truth) else []
                reported = list(perception.process(frame).obstacles)
                ev.frames += 1
                shown = [o.to_json() for o in reported]
                pairs, left = match_frame(objs, shown)  # one matcher for every bench: bench.field's
                for t, d in pairs:
                    ev.matches.append(Match(folder.name, frame.index, t, None if d is None else reported[shown.index(d)]))
                ev.false.extend((folder.name, frame.index, reported[shown.index(d)]) for d in left)
                if not objs:
                    ev.empty_frames += 1
                    ev.false_on_empty += len(reported)
    finally:
        perception.close()
    return ev


def recordings(shared: str | None) -> list[Path]:
    found = sorted(p for p in BUNDLED.iterdir() if (p / "truth.json").is_file())
    if shared:
        names = {p.name for p in found}
        base = Path(shared) / "foreign-renders"
        if base.is_dir():
            found += sorted(p for p in base.iterdir() if (p / "truth.json").is_file() and p.name not in names)
    return found


def main(args: argparse.Namespace | None = None) -> int:
    ev = Evaluation()
    for folder in recordings(getattr(args, "shared", None)):
        evaluate(folder, into=ev)
    print("Obstacles on an independent renderer's lawns (production defaults), matched by bearing within 6 deg")
    print(f"{'recording':<10} {'frame':>5} {'true m':>7} {'got m':>7} {'err %':>7} {'x paper':>7} {'w err cm':>8} "
          f"{'h err cm':>8}")
    for m in ev.matches:
        t = m.truth
        if m.found is None:
            print(f"{m.recording:<10} {m.frame:>5} {t['distance_m']:>7.2f}  missed")
            continue
        print(f"{m.recording:<10} {m.frame:>5} {t['distance_m']:>7.2f} {m.found.distance_m:>7.2f} "
              f"{100 * m.distance_error:>7.2f} {m.x_paper:>7.2f} {100 * (m.found.width_m - t['width_m']):>8.1f} "
              f"{100 * (m.found.height_m - t['height_m']):>8.1f}")
    for rec, frame, ob in ev.false:
        print(f"{rec:<10} {frame:>5} {'-':>7} {ob.distance_m:>7.2f}  false obstacle at {ob.bearing_deg:.1f} deg, "
              f"{ob.width_m:.2f} x {ob.height_m:.2f} m")
    found = [m for m in ev.matches if m.found is not None]
    sizes = [max(abs(m.found.width_m - m.truth["width_m"]), abs(m.found.height_m - m.truth["height_m"]))
             for m in found if m.found is not None]
    within = sum(m.x_paper <= 1.0 for m in found)
    print(f"found {len(found)} of {len(ev.matches)} obstacles; distance within the paper's error: {within} of "
          f"{len(found)} (median x paper {float(np.median([m.x_paper for m in found])) if found else float('nan'):.2f}, "
          f"max {max((m.x_paper for m in found), default=float('nan')):.2f})")
    print(f"size error within {100 * PAPER_SIZE_ERROR_M:.0f} cm: {sum(s <= PAPER_SIZE_ERROR_M for s in sizes)} of "
          f"{len(sizes)} (max {100 * max(sizes, default=float('nan')):.1f} cm)")
    print(f"false obstacles: {len(ev.false)} in {ev.frames} frames ({ev.false_on_empty} on {ev.empty_frames} "
          "frames with nothing in view)")
    return 0


if __name__ == "__main__":
    raise SystemExit(script(__doc__, main))
