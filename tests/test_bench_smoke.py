"""``mowerd bench accuracy --quick`` runs end to end and prints its tables."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np


def test_bench_accuracy_quick_prints_the_tables(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "mowerd", "bench", "accuracy", "--quick", "--log-level", "WARNING",
         "--plots", str(tmp_path)],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "Table I/III" in out.stdout and "Recall" in out.stdout and "False obstacles" in out.stdout
    rows = [line for line in out.stdout.splitlines() if line.strip().startswith(("1.342", "5.138", "10.556"))]
    assert len(rows) == 6  # the host path's table and the on-device depth's (emulated)
    assert "on-device depth (emulated StereoDepth" in out.stdout and "Luxonis %" in out.stdout
    # the plot of the error against distance, with the paper's curve, is saved next to the table
    plot = tmp_path / "accuracy-distance-error.png"
    assert f"plot: {plot}" in out.stdout
    img = cv2.imread(str(plot))
    assert img is not None and img.shape[0] > 300 and img.shape[1] > 500


def test_bench_speed_quick_saves_the_latency_histogram(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "mowerd", "bench", "speed", "--quick", "--log-level", "WARNING", "--plots", str(tmp_path)],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    plot = tmp_path / "speed-latency.png"
    assert f"plot: {plot}" in out.stdout and "median ms" in out.stdout
    # the whole replay against the plain-paper pipeline, a row each with its ratios
    for row in ("plain paper, no detector", "plain paper + SSD after the stereo", "mowerd replay, detector ssd",
                "mowerd replay, detector none"):
        line = next(ln for ln in out.stdout.splitlines() if ln.strip().startswith(row))
        assert len([float(v) for v in line.split("|")[1:]]) == 3, line
    img = cv2.imread(str(plot))
    assert img is not None and img.shape[0] > 300
    # two histograms (with and without the SSD) in matplotlib's first two colours, 55 % over white (BGR)
    for rgb in ((31, 119, 180), (255, 127, 14)):
        bgr = [255 - 0.55 * (255 - c) for c in reversed(rgb)]
        assert np.all(np.abs(img.astype(float) - bgr) < 8, axis=-1).sum() > 100, rgb


def test_bench_field_quick_prints_both_splits_and_a_verdict_on_the_held_out_seeds() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "mowerd", "bench", "field", "--quick", "--log-level", "WARNING"],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "tuning (median/max)" in out.stdout and "held-out (median/max)" in out.stdout
    families = [line.split()[:2] for line in out.stdout.splitlines() if line.strip().startswith("field_")]
    assert ["field_ladder", "tuning"] in families and ["field_garden", "held-out"] in families
    verdict = [line for line in out.stdout.splitlines() if line.startswith("held-out: ")]
    assert verdict in (["held-out: PASS"], ["held-out: FAIL"])


def test_bench_priority_quick_compares_the_detector_thread_priorities() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "mowerd", "bench", "priority", "--quick", "--log-level", "WARNING"],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [line.split("|") for line in out.stdout.splitlines() if line.strip().startswith(("idle", "CPU hog"))]
    # a row per condition and value (0, the default 5, 10), each with its times and SGBM alone's
    assert [r[0].split()[-1] for r in rows] == ["0", "5", "10"] * 2, out.stdout
    for r in rows:
        ready_p50, ready_p99 = (float(v) for v in r[1].split("/"))
        end_p50, end_p99 = (float(v) for v in r[3].split("/"))
        assert 0 < ready_p50 <= ready_p99 and 0 < end_p50 <= end_p99 and ready_p50 <= end_p50 and float(r[4]) > 0
