"""Accuracy of the obstacle estimation on synthetic scenes (the paper's Tables I and III).

``mowerd bench accuracy [--quick]`` prints

1. the paper's box (58.9 x 55.8 cm, 40 cm deep) at the paper's ten distances, several lateral
   offsets and textures, at 640x400 with OAK-D geometry: distance error rate, width and height
   error (median and max over the variations) next to the paper's numbers;
2. recall for obstacles from a 20 cm stone to a 1.1 m trash can within 10 m, over camera
   heights 0.25-0.5 m and pitches 0-15 degrees;
3. false obstacles per frame on empty lawns: flat, 5 and 10 degree slopes, +-2 degree pitch error;
4. the same tables on the OAK's own depth (the StereoDepth emulator ``camera.device_depth``), without
   and with the host's face refinement, beside the Luxonis accuracy spec (< 2 % below 4 m, < 4 % at
   4-7 m, < 6 % at 7-10 m).
"""

from __future__ import annotations

import argparse
import copy
import logging
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from bench import quick_flag, script
from camera.device_depth import DeviceDepthEmulator, StereoDepthSettings
from camera.frames import Mount, StereoFrame, TruthObstacle
from camera.synthetic import Box, Scene, SceneObject, Stone, oakd_calibration, render
from mowerd.config import Config
from mowerd.progress import progress
from perception.pipeline import Perception
from perception.result import Obstacle

log = logging.getLogger(__name__)

#: the paper's measured distances (Table I) and box (Table III)
PAPER_DISTANCES_M = (1.342, 2.154, 3.170, 4.088, 5.138, 6.021, 7.173, 8.036, 9.084, 10.556)
PAPER_BOX_M = (0.589, 0.558)  # width x height
BOX_DEPTH_M = 0.40
#: the paper's distance error rates where quoted (%), and its size error bound (m)
PAPER_DISTANCE_ERROR_PCT = {1.342: 1.7, 5.138: 3.7, 10.556: 4.6}
PAPER_SIZE_ERROR_M = 0.06
#: the Luxonis accuracy spec of the OAK-D's on-device depth: (up to this distance m, error %)
LUXONIS_SPEC_PCT = ((4.0, 2.0), (7.0, 4.0), (10.0, 6.0))
#: the targets (half the paper's error) and the size target
TARGET_DISTANCE_ERROR_PCT = {1.342: 0.9, 5.138: 1.9, 10.556: 2.3}
TARGET_SIZE_ERROR_M = 0.03

BENCH_MOUNT = Mount(height_m=0.35, pitch_deg=8.0)
#: the OAK-D's full mono resolution (fx 882 px): twice the disparity, four times the pixels
HIRES_SIZE = (1280, 800)


@dataclass
class Row:
    distance_m: float
    dist_err_pct: list[float]
    width_err_m: list[float]
    height_err_m: list[float]
    missed: int


def match(obstacles: Sequence[Obstacle], truth: TruthObstacle) -> Obstacle | None:
    """The detected obstacle whose bbox overlaps the truth's most (at least half of the smaller box)."""
    if truth.bbox is None:
        return None
    tx, ty, tw, th = truth.bbox
    best, best_frac = None, 0.5
    for ob in obstacles:
        x, y, w, h = ob.bbox
        ix = max(0, min(x + w, tx + tw) - max(x, tx))
        iy = max(0, min(y + h, ty + th) - max(y, ty))
        frac = ix * iy / max(1, min(w * h, tw * th))
        if frac > best_frac:
            best, best_frac = ob, frac
    return best


def luxonis_spec_pct(distance_m: float) -> float | None:
    """The Luxonis depth accuracy spec at a distance (None beyond 10 m)."""
    for up_to, pct in LUXONIS_SPEC_PCT:
        if distance_m < up_to:
            return pct
    return None


def _frame(scene: Scene, calib_mount: Mount, seed: int, size: tuple[int, int], config: Config, device: bool) -> StereoFrame:
    """A rendered frame; with ``device`` its depth as the OAK's StereoDepth gives it (the emulator)."""
    calib = oakd_calibration(size[0], size[1], mount=calib_mount)
    frame = render(replace(scene, seed=seed), calib)
    if device:
        frame = DeviceDepthEmulator(StereoDepthSettings.from_camera_config(config.camera), calib).apply(frame)
    return frame


