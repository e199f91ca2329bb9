"""``mowerd bench latency --quick`` runs end to end over a real pty and prints its tables."""

from __future__ import annotations

import re
import subprocess
import sys


def test_bench_latency_quick_prints_the_tables() -> None:
    proc = subprocess.run([sys.executable, "-m", "mowerd", "bench", "latency", "--quick", "--log-level", "ERROR"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout
    assert "frame arrival -> its OBSTACLE_DISTANCE decoded" in out and "stop command decoded" in out
    rows = [ln for ln in out.splitlines() if ln.strip().startswith(("idle", "CPU hog on 1 core", "10 fps, "))]
    assert len(rows) == 8, out  # the four conditions (unpaced and at the camera's 10 fps) in tables 1 and 2
    paced = [ln for ln in rows if ln.strip().startswith("10 fps, ")]
    assert len(paced) == 4 and int(re.split(r"\s{2,}", paced[0].strip())[1]) > 0, out
    wire = re.split(r"\s{2,}", rows[0].strip())
    assert int(wire[1]) > 0 and float(wire[2]) > 0  # frames on the wire, a p50
    assert re.search(r"^\s+depth\s+\d", out, re.MULTILINE)  # the per-stage split
