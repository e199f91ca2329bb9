"""``make demo``: generate (or reuse) the synthetic demo recording and run the perception on it.

    python -m mowerd.demo --recording var/demo-recording [--frames 30] [--json]

The recording is rendered into a temporary sibling folder and renamed into
place when complete, so an interrupted demo never leaves a half recording
that would be reused.  Then every frame goes through the same code as
``mowerd replay`` and one readable line per frame is printed.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from camera.replay import ReplaySource
from camera.synthetic import write_recording
from mowerd.errors import MowerdError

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


def run(recording: str, frames: int = DEMO_FRAMES, as_json: bool = False, config_path: str | None = None) -> int:
    from mowerd.config_loader import load_config
    from mowerd.replay_cmd import run_replay, summarize
    from perception.pipeline import Perception

    path = ensure_recording(recording, frames=frames)
    config = load_config(config_path)
    source = ReplaySource(path)
    source.validate(full=True)
    perception = Perception(config, source.calibration)
    with source:
        results = run_replay(source, perception.process, sys.stdout, as_json=as_json)
    log.info("%s: %s", path, summarize(results))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mowerd.demo", description=__doc__.splitlines()[0])
    parser.add_argument("--recording", default="var/demo-recording", metavar="DIR")
    parser.add_argument("--frames", type=int, default=DEMO_FRAMES, help="frames to render when generating")
    parser.add_argument("--json", action="store_true", help="print the JSON objects instead of readable lines")
    parser.add_argument("--config", metavar="FILE")
    parser.add_argument("--log-level", default="INFO", metavar="LEVEL")
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=getattr(logging, args.log_level.upper(), logging.INFO),
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    try:
        return run(args.recording, args.frames, args.json, args.config)
    except MowerdError as exc:
        sys.stderr.write(f"mowerd demo: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