def _process(
    perception: Perception, scene: Scene, calib_mount: Mount, seed: int, size: tuple[int, int] = (640, 400),
    device: bool = False,
) -> tuple[StereoFrame, list[Obstacle]]:
    frame = _frame(scene, calib_mount, seed, size, perception.config, device)
    return frame, perception.process(frame).obstacles


def box_table(
    config: Config, distances: Sequence[float], laterals: Sequence[float], textures: Sequence[str],
    size: tuple[int, int] = (640, 400), device: bool = False,
) -> list[Row]:
    perception = Perception(config, oakd_calibration(size[0], size[1], mount=BENCH_MOUNT))
    rows = []
    for i, dist in enumerate(progress(distances, total=len(distances), desc=f"accuracy {size[0]}x{size[1]}", unit="distance")):
        row = Row(dist, [], [], [], 0)
        for j, lateral in enumerate(laterals):
            for k, tex in enumerate(textures):
                box = Box.at_distance(dist, lateral, PAPER_BOX_M[0], BOX_DEPTH_M, PAPER_BOX_M[1], texture=tex)
                frame, obstacles = _process(perception, Scene((box,)), BENCH_MOUNT, 1000 * i + 10 * j + k, size, device)
                assert frame.truth is not None
                truth = frame.truth.obstacles[0]
                ob = match(obstacles, truth)
                if ob is None:
                    row.missed += 1
                    continue
                row.dist_err_pct.append(100.0 * abs(ob.distance_m - truth.distance_m) / truth.distance_m)
                row.width_err_m.append(abs(ob.width_m - truth.width_m))
                row.height_err_m.append(abs(ob.height_m - truth.height_m))
        rows.append(row)
    return rows


def _fmt(values: list[float], scale: float = 1.0, digits: int = 2) -> tuple[str, str]:
    if not values:
        return "-", "-"
    return f"{statistics.median(values) * scale:.{digits}f}", f"{max(values) * scale:.{digits}f}"


def print_box_table(rows: list[Row], variations: int, size: tuple[int, int] = (640, 400), note: str = "") -> None:
    fx = oakd_calibration(size[0], size[1]).fx
    print(f"\nTable I/III: the paper's box 58.9 x 55.8 cm at {size[0]}x{size[1]}, fx {fx:.0f} px, B 7.5 cm; "
          f"{variations} variations per distance (lateral offsets x textures){'; ' + note if note else ''}")
    print(f"{'dist m':>7} | {'paper %':>7} {'target %':>8} {'Luxonis %':>9} | {'dist err % med':>14} {'max':>6} | "
          f"{'width err cm med':>16} {'max':>5} | {'height err cm med':>17} {'max':>5} | missed")
    for r in rows:
        paper = PAPER_DISTANCE_ERROR_PCT.get(r.distance_m)
        target = TARGET_DISTANCE_ERROR_PCT.get(r.distance_m)
        spec = luxonis_spec_pct(r.distance_m)
        dm, dx = _fmt(r.dist_err_pct)
        wm, wx = _fmt(r.width_err_m, 100.0, 1)
        hm, hx = _fmt(r.height_err_m, 100.0, 1)
        print(f"{r.distance_m:7.3f} | {paper if paper else '-':>7} {target if target else '-':>8} {spec if spec else '-':>9} | "
              f"{dm:>14} {dx:>6} | {wm:>16} {wx:>5} | {hm:>17} {hx:>5} | {r.missed}")
    print(f"paper: size error < {PAPER_SIZE_ERROR_M * 100:.0f} cm; target: <= {TARGET_SIZE_ERROR_M * 100:.0f} cm up to 10 m")


#: recall objects: (name, factory(distance, lateral) -> object)
def _recall_objects() -> list[tuple[str, float]]:
    return [("stone 20 cm", 0.20), ("box 30 cm", 0.30), ("paper box 56 cm", 0.558), ("trash can 1.1 m", 1.10)]


