"""Depth on real photographs with ground truth, against plain OpenCV SGBM (issue 9).

``mowerd bench real [--shared DIR]`` runs the perception's depth stage (the production defaults, the
same code as ``mowerd replay --save-depth``) on real stereo pairs with ground-truth disparity and
prints, per pair, beside plain OpenCV SGBM with the same disparity range:

* density: the share of the ground truth's pixels given a disparity;
* bad among given: of those, the share off by more than 3 px and 5 % (KITTI's D1 criterion);
* bad + missing: the share of the ground truth's pixels either bad or without a disparity.

The pairs are the Middlebury scenes bundled in ``tests/data/real_stereo`` (provenance there), the
Middlebury 2014 "Motorcycle" pair that scikit-image ships (never looked at while tuning) and, with
``--shared DIR``, those of the shared development set (``DIR/real-stereo``) not bundled, and with
``--pairs DIR`` every pair in a folder of DIR (``left.png``, ``right.png`` and ``gt.pfm`` in pixels, or
``gt.png`` with its scale in ``gt_scale.txt``: ``folder_pairs``); none of them was rendered here.  The pass/fail line asks, on every pair, for a density at least
plain SGBM's and a bad-among-given share at most SGBM's.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from bench import script
from camera.frames import Calibration, Mount, StereoFrame
from mowerd.config import Config
from mowerd.config_loader import load_config
from mowerd.errors import ConfigError
from perception.pipeline import Perception

BUNDLED = Path(__file__).resolve().parents[1] / "tests" / "data" / "real_stereo"
#: bundled pairs: folder -> ground-truth disparity scale (value / scale = pixels)
BUNDLED_SCALES = {"cones": 4.0, "cloth3": 2.0, "wood2": 2.0}
#: the shared development set's layout: folder -> (left, right, truth, scale)
SHARED_PAIRS = {
    "cones": ("im2.png", "im6.png", "disp2.png", 4.0),
    "cloth3": ("view1.png", "view5.png", "disp1.png", 2.0),
    "wood2": ("view1.png", "view5.png", "disp1.png", 2.0),
    "aloe": ("aloeL.jpg", "aloeR.jpg", "aloeGT.png", 1.0),
}
#: an invented rectified rig (the photographs have no metric calibration): depth = 70 / disparity
FX_PX, BASELINE_M = 700.0, 0.1
#: KITTI's D1: a disparity is bad when off by more than 3 px and more than 5 %
BAD_PX, BAD_FRACTION = 3.0, 0.05


@dataclass
class RealPair:
    name: str
    left: np.ndarray  # BGR or grey, as stored
    right: np.ndarray
    truth_px: np.ndarray  # float32, NaN where unknown

    @property
    def num_disparities(self) -> int:
        """The search range both matchers get: the truth's largest disparity with 15 % margin."""
        return int(math.ceil((float(np.nanmax(self.truth_px)) * 1.15 + 2.0) / 16.0) * 16)


@dataclass
class Scores:
    density: float
    bad_given: float
    bad_or_missing: float


def _read(path: Path, flags: int = cv2.IMREAD_COLOR) -> np.ndarray:
    img = cv2.imread(str(path), flags)
    if img is None:
        raise ConfigError(f"{path}: not a readable image")
    return img


def _unknown_as_nan(truth_px: np.ndarray) -> np.ndarray:
    """A ground truth in pixels with its unknown values (0, negative, inf) as NaN, in place."""
    truth_px[~np.isfinite(truth_px) | (truth_px <= 0)] = np.nan
    return truth_px


def read_truth(path: Path, scale: float) -> np.ndarray:
    """A ground-truth disparity image in pixels (value / ``scale``), NaN where unknown: as stored,
    Middlebury's 8-bit and KITTI's 16-bit (disparity x 256) ones."""
    raw = _read(path, cv2.IMREAD_UNCHANGED)
    if raw.ndim == 3:
        raw = raw[:, :, 0]
    return _unknown_as_nan(raw.astype(np.float32) / np.float32(scale))


def _pair(name: str, left: Path, right: Path, truth: Path, scale: float) -> RealPair:
    return RealPair(name, _read(left), _read(right), read_truth(truth, scale))


