"""``--annotate`` / ``--video``: the annotated pictures of real rendered frames, as a user writes them."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import MOWERD

from camera.frames import Mount
from camera.synthetic import Billboard, Box, Scene, oakd_calibration
from mowerd.annotate import OBSTACLE_BGR, PEDESTRIAN_BGR, SECTOR_OBSTACLE_BGR, Annotator
from mowerd.config import Config


def _replay(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([MOWERD, "replay", *args], capture_output=True, text=True, timeout=300)


def _count(img: np.ndarray, bgr: tuple[int, int, int]) -> int:
    return int(np.all(img == np.array(bgr, dtype=np.uint8), axis=-1).sum())


def _near_box(img: np.ndarray, bbox: list[int], margin: int = 20) -> np.ndarray:
    x, y, w, h = bbox
    return img[max(y - margin, 0) : y + h + margin, max(x - margin, 0) : x + w + margin]


def test_replay_annotate_writes_one_picture_per_frame_with_the_obstacles(demo_recording: Path, tmp_path: Path):
    out, video = tmp_path / "annotated", tmp_path / "demo.mp4"
    proc = _replay(str(demo_recording), "--json", "--annotate", str(out), "--video", str(video))
    assert proc.returncode == 0, proc.stderr
    frames = [json.loads(line) for line in proc.stdout.splitlines()]  # stdout stays the JSON contract
    pngs = sorted(out.glob("*.png"))
    assert [p.name for p in pngs] == sorted(p.name for p in (demo_recording / "left").glob("*.png"))
    assert len(pngs) == len(frames) == 3
    calib = oakd_calibration()
    annotator = Annotator(Config(), calib)
    for png, result in zip(pngs, frames, strict=True):
        img = cv2.imread(str(png))
        # three panels: left image, depth, the square bird's-eye plot
        assert img.shape == (calib.height, 2 * calib.width + calib.height, 3)
        left, plot = img[:, : calib.width], img[:, 2 * calib.width :]
        assert result["obstacles"] and not result["stop"]
        for ob in result["obstacles"]:
            # the obstacle's hull and box are drawn in green around it; nothing is red (no pedestrian)
            assert _count(_near_box(left, ob["bbox"]), OBSTACLE_BGR) > 2 * (ob["bbox"][2] + ob["bbox"][3])
        assert _count(left, PEDESTRIAN_BGR) == 0
        # the nearest obstacle's sector is filled (orange) from the camera to it in the bird's-eye plot
        nearest = min(result["obstacles"], key=lambda o: o["distance_m"])
        x, y = annotator.plot_point(0.6 * nearest["distance_m"], nearest["bearing_deg"], calib.height)
        assert tuple(int(v) for v in plot[y, x]) == SECTOR_OBSTACLE_BGR
        # the colour-mapped depth is beside the image: coloured where the lawn is, black in the sky
        depth = img[:, calib.width : 2 * calib.width]
        assert depth[-20:].std(axis=-1).mean() > 10 and depth[40:60].max() <= 255
    cap = cv2.VideoCapture(str(video))
    n = 0
    while True:
        ok, picture = cap.read()
        if not ok:
            break
        assert picture.shape == (calib.height, 2 * calib.width + calib.height, 3)
        n += 1
    assert n == 3


def test_pedestrians_are_drawn_in_red(make_recording, tmp_path: Path):
    mount = Mount(0.35, 5.0, 0.0)
    scene = Scene(
        [Billboard(5.0, 0.2, 0.70, 1.75, texture="person", pedestrian=True, name="pedestrian"),
         Box(3.0, -1.2, 0.5, 0.4, 0.5, texture="cardboard", name="box")],
        mount=mount, color=True,
    )
    rec, _ = make_recording(scene, frames=3)
    out = tmp_path / "annotated"
    proc = _replay(str(rec), "--json", "--annotate", str(out))
    assert proc.returncode == 0, proc.stderr
    frames = [json.loads(line) for line in proc.stdout.splitlines()]
    seen = 0
    for result in frames:
        img = cv2.imread(str(out / f"{result['frame']:06d}.png"))
        left = img[:, :640]
        for ob in result["obstacles"]:
            region = _near_box(left, ob["bbox"], margin=3)
            if ob["pedestrian"]:
                seen += 1
                assert _count(region, PEDESTRIAN_BGR) > 2 * (ob["bbox"][2] + ob["bbox"][3])
                assert _count(region, OBSTACLE_BGR) == 0
            else:
                assert _count(region, OBSTACLE_BGR) > 2 * (ob["bbox"][2] + ob["bbox"][3])
    assert seen >= 2  # the person is labelled from the second frame on at the latest


@pytest.mark.parametrize("flag", ["--annotate", "--video"])
def test_unwritable_annotation_target_is_one_line_exit_2(demo_recording: Path, tmp_path: Path, flag: str):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    target = blocker / "sub" if flag == "--annotate" else blocker / "sub" / "x.mp4"
    proc = _replay(str(demo_recording), flag, str(target))
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and str(blocker) in proc.stderr


def test_run_annotate_writes_the_daemons_frames(demo_recording: Path, tmp_path: Path):
    out = tmp_path / "run-annotated"
    proc = subprocess.run(
        [MOWERD, "run", "--camera", f"replay:{demo_recording}", "--serial", "", "--fps", "20", "--annotate", str(out)],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) == 3
    img = cv2.imread(str(pngs[-1]))
    assert img.shape == (400, 2 * 640 + 400, 3) and _count(img[:, :640], OBSTACLE_BGR) > 100
