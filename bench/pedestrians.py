"""Pedestrian detection benchmark: the paper's Fig. 14 as tables.

``mowerd bench pedestrians [--quick]`` (or ``python -m bench.pedestrians``) compares PD-ML (OpenCV
HOG with the default people SVM, and the Haar full-body cascade) with PD-DL (SSDLite-MobileNetV2 on
onnxruntime), each inside the whole pipeline (stereo -> obstacles -> detector -> fusion -> tracking
-> stop) on rendered OAK-D stereo frames (640x400, 35 cm high, 8 degrees down):

1. single frames (tracks reset before each): photo billboards of real people at 2-10 m among a carton
   and a post: recall of the person as a pedestrian obstacle, split into "head in view, <= 8 m", "legs
   only, 2-4 m" and "8-10 m"; precision of the pedestrian labels; stops.  Twice, side by side: on the
   people the parameters were tuned on (tests/data/people) and on people held out from the tuning
   (tests/data/people_heldout; bench/people.py, tests/data/PROVENANCE.md); pass/fail on the held out;
2. walk-ups: a person walks up to the mower from 7 m (10 fps, 1.8 m/s closing speed); recall per
   legs-only frame at 2-4 m, where the track carries the label of the earlier, whole-body frames;
3. crossings: a person walks across the path at 3, 4.5 and 6 m (1.4 m/s, gray frames as the OAK-D's
   mono cameras give them); the share of frames that label them (target 90 %);
4. stop latency: a person steps into view 5 m ahead; time from the first frame showing them to the
   stop (frames x 100 ms + that frame's processing);
5. nothing that is not a person is labelled a person: obstacle-only scenes (cartons, posts, bins, stones,
   walls), labels off the person in the person scenes, and boxes on real photos without people;
6. the real photographs directly (no stereo: the classic detectors slide over the whole frame), tuning
   and held-out people, including real 1224x370 frames (KITTI's size) with people in the middle;
7. speed: milliseconds per frame of each detector and of the whole pipeline, against SGBM alone;
8. the SSD's cost: its whole-frame windows at 640x400 and 1224x370, preprocessing and inference per
   window under onnxruntime session options, and the windows against one crop per stereo obstacle
   candidate (sequential and batched).
"""

from __future__ import annotations

import argparse
import logging
import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from bench import quick_flag
from bench.people import (
    BASKETBALL_MAN,
    KITTI_WIDE,
    VTEST_WALKERS,
    cutouts,
    kitti_calibration,
    leuven_street,
    load,
    paste_person,
    wide_vtest,
)
from camera.frames import Mount, StereoFrame, TruthObstacle
from camera.synthetic import Billboard, Box, Scene, SceneObject, Stone, oakd_calibration, render
from mowerd.config import Config, PedestrianConfig
from mowerd.progress import progress
from perception.fusion import overlap
from perception.pedestrians import make_detector
from perception.pedestrians.base import PersonBox, box_iou
from perception.pipeline import Perception
from perception.result import FrameResult

log = logging.getLogger(__name__)

BENCH_MOUNT = Mount(height_m=0.35, pitch_deg=8.0)
FPS = 10.0
FRAME_NS = int(1e9 / FPS)
#: the branches compared: a detector name (``pedestrians.detector``), "-int8" for the SSD's 8-bit model
#: (``pedestrians.ssd_precision``; the default is the float model)
DETECTORS = ("hog", "cascade", "ssd", "ssd-int8")
BRANCH = {"hog": "PD-ML (HOG)", "cascade": "PD-ML (cascade)", "ssd": "PD-DL (SSD, float32 model)",
          "ssd-int8": "PD-DL (SSD, int8 model)"}


def configure_branch(cfg: PedestrianConfig, name: str) -> None:
    """``cfg`` set for the branch ``name``: "DETECTOR[-int8][-sequential]" (BRANCH; "-sequential": the
    SSD after the stereo, not beside it)."""
    detector, *options = name.split("-")
    cfg.detector = detector
    if "int8" in options:
        cfg.ssd_precision = "int8"
    if "sequential" in options:
        cfg.concurrent = False
#: the paper's HOG detector: 41 ms per 320x240 frame (its Fig. 14 setting: the whole frame)
PAPER_HOG_MS = 41.0
PAPER_HOG_SIZE = (320, 240)
#: the issue's targets
TARGET_RECALL_HEAD = 0.99
TARGET_RECALL_LEGS = 0.90
TARGET_FPS = 15.0
TARGET_STOP_MS = 150.0
#: a truth and a detected obstacle are the same object when they overlap this much (fusion.overlap)
MATCH_OVERLAP = 0.5
#: a person crossing the mower's path in gray frames is labelled in this share of the frames (issue 9)
TARGET_RECALL_CROSSING = 0.90
CROSSING_DISTANCES_M = (3.0, 4.5, 6.0)
WALK_SPEED_MPS = 1.4


