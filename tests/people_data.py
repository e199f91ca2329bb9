"""Real person photos for the pedestrian tests (see tests/data/PROVENANCE.md), with hand-drawn truth boxes."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

DATA = Path(__file__).resolve().parent / "data"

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


def load(name: str, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    img = cv2.imread(str(DATA / name), flags)
    assert img is not None, f"cannot read {DATA / name}"
    return img


def person_cutouts() -> list[np.ndarray]:
    """BGRA cut-outs of real people (alpha 0 around them), for photo billboards."""
    return [load(f"people/{p.name}") for p in sorted((DATA / "people").glob("*.png"))]
