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
    rows = [ln for ln in out.splitlines()
            if ln.strip().startswith(("idle", "CPU hog on 1 core", "10 fps, ", "hog, Nice="))]
    # the four conditions (unpaced and at the camera's 10 fps, idle and with the hog) in tables 1 and 2,
    # and the two with the hog and the daemon at the systemd unit's Nice= where this user may set it
    niced = [ln for ln in rows if "Nice=-10" in ln]
    assert len(niced) == 4 or "needs CAP_SYS_NICE: not measured" in out, out
    assert len(rows) == 8 + len(niced), out
    paced = [ln for ln in rows if ln.strip().startswith("10 fps, ")]
    assert len(paced) == 4 + len(niced) // 2 and int(re.split(r"\s{2,}", paced[0].strip())[1]) > 0, out
    assert re.search(r"^\s+depth\s+\d", out, re.MULTILINE)  # the per-stage split
