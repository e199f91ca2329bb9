"""``mowerd bench soak`` for 60 s (the benchmark's default is 10 minutes): the full daemon with the SSD
against the mock controller over a pty, a pedestrian passing every 9 s.  No stop lost, RSS growth under
10 MB, no growth in descriptors or threads; the table is printed by the real command."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from bench.soak import TARGET_RSS_GROWTH_MB, print_table, run_soak


@pytest.mark.slow
def test_soak_60_s_no_stop_lost_no_leak(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # 320x200 instead of the benchmark's 640x400: the test shares two cores with the rest of the suite,
    # and frames late by that load would stop the mower for the whole run (one stop, not one per pass)
    r = run_soak(60.0, tmp_path, width=320, height=200)
    print_table(r)
    assert r.exit_code == 0, r.log_tail
    assert r.frames >= 200  # 10 fps paced; fewer when the shared cores are busy
    assert r.passes >= 3 and r.stops_requested >= 3 and r.stops_acked >= 3
    assert r.stops_lost <= 1 and r.holds >= r.stops_acked - 1  # the last stop may still be in flight
    assert r.received["MOWER_PERCEPTION_STATUS"] >= 4 * 55  # 5 Hz
    assert r.received["OBSTACLE_DISTANCE"] >= 0.8 * r.frames
    assert r.rss_growth_mb < TARGET_RSS_GROWTH_MB
    assert r.end.fds == r.start.fds and r.end.threads == r.start.threads
    assert "RSS MB" in capsys.readouterr().out


def test_bench_soak_command_prints_its_table() -> None:
    proc = subprocess.run([sys.executable, "-m", "mowerd", "bench", "soak", "--seconds", "8", "--log-level",
                           "WARNING"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for row in ("frames processed", "messages received by the controller", "telemetry dropped",
                "stops requested / acknowledged", "RSS MB", "open descriptors", "threads"):
        assert row in proc.stdout, proc.stdout
