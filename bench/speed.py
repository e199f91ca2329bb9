"""Speed of the perception at 640x400: per-stage milliseconds and frames per second.

``mowerd bench speed [--quick]`` renders a few synthetic frames (the demo scene), then times

* load: reading the frame's PNG pair from a recording folder (decode only);
* the pipeline's stages (depth, ground, obstacles, and whatever stages were added later);
* OpenCV StereoSGBM alone on the same frames with the same parameters, as the reference.

It prints median and p99 per stage (wall clock), each stage's median relative to SGBM alone, and
the main thread's CPU milliseconds (what a stage costs itself, nearly independent of other load on
a shared machine; OpenCV's worker threads, used by the "3way" and "hh4" modes, are not counted),
then frames per second; once with the SSD person detector (``pedestrians.detector = "ssd"``,
which runs on a worker thread of its own beside the stereo's second band, ``depth.bands``) and once without
(``"none"``); then on the OAK's own depth (the StereoDepth emulator), with and without the host's face
refinement (``depth.refine_device_depth``).  The full run adds SGBM alone and the depth stage per matching mode, with the
process's CPU milliseconds (all threads).  Last, the whole replay (``mowerd replay --json``'s loop: its
read-ahead decoding, the perception, the JSON lines) of a recording of a pedestrian passing (54 frames;
``--quick``: 6 at 320x200) against the plain-paper pipeline (``bench/plain_paper.py``: OpenCV SGBM and the
paper's steps on one thread, without and with the SSD), the runs alternating: ms per frame and the ratios
(issue 11's target: the replay no slower than the plain pipeline).
"""

from __future__ import annotations

import argparse
import copy
import io
import logging
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from bench import quick_flag, script
from bench.plain_paper import PlainPaper
from bench.recordings import write_person_passing
from camera.device_depth import DeviceDepthEmulator, StereoDepthSettings
from camera.frames import Calibration, StereoFrame
from camera.replay import ReplaySource
from camera.synthetic import SyntheticSource
from mowerd.config import Config
from mowerd.replay_cmd import run_replay
from perception.depth import StereoDepth
from perception.pipeline import FrameContext, Perception

log = logging.getLogger(__name__)

#: the SGBM modes compared in the full run (depth.sgbm_mode)
SGBM_MODES = ("sgbm", "3way", "hh4")
#: the modes OpenCV runs on its thread pool (the others run on the calling thread)
_PARALLEL_MODES = ("3way", "hh4")


def _p99(values: list[float]) -> float:
    return float(np.percentile(values, 99))


def run(quick: bool = False, config: Config | None = None, plots: Path | None = None) -> int:
    config = config or Config()
    latencies: dict[str, list[float]] = {}
    n_frames = 3 if quick else 20
    repeats = 2 if quick else 5
    src = SyntheticSource("demo", frames=n_frames, seed=3)
    frames = list(src)
    for detector in ("ssd", "none"):
        cfg = copy.deepcopy(config)
        cfg.pedestrians.detector = detector
        latencies[f"detector {detector}"] = _table(f"pedestrians.detector = {detector}", cfg, src.calibration,
                                                    frames, repeats)
    # the mower's path: the OAK's own depth (emulated), with and without the host's face refinement
    emulator = DeviceDepthEmulator(StereoDepthSettings.from_camera_config(config.camera), src.calibration)
    device_frames = [emulator.apply(f) for f in frames]
    for refine in (True,) if quick else (True, False):
        cfg = copy.deepcopy(config)
        cfg.depth.refine_device_depth = refine
        _table(f"on-device depth (emulated), depth.refine_device_depth = {refine}, pedestrians.detector = "
               f"{cfg.pedestrians.detector}", cfg, src.calibration, device_frames, repeats)
    if plots is not None:
        from bench.plots import latency_histogram

        w, h = src.calibration.image_size
        path = latency_histogram(plots / "speed-latency.png", latencies, f"Perception latency per frame, {w}x{h}")
        print(f"plot: {path}")
    if not quick:
        _modes_table(config, src.calibration, frames, repeats)
    replay_vs_plain_paper(config, quick)
    return 0


#: the recording of the whole-replay comparison: the latency bench's pedestrian passing, 22 + 10 + 22 frames
REPLAY_CLEAR, REPLAY_PERSON = 22, 10


