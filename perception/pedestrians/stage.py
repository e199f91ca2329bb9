"""The pedestrian stages of the pipeline: detect -> fuse -> track -> stop decision.

``PedestrianStages(config, calibration).install(perception)`` adds these
stages after "obstacles": "tracking" (stable ``Obstacle.id`` and the tracks'
evidence, from the stereo alone), "obstacles_ready" (the frame's reported
obstacles handed out before the person detector's result, when it cannot
change them: ``Perception.process``'s ``on_obstacles``), "pedestrians"
(person boxes on ``frame.color`` when the recording has colour, else on the
left mono image, fused with the obstacles), "labels" (the sticky pedestrian
label along the tracks), "stop" (``FrameResult.stop`` with hysteresis) and
"evidence" (what is reported).  With ``detector = "none"`` the tracking and
the stop logic still run (nothing is ever a pedestrian).
Obstacles that may be legs only (cut by the image's top, person-wide, near)
and that no person box explains get a second look (``detect_legs``: the SSD
on a window with room above the legs) before the fusion.

A detector that needs no obstacle candidates (the SSD looks at the whole
frame) starts at the beginning of the frame, in parts (the SSD's windows),
on a worker thread of its own a few nice levels below the perception's
(``pedestrians.worker_nice``, perception/thread_priority.py), so it runs
while the perception thread and the stereo's worker match their bands and
the obstacles are extracted (onnxruntime and OpenCV release the GIL), and
takes what CPU the bands leave; the "pedestrians" stage then runs the parts
the worker has not begun yet itself (perception/work_sharing.py), waits for
the others and fuses.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

import numpy as np

from camera.frames import Calibration
from mowerd.config import Config
from perception.fusion import CUT_EDGE_PX, PersonSighting, fuse, overlap
from perception.pedestrians import make_detector
from perception.pedestrians.base import Box, PersonBox, PersonDetector
from perception.result import Obstacle
from perception.stop_decision import StopDecision
from perception.thread_priority import lowered_pool
from perception.tracking import ObstacleTracker
from perception.work_sharing import join_taking_back

if TYPE_CHECKING:
    from perception.pipeline import FrameContext, Perception

log = logging.getLogger(__name__)

_DEFAULT = object()


#: the person the whole-frame search is scaled for (issue 9: a person at the stop distance, fy * 1.7 / 8 px)
PERSON_HEIGHT_M = 1.7


def stop_person_frac(calibration: Calibration, stop_distance_m: float) -> float | None:
    """How tall a ``PERSON_HEIGHT_M`` person at the stop distance is, as a fraction of the image's height
    (the same for a colour view of another resolution and the same field of view)."""
    if stop_distance_m <= 0 or calibration.height <= 0:
        return None
    return calibration.fy * PERSON_HEIGHT_M / stop_distance_m / calibration.height


@dataclasses.dataclass
class PendingDetection:
    """A whole-frame detection ``stage_start`` began on the workers: the image, its parts (the SSD's
    windows) and their futures; it travels with its frame (``FrameContext.pending_people``)."""

    image: np.ndarray
    parts: list[Callable[[], Any]]
    futures: list[Future[Any]]


def _scale_box(b: Box, sx: float, sy: float) -> Box:
    return (int(round(b[0] * sx)), int(round(b[1] * sy)), int(round(b[2] * sx)), int(round(b[3] * sy)))


class PedestrianStages:
    """State of the pedestrian stages across frames (the tracks and the stop hysteresis)."""

    def __init__(
        self,
        config: Config,
        calibration: Calibration,
        detector: PersonDetector | None | object = _DEFAULT,
    ) -> None:
        self.config = config
        self.calibration = calibration
        pc = config.pedestrians
        self.detector: PersonDetector | None = (
            make_detector(pc.detector, pc) if detector is _DEFAULT else detector  # type: ignore[assignment]
        )
        if self.detector is not None:
            self.detector.set_view(stop_person_frac(calibration, config.stop.stop_distance_m))
        self.tracker = ObstacleTracker(
            pc.track_gate_m, pc.track_max_missed_frames, pc.fusion_min_overlap, pc.track_confirm_frames
        )
        self.stop_decision = StopDecision(config.stop)
        #: the last frame's person boxes (left-image pixels) and where they are
        self.sightings: list[PersonSighting] = []
        self.concurrent = self.detector is not None and not self.detector.uses_rois and pc.concurrent
        #: the whole-frame detection's worker thread (``install``)
        self._pool: ThreadPoolExecutor | None = None

    def install(self, perception: Perception, after: str = "obstacles") -> None:
        if self.concurrent:
            # on a worker of its own below the perception's priority (``worker_nice``): the stereo's bands
            # hold up the perception thread, the detection only the "pedestrians" stage after the obstacles
            self._pool = lowered_pool(1, "perception-people", self.config.pedestrians.worker_nice)
            perception.insert_stage("pedestrians_start", self.stage_start, after="depth_start")
        perception.insert_stage("tracking", self.stage_tracking, after=after)
        perception.insert_stage("obstacles_ready", self.stage_obstacles_ready, after="tracking")
        perception.insert_stage("pedestrians", self.stage_pedestrians, after="obstacles_ready")
        perception.insert_stage("labels", self.stage_labels, after="pedestrians")
        perception.insert_stage("stop", self.stage_stop, after="labels")
        perception.insert_stage("evidence", self.stage_evidence, after="stop")

    def detect(self, image: np.ndarray, rois: list[Box]) -> list[PersonBox]:
        """Person boxes in left-image pixels; ``image`` may be the colour view at another resolution."""
        if self.detector is None:
            return []
        det = self.detector
        return self._in_image(image, rois, lambda img, r: det.detect(img, r if det.uses_rois else None))

    def legs_candidates(self, obstacles: Sequence[Obstacle], found: Sequence[PersonBox]) -> list[Box]:
        """Obstacles that may be a person's legs (``legs_*`` in the config): cut by the image's top,
        person-wide, near, and not yet explained by a box in ``found``; the nearest ``legs_max_candidates``."""
        pc = self.config.pedestrians
        near_first = sorted(obstacles, key=lambda o: o.distance_m)
        return [
            o.bbox for o in near_first
            if o.bbox[1] <= CUT_EDGE_PX
            and pc.legs_min_width_m <= o.width_m <= pc.legs_max_width_m
            and o.distance_m <= pc.legs_max_distance_m
            and not any(
                b.score >= pc.fused_score_threshold and overlap(b.bbox, o.bbox) >= pc.fusion_min_overlap for b in found
            )
        ][: max(0, pc.legs_max_candidates)]

    def detect_legs(self, image: np.ndarray, obstacles: Sequence[Obstacle], found: Sequence[PersonBox]) -> list[PersonBox]:
        """The detector's second look at the ``legs_candidates``: a candidate on which it finds a person
        becomes a person box of the candidate's own extent (the window is wide: its box may also cover
        a post further away, which must not be fused with it); nothing else is kept."""
        pc = self.config.pedestrians
        if self.detector is None or not pc.legs_second_look:
            return []
        candidates = self.legs_candidates(obstacles, found)
        if not candidates:
            return []
        boxes = self._in_image(image, candidates, self.detector.detect_legs)
        confirmed = []
        for c in candidates:
            scores = [b.score for b in boxes if overlap(b.bbox, c) >= pc.fusion_min_overlap]
            if scores:
                confirmed.append(PersonBox(*c, max(scores)))
        return confirmed

    def _in_image(
        self, image: np.ndarray, rois: list[Box], run: Callable[[np.ndarray, list[Box]], list[PersonBox]]
    ) -> list[PersonBox]:
        """``run(image, rois)`` with ``rois`` and the boxes it returns mapped between left-image pixels and
        ``image``'s (the colour view may have another resolution)."""
        sx = image.shape[1] / float(self.calibration.width)
        sy = image.shape[0] / float(self.calibration.height)
        scaled = sx != 1.0 or sy != 1.0
        if scaled:
            rois = [_scale_box(r, sx, sy) for r in rois]
        boxes = run(image, rois)
        if scaled:
            boxes = [PersonBox(*_scale_box(b.bbox, 1 / sx, 1 / sy), b.score) for b in boxes]
        return boxes

    def close(self) -> None:
        """Stop the detection's worker thread (after the work it has been given)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)

    def reset(self) -> None:
        """Forget the tracks and the stop state (a new recording or scene)."""
        self.tracker.reset()
        self.stop_decision = StopDecision(self.config.stop)
        self.sightings = []

    # -- the stages ---------------------------------------------------------------------------
    @staticmethod
    def _image(ctx: FrameContext) -> np.ndarray:
        frame = ctx.frame
        return frame.color if frame.color is not None else frame.left

    def stage_start(self, ctx: FrameContext) -> None:
        assert self._pool is not None and self.detector is not None
        image = self._image(ctx)
        parts = self.detector.detect_parts(image)
        ctx.pending_people = PendingDetection(image, parts, [self._pool.submit(part) for part in parts])

    def _finish_detection(self, pending: PendingDetection) -> list[PersonBox]:
        """The boxes of the detection ``stage_start`` began: the parts (the SSD's windows) no worker has
        begun yet run here (``perception.work_sharing``)."""
        det = self.detector
        assert det is not None
        results = join_taking_back(pending.futures, lambda i: pending.parts[i]())
        return self._in_image(pending.image, [], lambda img, _rois: det.combine(img, results))

    def stage_pedestrians(self, ctx: FrameContext) -> None:
        pending, ctx.pending_people = ctx.pending_people, None
        if pending is not None:
            boxes = self._finish_detection(pending)
        else:
            boxes = self.detect(self._image(ctx), [o.bbox for o in ctx.obstacles])
        boxes = boxes + self.detect_legs(self._image(ctx), ctx.obstacles, boxes)
        depth = ctx.depth.depth_m if ctx.depth is not None else None
        pc = self.config.pedestrians
        self.sightings = fuse(
            boxes, ctx.obstacles, pc.fusion_min_overlap, depth, self.calibration,
            pc.score_threshold, pc.fused_score_threshold, (pc.min_person_height_m, pc.max_person_height_m),
            pc.min_person_extent_m, ctx.ground.plane if ctx.ground is not None else None,
        )

    def stage_tracking(self, ctx: FrameContext) -> None:
        self.tracker.associate(ctx.obstacles, ctx.frame.timestamp_ns)

    def stage_labels(self, ctx: FrameContext) -> None:
        self.tracker.label(ctx.obstacles)

    def reported_before_detection(self, obstacles: Sequence[Obstacle]) -> list[Obstacle] | None:
        """The obstacles ``stage_evidence`` will report, known before this frame's person detection: those
        whose track has the evidence or was a pedestrian already; ``None`` when another one's fate hangs
        on the detector (a weak blob is reported if it is labelled a pedestrian in this frame)."""
        need = self.config.obstacles.min_evidence
        reported = []
        for o in obstacles:
            if self.tracker.evidence(o.id) >= need or self.tracker.labelled_before(o.id):
                reported.append(o)
            elif self.detector is not None:
                return None
        return reported

    def stage_obstacles_ready(self, ctx: FrameContext) -> None:
        """Hand the frame's reported obstacles (copies: the later stages label them) to ``on_obstacles``
        when the person detector cannot change them; otherwise they come with the whole frame."""
        if ctx.on_obstacles is None:
            return
        reported = self.reported_before_detection(ctx.obstacles)
        if reported is not None:
            ctx.on_obstacles(ctx.result([dataclasses.replace(o) for o in reported]))

    def stage_evidence(self, ctx: FrameContext) -> None:
        """Report an obstacle once its track has gathered ``obstacles.min_evidence``: a clear one (a
        coherent, refined face: confidence ~1) in its first frame, a weak blob (a smear, an unrefined
        or incoherent piece) only when the next frames see it again, so a blob that appears once and
        vanishes is never reported.  Pedestrians are always reported (and the stop was decided before
        this stage: nothing here delays it)."""
        need = self.config.obstacles.min_evidence
        kept = [o for o in ctx.obstacles if o.pedestrian or self.tracker.evidence(o.id) >= need]
        if len(kept) < len(ctx.obstacles):
            log.debug("frame %d: %d obstacle(s) wait for more evidence", ctx.frame.index, len(ctx.obstacles) - len(kept))
        ctx.obstacles = kept

    def stage_stop(self, ctx: FrameContext) -> None:
        distances: list[float | None] = [o.distance_m for o in ctx.obstacles if o.pedestrian]
        distances += [s.distance_m for s in self.sightings if not s.obstacle_indices]
        ctx.stop = self.stop_decision.update(ctx.frame.timestamp_ns, distances)
