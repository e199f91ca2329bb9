"""``mowerd bench street``: the truth it derives from a ground-truth disparity, on a pair rendered here
with its exact depth (the KITTI photographs it is meant for are not bundled: CC BY-NC-SA)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from bench import street
from camera.calibration import calibration_to_json
from camera.frames import Mount
from camera.synthetic import Box, Scene, oakd_calibration, render
from mowerd.errors import ConfigError


def _write_pair(root: Path, objects: tuple[Box, ...]) -> None:
    calib = oakd_calibration(mount=Mount(0.35, 8.0, 0.0))
    frame = render(Scene(objects, seed=2), calib)
    assert frame.truth is not None and frame.right is not None
    d = root / "scene"
    d.mkdir(parents=True)
    cv2.imwrite(str(d / "left.png"), frame.left)
    cv2.imwrite(str(d / "right.png"), frame.right)
    z = frame.truth.depth_m
    gt = np.where(z > 0, calib.fx * calib.baseline_m / np.maximum(z, 1e-6), 0.0)
    cv2.imwrite(str(d / "gt.png"), np.round(gt * 256.0).astype(np.uint16))  # KITTI's format
    (d / "gt_scale.txt").write_text("256\n")
    (d / "calibration.json").write_text(json.dumps(calibration_to_json(calib)))


def test_a_box_on_the_lawn_is_confirmed_and_found(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _write_pair(tmp_path, (Box.at_distance(3.0, 0.3, 0.6, 0.4, 0.55, texture="cardboard"),))
    assert street.main(argparse.Namespace(pairs=str(tmp_path))) == 0
    totals = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert totals == {"reported": 1, "confirmed": 1, "false": 0, "things": 1, "found": 1}


def test_the_road_fitted_to_the_truth_is_the_lawn() -> None:
    calib = oakd_calibration(mount=Mount(0.35, 8.0, 0.0))
    frame = render(Scene((), seed=1), calib)
    assert frame.truth is not None
    z = frame.truth.depth_m
    gt = np.where(z > 0, calib.fx * calib.baseline_m / np.maximum(z, 1e-6), np.nan).astype(np.float32)
    height = street.road_heights(street.truth_points(gt, calib.fx, calib.baseline_m, calib.cx, calib.cy), calib.cy)
    assert np.nanmax(np.abs(height)) < 0.01


def test_a_folder_without_a_calibration_is_one_clear_error(tmp_path: Path) -> None:
    (tmp_path / "pair").mkdir()
    (tmp_path / "pair" / "left.png").write_bytes(b"")
    with pytest.raises(ConfigError, match="calibration.json"):
        street.street_pairs(tmp_path)
