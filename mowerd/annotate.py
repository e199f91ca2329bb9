"""Pictures of what the mower sees: one annotated image per frame (``--annotate``, ``--video``, the live page).

A frame's picture is three panels side by side, all as tall as the camera image:

* the left rectified image with each obstacle's convex hull and box, green (pedestrians red), labelled
  with its distance and its width x height, as in the paper's figures;
* the depth, colour-mapped (near = red, far = blue, unknown = black);
* a bird's-eye plot: the camera at the bottom, forward up, the 72 ``OBSTACLE_DISTANCE`` sectors as the
  controller receives them (``protocol.encode.obstacle_sectors_cm``: grey clear up to the frame's
  ``max_distance``, dark beyond it and behind obstacles, dark red unknown, orange up to an obstacle), the obstacles as segments across their bearing span, and the stop distance
  as a red arc.

The drawing is pure (``Annotator.render``); ``AnnotationWriter`` puts the pictures into PNG files
and/or a video with OpenCV's writer.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

import cv2
import numpy as np

from camera.frames import Calibration, StereoFrame
from mowerd.config import Config
from mowerd.errors import RecordingError
from perception.result import FrameResult, Obstacle
from protocol import encode

log = logging.getLogger(__name__)

#: BGR colours of the obstacle overlays (pure, so they can be told from any grey image)
OBSTACLE_BGR = (0, 255, 0)
PEDESTRIAN_BGR = (0, 0, 255)
STOP_BGR = (0, 0, 255)
SECTOR_OBSTACLE_BGR = (0, 140, 255)
SECTOR_CLEAR_BGR = (70, 70, 70)
SECTOR_SHADOW_BGR = (30, 30, 30)
SECTOR_UNKNOWN_BGR = (40, 40, 110)
TEXT_BGR = (255, 255, 255)
#: the depth panel maps 0..this range onto the colour map (farther depth saturates at the far colour)
DEPTH_PANEL_MAX_M = 12.0
#: the bird's-eye plot shows at least this range ahead (and 25 % beyond the stop distance)
PLOT_MIN_RANGE_M = 10.0
#: a video written with ``--video`` runs at this rate when the frames carry no usable timestamps
DEFAULT_VIDEO_FPS = 10.0

_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _bgr(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()


def _label(
    img: np.ndarray, text: str, org: tuple[int, int], color: tuple[int, int, int], scale: float = 0.45,
    taken: list[tuple[int, int, int, int]] | None = None,
) -> None:
    """Text with a black backing box so it stays legible on any background; moved up (then down) past
    the boxes in ``taken`` (x0, y0, x1, y1) so labels do not cover each other, and added to them."""
    (w, h), base = cv2.getTextSize(text, _FONT, scale, 1)
    x = int(min(max(org[0], 0), max(img.shape[1] - w - 2, 0)))
    y0 = int(min(max(org[1], h + 2), img.shape[0] - base - 1))
    y = y0
    if taken is not None:
        step = h + base + 3
        for k in range(1, 2 * img.shape[0] // step + 2):
            box = (x - 1, y - h - 2, x + w + 1, y + base)
            if not any(box[0] < t[2] and t[0] < box[2] and box[1] < t[3] and t[1] < box[3] for t in taken):
                break
            y = y0 - step * ((k + 1) // 2) if k % 2 else y0 + step * (k // 2)
            y = int(min(max(y, h + 2), img.shape[0] - base - 1))
        taken.append((x - 1, y - h - 2, x + w + 1, y + base))
    cv2.rectangle(img, (x - 1, y - h - 2), (x + w + 1, y + base), (0, 0, 0), cv2.FILLED)
    cv2.putText(img, text, (x, y), _FONT, scale, color, 1, cv2.LINE_AA)


def obstacle_label(ob: Obstacle) -> str:
    kind = "person " if ob.pedestrian else ""
    return f"{kind}{ob.distance_m:.2f} m  {ob.width_m:.2f}x{ob.height_m:.2f} m"


def stop_reasons_text(reasons: int) -> str:
    """The names of the bits of a MOWER_PERCEPTION_STATUS stop reason ("pedestrian, unsure")."""
    names = {
        encode.REASON_PEDESTRIAN: "pedestrian",
        encode.REASON_UNSURE: "unsure",
        encode.REASON_LATE: "late",
        encode.REASON_CAMERA_LOST: "camera lost",
        encode.REASON_ERROR: "frame failed",
        encode.REASON_SHUTDOWN: "shutdown",
    }
    return ", ".join(name for bit, name in names.items() if reasons & bit) or "none"


def depth_colormap(depth_m: np.ndarray | None, shape: tuple[int, int], max_m: float = DEPTH_PANEL_MAX_M) -> np.ndarray:
    """BGR picture of a depth map: near red .. far blue (turbo), black where unknown."""
    h, w = shape
    if depth_m is None:
        out = np.zeros((h, w, 3), dtype=np.uint8)
        _label(out, "no depth", (8, 20), TEXT_BGR)
        return out
    d = np.asarray(depth_m, dtype=np.float32)
    known = np.isfinite(d) & (d > 0)
    scaled = np.clip(np.where(known, d, max_m) / max_m, 0.0, 1.0)
    img = cv2.applyColorMap((255.0 * (1.0 - scaled)).astype(np.uint8), cv2.COLORMAP_TURBO)
    img[~known] = 0
    if img.shape[:2] != (h, w):
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_NEAREST)
    _label(img, f"depth 0-{max_m:g} m", (8, 20), TEXT_BGR)
    return img


class Annotator:
    """Draws the annotated picture of a frame for one camera (its calibration) and configuration."""

    def __init__(self, config: Config, calibration: Calibration) -> None:
        self.config = config
        self.calibration = calibration
        self.stop_distance_m = float(config.stop.stop_distance_m)
        self.range_m = max(PLOT_MIN_RANGE_M, 1.25 * self.stop_distance_m)

    # -- the panels --------------------------------------------------------------------------
    def image_panel(self, frame: StereoFrame, result: FrameResult | None) -> np.ndarray:
        img = _bgr(frame.left)
        if result is None:
            _label(img, f"frame {frame.index}: failed", (8, 20), STOP_BGR)
            return img
        ordered = sorted(result.obstacles, key=lambda o: -o.distance_m)  # nearest drawn last (on top)
        for ob in ordered:
            color = PEDESTRIAN_BGR if ob.pedestrian else OBSTACLE_BGR
            x, y, w, h = (int(v) for v in ob.bbox)
            cv2.rectangle(img, (x, y), (x + w - 1, y + h - 1), color, 1)
            if ob.hull_px is not None and len(ob.hull_px) >= 3:
                cv2.polylines(img, [ob.hull_px.reshape(-1, 1, 2).astype(np.int32)], True, color, 2, cv2.LINE_AA)
        taken: list[tuple[int, int, int, int]] = [(0, 0, img.shape[1], 26)]  # the header line
        for ob in reversed(ordered):  # the nearest obstacle's label sits closest to its box
            color = PEDESTRIAN_BGR if ob.pedestrian else OBSTACLE_BGR
            _label(img, obstacle_label(ob), (int(ob.bbox[0]), int(ob.bbox[1]) - 4), color, taken=taken)
        flags = []
        if result.stop:
            flags.append("STOP")
        if not result.confident:
            flags.append("UNSURE")
        nearest = result.nearest_m
        head = f"frame {result.frame}  {result.latency_ms:.0f} ms  " + (
            "nothing in view" if nearest is None else f"nearest {nearest:.2f} m"
        )
        _label(img, head + ("  " + " ".join(flags) if flags else ""), (8, 20), STOP_BGR if flags else TEXT_BGR)
        return img

    def plot_point(self, dist_m: float, bearing_deg: float, size: int) -> tuple[int, int]:
        scale = (size - 30) / self.range_m
        b = math.radians(bearing_deg)
        return (int(round(size / 2 + dist_m * math.sin(b) * scale)), int(round(size - 12 - dist_m * math.cos(b) * scale)))

    def _wedge(self, reach_m: float, a0_deg: float, a1_deg: float, size: int) -> np.ndarray:
        return np.array(
            [self.plot_point(0.0, 0.0, size), self.plot_point(reach_m, a0_deg, size), self.plot_point(reach_m, a1_deg, size)],
            dtype=np.int32,
        )

    def sector_plot(self, result: FrameResult | None, size: int) -> np.ndarray:
        """The bird's-eye plot (size x size): sectors, obstacles, range rings and the stop distance."""
        img = np.zeros((size, size, 3), dtype=np.uint8)
        hfov = self.calibration.hfov_deg
        offset, inc = encode.sector_geometry(hfov)
        link = self.config.link
        if result is not None:
            sectors = encode.obstacle_sectors_cm(result, self.calibration, link)
            limit_cm = encode.max_distance_cm(result, link)  # a clear sector is clear up to here, no farther
            clear = limit_cm + 1
            blocked = []
            # the whole fan in the shadow's shade (beyond the clear range and behind obstacles), then each
            # sector's own colour over it, then the obstacles' sectors (one colour at a time: no seams)
            fan = [self.plot_point(0.0, 0.0, size)] + [
                self.plot_point(self.range_m, a, size) for a in np.linspace(-hfov / 2, hfov / 2, 73)
            ]
            cv2.fillPoly(img, [np.array(fan, dtype=np.int32)], SECTOR_SHADOW_BGR)
            for k, cm in enumerate(sectors):
                a0, a1 = offset + k * inc, offset + (k + 1) * inc
                if cm == encode.UINT16_MAX:
                    cv2.fillConvexPoly(img, self._wedge(self.range_m, a0, a1, size), SECTOR_UNKNOWN_BGR)
                elif cm >= clear:
                    reach = min(self.range_m, limit_cm / 100.0)
                    cv2.fillConvexPoly(img, self._wedge(reach, a0, a1, size), SECTOR_CLEAR_BGR)
                else:
                    blocked.append((min(self.range_m, cm / 100.0), a0, a1))
            for reach, a0, a1 in blocked:
                cv2.fillConvexPoly(img, self._wedge(reach, a0, a1, size), SECTOR_OBSTACLE_BGR)
        # range rings every 2 m, the field of view's edges
        for r in np.arange(2.0, self.range_m + 1e-6, 2.0):
            pts = np.array([self.plot_point(float(r), a, size) for a in np.linspace(-hfov / 2, hfov / 2, 25)], np.int32)
            cv2.polylines(img, [pts], False, (150, 150, 150), 1, cv2.LINE_AA)
            x, y = self.plot_point(float(r), hfov / 2, size)
            cv2.putText(img, f"{r:g} m", (x + 3, y), _FONT, 0.35, (200, 200, 200), 1, cv2.LINE_AA)
        for edge in (-hfov / 2, hfov / 2):
            cv2.line(img, self.plot_point(0.0, 0.0, size), self.plot_point(self.range_m, edge, size), (150, 150, 150), 1)
        stop = np.array(
            [self.plot_point(self.stop_distance_m, a, size) for a in np.linspace(-hfov / 2, hfov / 2, 41)], np.int32
        )
        cv2.polylines(img, [stop], False, STOP_BGR, 2, cv2.LINE_AA)
        x, y = self.plot_point(self.stop_distance_m, -hfov / 2, size)
        _label(img, f"stop {self.stop_distance_m:g} m", (x - 10, y - 6), STOP_BGR, 0.4)
        if result is not None:
            for ob in result.obstacles:
                lo, hi = encode.obstacle_span_deg(ob)
                color = PEDESTRIAN_BGR if ob.pedestrian else OBSTACLE_BGR
                seg = np.array(
                    [self.plot_point(ob.distance_m, a, size) for a in np.linspace(lo, hi, 9)], dtype=np.int32
                )
                cv2.polylines(img, [seg], False, color, 3, cv2.LINE_AA)
        cv2.circle(img, self.plot_point(0.0, 0.0, size), 5, TEXT_BGR, cv2.FILLED)
        _label(img, "OBSTACLE_DISTANCE (72 sectors)", (6, 16), TEXT_BGR, 0.4)
        return img

    # -- the whole picture -------------------------------------------------------------------
    def render(self, frame: StereoFrame, result: FrameResult | None) -> np.ndarray:
        """BGR uint8 picture: [annotated left image | depth | bird's-eye sectors], as tall as the image."""
        left = self.image_panel(frame, result)
        h, w = left.shape[:2]
        depth = depth_colormap(None if result is None else result.depth_m, (h, w))
        return np.hstack([left, depth, self.sector_plot(result, h)])