def people(set_name: str = "tuning") -> list[np.ndarray]:
    """The real people's cut-outs of one set (bench/people.py: "tuning" or "held-out")."""
    return cutouts(set_name)


def person_billboard(img: np.ndarray, forward_m: float, lateral_m: float, height_m: float) -> Billboard:
    width = height_m * img.shape[1] / img.shape[0]
    return Billboard(forward_m, lateral_m, width, height_m, texture=img, pedestrian=True, name="person")


def distractors(rng: np.random.Generator, person_lateral_m: float) -> list[SceneObject]:
    """A carton and a post on the other side of the mower's path from the person."""
    side = -1.0 if person_lateral_m >= 0 else 1.0
    cd = float(rng.uniform(2.5, 7.0))
    pd = float(rng.uniform(3.0, 9.0))
    return [
        Box.at_distance(cd, side * float(rng.uniform(0.9, 0.35 * cd + 0.9)), 0.59, 0.40, 0.56,
                        texture="cardboard", name="carton"),
        Box(pd, side * float(rng.uniform(1.6, 0.3 * pd + 1.6)), 0.12, 0.12, 1.2, texture="plastic", name="post"),
    ]


# --------------------------------------------------------------------------- scenes


@dataclass
class Case:
    frames: list[StereoFrame]
    kind: str  # "single", "walkup", "stepin", "crossing", "empty"
    label: str = ""
    #: the crossing's distance ahead
    distance_m: float = 0.0


def _quick_people(set_name: str, quick: bool, n: int) -> list[np.ndarray]:
    """The set's people; with ``quick`` ``n`` of them (the tuning set's first is skipped, as before)."""
    imgs = people(set_name)
    if not quick:
        return imgs
    start = 1 if set_name == "tuning" and len(imgs) > n else 0
    return imgs[start : start + n]


def single_cases(quick: bool, seed: int, set_name: str = "tuning") -> list[Case]:
    rng = np.random.default_rng(seed)
    imgs = _quick_people(set_name, quick, 2)
    distances = (2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0) if not quick else (3.0, 5.5, 8.0, 9.5)
    calib = oakd_calibration(640, 400, BENCH_MOUNT)
    cases = []
    n = 0
    for k, img in enumerate(imgs):
        for d in distances:
            for side in (-1.0, 1.0):
                lateral = side * min(0.25 * d, 1.8) * float(rng.uniform(0.3, 1.0))
                height = float(rng.uniform(1.6, 1.85))
                objs = [person_billboard(img, d, lateral, height), *distractors(rng, lateral)]
                frame = render(Scene(objs, seed=seed + n), calib, supersample=1, index=n, timestamp_ns=0)
                cases.append(Case([frame], "single", f"person{k} {d:.1f} m"))
                n += 1
    return cases


def walkup_cases(quick: bool, seed: int, set_name: str = "tuning") -> list[Case]:
    rng = np.random.default_rng(seed + 1)
    imgs = _quick_people(set_name, quick, 1)
    calib = oakd_calibration(640, 400, BENCH_MOUNT)
    step = 1.8 / FPS  # closing speed: 1.4 m/s walking + 0.4 m/s mowing
    cases = []
    for k, img in enumerate(imgs):
        lateral = float(rng.uniform(-0.4, 0.4))
        height = float(rng.uniform(1.6, 1.85))
        extra = distractors(rng, lateral)
        frames = []
        d, i = 7.0, 0
        while d >= 1.9:
            objs = [person_billboard(img, d, lateral, height), *extra]
            frames.append(render(Scene(objs, seed=seed + 1000 * k + i), calib, supersample=1, index=i,
                                 timestamp_ns=i * FRAME_NS))
            d -= step
            i += 1
        cases.append(Case(frames, "walkup", f"person{k}"))
    return cases


def crossing_cases(quick: bool, seed: int, set_name: str = "tuning") -> list[Case]:
    """A person walks across the mower's path at 3, 4.5 and 6 m (1.4 m/s, 10 fps, gray frames as the
    OAK-D's mono cameras give them), from fully in view at one side to the other; the camera cuts the
    head at 3 m.  Every frame should label them."""
    imgs = _quick_people(set_name, quick, 1)
    calib = oakd_calibration(640, 400, BENCH_MOUNT)
    cases = []
    for k, img in enumerate(imgs):
        for d in CROSSING_DISTANCES_M if not quick else (4.5,):
            half_view_m = d * math.tan(math.radians(calib.hfov_deg / 2))
            width_m = 1.75 * img.shape[1] / img.shape[0]
            lateral, i, frames = -half_view_m + width_m / 2, 0, []
            while lateral <= half_view_m - width_m / 2:
                objs = [person_billboard(img, d, lateral, 1.75)]
                frames.append(render(Scene(objs, seed=seed + 3000 + 100 * k + i), calib, supersample=1, index=i,
                                     timestamp_ns=i * FRAME_NS))
                lateral += WALK_SPEED_MPS / FPS
                i += 1
            cases.append(Case(frames, "crossing", f"person{k} {d:.1f} m", d))
    return cases