def _recall_object(name: str, height: float, dist: float, lateral: float) -> SceneObject:
    if name.startswith("stone"):
        return Stone(dist + 0.15, lateral, 0.30, 0.30, height, name=name)
    if name.startswith("trash"):
        return Box.at_distance(dist, lateral, 0.50, 0.50, height, texture="plastic", name=name)
    return Box.at_distance(dist, lateral, 0.40, 0.30, height, texture="cardboard", name=name)


def recall_table(config: Config, distances: Sequence[float], mounts: Sequence[Mount], device: bool = False) -> None:
    print(f"\nRecall{' (on-device depth, emulated)' if device else ''}: obstacles within 10 m, mounts "
          f"{', '.join(f'{m.height_m:.2f} m/{m.pitch_deg:.0f} deg' for m in mounts)}")
    print(f"{'object':>16} | " + " ".join(f"{d:>5.1f}m" for d in distances) + " | recall")
    for n, (name, height) in enumerate(_recall_objects()):
        cells = []
        found_all = total_all = 0
        for i, dist in enumerate(distances):
            found = total = 0
            for j, mount in enumerate(mounts):
                perception = Perception(config, oakd_calibration(mount=mount))
                obj = _recall_object(name, height, dist, 0.3 if j % 2 else -0.2)
                frame, obstacles = _process(perception, Scene((obj,)), mount, 7919 * n + 101 * i + j, device=device)
                assert frame.truth is not None
                if not frame.truth.obstacles:
                    continue  # not in view from this mount
                total += 1
                found += match(obstacles, frame.truth.obstacles[0]) is not None
            cells.append(f"{found}/{total}")
            found_all += found
            total_all += total
        print(f"{name:>16} | " + " ".join(f"{c:>6}" for c in cells) + f" | {100.0 * found_all / max(1, total_all):.0f} %")


def false_obstacle_table(config: Config, mounts: Sequence[Mount], frames: int, device: bool = False) -> None:
    lawns = [
        ("flat", 0.0, 0.0),
        ("slope 5 deg", 5.0, 0.0),
        ("slope 10 deg", 10.0, 0.0),
        ("pitch error +2 deg", 0.0, 2.0),
        ("pitch error -2 deg", 0.0, -2.0),
        ("slope 5 deg to the side", -5.0, 0.0),
    ]
    print(f"\nFalse obstacles on empty lawns{' (on-device depth, emulated)' if device else ''} "
          f"({frames} frames x {len(mounts)} mounts each)")
    print(f"{'lawn':>24} | {'frames':>6} | {'false obstacles':>15} | {'per frame':>9} | {'unsure frames':>13} | "
          f"{'near-unknown frames':>19}")
    for n, (name, slope, pitch_err) in enumerate(lawns):
        count = unsure = near = total = 0
        for j, mount in enumerate(mounts):
            perception = Perception(config, oakd_calibration(mount=mount))
            true_mount = Mount(mount.height_m, mount.pitch_deg + pitch_err, mount.roll_deg)
            for f in range(frames):
                scene = Scene(
                    (), mount=true_mount, ground_slope_deg=abs(slope), ground_slope_dir_deg=90.0 if slope < 0 else 0.0,
                    camera_forward_m=0.7 * f, grass_tint_bgr=(0.9 + 0.05 * f, 1.0, 1.0),
                )
                frame = _frame(scene, mount, 31 * n + 7 * j + f, (640, 400), config, device)
                res = perception.process(frame)
                count += len(res.obstacles)
                unsure += not res.confident
                near += res.near_unknown is not None and bool(res.near_unknown.any())
                total += 1
        print(f"{name:>24} | {total:>6} | {count:>15} | {count / max(1, total):>9.2f} | {unsure:>13} | {near:>19}")


