"""The perception on field scenes it was not tuned on: ``mowerd bench field [--quick]``.

Renders the ``camera.field_scenes`` families (random cameras, lawns, light and backdrops; see
there) for the tuning seeds and the held-out seeds of ``bench.splits`` into recordings with
``truth.json``, runs the perception over each the way ``mowerd replay --json`` does (the
recording validated, read back from its PNGs, one ``Perception`` per recording, the JSON objects
it prints) and prints, the two splits side by side:

1. the paper's box on the ladder (2.6-10.6 m) and with the faulty rig (2-9.5 m): per distance band
   (the paper's Table I distance nearest to the truth) the distance error, median and max, the worst
   as a multiple of the paper's error at its true distance (Table I interpolated, as ``bench.foreign``),
   width and height errors and the boxes missed;
2. per family: frames, obstacles in the truth, found, missed (and of them those beyond the range R
   their frame declared it resolves obstacles to, ``FrameResult.range_m``, which OBSTACLE_DISTANCE's
   ``max_distance`` carries: the frame said it could not see there), false obstacles and per frame, on
   empty lawns, terrain and gardens;
3. false obstacles per frame and misses by the noise sigma of the recording's camera;
4. the verdict on the held-out seeds: every band within the paper's error, sizes within 6 cm,
   nothing missed, no false obstacles.

A detected obstacle matches a truth obstacle when their bearings differ by at most 6 degrees
(one-to-one, closest first, as the judge matches); every other detection is a false obstacle.
Recordings are kept under ``var/bench-field/<generator digest>/`` so a rerun after a perception
change only runs the perception; ``--quick`` renders a few frames into a temporary folder.
``--foreign DIR`` adds a column for every recording with a ``truth.json`` in DIR (such as the
foreign renders), matched and counted the same way but never part of the verdict.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import logging
import math
import shutil
import statistics
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from bench import quick_flag, script
from bench.foreign import (
    PAPER_SIZE_ERROR_M,
    PAPER_TABLE_I_ERR,
    PAPER_TABLE_I_M,
    Json,
    match_frame,
    paper_error,
)
from bench.splits import FIELD_FRAMES, QUICK_FRAMES, QUICK_SPLITS, SPLITS, VERDICT_SPLIT
from camera.replay import ReplaySource
from camera.synthetic import TRUTH_FILE, get_scenario, write_recording
from mowerd.config import Config
from mowerd.errors import ConfigError
from mowerd.replay_cmd import run_replay

log = logging.getLogger(__name__)

#: families with the paper's box (per-band tables) and families for the false-obstacle count
BOX_FAMILIES = ("field_ladder", "field_faults")
PAPER_BOX_M = (0.589, 0.558)
#: the cameras' noise sigma bands (grey levels) of the breakdown by noise
NOISE_BANDS_DN = ((0.5, 2.0), (2.0, 4.0), (4.0, 6.0))
#: the column of ``--foreign DIR``'s recordings (reported, never in the verdict)
FOREIGN_SPLIT = "foreign"
CACHE_ROOT = Path("var") / "bench-field"
#: the modules whose code decides what the recordings hold (their digest names the cache folder)
GENERATOR_MODULES = ("synthetic", "field_scenes", "sensor_model", "procedural", "textures", "shadows")



def band_of(distance_m: float) -> int:
    """Index of the paper's distance nearest to ``distance_m``."""
    return int(np.argmin(np.abs(np.asarray(PAPER_TABLE_I_M) - distance_m)))


@dataclass
class Band:
    """Errors of the matched boxes in one distance band."""

    dist_rel: list[float] = field(default_factory=list)
    #: each relative error over the paper's error at its true distance (Table I, interpolated)
    x_paper: list[float] = field(default_factory=list)
    width_m: list[float] = field(default_factory=list)
    height_m: list[float] = field(default_factory=list)
    missed: int = 0


#: the key ``perceive`` adds to each frame's JSON: the range the frame declared (``FrameResult.range_m``)
RANGE_KEY = "range_m"


