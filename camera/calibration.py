"""``calibration.json`` of a recording: load (with one-line errors naming the field) and save.

Rectified variant (the images on disk are rectified)::

    {"image_size": [W, H], "fx": .., "fy": .., "cx": .., "cy": .., "baseline_m": ..,
     "rectified": true, "mount": {"height_m": .., "pitch_deg": .., "roll_deg": ..}}

Unrectified variant (OpenCV ``stereoCalibrate`` conventions, ``T`` in metres;
the images are rectified on load, see ``camera.rectify``)::

    {"image_size": [W, H], "rectified": false,
     "left": {"K": 3x3, "D": [k1, k2, p1, p2, k3...]}, "right": {"K": .., "D": ..},
     "R": 3x3, "T": [tx, ty, tz], "mount": {...}}

``load_calibration`` returns a ``Calibration`` whose ``fx .. baseline_m`` are
those of the rectified left camera in both cases; for the unrectified variant
``raw`` holds the original parameters (``Calibration.rectified`` is False) and
``mount`` is the physical (raw) left camera's; ``camera.rectify.Rectifier``'s
``rectified_calibration`` turns it into the rectified camera's mount.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from camera.frames import Calibration, Mount, RawStereoCalibration
from mowerd.errors import CalibrationError

CALIBRATION_FILE = "calibration.json"
#: a mount pitch or roll beyond this cannot be a mower camera (and breaks the ground model)
MAX_MOUNT_ANGLE_DEG = 60.0
#: the largest image side a calibration may give (the OAK's 12 MP colour sensor is 4056 px wide)
MAX_IMAGE_SIDE_PX = 8192


class _Fields:
    """Typed access to a JSON object with errors ``FILE: field 'a.b' ...``."""

    def __init__(self, path: str, data: Any, prefix: str = "") -> None:
        self.path = path
        self.prefix = prefix
        if not isinstance(data, dict):
            what = f"field '{prefix.rstrip('.')}'" if prefix else "the top level"
            raise CalibrationError(f"{path}: {what} must be a JSON object")
        self.data: dict[str, Any] = data

    def err(self, name: str, msg: str) -> CalibrationError:
        return CalibrationError(f"{self.path}: field '{self.prefix}{name}' {msg}")

    def get(self, name: str) -> Any:
        if name not in self.data:
            raise self.err(name, "is missing")
        return self.data[name]

    def number(self, name: str, positive: bool = False, value: Any = None, label: str | None = None) -> float:
        v = self.get(name) if value is None else value
        label = label or name
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.err(label, "must be a positive number" if positive else "must be a number")
        if positive and v <= 0:
            raise self.err(label, "must be a positive number")
        return float(v)

    def sub(self, name: str) -> _Fields:
        return _Fields(self.path, self.get(name), f"{self.prefix}{name}.")

    def matrix(self, name: str, rows: int, cols: int) -> np.ndarray:
        v = self.get(name)
        shape = f"{rows}x{cols}" if rows > 1 else f"{cols}"
        try:
            arr = np.array(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.err(name, f"must be a {shape} array of numbers") from None
        want = (rows, cols) if rows > 1 else (cols,)
        if arr.shape != want or not np.all(np.isfinite(arr)) or _not_all_numbers(v):
            raise self.err(name, f"must be a {shape} array of numbers")
        return arr

    def vector(self, name: str, lengths: tuple[int, ...]) -> np.ndarray:
        v = self.get(name)
        try:
            arr = np.array(v, dtype=np.float64)
        except (TypeError, ValueError):
            arr = np.zeros((0, 0))
        if arr.ndim != 1 or len(arr) not in lengths or not np.all(np.isfinite(arr)) or _not_all_numbers(v):
            raise self.err(name, f"must be a list of {' or '.join(map(str, lengths))} numbers")
        return arr


def _not_all_numbers(v: Any) -> bool:
    """True if a (nested) list holds anything but JSON numbers (strings, booleans, null)."""
    if isinstance(v, list):
        return any(_not_all_numbers(x) for x in v)
    return isinstance(v, bool) or not isinstance(v, (int, float))


def _mount(f: _Fields) -> Mount:
    m = f.sub("mount")
    height = m.number("height_m", positive=True)
    pitch = m.number("pitch_deg")
    roll = m.number("roll_deg")
    for name, val in (("pitch_deg", pitch), ("roll_deg", roll)):
        if abs(val) > MAX_MOUNT_ANGLE_DEG:
            raise m.err(name, f"must be within +-{MAX_MOUNT_ANGLE_DEG:g} degrees, got {val:g}")
    return Mount(height_m=height, pitch_deg=pitch, roll_deg=roll)


def _image_size(f: _Fields) -> tuple[int, int]:
    v = f.get("image_size")
    if (
        not isinstance(v, list)
        or len(v) != 2
        or any(isinstance(x, bool) or not isinstance(x, int) or x <= 0 for x in v)
    ):
        raise f.err("image_size", "must be [width, height] in positive integer pixels")
    if max(v) > MAX_IMAGE_SIDE_PX:
        # a bigger one is a typo (the rectification maps alone would need gigabytes), not a camera
        raise f.err("image_size", f"must be at most {MAX_IMAGE_SIDE_PX} pixels a side, got {v[0]}x{v[1]}")
    return int(v[0]), int(v[1])


def parse_calibration(data: Any, path: str = CALIBRATION_FILE) -> Calibration:
    """A ``Calibration`` from the decoded JSON object; ``path`` only names the file in errors."""
    f = _Fields(path, data)
    width, height = _image_size(f)
    rectified = f.data.get("rectified", True)
    if not isinstance(rectified, bool):
        raise f.err("rectified", "must be true or false")
    mount = _mount(f)
    if rectified:
        fx = f.number("fx", positive=True)
        fy = f.number("fy", positive=True)
        cx = f.number("cx")
        cy = f.number("cy")
        for name, val, size in (("cx", cx, width), ("cy", cy, height)):
            if not 0 <= val < size:
                raise f.err(name, f"must lie inside the image (0 .. {size}), got {val:g}")
        baseline = f.number("baseline_m", positive=True)
        return Calibration(width, height, fx, fy, cx, cy, baseline, mount)

    raw = _raw(f)
    from camera.rectify import stereo_rectify

    try:
        rect = stereo_rectify(raw, (width, height))
    except ValueError as exc:
        raise CalibrationError(f"{path}: {exc}") from exc
    return Calibration(width, height, rect.fx, rect.fy, rect.cx, rect.cy, rect.baseline_m, mount, raw)


def _raw(f: _Fields) -> RawStereoCalibration:
    cams = {}
    for side in ("left", "right"):
        c = f.sub(side)
        k = c.matrix("K", 3, 3)
        if k[0, 0] <= 0 or k[1, 1] <= 0 or k[2, 2] != 1 or np.any(k[2, :2] != 0) or k[1, 0] != 0:
            raise c.err("K", "must be a camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
        d = c.vector("D", (4, 5, 8, 12, 14))
        cams[side] = (k, d)
    r = f.matrix("R", 3, 3)
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0:
        raise f.err("R", "must be a rotation matrix (orthonormal, determinant +1)")
    t = f.vector("T", (3,))
    if not np.linalg.norm(t) > 0:
        raise f.err("T", "must be a non-zero translation in metres")
    if t[0] >= 0:
        raise f.err("T", "must put the right camera to the right of the left one (T[0] < 0 in OpenCV convention)")
    return RawStereoCalibration(cams["left"][0], cams["left"][1], cams["right"][0], cams["right"][1], r, t)


def load_calibration(path: str | os.PathLike[str]) -> Calibration:
    """Read and validate ``calibration.json``; every problem is a one-line ``CalibrationError``."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CalibrationError(f"{p}: file is missing") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"{p}: cannot read ({exc.__class__.__name__}: {exc})") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"{p}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from exc
    return parse_calibration(data, str(p))


