"""The person detector's thread priority, compared on the same frames in one process.

``mowerd bench priority [--frames N] [--quick]`` (default 150 frames per condition; ``--quick``: 12 at
320x200) builds one perception per ``pedestrians.worker_nice`` value (0, the default, twice the default),
all with the production defaults otherwise (the SSD beside the stereo), and gives them the frames of the
latency recording (a pedestrian passing) in turn, frame by frame, with a pause between frames as a camera
leaves (so the machine's load moment hits each alike); idle, then with a CPU hog on one core. It prints,
per value, the time from the frame to its obstacles being ready (what ``OBSTACLE_DISTANCE`` waits for) and
to the frame's end (what the stop command waits for): p50 and p99, with OpenCV SGBM alone on the same
frames (interleaved) as the reference. ``bench latency`` measures the default end to end on the wire.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from bench import quick_flag, script
from bench.latency import CLEAR_FRAMES, PERSON_FRAMES, cpu_hog
from bench.recordings import write_person_passing
from camera.frames import StereoFrame
from camera.replay import ReplaySource
from mowerd.config import Config
from perception.depth import StereoDepth
from perception.pipeline import Perception
from perception.result import FrameResult

#: the pause after each frame (s): a camera at 10 fps leaves the daemon idle between its frames
PAUSE_S = 0.05


def _timed(perception: Perception, frame: StereoFrame) -> tuple[float, float]:
    """(ms to the obstacles being ready, ms to the frame's end) of one frame."""
    ready: list[float] = []

    def note(_: FrameResult) -> None:
        ready.append(time.perf_counter())

    t0 = time.perf_counter()
    perception.process(frame, on_obstacles=note)
    t1 = time.perf_counter()
    return ((ready[0] if ready else t1) - t0) * 1e3, (t1 - t0) * 1e3


def compare(frames: list[StereoFrame], values: list[int], n: int, hog: bool) -> dict[str, list[float]]:
    """The per-frame times of each ``worker_nice`` value ("ready N", "end N") and SGBM alone ("sgbm")."""
    base = Config()
    matcher = StereoDepth(base.depth, frames[0].calibration).matcher()
    times: dict[str, list[float]] = {"sgbm": []}
    for v in values:
        times[f"ready {v}"], times[f"end {v}"] = [], []
    perceptions: dict[int, Perception] = {}
    process = None
    try:
        for v in values:
            cfg = copy.deepcopy(base)
            cfg.pedestrians.worker_nice = v
            perceptions[v] = Perception(cfg, frames[0].calibration)
        process = cpu_hog() if hog else None
        for p in perceptions.values():  # warm-up: buffers, the first inference
            p.process(frames[0])
        for i in range(n):
            frame = frames[i % len(frames)]
            turn = values[i % len(values):] + values[: i % len(values)]  # each value first in turn
            for v in turn:
                ready, end = _timed(perceptions[v], frame)
                times[f"ready {v}"].append(ready)
                times[f"end {v}"].append(end)
                time.sleep(PAUSE_S)
            assert frame.right_gray is not None  # a recording of pairs
            t0 = time.perf_counter()
            matcher.compute(frame.left_gray, frame.right_gray)
            times["sgbm"].append((time.perf_counter() - t0) * 1e3)
            time.sleep(PAUSE_S)
    finally:
        if process is not None:
            process.kill()
            process.wait()
        for p in perceptions.values():
            p.close()
    return times


def main(args: argparse.Namespace | None = None) -> int:
    quick = quick_flag(args)
    n = int(getattr(args, "frames", None) or (12 if quick else 150))
    size = (320, 200) if quick else (640, 400)
    default = Config().pedestrians.worker_nice
    values = sorted({0, default, 2 * default})
    with tempfile.TemporaryDirectory(prefix="mowerd-priority-") as tmp:
        recording = Path(tmp) / "passing"
        write_person_passing(recording, *size, clear=CLEAR_FRAMES, person=PERSON_FRAMES)
        with ReplaySource(str(recording)) as source:
            frames = list(source)
        print(f"The person detector's worker priority (pedestrians.worker_nice), {size[0]}x{size[1]}, {n} frames a "
              f"condition, the values in turn frame by frame; ms, p50 / p99")
        print(f"   {'condition':<18} {'worker_nice':>11} | {'obstacles ready':>17} | {'p99 / SGBM':>10} | "
              f"{'frame end (stop)':>17} | {'SGBM alone p50':>14}")
        for hog in (False, True):
            times = compare(frames, values, n, hog)
            sgbm = statistics.median(times["sgbm"])
            for v in values:
                ready, end = np.asarray(times[f"ready {v}"]), np.asarray(times[f"end {v}"])
                name = "CPU hog on 1 core" if hog else "idle"
                print(f"   {name:<18} {v:>11} | {np.median(ready):7.1f} / {np.percentile(ready, 99):7.1f} | "
                      f"{np.percentile(ready, 99) / sgbm:10.2f} | {np.median(end):7.1f} / {np.percentile(end, 99):7.1f} | "
                      f"{sgbm:14.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(script(__doc__, main))
