"""Soak: the full daemon (``mowerd run``, production defaults: the SSD, 640x400) against the mock motor
controller over a pseudo-terminal null modem, replaying a recording in a loop in which a pedestrian passes
every ~9 s, for ``--seconds`` (default 600).

``mowerd bench soak [--seconds N]`` prints one table: frames processed, messages the controller received,
telemetry dropped, stops (pedestrian passes) expected, stop commands sent, stops acknowledged (the
controller switched to HOLD), and the daemon process's RSS, open descriptors and threads at the start
(after the first pass, once the allocator and the ONNX session are warm) and at the end.  Targets: no stop
lost, RSS growth < 10 MB, no growth in descriptors or threads.  ``stop.auto_resume`` is on (the one
change from the defaults): each pass must end in a resume for the next pass to be a new stop.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from bench.recordings import write_person_passing
from firmware_bridge.mock_controller import MODE_HOLD, MockController
from firmware_bridge.null_modem import NullModem

#: the recording: 4 s of empty lawn, the pedestrian for 1 s, 4 s of empty lawn (the stop holds 3 s after
#: the last sighting, the resume 3 s after that: the resume lands in the next pass's empty lawn)
CLEAR_FRAMES, PERSON_FRAMES = 40, 10
FPS = 10.0
TARGET_RSS_GROWTH_MB = 10.0


@dataclass
class Usage:
    rss_mb: float
    fds: int
    threads: int


def usage(pid: int) -> Usage:
    """RSS, open descriptors and threads of a process, from /proc."""
    status = Path(f"/proc/{pid}/status").read_text()
    rss_kb = int(re.search(r"^VmRSS:\s+(\d+)", status, re.MULTILINE).group(1))  # type: ignore[union-attr]
    threads = int(re.search(r"^Threads:\s+(\d+)", status, re.MULTILINE).group(1))  # type: ignore[union-attr]
    return Usage(rss_kb / 1024.0, len(os.listdir(f"/proc/{pid}/fd")), threads)


@dataclass
class SoakResult:
    seconds: float
    frames: int
    received: dict[str, int]
    dropped_telemetry: int
    passes: int
    stops_requested: int
    stop_commands: int
    stops_acked: int
    holds: int
    start: Usage
    end: Usage
    exit_code: int
    size: tuple[int, int] = (640, 400)
    log_tail: list[str] = field(default_factory=list)

    @property
    def rss_growth_mb(self) -> float:
        return self.end.rss_mb - self.start.rss_mb

    @property
    def stops_lost(self) -> int:
        """Stops requested that the controller never acknowledged (one may still be in flight at the end)."""
        return max(0, self.stops_requested - self.stops_acked)


def run_soak(seconds: float, root: Path, width: int = 640, height: int = 400, log_level: str = "INFO") -> SoakResult:
    recording = root / "passing"
    write_person_passing(recording, width, height, clear=CLEAR_FRAMES, person=PERSON_FRAMES)
    loop_s = (2 * CLEAR_FRAMES + PERSON_FRAMES) / FPS
    env = {k: v for k, v in os.environ.items() if not k.startswith("MOWERD_")}
    env.update({"MOWERD_STOP_AUTO_RESUME": "true", "PYTHONUNBUFFERED": "1"})
    with NullModem(root / "dev") as modem, MockController(modem.port_a) as ctl:
        proc = subprocess.Popen(
            [sys.executable, "-m", "mowerd", "run", "--camera", f"replay:{recording}", "--serial", modem.port_b,
             "--fps", f"{FPS:g}", "--loop", "--log-level", log_level],
            stderr=subprocess.PIPE, text=True, env=env,
        )
        lines: list[str] = []
        assert proc.stderr is not None
        reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)  # type: ignore[arg-type]
        reader.start()
        holds = 0
        last_mode = ctl.state.mode
        t0 = time.monotonic()
        start: Usage | None = None
        deadline = t0 + seconds
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
            mode = ctl.state.mode
            if mode != last_mode and mode == MODE_HOLD:
                holds += 1
            last_mode = mode
            if start is None and time.monotonic() - t0 >= min(loop_s, seconds / 3):
                start = usage(proc.pid)
        end = usage(proc.pid) if proc.poll() is None else Usage(0, 0, 0)
        started = start or end
        elapsed = time.monotonic() - t0
        proc.terminate()
        code = proc.wait(timeout=10)
        reader.join(timeout=5)
        received = dict(ctl.state.received)
        commands = len(ctl.state.commands)
        last_status = ctl.state.last.get("MOWER_PERCEPTION_STATUS")
    text = "".join(lines)
    dropped = re.search(r"(\d+) telemetry dropped", text)
    frames = re.search(r"stopped after (\d+) frames", text)
    n_frames = int(frames.group(1)) if frames else int(getattr(last_status, "frames", 0))
    # the passes the daemon saw whole: a pass's pedestrian enters CLEAR_FRAMES into each loop
    loop_frames = 2 * CLEAR_FRAMES + PERSON_FRAMES
    passes = n_frames // loop_frames + (1 if n_frames % loop_frames > CLEAR_FRAMES + 2 else 0)
    return SoakResult(
        seconds=elapsed, frames=n_frames, received=received,
        dropped_telemetry=int(dropped.group(1)) if dropped else -1, passes=passes,
        stops_requested=text.count("stop requested: sending MAV_CMD_DO_SET_MODE custom mode 4"),
        stop_commands=commands, stops_acked=text.count("controller acknowledged the stop"), holds=holds,
        start=started, end=end, exit_code=code, size=(width, height), log_tail=lines[-5:],
    )


def print_table(r: SoakResult) -> None:
    print(f"Soak: mowerd run (SSD, {r.size[0]}x{r.size[1]}, {FPS:g} fps, auto_resume) against the mock controller over a pty, "
          f"{r.seconds:.0f} s")
    print(f"   {'frames processed':<34} {r.frames}")
    total = sum(r.received.values())
    kinds = ", ".join(f"{k} {v}" for k, v in sorted(r.received.items()))
    print(f"   {'messages received by the controller':<34} {total} ({kinds})")
    print(f"   {'telemetry dropped':<34} {r.dropped_telemetry}")
    print(f"   {'pedestrian passes':<34} {r.passes}")
    print(f"   {'stops requested / acknowledged':<34} {r.stops_requested} / {r.stops_acked}"
          f" (HOLD entered {r.holds}x, {r.stop_commands} stop/resume commands received)")
    print(f"   {'stops lost':<34} {r.stops_lost}")
    print(f"   {'':<34} {'start':>10} {'end':>10} {'growth':>10} target")
    print(f"   {'RSS MB':<34} {r.start.rss_mb:>10.1f} {r.end.rss_mb:>10.1f} {r.rss_growth_mb:>+10.1f} "
          f"< {TARGET_RSS_GROWTH_MB:g}")
    print(f"   {'open descriptors':<34} {r.start.fds:>10} {r.end.fds:>10} {r.end.fds - r.start.fds:>+10} 0")
    print(f"   {'threads':<34} {r.start.threads:>10} {r.end.threads:>10} {r.end.threads - r.start.threads:>+10} 0")
    print(f"   exit status {r.exit_code}")


def main(args: argparse.Namespace | None = None) -> int:
    seconds = float(getattr(args, "seconds", None) or 600.0)
    with tempfile.TemporaryDirectory(prefix="mowerd-soak-") as tmp:
        result = run_soak(seconds, Path(tmp))
    print_table(result)
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description="soak the daemon against the mock controller")
    p.add_argument("--seconds", type=float, default=600.0)
    sys.exit(main(p.parse_args()))