def _plain_run(plain: PlainPaper, pairs: list[tuple[Path, Path]]) -> float:
    """Seconds for the plain-paper pipeline over the recording's PNG pairs (decoding included)."""
    t0 = time.perf_counter()
    for lp, rp in pairs:
        plain.process(cv2.imread(str(lp), cv2.IMREAD_GRAYSCALE), cv2.imread(str(rp), cv2.IMREAD_GRAYSCALE))
    return time.perf_counter() - t0


def _replay_run(perception: Perception, recording: Path) -> float:
    """Seconds for ``mowerd replay RECORDING --json``'s loop (its read-ahead decoding, the perception, the
    JSON lines) over the recording; the perception is built before (as the plain pipeline's detector)."""
    perception.pedestrians.reset()
    source = ReplaySource(str(recording))
    t0 = time.perf_counter()
    with source:
        run_replay(source, perception.process_stream, io.StringIO(), as_json=True)
    return time.perf_counter() - t0


def replay_vs_plain_paper(config: Config, quick: bool = False) -> dict[str, float]:
    """The whole replay of a recording against the plain-paper pipeline (``bench/plain_paper.py``) on the
    same frames, run alternately (the machine's load hits both alike); prints ms per frame and the
    ratios; returns the ms per frame by row."""
    size = (320, 200) if quick else (640, 400)
    repeats = 1 if quick else 3
    with tempfile.TemporaryDirectory(prefix="mowerd-speed-replay-") as tmp:
        recording = Path(tmp) / "passing"
        write_person_passing(recording, *size, clear=2 if quick else REPLAY_CLEAR, person=2 if quick else REPLAY_PERSON)
        pairs = list(zip(sorted((recording / "left").glob("*.png")), sorted((recording / "right").glob("*.png")),
                         strict=True))
        calibration = ReplaySource(str(recording)).calibration
        plains = {"plain paper, no detector": PlainPaper(config, calibration),
                  "plain paper + SSD after the stereo": PlainPaper(config, calibration, "ssd")}
        replays = {}
        for detector in (config.pedestrians.detector, "none"):
            cfg = copy.deepcopy(config)
            cfg.pedestrians.detector = detector
            replays[f"mowerd replay, detector {detector}"] = Perception(cfg, calibration)
        for plain in plains.values():  # warm-up (buffers, the first inference)
            plain.process(*(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in pairs[0]))
        first = ReplaySource(str(recording)).read()
        assert first is not None
        for perception in replays.values():
            perception.process(first)
        seconds: dict[str, list[float]] = {k: [] for k in [*plains, *replays]}
        for _ in range(repeats):
            for name, plain in plains.items():
                seconds[name].append(_plain_run(plain, pairs))
            for name, perception in replays.items():
                seconds[name].append(_replay_run(perception, recording))
        for perception in replays.values():
            perception.close()
    ms = {k: statistics.median(v) * 1e3 / len(pairs) for k, v in seconds.items()}
    w, h = size
    print(f"\nWhole replay vs the plain-paper pipeline (OpenCV SGBM and the paper's steps on one thread, "
          f"bench/plain_paper.py): {w}x{h}, {len(pairs)} frames (a pedestrian passing), median of {repeats} runs "
          f"each, alternating; decoding included")
    print(f"{'run':>40} | {'ms per frame':>12} | {'x plain paper':>13} | {'x plain paper + SSD':>19}")
    plain_ms, plain_ssd_ms = ms["plain paper, no detector"], ms["plain paper + SSD after the stereo"]
    for name, v in ms.items():
        print(f"{name:>40} | {v:12.1f} | {v / plain_ms:13.2f} | {v / plain_ssd_ms:19.2f}")
    return ms


def _cpu_timed(name: str, stage: Callable[[FrameContext], None], cpu: dict[str, list[float]]) -> Callable[[FrameContext], None]:
    """The stage, recording the calling thread's CPU milliseconds under ``name``."""

    def timed(ctx: FrameContext) -> None:
        t0 = time.thread_time()
        stage(ctx)
        cpu.setdefault(name, []).append((time.thread_time() - t0) * 1e3)

    return timed


