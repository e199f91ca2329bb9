"""The pedestrian stages of the pipeline: detect -> fuse -> track -> stop decision.

``PedestrianStages(config, calibration).install(perception)`` adds three
stages after "obstacles": "pedestrians" (person boxes on ``frame.color`` when
the recording has colour, else on the left mono image, fused with the
obstacles), "tracking" (stable ``Obstacle.id``, sticky pedestrian label) and
"stop" (``FrameResult.stop`` with hysteresis).  With ``detector = "none"``
the tracking and the stop logic still run (nothing is ever a pedestrian).
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np

from camera.frames import Calibration
from mowerd.config import Config
from perception.fusion import PersonSighting, fuse
from perception.pedestrians import make_detector
from perception.pedestrians.base import Box, PersonBox, PersonDetector
from perception.stop_decision import StopDecision
from perception.tracking import ObstacleTracker

if TYPE_CHECKING:
    from perception.pipeline import FrameContext, Perception

log = logging.getLogger(__name__)

_DEFAULT = object()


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
        self.tracker = ObstacleTracker(pc.track_gate_m, pc.track_max_missed_frames, pc.fusion_min_overlap)
        self.stop_decision = StopDecision(config.stop)
        #: the last frame's person boxes (left-image pixels) and where they are
        self.sightings: list[PersonSighting] = []

    def install(self, perception: Perception, after: str = "obstacles") -> None:
        perception.insert_stage("pedestrians", self.stage_pedestrians, after=after)
        perception.insert_stage("tracking", self.stage_tracking, after="pedestrians")
        perception.insert_stage("stop", self.stage_stop, after="tracking")

    def detect(self, image: np.ndarray, rois: list[Box]) -> list[PersonBox]:
        """Person boxes in left-image pixels; ``image`` may be the colour view at another resolution."""
        if self.detector is None:
            return []
        sx = image.shape[1] / float(self.calibration.width)
        sy = image.shape[0] / float(self.calibration.height)
        scaled = sx != 1.0 or sy != 1.0
        if scaled:
            rois = [_scale_box(r, sx, sy) for r in rois]
        boxes = self.detector.detect(image, rois if self.detector.uses_rois else None)
        if scaled:
            boxes = [PersonBox(*_scale_box(b.bbox, 1 / sx, 1 / sy), b.score) for b in boxes]
        return boxes

    # -- the stages ---------------------------------------------------------------------------
    def stage_pedestrians(self, ctx: FrameContext) -> None:
        frame = ctx.frame
        image = frame.color if frame.color is not None else frame.left
        boxes = self.detect(image, [o.bbox for o in ctx.obstacles])
        depth = ctx.depth.depth_m if ctx.depth is not None else None
        pc = self.config.pedestrians
        self.sightings = fuse(
            boxes, ctx.obstacles, pc.fusion_min_overlap, depth, self.calibration,
            pc.score_threshold, pc.fused_score_threshold,
        )

    def stage_tracking(self, ctx: FrameContext) -> None:
        self.tracker.update(ctx.obstacles, ctx.frame.timestamp_ns)

    def stage_stop(self, ctx: FrameContext) -> None:
        distances: list[float | None] = [o.distance_m for o in ctx.obstacles if o.pedestrian]
        distances += [s.distance_m for s in self.sightings if not s.obstacle_indices]
        ctx.stop = self.stop_decision.update(ctx.frame.timestamp_ns, distances)
