"""The camera mount (height, pitch, roll) from the ground seen in stereo frames of an empty lawn.

Per frame: the perception's own depth (``Perception.stage_depth_start`` / ``stage_depth``: SGBM or
the device's depth) and its own ground fitter (``perception.ground.GroundEstimator``).  The fitter
bounds the plane around a prior mount, which is right for a mower in use but would tie a calibration
to the mount it is meant to correct; so the fit is iterated from a wide search:

1. a first pass with wide bounds (``WIDE_TILT_DEG``, ``WIDE_OFFSET_M``) around the declared mount and
   more RANSAC hypotheses, which finds the lawn even when the declared mount is far off;
2. passes with the configured bounds around the previous pass's plane, until it moves less than
   ``CONVERGED_DEG`` / ``CONVERGED_M``;
3. a least-squares plane through all the candidates within the inlier tolerance (not a subsample).

Each frame also measures how much of the ground in view stands above the plane by more than the
obstacle band (``ground.min_height_m``): a calibration frame must be empty lawn.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from camera.frames import Calibration, Mount, StereoFrame
from mowerd.config import Config
from perception.depth import refine_face_disparity
from perception.geometry import GroundPlane, back_project, back_project_pixels
from perception.ground import _TOL_PER_M, GroundEstimator, plane_in_disparity

log = logging.getLogger(__name__)

#: the first pass searches this far around the declared mount (a mount off by more is not a mower's)
WIDE_TILT_DEG = 25.0
WIDE_OFFSET_M = 0.3
WIDE_RANSAC_ITERATIONS = 400
#: at most this many bounded passes after the wide one; a pass that moves the plane less than this has converged
MAX_PASSES = 6
CONVERGED_DEG = 0.01
CONVERGED_M = 0.0005
#: the final least-squares plane uses the candidates within this range (metres on the ground): farther
#: ground has too little disparity for a better fit (depth noise grows with the square of the range)
FIT_RANGE_M = 6.0
#: the photometric refinement of the ground plane uses this many of its pixels (evenly spread); it may
#: move the point fit by at most this much (more means it locked onto something else: kept the point fit)
PHOTOMETRIC_PIXELS = 6000
PHOTOMETRIC_MAX_MOVE_DEG = 2.0
PHOTOMETRIC_MAX_MOVE_M = 0.05


@dataclass(frozen=True)
class FrameMount:
    """One frame's fit."""

    index: int
    mount: Mount
    #: share of the ground points in view that stand above the fitted plane by more than the obstacle band
    obstacle_share: float
    #: share of the candidates within the inlier tolerance of the final plane
    inlier_fraction: float
    points: int


def plane_mount(plane: GroundPlane) -> Mount:
    pitch, roll = plane.pitch_roll_deg()
    return Mount(float(plane.offset_m), pitch, roll)


def _moved(a: GroundPlane, b: GroundPlane) -> tuple[float, float]:
    return a.tilt_to_deg(b), abs(a.offset_m - b.offset_m)


