"""The plain-paper pipeline: OpenCV SGBM and the paper's steps, written plainly, as the speed reference.

``PlainPaper(config, calibration).process(left, right)`` does per frame what the paper describes, on one
thread and without this project's additions (no padding, bands, confidence filter, noise estimate,
ground refinement, face refinement, splitting, tracking): OpenCV's StereoSGBM with the production
parameters; the points from the disparity; the height above the ground plane of the declared mount; the
points inside the height band and the range; opening and closing; connected components; each one's
convex hull, its face area in square metres at its range against the area threshold; its nearest
horizontal distance.  With ``detector`` (``pedestrians.detector``) the person detector runs after the
stereo on the same thread (the paper's PD-ML / PD-DL stage).

``bench/speed.py`` times it against the whole ``mowerd replay`` of the same recording.
"""

from __future__ import annotations

import cv2
import numpy as np

from camera.frames import Calibration
from mowerd.config import Config
from perception.depth import StereoDepth
from perception.geometry import GroundPlane, back_project, depth_from_disparity
from perception.pedestrians import make_detector


class PlainPaper:
    def __init__(self, config: Config, calibration: Calibration, detector: str = "none") -> None:
        self.config = config
        self.calibration = calibration
        depth = config.depth
        #: the production matcher (same parameters and disparity range), on the unpadded images
        self.matcher = StereoDepth(depth, calibration).matcher()
        self.min_disparity_px = calibration.fx * calibration.baseline_m / depth.max_range_m
        self.plane = GroundPlane.from_mount(calibration.mount)
        pc = config.pedestrians
        self.detector = None if detector == "none" else make_detector(detector, pc)
        oc = config.obstacles
        self.open_kernel = np.ones((oc.open_px, oc.open_px), np.uint8)
        self.close_kernel = np.ones((oc.close_px, oc.close_px), np.uint8)

    def process(self, left: np.ndarray, right: np.ndarray) -> list[float]:
        """The obstacles' nearest distances (m) of one rectified gray pair; the detector's boxes are made
        and dropped (the paper's pipeline has them, the timing needs them, the distances do not)."""
        cal, gc, oc = self.calibration, self.config.ground, self.config.obstacles
        disp = self.matcher.compute(left, right).astype(np.float32) * np.float32(1.0 / 16.0)
        disp[disp < self.min_disparity_px] = 0.0
        z = depth_from_disparity(disp, cal.fx, cal.baseline_m)
        points = back_project(z, cal)
        fwd, right_m, height = self.plane.ground_coordinates(points)
        horizontal = np.hypot(fwd, right_m)
        mask = ((z > 0) & (height > gc.min_height_m) & (height < gc.max_height_m)
                & (fwd > 0) & (horizontal < oc.max_distance_m)).astype(np.uint8)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self.open_kernel)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self.close_kernel)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        distances = []
        for i in range(1, n):
            x, y, w, h = stats[i, :4]
            blob = labels[y : y + h, x : x + w] == i
            hull = cv2.convexHull(cv2.findNonZero(blob.view(np.uint8)))
            zs = z[y : y + h, x : x + w][blob]
            range_m = float(np.median(zs[zs > 0])) if np.any(zs > 0) else 0.0
            area_m2 = cv2.contourArea(hull) * (range_m / cal.fx) * (range_m / cal.fy)
            if area_m2 >= oc.min_area_m2:
                distances.append(float(horizontal[y : y + h, x : x + w][blob].min()))
        if self.detector is not None:
            self.detector.detect(left, None)
        return distances