def stepin_cases(quick: bool, seed: int, set_name: str = "tuning") -> list[Case]:
    """A person steps in from outside the view, 5 m ahead, at 1.4 m/s."""
    imgs = _quick_people(set_name, quick, 1)
    calib = oakd_calibration(640, 400, BENCH_MOUNT)
    half_view_m = 5.0 * math.tan(math.radians(calib.hfov_deg / 2))
    cases = []
    for k, img in enumerate(imgs):
        frames = []
        for i in range(14):
            lateral = half_view_m + 0.9 - 1.4 * i / FPS
            objs = [person_billboard(img, 5.0, lateral, 1.75)]
            frames.append(render(Scene(objs, seed=seed + 77 * k + i), calib, supersample=1, index=i,
                                 timestamp_ns=i * FRAME_NS))
        cases.append(Case(frames, "stepin", f"person{k}"))
    return cases


def empty_cases(quick: bool, seed: int) -> list[Case]:
    rng = np.random.default_rng(seed + 2)
    calib = oakd_calibration(640, 400, BENCH_MOUNT)
    cases = []
    for n in range(8 if quick else 40):
        objs: list[SceneObject] = []
        for _ in range(int(rng.integers(2, 5))):
            kind = int(rng.integers(0, 5))
            d = float(rng.uniform(1.5, 10.0))
            lat = float(rng.uniform(-0.4, 0.4)) * d
            if kind == 0:
                objs.append(Box.at_distance(d, lat, 0.59, 0.40, 0.56, texture="cardboard", name="carton"))
            elif kind == 1:
                objs.append(Box(d, lat, 0.12, 0.12, float(rng.uniform(0.8, 1.8)), texture="plastic", name="post"))
            elif kind == 2:
                objs.append(Box(d, lat, 0.5, 0.5, 1.1, texture="plastic", name="trash can"))
            elif kind == 3:
                objs.append(Stone(d, lat, 0.3, 0.26, 0.2, name="stone"))
            else:
                objs.append(Box(d, lat, 1.2, 0.3, 0.8, texture="brick", name="wall"))
        frames = [render(Scene(objs, seed=seed + 5000 + n), calib, supersample=1, index=n, timestamp_ns=0)]
        cases.append(Case(frames, "empty", f"scene{n}"))
    return cases


# --------------------------------------------------------------------------- evaluation


def person_truth(frame: StereoFrame) -> TruthObstacle | None:
    assert frame.truth is not None
    return next((t for t in frame.truth.obstacles if t.pedestrian), None)


def labelled_as_pedestrian(result: FrameResult, truth: TruthObstacle) -> bool:
    assert truth.bbox is not None
    return any(o.pedestrian and overlap(o.bbox, truth.bbox) >= MATCH_OVERLAP for o in result.obstacles)


@dataclass
class Tally:
    hits: int = 0
    total: int = 0

    def add(self, hit: bool) -> None:
        self.total += 1
        self.hits += int(hit)

    def rate(self) -> float | None:
        return self.hits / self.total if self.total else None


@dataclass
class DetectorResult:
    name: str
    head: Tally = field(default_factory=Tally)  # head in view, <= 8 m, single frames
    legs: Tally = field(default_factory=Tally)  # legs only, 2-4 m, single frames
    far: Tally = field(default_factory=Tally)  # 8-10 m
    walk_legs: Tally = field(default_factory=Tally)  # legs only 2-4 m in walk-ups (tracking)
    walk_head: Tally = field(default_factory=Tally)
    crossing: Tally = field(default_factory=Tally)  # every frame of the crossings at 3-6 m (tracking)
    crossing_at: dict[float, Tally] = field(default_factory=dict)  # the same by distance
    stops_near: Tally = field(default_factory=Tally)  # single frames with a person <= 8 m that stop
    labels_true: int = 0
    labels_all: int = 0
    false_stops: Tally = field(default_factory=Tally)
    false_labels: int = 0
    stop_latency_ms: list[float] = field(default_factory=list)
    detector_ms: list[float] = field(default_factory=list)
    #: frames on which the pipeline raised (they count as misses)
    errors: list[str] = field(default_factory=list)


def count_labels(res: DetectorResult, result: FrameResult, truth: TruthObstacle | None) -> None:
    for o in result.obstacles:
        if o.pedestrian:
            res.labels_all += 1
            if truth is not None and truth.bbox is not None and overlap(o.bbox, truth.bbox) >= MATCH_OVERLAP:
                res.labels_true += 1


