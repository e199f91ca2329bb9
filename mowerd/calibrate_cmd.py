"""``mowerd calibrate-mount RECORDING [--write-config FILE] [--json]``: the camera mount from an empty lawn.

Fits the ground in every frame (``perception.mount_fit``), then reports the median height, pitch and
roll with their spread (standard deviation) over the frames.  ``--json`` prints exactly one object,
``{"height_m", "pitch_deg", "roll_deg", "frames_used", "spread": {"height_m", "pitch_deg", "roll_deg"}}``,
on stdout.  ``--write-config FILE`` sets ``[camera] mount_height_m / mount_pitch_deg / mount_roll_deg``
in a TOML file (created when missing) and keeps everything else in it, comments included.

It refuses (exit 2, one line) a recording where an obstacle covers more than ``MAX_OBSTACLE_SHARE``
of the ground in view in more than half the frames, where no ground is found, or where the frames
disagree by more than ``MAX_SPREAD_*``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

from camera.frames import Mount
from camera.replay import ReplaySource
from mowerd.errors import ConfigError, MowerdError, RecordingError
from mowerd.progress import progress
from perception.mount_fit import FrameMount, MountEstimate, MountFitter, combine

log = logging.getLogger(__name__)

#: a frame is not used when more than this share of the ground in view stands above the obstacle band
MAX_OBSTACLE_SHARE = 0.02
#: the calibration is refused when fewer than this share of the frames can be used
MIN_USED_SHARE = 0.5
#: ... or when the frames used disagree by more than this (standard deviation over the frames):
#: a mount that moves between frames (a loose bracket, a bumpy drive) has no one calibration
MAX_SPREAD_HEIGHT_M = 0.01
MAX_SPREAD_DEG = 0.3


class CalibrationRefused(MowerdError):
    """The recording cannot give a trustworthy mount."""


def estimate(recording: str, fits: list[FrameMount | None]) -> MountEstimate:
    """The mount over the frames, or ``CalibrationRefused`` naming the recording and the reason."""
    total = len(fits)
    if total == 0:
        raise CalibrationRefused(f"{recording}: no frames")
    found = [f for f in fits if f is not None]
    used = [f for f in found if f.obstacle_share <= MAX_OBSTACLE_SHARE]
    if len(used) < max(1.0, MIN_USED_SHARE * total):
        covered = [f for f in found if f.obstacle_share > MAX_OBSTACLE_SHARE]
        if covered:
            worst = max(f.obstacle_share for f in covered)
            raise CalibrationRefused(
                f"{recording}: an obstacle covers up to {100 * worst:.0f} % of the ground in {len(covered)} of "
                f"{total} frames (limit {100 * MAX_OBSTACLE_SHARE:.0f} %): calibrate on an empty lawn"
            )
        raise CalibrationRefused(f"{recording}: no ground plane found in {total - len(found)} of {total} frames")
    mount, (sd_h, sd_p, sd_r) = combine(used)
    if sd_h > MAX_SPREAD_HEIGHT_M or max(sd_p, sd_r) > MAX_SPREAD_DEG:
        raise CalibrationRefused(
            f"{recording}: the frames disagree (spread: height {100 * sd_h:.1f} cm, pitch {sd_p:.2f} deg, roll "
            f"{sd_r:.2f} deg; limits {100 * MAX_SPREAD_HEIGHT_M:.0f} cm, {MAX_SPREAD_DEG} deg): is the mount loose?"
        )
    return MountEstimate(mount, len(used), total, sd_h, sd_p, sd_r)


def fit_recording(recording: str, config: object, label: str = "calibrate-mount") -> list[FrameMount | None]:
    source = ReplaySource(recording)
    source.validate(full=True)
    fitter = MountFitter(config, source.calibration)  # type: ignore[arg-type]
    try:
        with source:
            return fitter.fit_frames(progress(source, total=len(source), desc=label, unit="frame"))
    finally:
        fitter.close()


def read_toml(path: str) -> Any:
    """The TOML file ``path`` as a tomlkit document (comments kept), empty when it does not exist yet."""
    import tomlkit
    from tomlkit.exceptions import TOMLKitError

    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{path}: --write-config names a folder, not a TOML file")
    try:
        doc = tomlkit.parse(p.read_text(encoding="utf-8")) if p.exists() else tomlkit.document()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the configuration ({exc})") from exc
    except TOMLKitError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from exc
    camera = doc.get("camera")
    if camera is not None and not isinstance(camera, dict):
        raise ConfigError(f"{path}: 'camera' is not a table")
    return doc


def write_mount(path: str, doc: Any, mount: Mount) -> None:
    """Set ``[camera] mount_*`` in ``doc`` (from ``read_toml``) and write it to ``path``."""
    import tomlkit

    if doc.get("camera") is None:
        doc["camera"] = tomlkit.table()
    camera = doc["camera"]
    camera["mount_height_m"] = round(mount.height_m, 4)
    camera["mount_pitch_deg"] = round(mount.pitch_deg, 3)
    camera["mount_roll_deg"] = round(mount.roll_deg, 3)
    try:
        Path(path).write_text(tomlkit.dumps(doc), encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write the configuration ({exc.strerror or exc})") from exc


def format_estimate(est: MountEstimate, declared: Mount) -> str:
    m = est.mount
    return (
        f"height {m.height_m:.4f} m (spread {100 * est.spread_height_m:.2f} cm), "
        f"pitch {m.pitch_deg:.3f} deg (spread {est.spread_pitch_deg:.3f}), "
        f"roll {m.roll_deg:+.3f} deg (spread {est.spread_roll_deg:.3f}); {est.frames_used} of {est.frames} frames; "
        f"the recording declares {declared.height_m:.3f} m, {declared.pitch_deg:.2f} deg, {declared.roll_deg:+.2f} deg"
    )


def main(args: argparse.Namespace) -> int:
    from mowerd.cli import json_stdout
    from mowerd.config_loader import load_config, overrides_from_args

    config = load_config(getattr(args, "config", None), overrides_from_args(args))
    doc = read_toml(args.write_config) if args.write_config else None  # a bad file fails before the fit
    out = json_stdout() if args.json else sys.stdout
    fits = fit_recording(args.recording, config)
    est = estimate(args.recording, fits)
    if args.write_config:
        write_mount(args.write_config, doc, est.mount)
        log.info("%s: [camera] mount_* set", args.write_config)
    if args.json:
        out.write(json.dumps(est.to_json()) + "\n")
    else:
        try:
            declared = ReplaySource(args.recording).calibration.mount
        except RecordingError:
            declared = est.mount
        out.write(format_estimate(est, declared) + "\n")
    out.flush()
    return 0
