"""``mowerd bench accuracy --quick`` runs end to end and prints its tables."""

from __future__ import annotations

import subprocess
import sys


def test_bench_accuracy_quick_prints_the_tables() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "mowerd", "bench", "accuracy", "--quick", "--log-level", "WARNING"],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "Table I/III" in out.stdout and "Recall" in out.stdout and "False obstacles" in out.stdout
    rows = [line for line in out.stdout.splitlines() if line.strip().startswith(("1.342", "5.138", "10.556"))]
    assert len(rows) == 3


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