def device_tables(
    config: Config, distances: Sequence[float], laterals: Sequence[float], textures: Sequence[str],
    recall_d: Sequence[float], mounts: Sequence[Mount], frames: int, quick: bool = False,
) -> list[tuple[str, list[Row]]]:
    """The same tables for the path that runs on the mower: the OAK's own depth (camera.device_depth),
    without (not with ``quick``) and with the host's face refinement on the rectified pair it streams
    beside the depth."""
    variations = len(laterals) * len(textures)
    settings = StereoDepthSettings.from_camera_config(config.camera)
    what = (f"on-device depth (emulated StereoDepth: {settings.max_disparity_px + 1} disparities, "
            f"{settings.subpixel_bits} fractional bits, median {settings.median_px}, LR check {settings.lr_threshold_px} px)")
    tables: list[tuple[str, list[Row]]] = []
    if not quick:
        plain = copy.deepcopy(config)
        plain.depth.refine_device_depth = False
        tables.append(("device depth", box_table(plain, distances, laterals, textures, device=True)))
        print_box_table(tables[-1][1], variations, note=what)
    refined = copy.deepcopy(config)
    refined.depth.refine_device_depth = True
    tables.append(("device depth + refinement", box_table(refined, distances, laterals, textures, device=True)))
    print_box_table(tables[-1][1], variations,
                    note=what + " + host face refinement on the streamed pair (depth.refine_device_depth)")
    recall_table(config, recall_d, mounts, device=True)
    false_obstacle_table(config, mounts, frames, device=True)
    return tables


def run(quick: bool = False, config: Config | None = None, plots: Path | None = None) -> int:
    config = config or Config()
    series: list[tuple[str, list[float], list[float], list[float]]] = []
    t0 = time.perf_counter()
    if quick:
        distances: Sequence[float] = (PAPER_DISTANCES_M[0], PAPER_DISTANCES_M[4], PAPER_DISTANCES_M[-1])
        laterals: Sequence[float] = (0.0,)
        textures: Sequence[str] = ("cardboard",)
        recall_d: Sequence[float] = (3.0, 9.5)
        mounts: Sequence[Mount] = (BENCH_MOUNT,)
        frames = 1
    else:
        distances, laterals, textures = PAPER_DISTANCES_M, (-0.6, 0.0, 0.45), ("cardboard", "brick")
        recall_d = (2.0, 4.0, 6.0, 8.0, 10.0)
        mounts = (Mount(0.25, 0.0), Mount(0.35, 8.0), Mount(0.5, 15.0), Mount(0.5, 5.0))
        frames = 2
    rows = box_table(config, distances, laterals, textures)
    print_box_table(rows, len(laterals) * len(textures))
    series.append(_series("640x400", rows))
    if not quick:  # the optional 1280x800 mode, for the far half where 640x400 runs out of pixels
        far = [d for d in distances if d > 7.0]
        hires = box_table(config, far, laterals, textures, HIRES_SIZE)
        print_box_table(hires, len(laterals) * len(textures), HIRES_SIZE)
        series.append(_series("1280x800", hires))
        # ... and with SGBM on the half-size pair (the cost of 640x400), the faces refined at 1280x800
        hybrid = copy.deepcopy(config)
        hybrid.depth.sgbm_downscale = 2
        rows = box_table(hybrid, far, laterals, textures, HIRES_SIZE)
        print_box_table(rows, len(laterals) * len(textures), HIRES_SIZE, "SGBM at half size (depth.sgbm_downscale = 2)")
    recall_table(config, recall_d, mounts)
    false_obstacle_table(config, mounts, frames)
    for label, device_rows in device_tables(config, distances, laterals, textures, recall_d, mounts, frames, quick):
        series.append(_series(label, device_rows))
    if plots is not None:
        from bench.plots import error_vs_distance

        path = error_vs_distance(plots / "accuracy-distance-error.png", series, PAPER_DISTANCE_ERROR_PCT,
                                 TARGET_DISTANCE_ERROR_PCT)
        print(f"plot: {path}")
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


def _series(label: str, rows: list[Row]) -> tuple[str, list[float], list[float], list[float]]:
    found = [r for r in rows if r.dist_err_pct]
    return (label, [r.distance_m for r in found], [statistics.median(r.dist_err_pct) for r in found],
            [max(r.dist_err_pct) for r in found])


def main(args: argparse.Namespace | None = None) -> int:
    from bench.plots import plot_dir

    return run(quick=quick_flag(args), plots=plot_dir(args))


if __name__ == "__main__":
    raise SystemExit(script(__doc__, main))