def calibration_to_json(calib: Calibration) -> dict[str, Any]:
    """The JSON object of the contract (the unrectified variant when ``calib.raw`` is set)."""
    out: dict[str, Any] = {"image_size": [int(calib.width), int(calib.height)]}
    if calib.raw is None:
        out.update(
            fx=float(calib.fx), fy=float(calib.fy), cx=float(calib.cx), cy=float(calib.cy),
            baseline_m=float(calib.baseline_m), rectified=True,
        )
    else:
        raw = calib.raw
        out.update(
            rectified=False,
            left={"K": raw.left_K.tolist(), "D": np.ravel(raw.left_D).tolist()},
            right={"K": raw.right_K.tolist(), "D": np.ravel(raw.right_D).tolist()},
            R=np.asarray(raw.R).tolist(),
            T=np.ravel(raw.T).tolist(),
        )
    m = calib.mount
    out["mount"] = {"height_m": float(m.height_m), "pitch_deg": float(m.pitch_deg), "roll_deg": float(m.roll_deg)}
    return out


def save_calibration(calib: Calibration, path: str | os.PathLike[str]) -> None:
    """Write ``calibration.json`` atomically (a crash never leaves half a file)."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(calibration_to_json(calib), fh, indent=2)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except OSError as exc:
        raise CalibrationError(f"{p}: cannot write ({exc.strerror or exc})") from exc
