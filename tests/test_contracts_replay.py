"""``mowerd replay --json`` on recordings written BY HAND from the format's description (issue 2).

No ``RecordingWriter``: ``calibration.json`` is a ``json.dump`` of exactly the
documented keys, the frames are plain ``cv2.imwrite`` PNGs.  The same rendered
pixels are written four ways (8-bit gray with ``frames.csv``, BGR, gray without
``frames.csv``, and the ``"rectified": false`` variant with left/right K, D, R, T
of an already aligned rig); all four must be accepted and give the same obstacles.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from conftest import MOWERD

from camera.synthetic import SyntheticSource

KEYS = ["frame", "timestamp_ns", "obstacles", "nearest_m", "stop", "latency_ms"]
OBSTACLE_KEYS = ["id", "distance_m", "bearing_deg", "width_m", "height_m", "bbox", "pedestrian", "confidence"]
FRAMES = 2
#: timestamps written into frames.csv (not 100 ms apart, so the test sees they are read)
CSV_TIMESTAMPS = [5_000_000_000, 5_040_000_000]


@pytest.fixture(scope="module")
def hand_written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    src = SyntheticSource("demo", frames=FRAMES, width=320, height=200)
    c = src.calibration
    frames = list(src)
    mount = {"height_m": c.mount.height_m, "pitch_deg": c.mount.pitch_deg, "roll_deg": c.mount.roll_deg}
    rectified = {"image_size": [c.width, c.height], "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
                 "baseline_m": c.baseline_m, "rectified": True, "mount": mount}
    k = [[c.fx, 0.0, c.cx], [0.0, c.fy, c.cy], [0.0, 0.0, 1.0]]
    raw = {"image_size": [c.width, c.height], "rectified": False,
           "left": {"K": k, "D": [0.0] * 5}, "right": {"K": k, "D": [0.0] * 5},
           "R": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "T": [-c.baseline_m, 0.0, 0.0], "mount": mount}
    root = tmp_path_factory.mktemp("hand")
    out: dict[str, Path] = {}
    for name, calib, colour, csv in (("gray", rectified, False, True), ("bgr", rectified, True, True),
                                     ("no-csv", rectified, False, False), ("unrectified", raw, False, True)):
        rec = root / name
        (rec / "left").mkdir(parents=True)
        (rec / "right").mkdir()
        (rec / "calibration.json").write_text(json.dumps(calib))
        for i, frame in enumerate(frames):
            for side, img in (("left", frame.left), ("right", frame.right)):
                gray = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
                pixels = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR) if colour else gray
                assert cv2.imwrite(str(rec / side / f"{i:06d}.png"), pixels)
        if csv:
            rows = "".join(f"{i},{t}\n" for i, t in enumerate(CSV_TIMESTAMPS))
            (rec / "frames.csv").write_text("index,timestamp_ns\n" + rows)
        out[name] = rec
    return out


def _replay(rec: Path) -> list[dict[str, Any]]:
    env = {**os.environ, "MOWERD_PEDESTRIANS_DETECTOR": "none"}
    proc = subprocess.run([MOWERD, "replay", str(rec), "--json"], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    objs = [json.loads(line) for line in lines]  # stdout holds nothing but JSON lines
    for obj in objs:
        assert list(obj) == KEYS
        assert type(obj["frame"]) is int and type(obj["timestamp_ns"]) is int
        assert type(obj["stop"]) is bool and type(obj["latency_ms"]) is float
        assert (obj["nearest_m"] is None) == (obj["obstacles"] == [])
        for ob in obj["obstacles"]:
            assert list(ob) == OBSTACLE_KEYS
            assert type(ob["id"]) is int and type(ob["pedestrian"]) is bool
            assert all(type(ob[k]) is float for k in ("distance_m", "bearing_deg", "width_m", "height_m"))
            assert isinstance(ob["confidence"], float | int) and 0.0 <= ob["confidence"] <= 1.0
            assert len(ob["bbox"]) == 4 and all(type(v) is int for v in ob["bbox"])
        if obj["obstacles"]:
            assert obj["nearest_m"] == min(ob["distance_m"] for ob in obj["obstacles"])
    return objs


def _obstacles(objs: list[dict[str, Any]]) -> list[list[tuple[float, float]]]:
    return [sorted((ob["distance_m"], ob["bearing_deg"]) for ob in o["obstacles"]) for o in objs]


def test_hand_written_recordings_in_every_documented_variant_are_accepted(hand_written: dict[str, Path]) -> None:
    results = {name: _replay(rec) for name, rec in hand_written.items()}
    gray = results["gray"]
    assert [o["frame"] for o in gray] == list(range(FRAMES))
    assert [o["timestamp_ns"] for o in gray] == CSV_TIMESTAMPS
    assert [o["timestamp_ns"] for o in results["no-csv"]] == [i * 100_000_000 for i in range(FRAMES)]
    assert all(o["obstacles"] for o in gray)  # the demo scene has obstacles in view
    # colour replicated from the same gray pixels, or no frames.csv: the very same obstacles
    assert _obstacles(results["bgr"]) == _obstacles(gray)
    assert _obstacles(results["no-csv"]) == _obstacles(gray)
    # rectified on load with an identity rectification: the same obstacles up to resampling
    unrect = _obstacles(results["unrectified"])
    assert [len(f) for f in unrect] == [len(f) for f in _obstacles(gray)]
    for got, ref in zip(unrect, _obstacles(gray), strict=True):
        assert np.allclose(np.array(got), np.array(ref), rtol=0.03, atol=0.3)
