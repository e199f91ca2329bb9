"""The perception pipeline: a list of named stages over one per-frame context.

``Perception(config, calibration).process(frame) -> FrameResult``.  Each stage reads what the
earlier ones left in the ``FrameContext`` and adds its own part (extract -> compute -> emit);
the time of every stage is recorded in ``FrameResult.stage_ms`` under its name.  A later stage
(pedestrians, tracking, stop logic) is added with ``insert_stage``::

    perception.insert_stage("pedestrians", detect, after="obstacles")

``process(frame, on_obstacles)`` hands out the frame's reported obstacles as soon as they are known,
before the person detector's result (``obstacles_ready`` in perception/pedestrians/stage.py): what
OBSTACLE_DISTANCE and DISTANCE_SENSOR carry can leave while the SSD finishes.

``process_stream(frames)`` gives the same results for a sequence whose next frame is at hand (a
recording replayed as fast as it goes): each frame's depth is begun on the workers while the frame
before it finishes its obstacles and its person detection, so the second core is not idle there.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from camera.device_depth import DEVICE_MASK_FAT_PX
from camera.frames import Calibration, Mount, StereoFrame
from mowerd.config import Config
from mowerd.errors import ConfigError
from perception.blas_threads import single_threaded_blas
from perception.depth import DepthMap, PendingDepth, StereoDepth
from perception.geometry import GroundPlane
from perception.ground import GroundEstimator, GroundFit
from perception.near_zone import near_zone_columns
from perception.obstacles import ObstacleExtractor
from perception.pedestrians.stage import PedestrianStages, PendingDetection
from perception.result import FrameResult, Obstacle
from perception.vertical_alignment import VerticalAlignment

log = logging.getLogger(__name__)

@dataclass
class FrameContext:
    """Everything the stages know about one frame; each stage fills its fields."""

    frame: StereoFrame
    left_gray: np.ndarray
    right_gray: np.ndarray | None
    pending_depth: PendingDepth | None = None
    #: the person detection begun on the workers (perception/pedestrians/stage.py ``stage_start``)
    pending_people: PendingDetection | None = None
    depth: DepthMap | None = None
    ground: GroundFit | None = None
    obstacles: list[Obstacle] = field(default_factory=list)
    confident: bool = True
    #: how far this frame resolves an obstacle from the ground (ground.resolve_sigmas); clear means clear to here
    range_m: float = float("inf")
    #: (W,) image columns where something may be nearer than depth.min_range_m (perception.near_zone)
    near_unknown: np.ndarray | None = None
    stop: bool = False
    #: the rms vertical offset the right view was resampled by (perception/vertical_alignment.py; 0: none)
    vertical_offset_px: float = 0.0
    stage_ms: dict[str, float] = field(default_factory=dict)
    #: when the frame's processing began (time.perf_counter), for the latency of what is handed out early
    started: float = field(default_factory=time.perf_counter)
    #: told the frame's reported obstacles once they are final, before the person detector's result
    on_obstacles: ObstaclesReady | None = None

    def result(self, obstacles: list[Obstacle]) -> FrameResult:
        """The frame's result as far as the stages have come, with ``obstacles`` as its obstacles and the
        latency up to now."""
        assert self.depth is not None
        return FrameResult(
            frame=self.frame.index,
            timestamp_ns=self.frame.timestamp_ns,
            obstacles=obstacles,
            stop=self.stop,
            latency_ms=(time.perf_counter() - self.started) * 1e3,
            stage_ms=dict(self.stage_ms),
            depth_m=self.depth.depth_m,
            confident=self.confident,
            range_m=self.range_m,
            near_unknown=self.near_unknown,
            vertical_offset_px=self.vertical_offset_px,
        )

    @property
    def plane(self) -> GroundPlane:
        assert self.ground is not None, "the ground stage has not run"
        return self.ground.plane


Stage = Callable[[FrameContext], None]
#: the stages that depend on their frame's images alone, not on the frames before it (no tracks, no
#: stop state; the rig's vertical offset they resample the right view by was measured by the frames before
#: the one ahead): ``Perception.process_stream`` runs them, where they lead the stages, one frame ahead
AHEAD_STAGES = frozenset({"depth_start", "pedestrians_start"})
#: sees a frame's obstacles before the frame is complete (``Perception.process``)
ObstaclesReady = Callable[[FrameResult], None]


def effective_calibration(config: Config, calib: Calibration) -> Calibration:
    """The calibration with the config's mount overrides (``camera.mount_*``) applied."""
    cam = config.camera
    if cam.mount_height_m is None and cam.mount_pitch_deg is None and cam.mount_roll_deg is None:
        return calib
    m = calib.mount
    return calib.with_mount(
        Mount(
            m.height_m if cam.mount_height_m is None else cam.mount_height_m,
            m.pitch_deg if cam.mount_pitch_deg is None else cam.mount_pitch_deg,
            m.roll_deg if cam.mount_roll_deg is None else cam.mount_roll_deg,
        )
    )


