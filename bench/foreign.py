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
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from bench import script
from camera.replay import ReplaySource
from camera.sensor_model import CAMERA_FAULTS, StereoFaults, draw_faults
from mowerd.config import Config
from mowerd.config_loader import load_config
from mowerd.errors import ConfigError, RecordingError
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

    def extend(self, other: Evaluation) -> None:
        """Add ``other``'s matches, false obstacles and frame counts to these."""
        self.matches += other.matches
        self.false += other.false
        self.frames += other.frames
        self.empty_frames += other.empty_frames
        self.false_on_empty += other.false_on_empty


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


#: the seed of ``--faults``' k-th drawn camera (``camera.sensor_model.draw_faults``): fixed, so a rerun
#: after a perception change sees the same cameras
FAULT_SEED_BASE = 1000


def fault_conditions(count: int) -> list[tuple[str, StereoFaults]]:
    """``--faults N``: the fixed rig of ``camera.sensor_model.CAMERA_FAULTS`` and ``N`` cameras drawn
    from ``draw_faults`` (gains, vignetting, defocus, motion blur, noise 0.5-6 DN, gamma, JPEG)."""
    drawn = [(f"drawn {k}", draw_faults(np.random.default_rng(FAULT_SEED_BASE + k))) for k in range(count)]
    return [("rig", CAMERA_FAULTS), *drawn]


def copy_seed(camera: int, recording: int) -> int:
    """The noise seed of ``fault_conditions``' ``camera``-th camera over the ``recording``-th recording."""
    return FAULT_SEED_BASE + 100 * camera + recording


def describe(faults: StereoFaults) -> str:
    """One line of what a camera does to the light."""
    left, right = faults.left, faults.right
    return (f"noise {faults.noise_sigma_dn:.1f} DN, right/left gain {right.gain / left.gain:.2f}, defocus "
            f"{left.defocus_px:.1f}/{right.defocus_px:.1f} px, motion {faults.motion_blur_px:.1f} px, gamma "
            f"{faults.gamma:.2f}, JPEG {faults.jpeg_quality or '-'}")


def faulted_copy(folder: Path, faults: StereoFaults, out: Path, seed: int) -> Path:
    """``folder``'s recording seen through ``faults``: each view's 8-bit images taken as the light the
    camera receives (the renderer's own noise stays in them); calibration and truth copied."""
    out.mkdir(parents=True)
    for name in ("calibration.json", "truth.json"):
        shutil.copy(folder / name, out / name)
    rng = np.random.default_rng(seed)
    for side in ("left", "right"):
        (out / side).mkdir()
    for png in sorted((folder / "left").glob("*.png")):
        for view, side in enumerate(("left", "right")):
            img = cv2.imread(str(folder / side / png.name), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise RecordingError(f"{folder / side / png.name}: not a readable image")
            cv2.imwrite(str(out / side / png.name), faults.apply(img.astype(np.float32), view, rng))
    return out


def summary(ev: Evaluation) -> tuple[int, int, int, float, float, int, int, int]:
    """(found, truths, within the paper's error, median and max x paper, sizes within 6 cm, false, false
    on the frames with nothing in view)."""
    found = [m for m in ev.matches if m.found is not None]
    x = [m.x_paper for m in found]
    sizes = sum(max(abs(m.found.width_m - m.truth["width_m"]), abs(m.found.height_m - m.truth["height_m"]))
                <= PAPER_SIZE_ERROR_M for m in found if m.found is not None)
    return (len(found), len(ev.matches), sum(v <= 1.0 for v in x), float(np.median(x)) if x else float("nan"),
            max(x, default=float("nan")), sizes, len(ev.false), ev.false_on_empty)


def print_fault_table(folders: Sequence[Path], count: int) -> None:
    """The recordings through each of ``fault_conditions(count)``: one row per camera, and all of them."""
    print(f"\nThe same recordings through camera faults (camera.sensor_model, {count} drawn cameras, seeds "
          f"{FAULT_SEED_BASE}-{FAULT_SEED_BASE + count - 1}, and the fixed rig)")
    print(f"{'camera':<9} {'found':>9} {'within paper':>12} {'x paper med':>11} {'max':>6} {'size <= 6 cm':>12} "
          f"{'false (on empty)':>16}  what the camera does")
    total = Evaluation()
    with tempfile.TemporaryDirectory(prefix="mowerd-foreign-faults-") as tmp:
        for k, (label, faults) in enumerate(fault_conditions(count)):
            ev = Evaluation()
            for j, folder in enumerate(folders):
                copy = faulted_copy(folder, faults, Path(tmp) / f"{k}" / folder.name, copy_seed(k, j))
                evaluate(copy, into=ev)
            total.extend(ev)
            print(f"{label:<9} {_row(ev)}  {describe(faults)}")
    print(f"{'all':<9} {_row(total)}")
    print(f"(frames {total.frames}, of them with nothing in view {total.empty_frames})")


def _row(ev: Evaluation) -> str:
    n, t, within, med, worst, sizes, false, on_empty = summary(ev)
    return (f"{n:>4} / {t:<4} {within:>12} {med:>11.2f} {worst:>6.2f} {sizes:>12} "
            f"{f'{false} ({on_empty})':>16}")


def main(args: argparse.Namespace | None = None) -> int:
    count = getattr(args, "faults", None)
    if count is not None and count < 0:
        raise ConfigError(f"bench foreign: --faults must be 0 or more, got {count}")
    ev = Evaluation()
    folders = recordings(getattr(args, "shared", None))
    for folder in folders:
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
    if count is not None:
        print_fault_table(folders, count)
    return 0


if __name__ == "__main__":
    raise SystemExit(script(__doc__, main))