@dataclass
class Tally:
    """What one split's recordings of one family gave."""

    frames: int = 0
    truths: int = 0
    found: int = 0
    false: int = 0
    #: of the missed, those beyond the range their frame declared it resolves obstacles to
    missed_beyond_range: int = 0
    bands: dict[int, Band] = field(default_factory=dict)

    def add(self, truth: Sequence[Json], detections: Sequence[Json], range_m: float = math.inf) -> None:
        self.frames += 1
        pairs, false = match_frame(truth, detections)
        self.false += len(false)
        for t, d in pairs:
            self.truths += 1
            band = self.bands.setdefault(band_of(float(t["distance_m"])), Band())
            if d is None:
                band.missed += 1
                self.missed_beyond_range += int(float(t["distance_m"]) > range_m)
                continue
            self.found += 1
            rel = abs(float(d["distance_m"]) - float(t["distance_m"])) / float(t["distance_m"])
            band.dist_rel.append(rel)
            band.x_paper.append(rel / paper_error(float(t["distance_m"])))
            band.width_m.append(abs(float(d["width_m"]) - float(t["width_m"])))
            band.height_m.append(abs(float(d["height_m"]) - float(t["height_m"])))

    @property
    def worst_ratio(self) -> float | None:
        """The largest distance error as a multiple of the paper's error at its true distance."""
        ratios = [r for b in self.bands.values() for r in b.x_paper]
        return max(ratios) if ratios else None

    @property
    def worst_size_m(self) -> float | None:
        sizes = [max(b.width_m + b.height_m) for b in self.bands.values() if b.dist_rel]
        return max(sizes) if sizes else None


def generator_digest() -> str:
    """A digest of the generator's code and the libraries that render (names the recordings' cache)."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent.parent / "camera"
    for name in GENERATOR_MODULES:
        h.update((root / f"{name}.py").read_bytes())
    h.update(f"{np.__version__} {cv2.__version__}".encode())
    return h.hexdigest()[:12]


def recording(root: Path, family: str, seed: int, frames: int) -> Path:
    """The recording of ``family`` for ``seed`` under ``root``, rendered when it is not there yet."""
    out = root / f"{family}-seed{seed}-{frames}f"
    if (out / TRUTH_FILE).is_file():
        return out
    partial = root / f"{out.name}.partial"
    shutil.rmtree(partial, ignore_errors=True)
    write_recording(str(partial), family, frames, seed)
    partial.rename(out)
    return out


def perceive(rec: Path, config: Config, depth: str = "host") -> list[Json]:
    """The perception over a recording, as ``mowerd replay --json`` runs it: its JSON objects; with
    ``depth = "device"`` on the depth the OAK's StereoDepth would compute from its pairs (the emulator)."""
    from camera.source import open_source
    from perception.pipeline import Perception

    replay = ReplaySource(str(rec))
    replay.validate(full=True)
    source = replay if depth == "host" else open_source(f"replay:{rec}?depth={depth}", config)
    perception = Perception(config, source.calibration)
    out = io.StringIO()
    try:
        with source:
            results = run_replay(source, perception.process_stream, out, as_json=True)
    finally:
        perception.close()
    frames = [json.loads(line) for line in out.getvalue().splitlines()]
    # beside the JSON, the range each frame declared it resolves obstacles to (OBSTACLE_DISTANCE's
    # max_distance): an obstacle beyond it was not missed silently, the frame said it could not see it
    for obj, result in zip(frames, results, strict=True):
        obj[RANGE_KEY] = result.range_m
    return frames


def noise_band(sigma_dn: float) -> str:
    """The label of the ``NOISE_BANDS_DN`` interval that holds ``sigma_dn``."""
    for lo, hi in NOISE_BANDS_DN:
        if sigma_dn < hi:
            return f"{lo:g}-{hi:g}"
    lo, hi = NOISE_BANDS_DN[-1]
    return f"{lo:g}-{hi:g}"


def recording_noise_dn(family: str, seed: int) -> float:
    """The noise sigma of a field recording's camera (drawn from its seed)."""
    faults = get_scenario(family).scene_at(0, 10.0, seed).faults
    return 0.0 if faults is None else faults.noise_sigma_dn


def evaluate(root: Path, splits: dict[str, tuple[int, ...]], frames: dict[str, int], config: Config,
             depth: str = "host") -> tuple[dict[str, dict[str, Tally]], dict[str, dict[str, Tally]]]:
    """split -> family -> tally, and split -> the cameras' noise band -> tally (all families)."""
    out: dict[str, dict[str, Tally]] = {}
    by_noise: dict[str, dict[str, Tally]] = {}
    for split, seeds in splits.items():
        per_family = out.setdefault(split, {})
        per_noise = by_noise.setdefault(split, {})
        for family, n in frames.items():
            tally = per_family.setdefault(family, Tally())
            for seed in seeds:
                rec = recording(root, family, seed, n)
                truth = json.loads((rec / TRUTH_FILE).read_text(encoding="utf-8"))
                results = perceive(rec, config, depth)
                noise = per_noise.setdefault(noise_band(recording_noise_dn(family, seed)), Tally())
                for t, r in zip(truth, results, strict=True):
                    tally.add(t, r["obstacles"], r[RANGE_KEY])
                    noise.add(t, r["obstacles"], r[RANGE_KEY])
            log.info("%s %s: %d frames", split, family, tally.frames)
    return out, by_noise


