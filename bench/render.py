"""Speed of the synthetic renderer and of the recording round trip.

    .venv/bin/python -m bench.render [--quick]

Prints, per resolution and super-sampling, the median and p99 milliseconds of
``camera.synthetic.render`` (both views, ground truth included) for the demo
scene, and the cost of writing and reading one frame of a recording.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from collections.abc import Callable, Sequence

import numpy as np

from camera.frames import Calibration
from camera.recording import RecordingWriter
from camera.replay import ReplaySource
from camera.synthetic import SCENARIOS, oakd_calibration, render


def _time(fn: Callable[[], object], repeats: int) -> list[float]:
    fn()  # warm-up: textures, mip pyramids, ray grids
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t) * 1e3)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.render", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 10
    scene = SCENARIOS["demo"].scene_at(0, 10.0, 0)
    print(f"{'resolution':>12} {'supersample':>11} {'median ms':>10} {'p99 ms':>8}")
    for width, height in ((640, 400), (1280, 800)):
        cal = oakd_calibration(width, height)
        for s in (1, 2):
            if args.quick and width > 640 and s > 1:
                continue
            def once(cal: Calibration = cal, s: int = s) -> object:
                return render(scene, cal, supersample=s)

            ms = _time(once, repeats)
            print(f"{width:>6}x{height:<5} {s:>11} {np.median(ms):>10.1f} {np.percentile(ms, 99):>8.1f}")

    cal = oakd_calibration()
    frame = render(scene, cal)
    with tempfile.TemporaryDirectory() as tmp:
        writer = RecordingWriter(f"{tmp}/rec", cal)
        stamps = iter(range(10**6))
        write_ms = _time(lambda: writer.write(dataclasses.replace(frame, timestamp_ns=next(stamps))), repeats)
        writer.close()
        src = ReplaySource(f"{tmp}/rec", loop=True)
        n = len(src)
        t = time.perf_counter()
        src.validate()
        validate_ms = (time.perf_counter() - t) * 1e3 / n
        read_ms = _time(src.read, repeats)
    print()
    print(f"{'recording (640x400 pair)':<28} {'median ms':>10}")
    print(f"{'write (2 PNGs + csv row)':<28} {np.median(write_ms):>10.1f}")
    print(f"{'validate (headers + CRCs)':<28} {validate_ms:>10.2f}")
    print(f"{'read (decode 2 PNGs)':<28} {np.median(read_ms):>10.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