def evaluate(name: str, cases: Sequence[Case], configure: Callable[[Config], None] | None = None) -> DetectorResult:
    cfg = Config()
    configure_branch(cfg.pedestrians, name)
    if configure is not None:
        configure(cfg)
    calib = cases[0].frames[0].calibration
    perception = Perception(cfg, calib)
    res = DetectorResult(name)
    for case in progress(cases, total=len(cases), desc=f"pedestrians {name}", unit="case"):
        perception.pedestrians.reset()
        first_visible: int | None = None
        stop_latency: float | None = None
        for frame in case.frames:
            try:
                result = perception.process(frame)
            except Exception as exc:  # a bug upstream (depth, obstacles): counted as a frame seeing nothing
                res.errors.append(f"{case.kind} {case.label} frame {frame.index}: {type(exc).__name__}: "
                                  f"{str(exc).strip().splitlines()[-1][:120]}")
                result = FrameResult(frame.index, frame.timestamp_ns, [])
            truth = person_truth(frame)
            count_labels(res, result, truth)
            if case.kind == "crossing":
                if truth is not None:
                    hit = labelled_as_pedestrian(result, truth)
                    res.crossing.add(hit)
                    res.crossing_at.setdefault(case.distance_m, Tally()).add(hit)
                continue
            if case.kind == "empty":
                res.false_stops.add(result.stop)
                res.false_labels += sum(o.pedestrian for o in result.obstacles)
                continue
            if case.kind == "stepin":
                if truth is not None and truth.bbox is not None and first_visible is None:
                    x, _, w, _ = truth.bbox
                    if x > 0 and x + w < frame.calibration.width:  # the whole person is in view
                        first_visible = frame.index
                if result.stop and first_visible is not None and stop_latency is None:
                    stop_latency = (frame.index - first_visible) * 1e3 / FPS + result.latency_ms
                continue
            if truth is None:
                continue
            hit = labelled_as_pedestrian(result, truth)
            d = truth.distance_m
            if case.kind == "single":
                if truth.head_visible and d <= 8.0:
                    res.head.add(hit)
                elif not truth.head_visible and 2.0 <= d <= 4.0:
                    res.legs.add(hit)
                elif d > 8.0:
                    res.far.add(hit)
                if d <= 8.0:
                    res.stops_near.add(result.stop)
            elif case.kind == "walkup":
                if not truth.head_visible and 2.0 <= d <= 4.0:
                    res.walk_legs.add(hit)
                elif truth.head_visible and d <= 8.0:
                    res.walk_head.add(hit)
        if case.kind == "stepin":
            res.stop_latency_ms.append(math.inf if stop_latency is None else stop_latency)
    # the detector alone, on the pedestrian frames (it runs beside the stereo in the pipeline)
    det = perception.pedestrians.detector
    if det is not None:
        frames = [c.frames[0] for c in cases if c.kind == "single"][:20]
        rois = [[t.bbox for t in f.truth.obstacles if t.bbox] if f.truth else [] for f in frames]
        for f, r in zip(frames, rois, strict=True):
            t0 = time.perf_counter()
            det.detect(f.left, r if det.uses_rois else None)
            res.detector_ms.append((time.perf_counter() - t0) * 1e3)
    perception.close()
    return res


# --------------------------------------------------------------------------- real photos


Truth = list[tuple[int, int, int, int]]