def read_pfm(path: Path) -> np.ndarray:
    """A one-channel PFM image (Middlebury 2014's ground truth: disparities in pixels, inf unknown) as
    float32, top row first (PFM stores the bottom row first; a negative scale means little-endian)."""
    try:
        raw = path.read_bytes()
        kind, size, scale, data = raw.split(b"\n", 3)
        w, h = (int(v) for v in size.split())
        little = float(scale) < 0
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: not a readable PFM image ({exc})") from exc
    if kind.strip() != b"Pf" or len(data) < w * h * 4:
        raise ConfigError(f"{path}: not a one-channel PFM image of {w}x{h}")
    img = np.frombuffer(data[: w * h * 4], dtype="<f4" if little else ">f4").reshape(h, w)
    return np.ascontiguousarray(img[::-1], dtype=np.float32)


#: ``--pairs DIR``: a pair's folder holds these images and either ``gt.pfm`` (pixels) or ``gt.png`` with
#: ``gt_scale.txt`` (a PNG value over the scale is pixels; 0 unknown)
PAIR_LEFT, PAIR_RIGHT, PAIR_PFM, PAIR_PNG, PAIR_SCALE = "left.png", "right.png", "gt.pfm", "gt.png", "gt_scale.txt"


def pair_folders(root: Path) -> list[Path]:
    """The sub-folders of ``root`` that hold a ``PAIR_LEFT``, by name."""
    if not root.is_dir():
        raise ConfigError(f"--pairs {root}: not a folder")
    return sorted(p for p in root.iterdir() if (p / PAIR_LEFT).is_file())


def folder_truth(folder: Path) -> np.ndarray:
    """A pair folder's ground truth in pixels: ``PAIR_PFM``, or ``PAIR_PNG`` with its scale in ``PAIR_SCALE``."""
    if (folder / PAIR_PFM).is_file():
        return _unknown_as_nan(read_pfm(folder / PAIR_PFM))
    try:
        scale = float((folder / PAIR_SCALE).read_text().split()[0])
    except (OSError, ValueError, IndexError) as exc:
        raise ConfigError(f"{folder / PAIR_SCALE}: the ground truth's scale is missing or not a number") from exc
    return read_truth(folder / PAIR_PNG, scale)


def folder_pairs(root: Path) -> list[RealPair]:
    """Every sub-folder of ``root`` that holds a pair in the ``PAIR_*`` layout, by name."""
    pairs = []
    for d in pair_folders(root):
        truth = folder_truth(d)  # a bad truth file is named before the images are read
        pairs.append(RealPair(d.name, _read(d / PAIR_LEFT), _read(d / PAIR_RIGHT), truth))
    if not pairs:
        raise ConfigError(f"--pairs {root}: no folder with {PAIR_LEFT}, {PAIR_RIGHT} and a ground truth")
    return pairs


def bundled_pairs() -> list[RealPair]:
    return [_pair(n, BUNDLED / n / "left.png", BUNDLED / n / "right.png", BUNDLED / n / "disp.png", s)
            for n, s in BUNDLED_SCALES.items()]


def motorcycle_pair() -> RealPair:
    """Middlebury 2014 "Motorcycle" at a quarter size, as scikit-image ships it (never tuned on here)."""
    from skimage import data

    left, right, disp = data.stereo_motorcycle()
    gt = _unknown_as_nan(np.asarray(disp, dtype=np.float32).copy())
    bgr = [cv2.cvtColor(np.ascontiguousarray(i), cv2.COLOR_RGB2BGR) for i in (left, right)]
    return RealPair("motorcycle", bgr[0], bgr[1], gt)


def shared_pairs(root: Path) -> list[RealPair]:
    base = root / "real-stereo"
    return [_pair(n, base / n / left, base / n / right, base / n / gt, s)
            for n, (left, right, gt, s) in SHARED_PAIRS.items() if (base / n).is_dir() and n not in BUNDLED_SCALES]


def scores(disparity: np.ndarray, truth_px: np.ndarray) -> Scores:
    known = np.isfinite(truth_px)
    given = np.isfinite(disparity) & (disparity > 0)
    err = np.abs(np.nan_to_num(disparity) - np.nan_to_num(truth_px))
    bad = (err > BAD_PX) & (err > BAD_FRACTION * np.nan_to_num(truth_px, nan=1.0))
    both = known & given
    return Scores(
        density=float(both.sum() / known.sum()),
        bad_given=float(bad[both].mean()) if both.any() else 1.0,
        bad_or_missing=float(((~given) | bad)[known].mean()),
    )