def print_noise_table(by_noise: dict[str, dict[str, Tally]]) -> None:
    print("\nBy the camera's noise sigma (grey levels at mid grey), all families")
    splits = list(by_noise)
    print(f"{'sigma':>7} | " + " | ".join(f"{s:^38}" for s in splits))
    print(f"{'':>7} | " + " | ".join(f"{'frames':>6} {'missed':>6} {'false/frame':>11} {'worst x paper':>13}"
                                       for _ in splits))
    for lo, hi in NOISE_BANDS_DN:
        label = f"{lo:g}-{hi:g}"
        cells = []
        for s in splits:
            t = by_noise[s].get(label)
            if t is None:
                cells.append(" " * 39)
                continue
            ratio = "-" if t.worst_ratio is None else f"{t.worst_ratio:.2f}"
            cells.append(f"{t.frames:>6} {t.truths - t.found:>6} {t.false / max(1, t.frames):>11.2f} {ratio:>13}")
        print(f"{label:>7} | " + " | ".join(cells))


def _med_max(values: list[float], scale: float, digits: int) -> str:
    if not values:
        return "-"
    return f"{statistics.median(values) * scale:.{digits}f}/{max(values) * scale:.{digits}f}"


def _band_cells(band: Band | None, k: int) -> str:
    if band is None:
        return " " * 51
    n = len(band.dist_rel) + band.missed
    ratio = f"{max(band.x_paper):.2f}" if band.x_paper else "-"
    return (f"{n:>3} {_med_max(band.dist_rel, 100.0, 2):>11} {ratio:>7} {_med_max(band.width_m, 100.0, 1):>11} "
            f"{_med_max(band.height_m, 100.0, 1):>11} {band.missed:>4}")


def print_band_table(title: str, columns: list[tuple[str, Tally]]) -> None:
    """Per distance band, one column block per (label, tally)."""
    print(f"\n{title}")
    head = f"{'n':>3} {'dist err %':>11} {'x paper':>7} {'width cm':>11} {'height cm':>11} {'miss':>4}"
    print(f"{'band m':>7} {'paper %':>7} | " + " | ".join(f"{label + ' (median/max)':^51}" for label, _ in columns))
    print(f"{'':>7} {'':>7} | " + " | ".join(head for _ in columns))
    bands = sorted({k for _, t in columns for k in t.bands})
    for k in bands:
        cells = [_band_cells(t.bands.get(k), k) for _, t in columns]
        print(f"{PAPER_TABLE_I_M[k]:>7.3f} {PAPER_TABLE_I_ERR[k] * 100:>7.2f} | " + " | ".join(cells))


def is_paper_box(truth: Sequence[Sequence[Json]]) -> bool:
    """Every obstacle of the recording's truth is the paper's box (and there is one)."""
    obstacles = [o for frame in truth for o in frame]
    return bool(obstacles) and all(
        abs(o["width_m"] - PAPER_BOX_M[0]) < 1e-3 and abs(o["height_m"] - PAPER_BOX_M[1]) < 1e-3 for o in obstacles
    )


def evaluate_folder(folder: Path, config: Config) -> tuple[dict[str, Tally], list[str]]:
    """Every recording with a truth.json in ``folder`` (e.g. the foreign renders): name -> tally, and the
    names of those that show the paper's box."""
    tallies: dict[str, Tally] = {}
    boxes = []
    for rec in sorted(p for p in folder.iterdir() if (p / TRUTH_FILE).is_file()):
        truth = json.loads((rec / TRUTH_FILE).read_text(encoding="utf-8"))
        tally = tallies.setdefault(rec.name, Tally())
        for t, r in zip(truth, perceive(rec, config), strict=True):
            tally.add(t, r["obstacles"], r[RANGE_KEY])
        if is_paper_box(truth):
            boxes.append(rec.name)
    return tallies, boxes