def photo_sets() -> dict[str, list[tuple[str, np.ndarray, Truth]]]:
    """Real photographs with hand-drawn person boxes, by set (bench/people.py), and real photos without
    anyone: the tuning people's own photos (basketball1, vtest frame 300, and that frame at KITTI's
    1224x370 with four walkers in the middle); the held-out people (scikit-image's astronaut, and the
    held-out cut-outs standing 165 px tall, 8.4 m in KITTI's camera, in the middle of a real 1224x370
    street); the negatives (coffee, cat, rocket, grass, a street, a building, cartons on a table)."""
    import skimage.data

    street = leuven_street()
    held: list[tuple[str, np.ndarray, Truth]] = [
        ("astronaut", cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR), [(0, 30, 380, 482)]),
    ]
    for k, cut in enumerate(cutouts("held-out")):
        img, box = paste_person(street, cut, KITTI_WIDE[0] // 2, 330, 165)
        held.append((f"held-out person {k} on a 1224x370 street", img, [box]))
    wide, walkers = wide_vtest()
    return {
        "tuning": [("basketball1", load("basketball1.png", cv2.IMREAD_GRAYSCALE), [BASKETBALL_MAN]),
                   ("vtest frame 300", load("vtest_frame300.jpg"), VTEST_WALKERS),
                   ("vtest frame 300 at 1224x370", wide, walkers)],
        "held-out": held,
        "negatives": [("coffee", skimage.data.coffee()[:, :, ::-1], []), ("cat", skimage.data.chelsea()[:, :, ::-1], []),
                      ("rocket", skimage.data.rocket()[:, :, ::-1], []), ("grass", skimage.data.grass(), []),
                      ("street 1224x370", street, []), ("building", load("building.jpg"), []),
                      ("cartons", load("box_in_scene.png"), [])],
    }


@dataclass
class PhotoScore:
    found: int = 0
    total: int = 0
    reported: int = 0
    false: int = 0
    ms: list[float] = field(default_factory=list)


def photo_scores(name: str, photos: Sequence[tuple[str, np.ndarray, Truth]], gray: bool = False) -> PhotoScore:
    """One detector on whole photos (no stereo: the classic detectors slide over the whole frame, upscaled
    2x so that 60-90 px walkers fill the 64x128 window), at the production score threshold; a box is a
    person found at IoU >= 0.4 with a truth box and false below IoU 0.3 with all of them."""
    cfg = Config().pedestrians
    cfg.roi_only = False
    cfg.full_frame_upscale = 2.0
    configure_branch(cfg, name)
    det = make_detector(cfg.detector, cfg)
    assert det is not None
    res = PhotoScore()
    for _, img, truths in photos:
        view = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if gray and img.ndim == 3 else img
        t0 = time.perf_counter()
        boxes: list[PersonBox] = [b for b in det.detect(view) if b.score >= cfg.score_threshold]
        res.ms.append((time.perf_counter() - t0) * 1e3)
        res.total += len(truths)
        res.found += sum(any(box_iou(b.bbox, t) >= 0.4 for b in boxes) for t in truths)
        res.reported += len(boxes)
        res.false += sum(all(box_iou(b.bbox, t) < 0.3 for t in truths) for b in boxes)
    return res


def photo_table(names: Sequence[str]) -> list[list[str]]:
    """Per branch, colour and gray: people found in the tuning and the held-out photos, precision, and
    boxes on the photos without people."""
    sets = photo_sets()
    rows = []
    for name in names:
        for gray in (False, True):
            tune, held, neg = (photo_scores(name, sets[k], gray) for k in ("tuning", "held-out", "negatives"))
            reported = tune.reported + held.reported
            rows.append([BRANCH[name], "gray" if gray else "as shot", f"{tune.found}/{tune.total}",
                         f"{held.found}/{held.total}",
                         pct(1 - (tune.false + held.false) / reported) if reported else "-", str(neg.reported),
                         f"{med(tune.ms + held.ms):.0f}"])
    return rows


def paper_hog_rows(frames: Sequence[StereoFrame], hog_roi_ms: float, repeats: int) -> list[list[str]]:
    """The HOG detector in the paper's setting (sliding over the whole 320x240 frame: the 4:3 middle of
    each 640x400 frame, resized) against the paper's 41 ms, and over the stereo's candidates at 640x400."""
    cfg = Config().pedestrians
    cfg.roi_only = False
    det = make_detector("hog", cfg)
    assert det is not None
    ms = []
    for _ in range(repeats):
        for f in frames:
            h, w = f.left_gray.shape
            cw = min(w, h * PAPER_HOG_SIZE[0] // PAPER_HOG_SIZE[1])
            x0 = (w - cw) // 2
            small = cv2.resize(f.left_gray[:, x0 : x0 + cw], PAPER_HOG_SIZE, interpolation=cv2.INTER_AREA)
            t0 = time.perf_counter()
            det.detect(small)
            ms.append((time.perf_counter() - t0) * 1e3)
    w, h = PAPER_HOG_SIZE
    return [
        [f"whole frame, {w}x{h} (the paper's setting)", f"{PAPER_HOG_MS:.0f}", f"{med(ms):.1f}", f"{med(ms) / PAPER_HOG_MS:.2f}"],
        ["stereo candidates only, 640x400 (default roi_only)", "", f"{hog_roi_ms:.1f}", f"{hog_roi_ms / PAPER_HOG_MS:.2f}"],
    ]


# --------------------------------------------------------------------------- tables


def _meets(t: Tally, target: float) -> bool:
    """A tally meets its target (an empty one has nothing to miss)."""
    rate = t.rate()
    return rate is None or rate >= target


def pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def tally(t: Tally) -> str:
    return "-" if not t.total else f"{pct(t.rate())} ({t.hits}/{t.total})"


def table(title: str, header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    print(f"\n{title}")
    print("  ".join(str(h).ljust(w) for h, w in zip(header, widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)))


def med(xs: Sequence[float]) -> float:
    return statistics.median(xs) if xs else float("nan")


def speed_ms(names: Sequence[str], frames: Sequence[StereoFrame], repeats: int) -> dict[str, float]:
    """Median whole-pipeline milliseconds per frame for each detector ("none" too) and for SGBM alone,
    measured interleaved on the same frames so that the machine's load hits all alike."""
    calib = frames[0].calibration
    pipelines = {}
    for name in ["none", *names, *(["ssd-sequential"] if "ssd" in names else [])]:
        cfg = Config()
        configure_branch(cfg.pedestrians, name)
        pipelines[name] = Perception(cfg, calib)
    ms: dict[str, list[float]] = {k: [] for k in ["sgbm", *pipelines]}
    for rep in range(repeats):
        for i, f in enumerate(frames):
            t0 = time.perf_counter()
            pipelines["none"].stereo.matcher().compute(f.left_gray, f.right_gray)  # type: ignore[arg-type]
            ms["sgbm"].append((time.perf_counter() - t0) * 1e3)
            for name, p in pipelines.items():
                f.timestamp_ns = (rep * len(frames) + i) * FRAME_NS
                t0 = time.perf_counter()
                p.process(f)
                ms[name].append((time.perf_counter() - t0) * 1e3)
    return {k: med(v) for k, v in ms.items()}


def ssd_cost(frames: Sequence[StereoFrame], repeats: int) -> tuple[list[list[str]], list[list[str]]]:
    """The SSD's cost split on ``frames``: (session option rows, tiles-vs-candidate-crops rows)."""
    from perception.pedestrians.base import person_search_window, to_bgr
    from perception.pedestrians.ssd import BUNDLED_INT8_MODEL, SSDDetector, _session

    cfg = Config()
    det = SSDDetector.from_config(cfg.pedestrians)
    assert isinstance(det, SSDDetector)
    windows = []
    for f in frames:
        bgr = to_bgr(f.color if f.color is not None else f.left)
        windows += [bgr[y : y + h, x : x + w] for x, y, w, h in det.tile_windows(bgr.shape[1], bgr.shape[0])]
    pre: list[float] = []
    dec: list[float] = []
    tensors = []
    for win in windows:
        t0 = time.perf_counter()
        tensors.append(det.input_tensor(win))
        pre.append((time.perf_counter() - t0) * 1e3)
    variants = [("the float32 model: 1 thread, all optimizations, sequential (default)", 1, "all", False),
                ("2 threads, all, sequential", 2, "all", False), ("1 thread, basic, sequential", 1, "basic", False),
                ("1 thread, extended, sequential", 1, "extended", False), ("1 thread, all, parallel", 1, "all", True),
                ("2 threads, all, parallel", 2, "all", True)]
    sessions = [(label, _session(det.model_path, th, opt, par)) for label, th, opt, par in variants]
    sessions.append(("the int8 model (person_ssdlite_int8.onnx), 1 thread, all, sequential",
                     _session(BUNDLED_INT8_MODEL, 1, "all", False)))
    run_ms: dict[str, list[float]] = {label: [] for label, _ in sessions}
    for _ in range(repeats):
        for t, win in zip(tensors, windows, strict=True):
            for label, sess in sessions:  # interleaved: the machine's load hits all alike
                t0 = time.perf_counter()
                out = det.run(t, sess)
                run_ms[label].append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            det.decode(out, win.shape[1], win.shape[0])
            dec.append((time.perf_counter() - t0) * 1e3)
    option_rows = [[label, f"{med(pre):.1f}", f"{med(v):.1f}", f"{min(v):.1f}", f"{med(dec):.2f}"]
                   for label, v in run_ms.items()]

    # whole frames: 2 tiles vs one crop per stereo obstacle candidate (needs the stereo first)
    none_cfg = Config()
    none_cfg.pedestrians.detector = "none"
    perception = Perception(none_cfg, frames[0].calibration)
    tiles_ms: list[float] = []
    seq_ms: list[float] = []
    batch_ms: list[float] = []
    n_crops: list[float] = []
    for f in frames:
        image = f.color if f.color is not None else f.left
        obstacles = perception.process(f).obstacles
        bgr = to_bgr(image)
        crops = []
        for o in obstacles:
            x, y, w, h = person_search_window(o.bbox, bgr.shape[1], bgr.shape[0], cfg.pedestrians.roi_margin_frac)
            side = max(w, h)
            crops.append(bgr[y : y + side, max(0, x + w // 2 - side // 2) : x + w // 2 + side // 2])
        n_crops.append(len(crops))
        t0 = time.perf_counter()
        det.detect(image)
        tiles_ms.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        for c in crops:
            det._detect_window(c)
        seq_ms.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        if crops:
            det.run(np.concatenate([det.input_tensor(c) for c in crops]))
        batch_ms.append((time.perf_counter() - t0) * 1e3)
    n_windows = len(det.tile_windows(frames[0].calibration.width, frames[0].calibration.height))
    crop_rows = [
        [f"{n_windows} square windows (concurrent with the stereo)", f"{n_windows}", f"{med(tiles_ms):.1f}", "no"],
        ["1 crop per obstacle candidate, sequential", f"{med(n_crops):.0f} (max {max(n_crops):.0f})",
         f"{med(seq_ms):.1f}", "yes"],
        ["1 crop per obstacle candidate, one batch", f"{med(n_crops):.0f} (max {max(n_crops):.0f})",
         f"{med(batch_ms):.1f}", "yes"],
    ]
    return option_rows, crop_rows


def ssd_size_rows(frames: Sequence[StereoFrame], repeats: int) -> list[list[str]]:
    """The SSD's whole-frame cost (automatic windows) on the 640x400 gray bench frames and on real
    1224x370 frames (bench/people.py, KITTI's camera: the stage's ``set_view``), interleaved."""
    from perception.pedestrians.ssd import SSDDetector
    from perception.pedestrians.stage import stop_person_frac

    cfg = Config()
    small = SSDDetector.from_config(cfg.pedestrians)
    small.set_view(stop_person_frac(frames[0].calibration, cfg.stop.stop_distance_m))
    wide = SSDDetector.from_config(cfg.pedestrians)
    wide.set_view(stop_person_frac(kitti_calibration(), cfg.stop.stop_distance_m))
    street = leuven_street()
    wide_imgs = [wide_vtest()[0], street, *[paste_person(street, c, KITTI_WIDE[0] // 2, 330, 165)[0]
                                           for c in cutouts("held-out")]]
    wide_imgs += [cv2.cvtColor(i, cv2.COLOR_BGR2GRAY) for i in wide_imgs]
    ms: dict[str, list[float]] = {"small": [], "wide": []}
    small.detect(frames[0].left)
    wide.detect(wide_imgs[0])  # warm-up
    for _ in range(repeats):
        for f, img in zip(frames, [wide_imgs[i % len(wide_imgs)] for i in range(len(frames))], strict=True):
            for key, det, view in (("small", small, f.left), ("wide", wide, img)):
                t0 = time.perf_counter()
                det.detect(view)
                ms[key].append((time.perf_counter() - t0) * 1e3)
    rows = []
    for key, det, (w, h) in (("small", small, frames[0].calibration.image_size), ("wide", wide, KITTI_WIDE)):
        n = len(det.tile_windows(w, h))
        rows.append([f"{w}x{h}", str(n), f"{med(ms[key]):.1f}", f"{med(ms[key]) / n:.1f}"])
    return rows


def run(quick: bool, names: Sequence[str], seed: int = 0, out: Callable[[str], None] = print) -> int:
    t0 = time.perf_counter()
    cases = (single_cases(quick, seed) + walkup_cases(quick, seed) + stepin_cases(quick, seed)
             + crossing_cases(quick, seed) + empty_cases(quick, seed))
    held_cases = (single_cases(quick, seed, "held-out") + walkup_cases(quick, seed, "held-out")
                  + crossing_cases(quick, seed, "held-out"))
    n_frames = sum(len(c.frames) for c in cases + held_cases)
    out(f"rendered {n_frames} frames ({len(cases) + len(held_cases)} scenes) in {time.perf_counter() - t0:.0f} s")
    results, held = [], []
    for name in names:
        t1 = time.perf_counter()
        results.append(evaluate(name, cases))
        held.append(evaluate(name, held_cases))
        log.info("%s: %.0f s", name, time.perf_counter() - t1)

    photo_neg = {name: sum(photo_scores(name, photo_sets()["negatives"], g).reported for g in (False, True))
                 for name in names}
    rows = []
    for r, h in zip(results, held, strict=True):
        for set_name, x in (("tuning", r), ("held-out", h)):
            verdict = ""
            if set_name == "held-out":
                ok = (_meets(x.head, TARGET_RECALL_HEAD) and _meets(x.legs, TARGET_RECALL_LEGS)
                      and _meets(x.crossing, TARGET_RECALL_CROSSING) and _meets(x.walk_legs, TARGET_RECALL_LEGS)
                      and x.labels_all == x.labels_true)
                verdict = "PASS" if ok else "FAIL"
            rows.append([BRANCH[r.name], set_name, tally(x.head), tally(x.legs), tally(x.far), tally(x.walk_legs),
                         tally(x.crossing), pct(x.labels_true / x.labels_all) if x.labels_all else "-", verdict])
    table(
        "Recall of pedestrians on the people tuned on and on people held out (bench/people.py; real cut-outs "
        "among a carton and a post, gray frames); pass/fail on the held-out people",
        ["branch", "people", f"head in view <= 8 m (target {pct(TARGET_RECALL_HEAD)})",
         f"legs only 2-4 m (target {pct(TARGET_RECALL_LEGS)})", "8-10 m",
         f"walk-up legs only (target {pct(TARGET_RECALL_LEGS)})",
         f"crossing 3-6 m, every frame (target {pct(TARGET_RECALL_CROSSING)})", "precision", "held-out"],
        rows,
    )
    table(
        "Crossings (1.4 m/s across the path, 10 fps, gray): share of the frames that label the person",
        ["branch", "people", *[f"{d:.1f} m" for d in CROSSING_DISTANCES_M]],
        [[BRANCH[r.name], set_name, *[tally(x.crossing_at.get(d, Tally())) for d in CROSSING_DISTANCES_M]]
         for r, h in zip(results, held, strict=True) for set_name, x in (("tuning", r), ("held-out", h))],
    )
    table(
        "Nothing that is not a person is labelled a person (target: zero everywhere)",
        ["branch", "obstacle-only scenes: false labels", "frames with a stop",
         "labels off the person in person scenes", "boxes on real photos without people (as shot + gray)", ""],
        [[BRANCH[r.name], str(r.false_labels), f"{r.false_stops.hits}/{r.false_stops.total}",
          str(r.labels_all - r.labels_true + h.labels_all - h.labels_true), str(photo_neg[r.name]),
          "PASS" if r.false_labels == 0 and r.false_stops.hits == 0 and photo_neg[r.name] == 0
          and r.labels_all == r.labels_true and h.labels_all == h.labels_true else "FAIL"]
         for r, h in zip(results, held, strict=True)],
    )
    table(
        f"Stop latency: a person steps into view 5 m ahead (target {TARGET_STOP_MS:.0f} ms at 10 fps)",
        ["branch", "median ms", "max ms", "never stopped"],
        [[BRANCH[r.name], f"{med([x for x in r.stop_latency_ms if math.isfinite(x)]):.0f}",
          f"{max([x for x in r.stop_latency_ms if math.isfinite(x)], default=float('nan')):.0f}",
          str(sum(not math.isfinite(x) for x in r.stop_latency_ms))] for r in results],
    )
    table(
        "Real photographs directly, whole frame (HOG/cascade upscaled 2x): tuning people's photos (basketball1, "
        "vtest frame 300, the same at 1224x370), held-out (astronaut; held-out people in a 1224x370 street); "
        "negatives: coffee, cat, rocket, grass, street, building, cartons",
        ["branch", "image", "tuning found", "held-out found", "precision", "boxes on negatives", "ms per photo"],
        photo_table(names),
    )
    speed_frames = [c.frames[0] for c in cases if c.kind == "single"][: 6 if quick else 20]
    speed = speed_ms(names, speed_frames, 1 if quick else 3)
    sgbm = speed["sgbm"]
    rows = [["none (stereo + obstacles only)", "-", f"{speed['none']:.1f}", f"{1e3 / speed['none']:.1f}",
             f"{sgbm / speed['none']:.2f}", "yes" if 1e3 / speed["none"] >= TARGET_FPS else "no"]]
    for r in results:
        total = speed[r.name]
        rows.append([BRANCH[r.name], f"{med(r.detector_ms):.1f}", f"{total:.1f}", f"{1e3 / total:.1f}",
                     f"{sgbm / total:.2f}", "yes" if 1e3 / total >= TARGET_FPS else "no"])
    if "ssd-sequential" in speed:
        total = speed["ssd-sequential"]
        rows.append([f"{BRANCH['ssd']}, not beside the stereo", "", f"{total:.1f}", f"{1e3 / total:.1f}",
                     f"{sgbm / total:.2f}", "yes" if 1e3 / total >= TARGET_FPS else "no"])
    table(
        f"Speed at 640x400, 2 cores (medians; same frames for all; the SSD runs on a worker thread beside "
        f"the stereo's second band; OpenCV SGBM alone {sgbm:.1f} ms = {1e3 / sgbm:.1f} fps)",
        ["pipeline", "detector alone ms", "pipeline ms", "pipeline fps", "fps / SGBM-alone fps",
         f">= {TARGET_FPS:.0f} fps"],
        rows,
    )
    hog = next((r for r in results if r.name == "hog"), None)
    if hog is not None:
        table(
            "PD-ML HOG speed against the paper (medians, ms per frame)",
            ["HOG over", "paper ms", "ms", "x paper"],
            paper_hog_rows(speed_frames, med(hog.detector_ms), 1 if quick else 3),
        )
    if "ssd" in names:
        option_rows, crop_rows = ssd_cost(speed_frames[: 4 if quick else 10], 1 if quick else 3)
        table(
            "SSD cost per 300x300 window (medians; preprocessing = resize + colour + tensor)",
            ["onnxruntime session", "preprocess ms", "session.run ms", "best ms", "decode ms"],
            option_rows,
        )
        table(
            "SSD whole frame by frame size (automatic square windows covering the frame; medians)",
            ["frame", "windows", "ms per frame", "ms per window"],
            ssd_size_rows(speed_frames, 1 if quick else 3),
        )
        table(
            "SSD per frame: full-height tiles vs one crop per stereo obstacle candidate (medians)",
            ["SSD input", "inferences per frame", "ms per frame", "waits for the stereo"],
            crop_rows,
        )
    for r in results:
        if r.errors:
            out(f"\n{BRANCH[r.name]}: the pipeline raised on {len(r.errors)} frames, e.g. {r.errors[0]}")
    out(f"\ntotal {time.perf_counter() - t0:.0f} s on {n_frames} frames per branch")
    return 0


def main(args: argparse.Namespace) -> int:
    logging.getLogger("perception.stop_decision").setLevel(logging.WARNING)  # one line per stop: too many here
    names = [d for d in getattr(args, "detectors", None) or DETECTORS]
    return run(quick_flag(args), names)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--detectors", nargs="*", choices=DETECTORS)
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    sys.exit(main(ap.parse_args()))