class AnnotationWriter:
    """Writes the annotated pictures: one PNG per frame into a folder, and/or a video file."""

    def __init__(self, annotator: Annotator, out_dir: str | None = None, video_path: str | None = None,
                 fps: float = DEFAULT_VIDEO_FPS) -> None:
        self.annotator = annotator
        self.out_dir = prepare_dir(out_dir, "--annotate") if out_dir else None
        self.video_path = video_path
        self.fps = fps if fps > 0 else DEFAULT_VIDEO_FPS
        self._video: cv2.VideoWriter | None = None
        self.written = 0
        if video_path:
            parent = Path(video_path).resolve().parent
            if not parent.is_dir():
                raise RecordingError(f"{video_path}: --video folder {parent} does not exist")

    def write(self, frame: StereoFrame, result: FrameResult | None, name: str | None = None) -> np.ndarray:
        picture = self.annotator.render(frame, result)
        if self.out_dir is not None:
            path = self.out_dir / (name or f"{frame.index:06d}.png")
            if not cv2.imwrite(str(path), picture):
                raise RecordingError(f"{path}: cannot write the annotated PNG")
        if self.video_path:
            if self._video is None:
                h, w = picture.shape[:2]
                self._video = cv2.VideoWriter(self.video_path, cv2.VideoWriter.fourcc(*"mp4v"), self.fps, (w, h))
                if not self._video.isOpened():
                    raise RecordingError(f"{self.video_path}: OpenCV cannot write this video (use a .mp4 name)")
            self._video.write(picture)
        self.written += 1
        return picture

    def close(self) -> None:
        if self._video is not None:
            self._video.release()
            self._video = None

    def __enter__(self) -> AnnotationWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def prepare_dir(path: str, option: str) -> Path:
    """Create an output folder for ``option``; a one-line error when it cannot be written."""
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RecordingError(f"{out}: cannot create the {option} folder ({exc.strerror or exc})") from exc
    if not os.access(out, os.W_OK):
        raise RecordingError(f"{out}: {option} folder is not writable")
    return out


class AnnotatingObserver:
    """``mowerd run --annotate DIR / --video FILE``: the daemon's frames as annotated pictures
    (a ``mowerd.daemon.DaemonObserver``; drawn on the perception thread, about 20 ms a frame)."""

    def __init__(self, config: Config, out_dir: str | None, video_path: str | None, fps: float) -> None:
        self.config = config
        self.out_dir = out_dir
        self.video_path = video_path
        self.fps = fps
        self.writer: AnnotationWriter | None = None
        if out_dir:  # a bad folder is reported before the daemon starts
            prepare_dir(out_dir, "--annotate")

    def frame_done(self, frame: StereoFrame, result: FrameResult | None) -> None:
        if self.writer is None:
            self.writer = AnnotationWriter(Annotator(self.config, frame.calibration), self.out_dir,
                                           self.video_path, self.fps)
        self.writer.write(frame, result)

    def message_sent(self, msg: object) -> None:
        pass

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
