"""``make demo``: the daemon on the synthetic demo recording, talking MAVLink to a simulated controller.

    python -m mowerd.demo --recording var/demo-recording [--frames 30] [--json]

The recording is rendered into a temporary sibling folder and renamed into
place when complete, so an interrupted demo never leaves a half recording
that would be reused.  Then a pair of pseudo-terminals is wired as a null-modem
cable: the mock motor controller (``firmware_bridge.mock_controller``) listens
on one end, ``mowerd run --camera replay:RECORDING --serial <other end>`` runs
on the other; one readable line per frame is printed, then what the controller
received and did (including its fail-safe once the daemon has exited).
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import sys
from pathlib import Path

from camera.replay import ReplaySource
from camera.synthetic import write_recording

log = logging.getLogger("mowerd.demo")

DEMO_SCENE = "demo"
#: 30 frames = 3 s of driving at 10 fps: the mower gets 1.2 m closer to the obstacles
DEMO_FRAMES = 30


def ensure_recording(path: str | os.PathLike[str], scene: str = DEMO_SCENE, frames: int = DEMO_FRAMES,
                     seed: int = 0) -> Path:
    """Return ``path``, rendering the scene's recording there first if the folder is missing or empty."""
    out = Path(path)
    if out.is_dir() and any(out.iterdir()):
        log.info("reusing the recording in %s", out)
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    log.info("rendering %d frames of the synthetic '%s' scene into %s", frames, scene, out)
    try:
        write_recording(str(tmp), scene, frames, seed)
        if out.is_dir():
            out.rmdir()  # empty (checked above)
        os.replace(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def _say(text: str) -> None:
    """The demo's output: stdout, flushed (the logs go to stderr)."""
    sys.stdout.write(text + "\n")
    sys.stdout.flush()


def _frame_line(obj: dict[str, object]) -> str:
    obstacles = obj["obstacles"]
    assert isinstance(obstacles, list)
    parts = [f"{o['distance_m']:.2f} m at {o['bearing_deg']:+.1f} deg ({o['width_m']:.2f} x {o['height_m']:.2f} m"
             f"{', pedestrian' if o['pedestrian'] else ''})" for o in obstacles]
    stop = "  STOP" if obj["stop"] else ""
    return f"frame {obj['frame']:3d}: {len(obstacles)} obstacles{stop}  " + "; ".join(parts)


def run(recording: str, frames: int = DEMO_FRAMES, as_json: bool = False, config_path: str | None = None) -> int:
    import json
    import subprocess
    import tempfile
    import time

    from firmware_bridge.mock_controller import MockController
    from firmware_bridge.null_modem import NullModem

    path = ensure_recording(recording, frames=frames)
    ReplaySource(path).validate(full=True)
    with tempfile.TemporaryDirectory(prefix="mowerd-demo-") as tmp, NullModem(tmp) as cable:
        with MockController(cable.port_a) as controller:
            log.info("mock controller on %s, daemon on %s", cable.port_a, cable.port_b)
            cmd = [sys.executable, "-m", "mowerd", "run", "--camera", f"replay:{path}", "--serial", cable.port_b,
                   "--json"]
            if config_path:
                cmd += ["--config", config_path]
            with subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) as daemon:
                assert daemon.stdout is not None
                for line in daemon.stdout:
                    _say(line.rstrip() if as_json else _frame_line(json.loads(line)))
            # the daemon is gone: within the perception timeout the controller stops the blades by itself
            time.sleep(controller.perception_timeout_s + 0.3)
            seen = controller.snapshot()
    _say(f"\nmowerd run exited with status {daemon.returncode}")
    _say("the motor controller received:")
    for kind, count in sorted(seen["received"].items()):
        _say(f"  {kind:<26} {count:5d}")
    _say(f"  garbage bytes {seen['garbage_bytes']}, unknown messages {seen['unknown_messages']}")
    _say("what it did:")
    for event in seen["events"]:
        _say(f"  {event}")
    _say(f"final state: mode {seen['mode']}, blades {'on' if seen['blades_on'] else 'off'}")
    return int(daemon.returncode != 0)


def main(args: argparse.Namespace) -> int:
    """``mowerd demo`` (sub-command of ``mowerd.cli``, which handles logging and errors)."""
    return run(args.recording, args.frames or DEMO_FRAMES, args.json, args.config)


if __name__ == "__main__":
    from mowerd.cli import main as cli_main

    sys.exit(cli_main(["demo", *sys.argv[1:]]))