class MountFitter:
    """Fits the ground of frames whose calibration declares ``calibration.mount`` (only a starting point)."""

    def __init__(self, config: Config, calibration: Calibration) -> None:
        from perception.pipeline import Perception

        cfg = dataclasses.replace(
            config,
            pedestrians=dataclasses.replace(config.pedestrians, detector="none"),
            camera=dataclasses.replace(config.camera, mount_height_m=None, mount_pitch_deg=None, mount_roll_deg=None),
        )
        self.config = cfg
        self.calibration = calibration
        self.perception = Perception(cfg, calibration)  # its depth stages only
        self.wide = dataclasses.replace(
            cfg.ground, refine=True, max_tilt_deg=WIDE_TILT_DEG, max_offset_m=WIDE_OFFSET_M,
            ransac_iterations=WIDE_RANSAC_ITERATIONS,
        )
        self.bounded = dataclasses.replace(cfg.ground, refine=True, fit_range_m=min(cfg.ground.fit_range_m, FIT_RANGE_M))

    def close(self) -> None:
        self.perception.close()

    def points(self, frame: StereoFrame) -> tuple[np.ndarray, np.ndarray]:
        """The frame's camera-frame points (H, W, 3) and their validity, as the perception computes them."""
        from perception.pipeline import FrameContext

        ctx = FrameContext(frame, frame.left_gray, frame.right_gray)
        self.perception.stage_depth_start(ctx)
        self.perception.stage_depth(ctx)
        assert ctx.depth is not None
        return back_project(ctx.depth.depth_m, self.perception.calibration), ctx.depth.valid

    def _estimator(self, ground: object, mount: Mount) -> GroundEstimator:
        return GroundEstimator(ground, self.calibration.with_mount(mount))  # type: ignore[arg-type]

    def photometric_plane(
        self, plane: GroundPlane, points: np.ndarray, valid: np.ndarray, left_gray: np.ndarray, right_gray: np.ndarray
    ) -> GroundPlane | None:
        """The ground plane refined on the images themselves.

        SGBM's disparity on a surface as slanted as the ground is biased low by 0.1-0.3 px (the window
        assumes a fronto-parallel patch), which tilts a plane fitted to its points by ~0.3 degrees.  A
        plane in space is a plane in disparity (``perception.ground.plane_in_disparity``), so the face
        refinement (``perception.depth.refine_face_disparity``, a free disparity plane warping the right
        image onto the left) fits it without that bias.
        """
        c = self.calibration
        _, _, h = plane.ground_coordinates(points)
        fwd, right, _ = plane.ground_coordinates(points)
        tol = self.bounded.inlier_tol_m + _TOL_PER_M * points[..., 2]
        near = valid & (np.abs(h) < tol) & (fwd > 0) & (np.hypot(fwd, right) < self.bounded.fit_range_m)
        vy, vx = np.nonzero(near)
        if vx.size < 200:
            return None
        if vx.size > PHOTOMETRIC_PIXELS:
            keep = np.linspace(0, vx.size - 1, PHOTOMETRIC_PIXELS).astype(np.intp)
            vy, vx = vy[keep], vx[keep]
        d_sgbm = c.fx * c.baseline_m / points[vy, vx, 2].astype(np.float64)
        depth_cfg = dataclasses.replace(self.config.depth, refine_prior_sd_px=0.0, refine_iterations=20)
        fit = refine_face_disparity(left_gray, right_gray, vx.astype(np.float64), vy.astype(np.float64), d_sgbm,
                                    depth_cfg)
        if fit is None:
            return None
        # the fitted disparity plane's points (exactly on one plane) give the plane in space
        d = fit.disparity(vx.astype(np.float64), vy.astype(np.float64))
        on = d > 0
        if on.sum() < 3:
            return None
        fb = c.fx * c.baseline_m
        refined = plane_in_disparity(back_project_pixels(vx[on], vy[on], fb / d[on], c), fb)
        if refined is None:
            return None
        moved_deg, moved_m = _moved(plane, refined)
        if moved_deg > PHOTOMETRIC_MAX_MOVE_DEG or moved_m > PHOTOMETRIC_MAX_MOVE_M:
            log.debug("photometric ground fit moved %.2f deg / %.3f m: kept the point fit", moved_deg, moved_m)
            return None
        return refined

    def fit_points(
        self, points: np.ndarray, valid: np.ndarray, index: int = 0,
        left_gray: np.ndarray | None = None, right_gray: np.ndarray | None = None,
    ) -> FrameMount | None:
        """The mount of one frame's points (refined on the images when given), or None without a ground."""
        fit = self._estimator(self.wide, self.calibration.mount).estimate(points, valid)
        if not fit.refined:
            return None
        plane = fit.plane
        for _ in range(MAX_PASSES):
            est = self._estimator(self.bounded, plane_mount(plane))
            fit = est.estimate(points, valid)
            if not fit.refined:
                return None
            moved_deg, moved_m = _moved(plane, fit.plane)
            plane = fit.plane
            if moved_deg < CONVERGED_DEG and moved_m < CONVERGED_M:
                break
        est = self._estimator(self.bounded, plane_mount(plane))
        cand = est.candidates(points, valid)
        tol = self.bounded.inlier_tol_m + _TOL_PER_M * cand[:, 2]
        inliers = cand[np.abs(plane.height(cand)) < tol]
        if len(inliers) < 30:
            return None
        plane = plane_in_disparity(inliers, self.calibration.fx * self.calibration.baseline_m) or plane
        if left_gray is not None and right_gray is not None:
            plane = self.photometric_plane(plane, points, valid, left_gray, right_gray) or plane
        # how much of the ground in view is covered: valid points ahead, within range, above the band
        p = points[::4, ::4][valid[::4, ::4]].astype(np.float64)
        fwd, right, h = plane.ground_coordinates(p)
        near = (fwd > 0) & (np.hypot(fwd, right) < self.bounded.fit_range_m) & (h < self.bounded.max_height_m)
        above = near & (h > self.bounded.min_height_m)
        share = float(above.sum()) / max(1, int(near.sum()))
        frac = float(len(inliers)) / max(1, len(cand))
        return FrameMount(index, plane_mount(plane), share, frac, len(inliers))

    def fit_frames(self, frames: Iterable[StereoFrame]) -> list[FrameMount | None]:
        out: list[FrameMount | None] = []
        for frame in frames:
            points, valid = self.points(frame)
            right = frame.right_gray if frame.depth_m is None else None
            fm = self.fit_points(points, valid, frame.index, frame.left_gray, right)
            if fm is None:
                log.info("frame %d: no ground plane found", frame.index)
            else:
                log.debug("frame %d: %s, %.1f %% above the ground", frame.index, fm.mount, 100 * fm.obstacle_share)
            out.append(fm)
        return out


@dataclass(frozen=True)
class MountEstimate:
    """The mount over frames: medians and their spread (standard deviations over the frames used)."""

    mount: Mount
    frames_used: int
    frames: int
    spread_height_m: float
    spread_pitch_deg: float
    spread_roll_deg: float

    def to_json(self) -> dict[str, object]:
        return {
            "height_m": round(self.mount.height_m, 4),
            "pitch_deg": round(self.mount.pitch_deg, 3),
            "roll_deg": round(self.mount.roll_deg, 3),
            "frames_used": self.frames_used,
            "spread": {
                "height_m": round(self.spread_height_m, 4),
                "pitch_deg": round(self.spread_pitch_deg, 3),
                "roll_deg": round(self.spread_roll_deg, 3),
            },
        }


def combine(fits: list[FrameMount]) -> tuple[Mount, tuple[float, float, float]]:
    """Median mount of frame fits and the standard deviation of each component."""
    arr = np.array([[f.mount.height_m, f.mount.pitch_deg, f.mount.roll_deg] for f in fits], dtype=np.float64)
    med = np.median(arr, axis=0)
    sd = arr.std(axis=0) if len(arr) > 1 else np.zeros(3)
    return Mount(float(med[0]), float(med[1]), float(med[2])), (float(sd[0]), float(sd[1]), float(sd[2]))


def angle_diff_deg(a: float, b: float) -> float:
    return (a - b + 180.0) % 360.0 - 180.0


def mount_error(found: Mount, true: Mount) -> tuple[float, float, float]:
    """(height m, pitch deg, roll deg) differences found - true."""
    return (found.height_m - true.height_m, angle_diff_deg(found.pitch_deg, true.pitch_deg),
            angle_diff_deg(found.roll_deg, true.roll_deg))


