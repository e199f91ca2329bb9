"""Mount calibration (``mowerd calibrate-mount``) on rendered empty lawns with a known mount.

    mowerd bench mount [--quick]

Per scene: an empty lawn rendered with a true mount into a recording whose calibration.json declares
either that mount or a wrong one (the fit must not depend on it); then the calibration as the command
runs it (``mowerd.calibrate_cmd.fit_recording`` and ``estimate``).  Prints the true, declared and
recovered mounts and the errors against the targets: height within 1 cm, pitch and roll within 0.3 deg.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from bench import quick_flag, script
from camera.frames import Mount
from camera.synthetic import write_recording
from mowerd.calibrate_cmd import estimate, fit_recording
from mowerd.config import Config
from mowerd.progress import progress
from perception.mount_fit import mount_error

TARGET_HEIGHT_M = 0.01
TARGET_DEG = 0.3

#: (true mount, declared mount): typical mower mounts, and declarations off by up to 15 cm and 7 degrees
SCENES: list[tuple[Mount, Mount]] = [
    (Mount(0.35, 8.0, 0.0), Mount(0.35, 8.0, 0.0)),
    (Mount(0.25, 3.0, 1.5), Mount(0.35, 8.0, 0.0)),
    (Mount(0.50, 15.0, -2.0), Mount(0.35, 8.0, 0.0)),
    (Mount(0.42, 10.0, 0.7), Mount(0.30, 5.0, -1.0)),
    (Mount(0.30, 0.0, 0.0), Mount(0.30, 6.0, 2.0)),
    (Mount(0.60, 20.0, 3.0), Mount(0.45, 13.0, 0.0)),
]


def _fmt(m: Mount) -> str:
    return f"{m.height_m:.3f} m {m.pitch_deg:5.2f}° {m.roll_deg:+5.2f}°"


def run(quick: bool = False, frames: int | None = None) -> int:
    n = frames or (2 if quick else 5)
    scenes = SCENES[1:3] if quick else SCENES
    print(f"Mount calibration on rendered empty lawns, {n} frames each (640x400, seed = scene index)")
    print("| true mount | declared | recovered | height err cm | pitch err ° | roll err ° | spread h cm / p ° / r ° | s |")
    print("|---|---|---|---|---|---|---|---|")
    worst = [0.0, 0.0, 0.0]
    config = Config()
    with tempfile.TemporaryDirectory(prefix="bench-mount-") as tmp:
        for k, (true, declared) in enumerate(progress(scenes, total=len(scenes), desc="bench mount", unit="scene")):
            rec = str(Path(tmp) / f"scene{k}")
            write_recording(rec, "empty", n, seed=k, mount=true, declared_mount=declared)
            t0 = time.perf_counter()
            est = estimate(rec, fit_recording(rec, config, label=f"scene {k}"))
            elapsed = time.perf_counter() - t0
            err = mount_error(est.mount, true)
            worst = [max(w, abs(e)) for w, e in zip(worst, err, strict=True)]
            print(
                f"| {_fmt(true)} | {_fmt(declared)} | {_fmt(est.mount)} | {100 * err[0]:+.2f} | {err[1]:+.3f} | "
                f"{err[2]:+.3f} | {100 * est.spread_height_m:.2f} / {est.spread_pitch_deg:.3f} / "
                f"{est.spread_roll_deg:.3f} | {elapsed:.1f} |"
            )
    ok = worst[0] <= TARGET_HEIGHT_M and max(worst[1:]) <= TARGET_DEG
    print(
        f"worst: height {100 * worst[0]:.2f} cm (target {100 * TARGET_HEIGHT_M:.0f}), pitch {worst[1]:.3f}° and roll "
        f"{worst[2]:.3f}° (target {TARGET_DEG}°): {'within' if ok else 'OUTSIDE'} the targets"
    )
    return 0


def main(args: argparse.Namespace | None = None) -> int:
    return run(quick=quick_flag(args))


if __name__ == "__main__":
    raise SystemExit(script(__doc__, main))
