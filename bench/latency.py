"""The latency tail on the wire: the daemon (production defaults, SSD, 640x400) over a pty null modem.

``mowerd bench latency [--frames N] [--quick]`` (default 1000 per condition; ``--quick``: 60 at 320x200) prints, idle and with a CPU hog on one
core (a busy-looping process):

1. frame arrival (the source hands the frame to the daemon) -> its OBSTACLE_DISTANCE decoded at the far
   end of the pty: p50 / p99 / max, and the frames whose telemetry was not sent (later than
   ``service.max_latency_ms``: the status says late instead);
2. a person's first frame (the pedestrian enters the view) -> the stop command decoded at the far end;
3. the per-stage split (median / p99 of ``FrameResult.stage_ms``);
4. OpenCV SGBM alone (the pipeline's matcher on the same frames, same condition) as the reference, and the
   ratio frame-to-wire p99 / SGBM median (target <= 2).

Each condition runs twice: with frames as fast as the daemon takes them (a replay without pacing: the
daemon never idles, each frame's work overlaps the decoding of the next), and paced at the camera's rate
(``camera.fps``, 10: as the OAK-D delivers them on the mower, decoded beforehand, so no PNG decoding runs
beside the daemon; a frame's arrival is when the camera would have delivered it, and when the daemon
falls a whole period behind, the frames it missed are dropped, as the device's newest-frame output queue
drops them).  Either way the latency is the daemon's, not a frame period's.  The far end acknowledges
every stop command, and ``stop.resume_after_s`` is 1 s so each pass of the pedestrian is one stop (the
recording has 4 s of empty lawn between passes).  The hog's two conditions run again with every thread of
the daemon at the systemd unit's ``Nice=`` (``systemd/mowerd.service``; where this user may set it), the
hog at the default priority: the mower's daemon beside another program.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench import quick_flag
from bench.recordings import write_person_passing
from camera.frames import StereoFrame
from camera.replay import ReplaySource
from camera.source import FrameSource
from firmware_bridge.null_modem import NullModem
from firmware_bridge.peer import CablePeer
from mowerd.config import Config
from mowerd.daemon import Daemon
from perception.depth import StereoDepth
from perception.result import FrameResult

CLEAR_FRAMES, PERSON_FRAMES = 40, 10
#: the targets of issue 11
TARGET_WIRE_P99_X_SGBM = 2.0
TARGET_STOP_P99_MS = 150.0


class ArrivalSource(FrameSource):
    """A recording replayed in a loop; notes when each frame was handed over (by its timestamp).  With
    ``period_s`` the frames come at that period (a camera): a frame's arrival is its due time, and the
    frames whose successor is due already are skipped (``skipped``); they are decoded once, beforehand,
    and handed over as fresh copies, as a camera's frames arrive (no PNG decoding beside the daemon)."""

    def __init__(self, recording: Path, frames: int, period_s: float = 0.0) -> None:
        self.replay = ReplaySource(str(recording), loop=True)
        self.calibration = self.replay.calibration
        self.limit = frames
        self.period_s = period_s
        self.arrivals: dict[int, float] = {}
        #: arrival times of the frames where the pedestrian enters the view
        self.person_first: list[float] = []
        self.skipped = 0
        self._loop_frames = len(self.replay)
        self._due: float | None = None
        self._decoded: list[StereoFrame] = []
        self._span_ns = 0  # the decoded loop's length in time (its frames' span and one period)
        if period_s > 0:
            with ReplaySource(str(recording)) as once:
                self._decoded = list(once)
            ts = [f.timestamp_ns for f in self._decoded]
            self._span_ns = ts[-1] - ts[0] + (ts[1] - ts[0] if len(ts) > 1 else 1)
        self._taken = 0

    def _enters(self, frame: StereoFrame) -> bool:
        """Is this the frame where the pedestrian enters the view?"""
        return frame.index % self._loop_frames == CLEAR_FRAMES

    def _take(self) -> StereoFrame:
        """The recording's next frame (looped): decoded now, or a copy of the one decoded beforehand."""
        if not self._decoded:
            frame = self.replay.read()
            assert frame is not None
            return frame
        loops, i = divmod(self._taken, len(self._decoded))
        self._taken += 1
        f = self._decoded[i]
        return dataclasses.replace(
            f, index=f.index + loops * len(self._decoded), timestamp_ns=f.timestamp_ns + loops * self._span_ns,
            left=f.left.copy(), right=None if f.right is None else f.right.copy(),
            color=None if f.color is None else f.color.copy())

    @classmethod
    def from_spec(cls, arg: str, config: Any = None) -> ArrivalSource:
        raise NotImplementedError("built by the benchmark")

    def read(self, timeout_s: float | None = None) -> StereoFrame | None:
        if len(self.arrivals) >= self.limit:
            return None
        frame = self._take()
        now = time.monotonic()
        person = self._enters(frame)
        if self.period_s > 0:
            due = now if self._due is None else self._due
            while due + self.period_s <= now:  # the camera's newest frame replaced this one
                self.skipped += 1
                if person:  # the pedestrian entered the view in a frame the daemon never got
                    self.person_first.append(due)
                frame = self._take()
                person = self._enters(frame)
                due += self.period_s
            if due > now:
                time.sleep(due - now)
            self._due, now = due + self.period_s, due
        self.arrivals[frame.timestamp_ns // 1000] = now
        if person:
            self.person_first.append(now)
        return frame

    def close(self) -> None:
        self.replay.close()


@dataclass
class Condition:
    name: str
    wire_ms: list[float] = field(default_factory=list)
    unsent: int = 0
    stop_ms: list[float] = field(default_factory=list)
    passes: int = 0
    stages: dict[str, list[float]] = field(default_factory=dict)
    sgbm_ms: list[float] = field(default_factory=list)
    frames: int = 0
    #: frames a paced camera delivered while the daemon was still busy a whole period later (dropped)
    skipped: int = 0


def _pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def _acknowledge(peer: CablePeer, stop: threading.Event) -> None:
    """The far end as a controller: acknowledge every COMMAND_LONG."""
    done = 0
    d = peer.codec.dialect
    while not stop.is_set():
        cmds = peer.of_type("COMMAND_LONG")
        for cmd in cmds[done:]:
            peer.write(peer.codec.pack(peer.codec.mav.command_ack_encode(
                int(cmd.command), d.MAV_RESULT_ACCEPTED, 0, 0, cmd.get_srcSystem(), cmd.get_srcComponent())))
        done = len(cmds)
        time.sleep(0.005)


def measure(name: str, recording: Path, frames: int, root: Path, paced: bool = False) -> Condition:
    cond = Condition(name)
    cfg = Config()
    cfg.stop.resume_after_s = 1.0
    source = ArrivalSource(recording, frames, 1.0 / cfg.camera.fps if paced and cfg.camera.fps > 0 else 0.0)
    with NullModem(root / f"dev-{name}") as modem:
        cfg.link.serial = modem.port_b
        peer = CablePeer(modem.port_a)
        stop = threading.Event()
        acker = threading.Thread(target=_acknowledge, args=(peer, stop), daemon=True)
        acker.start()

        def on_frame(result: FrameResult) -> None:
            for stage, ms in result.stage_ms.items():
                cond.stages.setdefault(stage, []).append(ms)

        daemon = Daemon(cfg, source=source, on_frame=on_frame)
        daemon.run()
        time.sleep(0.3)
        stop.set()
        acker.join()
        peer.close()
    cond.frames, cond.skipped = daemon.frames, source.skipped
    warm = sorted(source.arrivals.values())[5] if len(source.arrivals) > 5 else 0.0  # skip the warm-up
    sent = {m.time_usec: t for t, m in peer.arrivals("OBSTACLE_DISTANCE")}
    for usec, arrived in source.arrivals.items():
        if arrived < warm:
            continue
        if usec in sent:
            cond.wire_ms.append((sent[usec] - arrived) * 1e3)
        else:
            cond.unsent += 1
    commands = [t for t, _ in peer.arrivals("COMMAND_LONG")]
    for first in source.person_first:
        after = [t for t in commands if t >= first]
        cond.passes += 1
        if after and after[0] - first < 2.0:
            cond.stop_ms.append((after[0] - first) * 1e3)
    # the reference: the pipeline's own SGBM matcher alone on the same frames, same condition
    stereo = StereoDepth(cfg.depth, source.calibration)
    replay = ReplaySource(str(recording))
    for frame in list(replay)[: min(100, frames)]:
        right = frame.right_gray
        assert right is not None
        t0 = time.perf_counter()
        stereo.matcher().compute(frame.left_gray, right)
        cond.sgbm_ms.append((time.perf_counter() - t0) * 1e3)
    return cond


def cpu_hog() -> subprocess.Popen[bytes]:
    """A busy loop pinned to one core (the last one)."""
    code = "import os\ntry:\n os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})\nexcept OSError:\n pass\nwhile True:\n pass\n"
    return subprocess.Popen([sys.executable, "-c", code])


#: the systemd unit the daemon runs under on the mower (its Nice= is measured too)
UNIT = Path(__file__).resolve().parents[1] / "systemd" / "mowerd.service"


def unit_nice(unit: Path = UNIT) -> int | None:
    """The ``Nice=`` of the systemd unit (None when the unit or the setting is missing)."""
    try:
        text = unit.read_text()
    except OSError:
        return None
    found = re.search(r"^\s*Nice\s*=\s*(-?\d+)\s*$", text, re.MULTILINE)
    return int(found.group(1)) if found else None


def _renice_process(nice: int) -> None:
    """Every thread of this process at ``nice`` (systemd's ``Nice=`` starts them all there; the threads
    started later inherit it); PermissionError without CAP_SYS_NICE for a negative value."""
    for tid in os.listdir("/proc/self/task"):
        with contextlib.suppress(ProcessLookupError):  # a thread that ended meanwhile
            os.setpriority(os.PRIO_PROCESS, int(tid), nice)


def run(frames: int, root: Path, size: tuple[int, int] = (640, 400)) -> tuple[list[Condition], str | None]:
    """The conditions' figures, and why the unit's priority was not measured (None when it was)."""
    recording = root / "passing"
    write_person_passing(recording, *size, clear=CLEAR_FRAMES, person=PERSON_FRAMES)
    fps = Config().camera.fps
    results = [measure("idle", recording, frames, root), measure(f"{fps:g} fps, idle", recording, frames, root, True)]
    nice, skipped = unit_nice(), None
    hog = cpu_hog()
    try:
        results.append(measure("CPU hog on 1 core", recording, frames, root))
        results.append(measure(f"{fps:g} fps, CPU hog", recording, frames, root, True))
        if nice is None:
            skipped = f"{UNIT} sets no Nice="
        else:
            # the daemon as the unit runs it, the hog (another program) at the default priority
            try:
                _renice_process(nice)
            except PermissionError:
                _renice_process(0)  # the threads it reached, if any (raising the value is always allowed)
                skipped = f"Nice={nice} (the unit's) needs CAP_SYS_NICE: not measured"
            else:
                try:
                    results.append(measure(f"hog, Nice={nice}", recording, frames, root))
                    results.append(measure(f"{fps:g} fps, hog, Nice={nice}", recording, frames, root, True))
                finally:
                    _renice_process(0)
    finally:
        hog.kill()
        hog.wait()
    return results, skipped


def print_tables(results: list[Condition], size: tuple[int, int] = (640, 400)) -> None:
    print(f"Latency on the wire: mowerd daemon (SSD, {size[0]}x{size[1]}, defaults) -> pty null modem -> pymavlink parser; "
          f"{os.cpu_count()} cores")
    print(f"\n1. frame arrival -> its OBSTACLE_DISTANCE decoded, ms (target p99 <= {TARGET_WIRE_P99_X_SGBM:g}x SGBM "
          "alone's median)")
    print(f"   {'condition':<22} {'frames':>6} {'p50':>7} {'p99':>7} {'max':>7} {'not sent (late)':>16} "
          f"{'SGBM alone p50':>15} {'p99 / SGBM':>11} {'dropped by camera':>18}")
    for c in results:
        sgbm = statistics.median(c.sgbm_ms) if c.sgbm_ms else float("nan")
        print(f"   {c.name:<22} {len(c.wire_ms):>6} {_pct(c.wire_ms, .5):>7.1f} {_pct(c.wire_ms, .99):>7.1f} "
              f"{max(c.wire_ms, default=float('nan')):>7.1f} {c.unsent:>16} {sgbm:>15.1f} "
              f"{_pct(c.wire_ms, .99) / sgbm:>11.2f} {c.skipped:>18}")
    print(f"\n2. the pedestrian's first frame -> the stop command decoded, ms (target p99 <= {TARGET_STOP_P99_MS:g} "
          "under the hog)")
    print(f"   {'condition':<22} {'passes':>6} {'stops':>6} {'p50':>7} {'p99':>7} {'max':>7}")
    for c in results:
        print(f"   {c.name:<22} {c.passes:>6} {len(c.stop_ms):>6} {_pct(c.stop_ms, .5):>7.1f} "
              f"{_pct(c.stop_ms, .99):>7.1f} {max(c.stop_ms, default=float('nan')):>7.1f}")
    print("\n3. per stage, ms (median / p99)")
    stages = sorted({s for c in results for s in c.stages}, key=lambda s: -statistics.median(results[0].stages.get(s, [0])))
    print(f"   {'stage':<14} " + " ".join(f"{c.name:>24}" for c in results))
    for s in stages:
        cells = []
        for c in results:
            v = c.stages.get(s, [])
            cells.append(f"{_pct(v, .5):>12.1f} / {_pct(v, .99):>9.1f}" if v else f"{'':>24}")
        print(f"   {s:<14} " + " ".join(cells))


def main(args: argparse.Namespace | None = None) -> int:
    quick = quick_flag(args)
    frames = int(getattr(args, "frames", None) or (60 if quick else 1000))
    size = (320, 200) if quick else (640, 400)  # --quick: a smoke run
    with tempfile.TemporaryDirectory(prefix="mowerd-latency-") as tmp:
        results, skipped = run(frames, Path(tmp), size)
    print_tables(results, size)
    if skipped:
        print(f"\n(the daemon at the systemd unit's priority: {skipped})")
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description="the latency tail on the wire")
    p.add_argument("--frames", type=int)
    p.add_argument("--quick", action="store_true")
    sys.exit(main(p.parse_args()))