class Perception:
    def __init__(self, config: Config, calibration: Calibration) -> None:
        self.config = config
        single_threaded_blas()  # idle BLAS workers spin and take a core from SGBM and the SSD (perception/blas_threads.py)
        self.calibration = effective_calibration(config, calibration)
        self.stereo = StereoDepth(config.depth, self.calibration)
        dc = config.depth
        #: the right views onto the left views' rows (a rig whose rectification has drifted)
        self.alignment = VerticalAlignment(dc.vertical_check_frames, dc.vertical_min_rms_px, dc.vertical_search_px,
                                           self.stereo.num_disparities)
        self.ground_estimator = GroundEstimator(config.ground, self.calibration)
        self.extractor = ObstacleExtractor(config.obstacles, config.ground, config.depth, self.calibration)
        # pedestrians -> tracking -> stop (perception/pedestrians/stage.py); detector from config
        self.pedestrians = PedestrianStages(config, self.calibration)
        #: the worker threads beside the perception thread: one per SGBM band but the first (depth.bands);
        #: whatever no worker has begun when the perception thread needs it, it does itself
        #: (perception/work_sharing.py). A whole-frame person detector has a worker of its own, at a lower
        #: priority (perception/pedestrians/stage.py): three threads on two cores, so when another process
        #: takes a core the scheduler's fair share still gives the perception most of the cores (bench/latency.py)
        self.worker = ThreadPoolExecutor(max(1, config.depth.bands - 1), thread_name_prefix="perception-worker")
        self.stages: list[tuple[str, Stage]] = [
            ("depth_start", self.stage_depth_start),
            ("depth", self.stage_depth),
            ("ground", self.stage_ground),
            ("near_zone", self.stage_near_zone),
            ("obstacles", self.stage_obstacles),
        ]
        self.pedestrians.install(self)
        #: the share of SGBM's rows matched on this thread (depth.first_band_share; None: an even split)
        share = config.depth.first_band_share
        self.first_band_share: float | None = share if share > 0 else None

    # -- composition -------------------------------------------------------------------------
    def insert_stage(self, name: str, stage: Stage, after: str | None = None) -> None:
        """Add a stage after the named one (at the end when ``after`` is None)."""
        if after is None:
            self.stages.append((name, stage))
            return
        for i, (n, _) in enumerate(self.stages):
            if n == after:
                self.stages.insert(i + 1, (name, stage))
                return
        raise ValueError(f"no stage named {after!r}")

    def close(self) -> None:
        """Stop the worker threads (after the work they have been given)."""
        self.worker.shutdown(wait=True)
        self.pedestrians.close()

    # -- the stages --------------------------------------------------------------------------
    def stage_depth_start(self, ctx: FrameContext) -> None:
        f = ctx.frame
        if ctx.right_gray is not None:  # (the OAK's own depth too: its right view serves the face refinement)
            ctx.right_gray = self.alignment.right_view(ctx.left_gray, ctx.right_gray)
            applied = self.alignment.applied
            ctx.vertical_offset_px = 0.0 if applied is None else applied.rms_px()
            if self.alignment.off_rows:  # safety: the views cannot be matched on their rows
                ctx.confident = False
        if f.depth_m is None and ctx.right_gray is not None:
            pool = self.worker if self.config.depth.bands > 1 else None
            ctx.pending_depth = self.stereo.start(ctx.left_gray, ctx.right_gray, pool, self.first_band_share)

    def stage_depth(self, ctx: FrameContext) -> None:
        f = ctx.frame
        if f.depth_m is not None:
            ctx.depth = self.stereo.from_device_depth(f.depth_m)
        elif ctx.pending_depth is not None:
            ctx.depth = self.stereo.finish(ctx.pending_depth)
            ctx.pending_depth = None
        else:
            raise ConfigError(f"frame {f.index}: neither a right image nor on-device depth")
        # safety: a covered lens or a blinded camera gives (almost) no depth where the ground should be
        z = ctx.depth.depth_m
        lower = z[z.shape[0] // 2 :] > 0
        frac = float(lower.mean()) if lower.size else 0.0
        if frac < self.config.obstacles.min_valid_fraction:
            log.debug("frame %d: only %.0f %% valid depth in the lower half", f.index, 100 * frac)
            ctx.confident = False

    def stage_ground(self, ctx: FrameContext) -> None:
        assert ctx.depth is not None
        ctx.ground = self.ground_estimator.estimate_depth(ctx.depth.depth_m)

    def stage_near_zone(self, ctx: FrameContext) -> None:
        assert ctx.depth is not None
        ctx.near_unknown = near_zone_columns(ctx.depth, ctx.plane, self.calibration, self.config.depth.min_range_m)
        if ctx.near_unknown.any():
            log.debug("frame %d: %d columns may hold something nearer than %.2f m", ctx.frame.index,
                      int(ctx.near_unknown.sum()), self.config.depth.min_range_m)

    def stage_obstacles(self, ctx: FrameContext) -> None:
        assert ctx.depth is not None
        # the face refinement aligns the pair: the host's, or the rectified pair the OAK streams beside its
        # depth (depth.refine_device_depth)
        right = ctx.right_gray if ctx.frame.depth_m is None or self.config.depth.refine_device_depth else None
        # the mask's fattening is the depth source's: host SGBM's (the extractor's default) or the device's
        fat = None if ctx.frame.depth_m is None else DEVICE_MASK_FAT_PX[self.config.camera.stereo_median_px]
        assert ctx.ground is not None
        ge, fit = self.ground_estimator, ctx.ground
        # "unknown beyond R": where stereo cannot tell the height band from the ground, a low blob is no
        # evidence of an obstacle (a tall one still is)
        ctx.range_m = min(ge.resolvable_range_m(ctx.ground), self.config.obstacles.max_distance_m)
        found = self.extractor.extract(
            ctx.depth, ctx.plane, ctx.left_gray, right, mask_fat_px=fat,
            height_error_m=lambda z: ge.height_error_m(fit, z), range_m=ctx.range_m,
        )
        ctx.obstacles = [o for o in found if ge.resolves(o.distance_m, o.height_m, ctx.ground)]

    # -- per frame ---------------------------------------------------------------------------
    def process(self, frame: StereoFrame, on_obstacles: ObstaclesReady | None = None) -> FrameResult:
        """The frame's result; ``on_obstacles`` (on this thread, at most once) gets a partial result as
        soon as the reported obstacles, the range, the confidence and the near zone are final and the
        person detector cannot change them: ``stop`` is not decided there (False) and the obstacles carry
        no labels yet (perception/pedestrians/stage.py ``stage_obstacles_ready``)."""
        ctx = FrameContext(frame, frame.left_gray, frame.right_gray, on_obstacles=on_obstacles)
        _run_stages(ctx, self.stages)
        return _final_result(ctx)

    def process_stream(self, frames: Iterable[StereoFrame]) -> Iterator[FrameResult]:
        """The results of ``frames`` in order, the same as ``process`` gives frame by frame; the next
        frame is taken from ``frames`` once this one's depth is done, and its leading ``AHEAD_STAGES``
        (the noise estimate, the workers' SGBM bands and SSD windows: work on the frame's own images)
        begin then, while this frame's obstacles and person detection finish.  For a sequence whose next
        frame is at hand (a recording replayed as fast as it goes): taking the next frame from a live
        camera or a paced replay would wait for it.  What taking or beginning the next frame raises is
        raised after this frame's result, in that frame's turn."""
        names = [name for name, _ in self.stages]
        lead = next(i for i, name in enumerate(names) if name not in AHEAD_STAGES)
        cut = names.index("depth") + 1
        ahead_stages, until_depth, after_depth = self.stages[:lead], self.stages[lead:cut], self.stages[cut:]
        it = iter(frames)

        def begin() -> FrameContext | Exception | None:
            try:
                frame = next(it, None)
                if frame is None:
                    return None
                ctx = FrameContext(frame, frame.left_gray, frame.right_gray)
                _run_stages(ctx, ahead_stages)
                return ctx
            except Exception as exc:  # raised in its frame's turn: the frame before gets its result
                return exc

        ahead = begin()
        while ahead is not None:
            if isinstance(ahead, Exception):
                raise ahead
            ctx = ahead
            _run_stages(ctx, until_depth)
            ahead = begin()
            _run_stages(ctx, after_depth)
            yield _final_result(ctx)


def _run_stages(ctx: FrameContext, stages: Iterable[tuple[str, Stage]]) -> None:
    """Run ``stages`` on ``ctx`` in order, each one's wall time in ``ctx.stage_ms``."""
    for name, stage in stages:
        ts = time.perf_counter()
        stage(ctx)
        ctx.stage_ms[name] = (time.perf_counter() - ts) * 1e3


def _final_result(ctx: FrameContext) -> FrameResult:
    result = ctx.result(ctx.obstacles)
    result.stage_ms = ctx.stage_ms
    return result