def plain_sgbm(pair: RealPair) -> np.ndarray:
    """OpenCV's StereoSGBM as its documentation sets it up (5 px window, P1 = 8 and P2 = 32 per pixel of
    it, uniqueness 10, speckle 100 / 2, left-right 1 px): the reference, in pixels, NaN where none."""
    m = cv2.StereoSGBM.create(0, pair.num_disparities, 5, P1=200, P2=800, disp12MaxDiff=1, uniquenessRatio=10,
                              speckleWindowSize=100, speckleRange=2)
    grey = [cv2.cvtColor(i, cv2.COLOR_BGR2GRAY) if i.ndim == 3 else i for i in (pair.left, pair.right)]
    d = m.compute(grey[0], grey[1]).astype(np.float32) / np.float32(16.0)
    d[d <= 0] = np.nan
    return d


def mowerd_disparity(pair: RealPair, config: Config | None = None) -> np.ndarray:
    """The perception's depth of the pair (production defaults, the same disparity range as the
    reference, no range cut-off), back in pixels of disparity, NaN where unknown."""
    h, w = pair.truth_px.shape
    calib = Calibration(w, h, FX_PX, FX_PX, (w - 1) / 2.0, (h - 1) / 2.0, BASELINE_M, Mount(1.0))
    cfg = load_config() if config is None else config
    cfg.depth.min_range_m = FX_PX * BASELINE_M / pair.num_disparities
    cfg.depth.max_range_m = 500.0
    cfg.pedestrians.detector = "none"  # depth only
    perception = Perception(cfg, calib)
    try:
        result = perception.process(StereoFrame(0, 0, pair.left, pair.right, calib))
    finally:
        perception.close()
    assert result.depth_m is not None
    z = result.depth_m
    with np.errstate(divide="ignore"):
        return np.where(z > 0, FX_PX * BASELINE_M / np.where(z > 0, z, 1.0), np.nan).astype(np.float32)


def main(args: argparse.Namespace | None = None) -> int:
    shared = getattr(args, "shared", None)
    sets = [("bundled (tests/data/real_stereo)", bundled_pairs()), ("scikit-image (never tuned on)", [motorcycle_pair()])]
    if shared:
        sets.append((f"shared ({shared}/real-stereo)", shared_pairs(Path(shared))))
    more = getattr(args, "pairs", None)
    if more:
        sets.append((f"--pairs {more}", folder_pairs(Path(more))))
    print("Depth on real photographs with ground truth: mowerd (production defaults) vs plain OpenCV SGBM,")
    print("same disparity range; bad = off by > 3 px and > 5 % (KITTI D1); missing counts as bad in the last two")
    print(f"{'set':<36} {'pair':<10} {'density':>8} {'SGBM':>6} {'bad|given':>10} {'SGBM':>6} {'bad+miss':>9} {'SGBM':>6}  ok")
    failures = 0
    ratios = []
    for label, pairs in sets:
        for pair in pairs:
            ours, ref = scores(mowerd_disparity(pair), pair.truth_px), scores(plain_sgbm(pair), pair.truth_px)
            ok = ours.density >= ref.density and ours.bad_given <= ref.bad_given
            failures += not ok
            ratios.append(ours.bad_or_missing / ref.bad_or_missing)
            print(f"{label:<36} {pair.name:<10} {100 * ours.density:7.1f}% {100 * ref.density:5.1f}% "
                  f"{100 * ours.bad_given:9.2f}% {100 * ref.bad_given:5.2f}% {100 * ours.bad_or_missing:8.1f}% "
                  f"{100 * ref.bad_or_missing:5.1f}%  {'yes' if ok else 'NO'}")
    print(f"bad + missing, mowerd / SGBM: median {float(np.median(ratios)):.2f} (moonshot: 0.5)")
    print(f"pairs with density >= SGBM's and bad|given <= SGBM's: {len(ratios) - failures} of {len(ratios)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(script(__doc__, main))
