"""The ``mowerd`` command line.

Each sub-command lives in its own module and is imported only when used.  A
``MowerdError`` becomes one line on stderr and exit status 2; nothing a user
can cause ends in a traceback.
"""

from __future__ import annotations

import argparse
import io
import logging
import os
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn, TextIO

from mowerd import __version__
from mowerd.bench_cmd import BENCHMARKS
from mowerd.errors import MowerdError
from mowerd.lazy_import import load

log = logging.getLogger("mowerd")

#: sub-command -> "module:function"; each function takes the parsed args and returns an exit code
COMMANDS: dict[str, str] = {
    "replay": "mowerd.replay_cmd:main",
    "run": "mowerd.daemon:main",
    "mock-controller": "firmware_bridge.mock_controller:main",
    "record": "mowerd.record_cmd:main",
    "config": "mowerd.config_loader:main",
    "bench": "mowerd.bench_cmd:main",
    "make-recording": "camera.synthetic:main",
    "demo": "mowerd.demo:main",
    "calibrate-mount": "mowerd.calibrate_cmd:main",
}


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="TOML configuration file (default /etc/mowerd/mowerd.toml)")
    p.add_argument("--log-level", metavar="LEVEL", help="DEBUG, INFO, WARNING or ERROR")


def _add_annotate(p: argparse.ArgumentParser) -> None:
    p.add_argument("--annotate", metavar="OUTDIR",
                   help="write one annotated PNG per frame (obstacles, depth, the 72 sectors) into OUTDIR")
    p.add_argument("--video", metavar="FILE.mp4", help="write the annotated frames as a video")


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage block): ``mowerd run: error: ... (see mowerd run --help)``."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def one_line(text: str) -> str:
    """``text`` on one line: characters that end or break a line (newlines, ``\\x1e``, U+2028...) or that a
    terminal would act on are shown escaped, so a value quoted from a user's file cannot split the message."""
    return "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode("ascii") for ch in text)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mowerd", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"mowerd {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("replay", help="run the perception on a recording folder")
    p.add_argument("recording", metavar="RECORDING", help="recording folder (calibration.json, left/, right/)")
    p.add_argument("--json", action="store_true", help="print one JSON object per frame on stdout")
    p.add_argument("--save-depth", metavar="DIR", help="write each frame's depth as 16-bit PNG millimetres")
    _add_annotate(p)
    p.add_argument("--host-stereo", action="store_true",
                   help="match the pair on the host even where the recording holds depth/ (the depth that ran live)")
    _add_common(p)

    p = sub.add_parser("run", help="the daemon: camera -> perception -> MAVLink to the motor controller")
    p.add_argument("--camera", metavar="SOURCE", help="replay:PATH, synthetic:NAME, depthai[:MXID_OR_IP]")
    p.add_argument("--serial", metavar="PORT", help="serial device, pseudo-terminal or pyserial URL")
    p.add_argument("--baud", type=int, metavar="N", help="serial baud rate (default 115200)")
    p.add_argument("--fps", type=float, metavar="N", help="pace replays at N frames per second")
    p.add_argument("--loop", action="store_true", help="replay the recording again and again")
    p.add_argument("--json", action="store_true", help="also print the per-frame JSON objects on stdout")
    p.add_argument("--http", metavar="HOST:PORT",
                   help="serve a read-only live page (localhost; another address needs [http] token_file)")
    _add_annotate(p)
    _add_common(p)

    p = sub.add_parser("mock-controller", help="simulate the motor-controller firmware on a serial port")
    p.add_argument("--serial", metavar="PORT", required=True, help="serial device, pseudo-terminal or URL")
    p.add_argument("--baud", type=int, default=115200, metavar="N")
    p.add_argument("--perception-timeout-ms", type=float, default=500.0, metavar="MS")
    p.add_argument("--duration", type=float, default=0.0, metavar="S", help="exit after S seconds (0 = never)")
    p.add_argument("--log-level", metavar="LEVEL")

    p = sub.add_parser("record", help="record frames from a source in the recording format")
    p.add_argument("--camera", metavar="SOURCE", required=True)
    p.add_argument("--out", metavar="DIR", required=True)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--seconds", type=float, metavar="N")
    g.add_argument("--frames", type=int, metavar="N")
    _add_common(p)

    p = sub.add_parser("config", help="show or check the configuration")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION")
    csub.required = True
    c = csub.add_parser("show", help="print the effective configuration and where each value came from")
    _add_common(c)
    c = csub.add_parser("check", help="validate a configuration file")
    c.add_argument("file", metavar="FILE")
    c.add_argument("--log-level", metavar="LEVEL")

    p = sub.add_parser("bench", help="benchmarks (print tables)")
    p.add_argument("which", choices=sorted(BENCHMARKS))
    p.add_argument("--quick", action="store_true", help="fewer scenes, for a smoke run")
    p.add_argument("--shared", metavar="DIR",
                   help="real, foreign: also the project's shared development material in DIR (e.g. ../shared/data)")
    p.add_argument("--foreign", metavar="DIR",
                   help="field: also report the recordings with a truth.json in DIR (not in the verdict)")
    p.add_argument("--pairs", metavar="DIR",
                   help="real: also every stereo pair in a folder of DIR (left.png, right.png, gt.pfm or gt.png "
                        "with gt_scale.txt); street: the pairs (gt.png, gt_scale.txt and calibration.json)")
    p.add_argument("--plots", metavar="DIR", help="where accuracy and speed save their plots (default var/bench)")
    p.add_argument("--depth", choices=["host", "device"], default="host",
                   help="field: the depth the perception runs on: host SGBM, or the OAK's (emulated StereoDepth)")
    p.add_argument("--seconds", type=float, metavar="N", help="soak: how long to run (default 600)")
    p.add_argument("--frames", type=int, metavar="N", help="latency: frames per condition (default 1000); priority: frames per condition (default 150)")
    p.add_argument("--faults", type=int, metavar="N",
                   help="foreign: also through N cameras drawn by camera.sensor_model.draw_faults and the fixed rig")
    p.add_argument("--log-level", metavar="LEVEL")

    p = sub.add_parser("demo", help="the embedded demo: mock controller + mowerd run on a synthetic recording")
    p.add_argument("--recording", default="var/demo-recording", metavar="DIR",
                   help="recording to replay (rendered first when missing)")
    p.add_argument("--frames", type=int, metavar="N", help="frames to render when generating (default 30)")
    p.add_argument("--json", action="store_true", help="print the JSON objects instead of readable lines")
    _add_common(p)

    p = sub.add_parser("calibrate-mount", help="the camera's height, pitch and roll from a recording of empty lawn")
    p.add_argument("recording", metavar="RECORDING", help="recording folder of an empty lawn")
    p.add_argument("--write-config", metavar="FILE", help="set [camera] mount_* in this TOML file (comments kept)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    _add_common(p)

    p = sub.add_parser("make-recording", help="write a synthetic recording (for demos and tests)")
    p.add_argument("out", metavar="DIR")
    p.add_argument("--scene", default="demo", help="scenario name (see camera.synthetic.SCENARIOS)")
    p.add_argument("--frames", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mount", metavar="H,PITCH,ROLL", help="render with this true mount (m, deg, deg)")
    p.add_argument("--declared-mount", metavar="H,PITCH,ROLL",
                   help="write this mount into calibration.json (default: the true mount)")
    p.add_argument("--log-level", metavar="LEVEL")
    return parser


def json_stdout() -> TextIO:
    """A stream for the ``--json`` lines, which then own stdout alone.

    File descriptor 1 is duplicated for the JSON lines and then pointed at stderr,
    so whatever else writes to stdout (depthai's native logger does, below Python)
    lands in the log instead of between the JSON objects.  Without a real fd 1
    (stdout replaced in-process) the current ``sys.stdout`` is returned.
    """
    try:
        if sys.stdout.fileno() != 1:
            return sys.stdout
    except (AttributeError, ValueError, io.UnsupportedOperation):
        return sys.stdout
    sys.stdout.flush()
    out = os.fdopen(os.dup(1), "w", buffering=1, encoding="utf-8")
    os.dup2(2, 1)
    return out


def _setup_logging(level: str | None) -> None:
    logging.basicConfig(
        level=getattr(logging, (level or "INFO").upper(), logging.INFO),
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _setup_logging(getattr(args, "log_level", None))
    try:
        func: Callable[[argparse.Namespace], int] = load(COMMANDS[args.command])
        return int(func(args) or 0)
    except MowerdError as exc:
        print(f"mowerd {args.command}: error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
