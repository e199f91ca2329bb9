"""Speed of the perception at 640x400: per-stage milliseconds and frames per second.

``mowerd bench speed [--quick]`` renders a few synthetic frames (the demo scene), then times

* load: reading the frame's PNG pair from a recording folder (decode only);
* the pipeline's stages (depth, ground, obstacles, and whatever stages were added later);
* OpenCV StereoSGBM alone on the same frames with the same parameters, as the reference.

It prints median and p99 per stage, fps, and each stage's share relative to SGBM alone, for the
whole pipeline and for the obstacle branch alone (the pedestrian detector runs beside the depth
stage and shares the same cores).
"""

from __future__ import annotations

import argparse
import copy
import logging
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from camera.frames import Calibration, StereoFrame
from camera.synthetic import SyntheticSource
from mowerd.config import Config
from perception.pipeline import Perception

log = logging.getLogger(__name__)


def _p99(values: list[float]) -> float:
    return float(np.percentile(values, 99))


def run(quick: bool = False, config: Config | None = None) -> int:
    config = config or Config()
    n_frames = 3 if quick else 20
    repeats = 2 if quick else 5
    src = SyntheticSource("demo", frames=n_frames, seed=3)
    frames = list(src)
    # the whole pipeline, then the obstacle branch alone (the pedestrian detector shares the cores)
    branch = copy.deepcopy(config)
    branch.pedestrians.detector = "none"
    for title, cfg in (("whole pipeline", config), ("obstacle branch (pedestrians.detector = none)", branch)):
        _table(title, cfg, src.calibration, frames, repeats)
    return 0


def _table(title: str, config: Config, calibration: Calibration, frames: list[StereoFrame], repeats: int) -> None:
    perception = Perception(config, calibration)
    perception.process(frames[0])  # warm-up (allocations, first-call costs)

    times: dict[str, list[float]] = {"load": [], "sgbm alone": [], "total": []}
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for f in frames:
            lp, rp = Path(tmp) / f"l{f.index:06d}.png", Path(tmp) / f"r{f.index:06d}.png"
            cv2.imwrite(str(lp), f.left)
            cv2.imwrite(str(rp), f.right if f.right is not None else f.left)
            paths.append((lp, rp))
        for _ in range(repeats):
            for (lp, rp), f in zip(paths, frames, strict=True):
                t0 = time.perf_counter()
                cv2.imread(str(lp), cv2.IMREAD_UNCHANGED)
                cv2.imread(str(rp), cv2.IMREAD_UNCHANGED)
                times["load"].append((time.perf_counter() - t0) * 1e3)
                t0 = time.perf_counter()
                res = perception.process(f)
                times["total"].append((time.perf_counter() - t0) * 1e3)
                for name, ms in res.stage_ms.items():
                    times.setdefault(name, []).append(ms)
                right = f.right_gray
                assert right is not None
                t0 = time.perf_counter()
                perception.stereo.matcher().compute(f.left_gray, right)
                times["sgbm alone"].append((time.perf_counter() - t0) * 1e3)

    w, h = calibration.image_size
    sgbm = statistics.median(times["sgbm alone"])
    print(f"\nSpeed, {title}: {w}x{h}, {len(frames)} frames x {repeats} repeats, "
          f"{perception.stereo.num_disparities} disparities, mode {config.depth.sgbm_mode}, "
          f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads")
    print(f"{'stage':>12} | {'median ms':>9} | {'p99 ms':>7} | {'x SGBM alone':>12}")
    order = ["load"] + [n for n, _ in perception.stages] + ["total", "sgbm alone"]
    for name in order:
        v = times.get(name)
        if not v:
            continue
        med = statistics.median(v)
        print(f"{name:>12} | {med:9.2f} | {_p99(v):7.2f} | {med / sgbm:12.2f}")
    total = statistics.median(times["total"]) + statistics.median(times["load"])
    print(f"pipeline fps (load + total, median): {1e3 / total:.1f}; SGBM alone: {1e3 / sgbm:.1f} fps")


def main(args: argparse.Namespace | None = None) -> int:
    return run(quick=bool(getattr(args, "quick", False)))


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    raise SystemExit(main(p.parse_args()))
