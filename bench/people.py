"""Real person photographs for the pedestrian benchmark and tests (tests/data/, see its PROVENANCE.md):
the cut-outs by set (the people the parameters were tuned on, and people held out from the tuning), the
hand-drawn truth of the photos, and real frames of KITTI's size built from them."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from camera.frames import Calibration, Mount

DATA = Path(__file__).resolve().parent.parent / "tests" / "data"
#: the cut-out sets: the parameters were tuned on "tuning" (vtest walkers, basketball1 man); "held-out"
#: are people from other photographs (basketball2 man, messi5 player), used only to report
PEOPLE_SETS = {"tuning": "people", "held-out": "people_heldout"}

#: the upright man on the left of basketball1.png (x, y, w, h), drawn by hand from head to shoes
BASKETBALL_MAN = (35, 85, 130, 392)
#: the six walkers of vtest_frame300.jpg (x, y, w, h), drawn by hand
VTEST_WALKERS = [
    (188, 158, 30, 75),
    (244, 158, 26, 60),
    (298, 158, 25, 72),
    (315, 209, 29, 87),
    (583, 158, 28, 77),
    (619, 157, 24, 76),
]
#: KITTI's rectified left camera at 1224x370 (fx of the 2012 calibration, ~721 px at 1242 wide)
KITTI_WIDE = (1224, 370)
KITTI_FX = 711.0

Box = tuple[int, int, int, int]


def kitti_calibration() -> Calibration:
    """KITTI's left camera at ``KITTI_WIDE`` (1.65 m high, level; 0.54 m baseline)."""
    w, h = KITTI_WIDE
    return Calibration(width=w, height=h, fx=KITTI_FX, fy=KITTI_FX, cx=(w - 1) / 2, cy=(h - 1) / 2,
                       baseline_m=0.54, mount=Mount(height_m=1.65, pitch_deg=0.0))


def load(name: str, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    img = cv2.imread(str(DATA / name), flags)
    if img is None:
        raise FileNotFoundError(f"cannot read {DATA / name}")
    return np.asarray(img)


def cutouts(set_name: str = "tuning") -> list[np.ndarray]:
    """BGRA cut-outs of real people (alpha 0 around them) of one of ``PEOPLE_SETS``, for photo billboards."""
    folder = PEOPLE_SETS[set_name]
    return [load(f"{folder}/{p.name}") for p in sorted((DATA / folder).glob("*.png"))]


def wide_vtest() -> tuple[np.ndarray, list[Box]]:
    """A real 1224x370 frame of KITTI's size and aspect: vtest frame 300 enlarged 2.2x (the walkers
    become 130-190 px tall, a person at ~8 m in KITTI's camera) and cut to 1224x370; four of the
    walkers are in the middle (x 413-756), which two full-height tiles never saw.  With their boxes."""
    s, top = 2.2, 250
    big = cv2.resize(load("vtest_frame300.jpg"), None, fx=s, fy=s, interpolation=cv2.INTER_CUBIC)
    frame = big[top : top + KITTI_WIDE[1], : KITTI_WIDE[0]]
    boxes = []
    for x, y, w, h in VTEST_WALKERS:
        x0, y0 = int(x * s), int(y * s) - top
        x1, y1 = min(KITTI_WIDE[0], int((x + w) * s)), min(KITTI_WIDE[1], int((y + h) * s) - top)
        if x1 - x0 > 10:
            boxes.append((x0, y0, x1 - x0, y1 - y0))
    return np.ascontiguousarray(frame), boxes


def leuven_street() -> np.ndarray:
    """A real street without people (leuvenA.jpg's lower band) at KITTI's 1224x370."""
    return np.asarray(cv2.resize(load("leuven_street_band.jpg"), KITTI_WIDE, interpolation=cv2.INTER_CUBIC))


def paste_person(background: np.ndarray, cutout: np.ndarray, center_x: int, foot_y: int, height_px: int) -> tuple[np.ndarray, Box]:
    """``background`` with the BGRA ``cutout`` scaled to ``height_px`` tall, standing on row ``foot_y``
    at column ``center_x`` (alpha-blended; inside the background); and the person's box."""
    scale = height_px / cutout.shape[0]
    person = cv2.resize(cutout, (max(1, round(cutout.shape[1] * scale)), height_px), interpolation=cv2.INTER_AREA)
    h, w = person.shape[:2]
    x0, y0 = center_x - w // 2, foot_y - h
    out = background.copy()
    region = out[y0 : y0 + h, x0 : x0 + w].astype(np.float32)
    alpha = person[:, :, 3:].astype(np.float32) / 255.0
    color = person[:, :, :3].astype(np.float32)
    if out.ndim == 2:
        color, alpha = cv2.cvtColor(person[:, :, :3], cv2.COLOR_BGR2GRAY).astype(np.float32), alpha[:, :, 0]
    out[y0 : y0 + h, x0 : x0 + w] = np.clip(color * alpha + region * (1 - alpha), 0, 255).astype(np.uint8)
    return out, (x0, y0, w, h)