def print_family_table(results: dict[str, dict[str, Tally]]) -> None:
    print("\nPer family: obstacles in the truth found (bearing within 6 deg) and false obstacles")
    print(f"{'family':>14} {'split':>9} | {'frames':>6} {'truth':>5} {'found':>5} {'missed':>6} {'beyond R':>8} | "
          f"{'false':>5} {'per frame':>9} | {'worst dist x paper':>18} {'worst size cm':>13}")
    families = list(dict.fromkeys(f for s in results.values() for f in s))
    for family in families:
        for split, per_family in results.items():
            t = per_family.get(family)
            if t is None:
                continue
            ratio = "-" if t.worst_ratio is None else f"{t.worst_ratio:.2f}"
            size = "-" if t.worst_size_m is None else f"{t.worst_size_m * 100:.1f}"
            print(f"{family:>14} {split:>9} | {t.frames:>6} {t.truths:>5} {t.found:>5} {t.truths - t.found:>6} "
                  f"{t.missed_beyond_range:>8} | {t.false:>5} {t.false / max(1, t.frames):>9.2f} | {ratio:>18} {size:>13}")


def verdict(per_family: dict[str, Tally]) -> list[tuple[str, bool, str]]:
    """(criterion, passed, the measured value) on one split."""
    checks = []
    for family in BOX_FAMILIES:
        t = per_family.get(family)
        if t is None:
            continue
        ratio = t.worst_ratio
        checks.append((f"{family}: worst distance error <= the paper's at its distance",
                       ratio is not None and ratio <= 1.0, "-" if ratio is None else f"{ratio:.2f} x"))
    sizes = [t.worst_size_m for t in per_family.values() if t.worst_size_m is not None]
    worst = max(sizes) if sizes else None
    checks.append((f"sizes within {PAPER_SIZE_ERROR_M * 100:.0f} cm", worst is not None and worst <= PAPER_SIZE_ERROR_M,
                   "-" if worst is None else f"{worst * 100:.1f} cm"))
    missed = sum(t.truths - t.found for t in per_family.values())
    beyond = sum(t.missed_beyond_range for t in per_family.values())
    checks.append(("no obstacle missed", missed == 0,
                   f"{missed} missed ({beyond} beyond the range R their frame declared, {missed - beyond} within it)"))
    false = sum(t.false for t in per_family.values())
    frames = sum(t.frames for t in per_family.values())
    checks.append(("no false obstacle", false == 0, f"{false} in {frames} frames"))
    return checks


def run(quick: bool = False, config: Config | None = None, cache: Path | None = None,
        foreign: Path | None = None, depth: str = "host") -> int:
    config = config or Config()
    t0 = time.perf_counter()
    if foreign is not None and not foreign.is_dir():
        raise ConfigError(f"--foreign {foreign}: not a folder")
    splits = QUICK_SPLITS if quick else SPLITS
    frames = QUICK_FRAMES if quick else FIELD_FRAMES
    with tempfile.TemporaryDirectory(prefix="mowerd-bench-field-") as tmp:
        root = Path(tmp) if quick else (cache or CACHE_ROOT) / generator_digest()
        root.mkdir(parents=True, exist_ok=True)
        results, by_noise = evaluate(root, splits, frames, config, depth)
    foreign_boxes: list[str] = []
    if foreign is not None:
        results[FOREIGN_SPLIT], foreign_boxes = evaluate_folder(foreign, config)
    print(f"Field scenes (camera.field_scenes), {depth} depth"
          f"{' (the emulated StereoDepth, camera.device_depth)' if depth == 'device' else ''}, seeds: " + "; ".join(
        f"{name} {seeds[0]}-{seeds[-1]}" for name, seeds in splits.items())
        + (f"; {FOREIGN_SPLIT}: {foreign}" if foreign is not None else ""))
    for family, title in (
        ("field_ladder", "The paper's box 58.9 x 55.8 cm on the ladder (2.6-10.6 m), random cameras and lawns"),
        ("field_faults", "The paper's box at 2-9.5 m, rig with right gain +12 %, vignetting, soft lens, noise 4"),
    ):
        if family in frames:
            columns = [(split, results[split][family]) for split in splits]
            if family == "field_ladder":
                columns += [(f"{FOREIGN_SPLIT} {name}", results[FOREIGN_SPLIT][name]) for name in foreign_boxes]
            print_band_table(title, columns)
    print_family_table(results)
    print_noise_table(by_noise)
    checks = verdict(results[VERDICT_SPLIT])
    print(f"\nVerdict on the {VERDICT_SPLIT} seeds (never tuned on):")
    for name, ok, value in checks:
        print(f"  {'PASS' if ok else 'FAIL'}  {name}: {value}")
    print(f"{VERDICT_SPLIT}: {'PASS' if all(ok for _, ok, _ in checks) else 'FAIL'}")
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


def main(args: argparse.Namespace | None = None) -> int:
    foreign = getattr(args, "foreign", None)
    return run(quick=quick_flag(args), foreign=Path(foreign) if foreign else None,
               depth=getattr(args, "depth", None) or "host")


if __name__ == "__main__":
    raise SystemExit(script(__doc__, main))