def _table(title: str, config: Config, calibration: Calibration, frames: list[StereoFrame], repeats: int) -> list[float]:
    """Print the stage table; returns the per-frame total latencies (ms)."""
    perception = Perception(config, calibration)
    cpu: dict[str, list[float]] = {}
    perception.stages = [(name, _cpu_timed(name, stage, cpu)) for name, stage in perception.stages]
    perception.process(frames[0])  # warm-up (allocations, first-call costs)
    cpu.clear()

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
                t0, c0 = time.perf_counter(), time.thread_time()
                cv2.imread(str(lp), cv2.IMREAD_UNCHANGED)
                cv2.imread(str(rp), cv2.IMREAD_UNCHANGED)
                times["load"].append((time.perf_counter() - t0) * 1e3)
                cpu.setdefault("load", []).append((time.thread_time() - c0) * 1e3)
                t0, c0 = time.perf_counter(), time.thread_time()
                res = perception.process(f)
                times["total"].append((time.perf_counter() - t0) * 1e3)
                cpu.setdefault("total", []).append((time.thread_time() - c0) * 1e3)
                for name, ms in res.stage_ms.items():
                    times.setdefault(name, []).append(ms)
                right = f.right_gray
                assert right is not None
                t0, c0 = time.perf_counter(), time.thread_time()
                perception.stereo.matcher().compute(f.left_gray, right)
                times["sgbm alone"].append((time.perf_counter() - t0) * 1e3)
                cpu.setdefault("sgbm alone", []).append((time.thread_time() - c0) * 1e3)
    perception.close()

    w, h = calibration.image_size
    sgbm = statistics.median(times["sgbm alone"])
    share = "even" if perception.first_band_share is None else f"{perception.first_band_share:.2f}"
    print(f"\nSpeed, {title}: {w}x{h}, {len(frames)} frames x {repeats} repeats, "
          f"{perception.stereo.num_disparities} disparities, mode {config.depth.sgbm_mode}, "
          f"{config.depth.bands} bands (this thread's share {share}), "
          f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads")
    print(f"{'stage':>17} | {'median ms':>9} | {'p99 ms':>7} | {'x SGBM alone':>12} | {'main-thread cpu ms':>18}")
    order = ["load"] + [n for n, _ in perception.stages] + ["total", "sgbm alone"]
    for name in order:
        v = times.get(name)
        if not v:
            continue
        med = statistics.median(v)
        c = cpu.get(name)
        c_txt = f"{statistics.median(c):18.1f}" if c else f"{'':18}"
        print(f"{name:>17} | {med:9.2f} | {_p99(v):7.2f} | {med / sgbm:12.2f} | {c_txt}")
    after = sum(statistics.median(times[n]) for n, _ in perception.stages if n not in ("depth",) and n in times)
    total = statistics.median(times["total"])
    print(f"fps (median): pipeline {1e3 / total:.1f}, with load {1e3 / (total + statistics.median(times['load'])):.1f}, "
          f"SGBM alone {1e3 / sgbm:.1f}; pipeline / SGBM alone {total / sgbm:.2f}, "
          f"after depth / SGBM alone {after / sgbm:.2f}")
    main_cpu = statistics.median(cpu["total"])
    caveat = " (SGBM's OpenCV worker threads not counted)" if config.depth.sgbm_mode in _PARALLEL_MODES else ""
    print(f"main thread busy {main_cpu:.1f} ms per frame: {1e3 / main_cpu:.1f} fps when it never waits for a core "
          f"(the workers, SGBM's other band and the detector, on the other one){caveat}")
    return times["total"]


def _modes_table(config: Config, calibration: Calibration, frames: list[StereoFrame], repeats: int) -> None:
    """SGBM alone and the whole depth stage (padding, confidence filter) per matching mode."""
    print(f"\nSGBM modes ({cv2.getNumThreads()} OpenCV threads): median ms over {len(frames)} frames x {repeats}")
    print(f"{'mode':>6} | {'sgbm alone':>10} | {'depth stage':>11} | {'cpu ms (all threads)':>20}")
    for mode in SGBM_MODES:
        cfg = copy.deepcopy(config.depth)
        cfg.sgbm_mode = mode
        stereo = StereoDepth(cfg, calibration)
        alone, stage, cpu = [], [], []
        for _ in range(repeats):
            for f in frames:
                right = f.right_gray
                assert right is not None
                t0 = time.perf_counter()
                stereo.matcher().compute(f.left_gray, right)
                alone.append((time.perf_counter() - t0) * 1e3)
                t0, c0 = time.perf_counter(), time.process_time()
                stereo.compute(f.left_gray, right)
                stage.append((time.perf_counter() - t0) * 1e3)
                cpu.append((time.process_time() - c0) * 1e3)
        print(f"{mode:>6} | {statistics.median(alone):10.1f} | {statistics.median(stage):11.1f} | "
              f"{statistics.median(cpu):20.1f}")


def main(args: argparse.Namespace | None = None) -> int:
    from bench.plots import plot_dir

    return run(quick=quick_flag(args), plots=plot_dir(args))


if __name__ == "__main__":
    raise SystemExit(script(__doc__, main))
