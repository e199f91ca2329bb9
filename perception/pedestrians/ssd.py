"""PD-DL: an SSD person detector (SSDLite-MobileNetV2 by default) run through onnxruntime.

Two output layouts are accepted:

* TensorFlow Object Detection API (the bundled ``person_ssdlite.onnx``, the default, and its 8-bit
  ``person_ssdlite_int8.onnx``: ``pedestrians.ssd_precision``):
  input ``image_tensor:0`` uint8 NHWC RGB, outputs ``num_detections``,
  ``detection_boxes`` (normalized y0, x0, y1, x1), ``detection_scores``,
  ``detection_classes``;
* torchvision style: float NCHW RGB in [0, 1] (or uint8 NHWC), outputs
  ``boxes`` (x0, y0, x1, y1 in input pixels or normalized), ``labels``, ``scores``.

The person class id is configurable.  A missing or unusable model is a
``ModelError`` naming the file.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from mowerd.errors import ModelError
from perception.pedestrians.base import (
    Box,
    PersonBox,
    PersonDetector,
    box_intersection,
    is_gray,
    merge_overlapping,
    to_bgr,
    to_gray,
)

if TYPE_CHECKING:
    from mowerd.config import PedestrianConfig

log = logging.getLogger(__name__)

_MODELS = Path(__file__).resolve().parent.parent / "models"
#: the models shipped with the package (see perception/models/PROVENANCE.md): the converted network, and
#: the same network quantized to 8 bits by tools/quantize_person_model.py (half the CPU per window where
#: the CPU has 8-bit dot products, AVX-512 VNNI or Arm's; none on plain AVX2)
BUNDLED_FLOAT_MODEL = _MODELS / "person_ssdlite.onnx"
BUNDLED_INT8_MODEL = _MODELS / "person_ssdlite_int8.onnx"
#: ``pedestrians.ssd_precision`` -> the bundled model
BUNDLED_MODELS = {"int8": BUNDLED_INT8_MODEL, "float32": BUNDLED_FLOAT_MODEL}
#: the bundled model of the default precision
BUNDLED_MODEL = BUNDLED_MODELS["float32"]

TF_OUTPUTS = ("num_detections", "detection_boxes", "detection_scores", "detection_classes")
TORCHVISION_OUTPUTS = ("boxes", "labels", "scores")
#: neighbouring windows of the automatic tiling overlap by at least this fraction of a window
TILE_OVERLAP = 1.0 / 3.0
#: a box this close (window pixels) to a window's edge inside the frame is cut by the window
CUT_EDGE_PX = 2
#: a cut box gives way to a whole box of another window holding this fraction of its area
CUT_HELD = 0.7


def _base_name(name: str) -> str:
    """``detection_boxes:0`` -> ``detection_boxes`` (TF graphs keep the tensor index in the name)."""
    return name.split(":", 1)[0]


#: one onnxruntime session per (model file, threads, options), shared by every detector of the process:
#: loading the model takes ~0.3 s, and InferenceSession.run is thread-safe
_SESSIONS: dict[tuple[str, int, float, str, bool], Any] = {}


def _session(path: Path, threads: int, optimization: str = "all", parallel: bool = False) -> Any:
    """The onnxruntime session of ``path``.  The defaults are the fastest measured (bench/pedestrians.py,
    "SSD cost" table): all graph optimizations, sequential execution, ``threads`` intra-op threads."""
    key = (str(path.resolve()), threads, path.stat().st_mtime, optimization, parallel)
    if key in _SESSIONS:
        return _SESSIONS[key]
    import onnxruntime as ort

    opts = ort.SessionOptions()
    if threads > 0:
        opts.intra_op_num_threads = threads
    # the cores are shared with the stereo: onnxruntime's intra-op threads would otherwise spin after each
    # run and take the core the SGBM band needs (and the next inference of another session, in the bench)
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.graph_optimization_level = {
        "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
        "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
        "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
    }[optimization]
    opts.execution_mode = ort.ExecutionMode.ORT_PARALLEL if parallel else ort.ExecutionMode.ORT_SEQUENTIAL
    opts.log_severity_level = 3
    try:
        session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types for a bad file
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"pedestrian model {path}: cannot be loaded by onnxruntime ({first})") from exc
    _SESSIONS[key] = session
    return session


class SSDDetector(PersonDetector):
    name = "ssd"

    def __init__(
        self,
        model_path: str | Path = "",
        person_class_id: int = 1,
        score_threshold: float = 0.5,
        input_size_px: int = 300,
        threads: int = 0,
        tiles: int = 0,
        nms_iou: float = 0.4,
        min_person_px: float = 0.0,
        legs_top_pad_frac: float = 1.2,
        legs_context: float = 1.3,
        legs_blur_sigma_px: float = 0.8,
        gray_stretch: bool = True,
        precision: str = "float32",
    ) -> None:
        if not model_path and precision not in BUNDLED_MODELS:
            raise ModelError(f"pedestrian model: no bundled model of precision {precision!r} "
                             f"(one of {', '.join(BUNDLED_MODELS)})")
        path = Path(model_path) if model_path else BUNDLED_MODELS[precision]
        self.model_path = path
        self.person_class_id = int(person_class_id)
        self.score_threshold = float(score_threshold)
        self.tiles = max(0, int(tiles))
        self.min_person_px = float(min_person_px)
        self.nms_iou = float(nms_iou)
        self.legs_top_pad_frac = float(legs_top_pad_frac)
        self.legs_context = float(legs_context)
        self.legs_blur_sigma_px = float(legs_blur_sigma_px)
        self.gray_stretch = bool(gray_stretch)
        if not path.is_file():
            raise ModelError(f"pedestrian model {path}: no such file")
        self.session = _session(path, int(threads))

        inputs = self.session.get_inputs()
        if len(inputs) != 1:
            raise ModelError(f"pedestrian model {path}: expected one image input, found {len(inputs)}")
        self.input_name: str = inputs[0].name
        shape: list[Any] = list(inputs[0].shape)
        if len(shape) != 4:
            raise ModelError(f"pedestrian model {path}: input {self.input_name} is not a 4-D image tensor")
        self.input_uint8 = "uint8" in inputs[0].type
        self.nchw = shape[1] == 3 and shape[3] != 3
        h, w = (shape[2], shape[3]) if self.nchw else (shape[1], shape[2])
        self.input_w = int(w) if isinstance(w, int) and w > 0 else int(input_size_px)
        self.input_h = int(h) if isinstance(h, int) and h > 0 else int(input_size_px)

        outputs = {_base_name(o.name): o.name for o in self.session.get_outputs()}
        if all(k in outputs for k in TF_OUTPUTS):
            self.layout = "tf"
            self.output_names = [outputs[k] for k in TF_OUTPUTS]
        elif all(k in outputs for k in TORCHVISION_OUTPUTS):
            self.layout = "torchvision"
            self.output_names = [outputs[k] for k in TORCHVISION_OUTPUTS]
        else:
            raise ModelError(
                f"pedestrian model {path}: outputs {sorted(outputs)} are neither "
                f"{', '.join(TF_OUTPUTS)} nor {', '.join(TORCHVISION_OUTPUTS)}"
            )
        log.info(
            "SSD person detector %s (%s layout, %dx%d %s input)",
            path.name, self.layout, self.input_w, self.input_h, "uint8" if self.input_uint8 else "float",
        )
        if path == BUNDLED_INT8_MODEL:
            log.warning("SSD: the 8-bit model finds fewer people than the float one (bench pedestrians, held-out "
                        "crossings at 3 m: 54 against 100 %); pedestrians.ssd_precision = \"float32\" is the default")

    @classmethod
    def from_config(cls, config: PedestrianConfig) -> SSDDetector:
        return cls(
            model_path=config.model_path,
            person_class_id=config.person_class_id,
            score_threshold=min(config.score_threshold, config.fused_score_threshold),
            input_size_px=config.ssd_input_px,
            threads=config.ssd_threads,
            tiles=config.ssd_tiles,
            min_person_px=config.ssd_min_person_px,
            legs_top_pad_frac=config.legs_top_pad_frac,
            legs_context=config.legs_context,
            legs_blur_sigma_px=config.legs_blur_sigma_px,
            gray_stretch=config.ssd_gray_stretch,
            precision=config.ssd_precision,
        )

    def _tensor(self, rgb: np.ndarray) -> np.ndarray:
        if self.input_uint8:
            t = rgb
        else:
            t = rgb.astype(np.float32) / np.float32(255.0)
        if self.nchw:
            t = np.transpose(t, (2, 0, 1))
        return np.ascontiguousarray(t[None])

    def window_side(self, img_w: int, img_h: int) -> int:
        """The side (image pixels) of the square windows of the automatic tiling: the frame's height
        (its shorter side), or less when a person at the stop distance (``stop_person_frac``) would
        then be under ``min_person_px`` tall at the model's input."""
        side = min(img_w, img_h)
        if self.stop_person_frac is not None and self.stop_person_frac > 0 and self.min_person_px > 0:
            person_px = self.stop_person_frac * img_h
            side = min(side, int(person_px * min(self.input_w, self.input_h) / self.min_person_px))
        return max(1, side)

    def tile_windows(self, img_w: int, img_h: int) -> list[Box]:
        """The windows the SSD looks at the frame through; together they cover all of it.

        ``tiles`` = 0 (automatic): square windows (the model's 300x300 aspect: a 640x400 frame squashed
        into 300x300 narrows people by 0.6 and loses the far ones) of ``window_side``, as many across
        (and down, when the side is under the height) as it takes for neighbours to overlap by at least
        ``TILE_OVERLAP`` of a window: a person narrower than that is whole in one window.  640x400 gets
        2 windows (overlap 160 px), 1224x370 gets 5 (overlap 158 px), 400x640 gets 2 down.
        ``tiles`` = N >= 1: N full-height windows spread across (1 = the whole frame squashed into one).
        """
        if self.tiles == 1:
            return [(0, 0, img_w, img_h)]
        if self.tiles > 1:
            tw = min(img_w, int(round(img_h * self.input_w / self.input_h)))
            return [(int(round(x)), 0, tw, img_h) for x in np.linspace(0, img_w - tw, self.tiles)]
        side = self.window_side(img_w, img_h)
        return [(x, y, side, side) for y in _tile_starts(img_h, side) for x in _tile_starts(img_w, side)]

    def detect(self, image: np.ndarray, rois: Sequence[Box] | None = None) -> list[PersonBox]:
        """Whole-image detection through ``tile_windows`` (``rois`` are not needed: the SSD sees everything);
        the detections of overlapping windows are merged by non-maximum suppression, and a box cut by
        a window's inner edge gives way to a box of another window that holds it (the whole person)."""
        return self.combine(image, [part() for part in self.detect_parts(image)])

    def detect_parts(self, image: np.ndarray) -> list[Callable[[], Any]]:
        """One part per window of ``tile_windows``: its boxes in image pixels, each with whether the
        window's inner edge cuts it."""
        pixels = _pixels(image)
        img_h, img_w = pixels.shape[:2]
        stretch = self.gray_stretch and is_gray(image)
        return [partial(self._window_boxes, pixels, window, stretch) for window in self.tile_windows(img_w, img_h)]

    def _window_boxes(self, pixels: np.ndarray, window: Box, stretch: bool) -> list[tuple[PersonBox, bool]]:
        x0, y0, w, h = window
        img_h, img_w = pixels.shape[:2]
        return [
            (PersonBox(b.x + x0, b.y + y0, b.w, b.h, b.score),
             (b.x <= CUT_EDGE_PX and x0 > 0) or (b.x + b.w >= w - CUT_EDGE_PX and x0 + w < img_w)
             or (b.y <= CUT_EDGE_PX and y0 > 0) or (b.y + b.h >= h - CUT_EDGE_PX and y0 + h < img_h))
            for b in self._detect_window(pixels[y0 : y0 + h, x0 : x0 + w], stretch=stretch)
        ]

    def combine(self, image: np.ndarray, results: Sequence[Any]) -> list[PersonBox]:
        if len(results) == 1:
            return [b for b, _ in results[0]]
        found: list[tuple[PersonBox, bool]] = [item for window in results for item in window]
        whole = [b for b, cut in found if not cut]
        boxes = whole + [
            b for b, cut in found if cut and not any(box_intersection(b.bbox, k.bbox) >= CUT_HELD * b.area for k in whole)
        ]
        return merge_overlapping(boxes, self.nms_iou)

    def legs_window(self, box: Box) -> Box:
        """The square window the second look at a legs-only candidate sees, in image pixels (it may reach
        past the image's edges: ``pad_window`` fills those with replicated borders).

        The SSD was trained on whole people: legs alone at 2-4 m score nearly nothing, but the same
        legs at the bottom of a window with room above them, where the body would continue, score like
        a person (bench/pedestrians.py).  The window stands on the candidate's foot row, is
        ``1 + legs_top_pad_frac`` times the candidate's height tall (times ``legs_context`` for the
        surroundings) and centred on it.
        """
        x, y, w, h = box
        side = int(round(max(h * (1.0 + self.legs_top_pad_frac), w) * self.legs_context))
        x0 = int(round(x + w / 2.0 - side / 2.0))
        y1 = y + h + int(round(0.05 * side))
        return (x0, y1 - side, side, side)

    def detect_legs(self, image: np.ndarray, candidates: Sequence[Box]) -> list[PersonBox]:
        """One inference per legs-only candidate on its ``legs_window`` (sequential: a batch of two
        measured slower than two runs on these CPUs), and when that finds nothing a second one on the
        window blurred by ``legs_blur_sigma_px`` (model-input pixels): legs at 2 m, downscaled about 2x,
        keep a fabric texture the SSD scores lower than the same legs smoothed (bench/pedestrians.py);
        boxes clipped to the image."""
        pixels = _pixels(image)
        img_h, img_w = pixels.shape[:2]
        stretch = self.gray_stretch and is_gray(image)
        found: list[PersonBox] = []
        for box in candidates:
            wx, wy, side, _ = self.legs_window(box)
            window = pad_window(pixels, wx, wy, side)
            hits = self._detect_window(window, stretch=stretch)
            if not hits and self.legs_blur_sigma_px > 0:
                hits = self._detect_window(window, self.legs_blur_sigma_px, stretch)
            for b in hits:
                x0, y0 = max(0, b.x + wx), max(0, b.y + wy)
                x1, y1 = min(img_w, b.x + b.w + wx), min(img_h, b.y + b.h + wy)
                if x1 > x0 and y1 > y0:
                    found.append(PersonBox(x0, y0, x1 - x0, y1 - y0, b.score))
        return merge_overlapping(found, self.nms_iou)

    def _detect_window(self, window: np.ndarray, blur_sigma_px: float = 0.0, stretch: bool = False) -> list[PersonBox]:
        img_h, img_w = window.shape[:2]
        return self.decode(self.run(self.input_tensor(window, blur_sigma_px, stretch)), img_w, img_h)

    def input_tensor(self, window: np.ndarray, blur_sigma_px: float = 0.0, stretch: bool = False) -> np.ndarray:
        """The preprocessing: a BGR or gray window resized to the model's input (its levels stretched to
        0-255 with ``stretch``: ``gray_stretch``; then blurred by ``blur_sigma_px`` when given), as its
        RGB input tensor (batch of 1).  A gray window becomes RGB only at the model's size: the same
        values as replicating it first (every step treats the channels alike), for a third of the work."""
        small = cv2.resize(window, (self.input_w, self.input_h), interpolation=cv2.INTER_AREA)
        if stretch:
            small = cv2.normalize(small, np.empty_like(small), 0, 255, cv2.NORM_MINMAX)
        if blur_sigma_px > 0:
            small = cv2.GaussianBlur(small, (0, 0), blur_sigma_px)
        return self._tensor(cv2.cvtColor(small, cv2.COLOR_GRAY2RGB if small.ndim == 2 else cv2.COLOR_BGR2RGB))

    def run(self, tensor: np.ndarray, session: Any = None) -> list[Any]:
        """The inference (``session`` defaults to the detector's own; the bench compares others)."""
        return list((session or self.session).run(self.output_names, {self.input_name: tensor}))

    def decode(self, out: Sequence[Any], img_w: int, img_h: int) -> list[PersonBox]:
        """The model's outputs -> person boxes in the window's pixels (``img_w`` x ``img_h``)."""
        if self.layout == "tf":
            n = int(np.asarray(out[0]).reshape(-1)[0])
            boxes = np.asarray(out[1]).reshape(-1, 4)[:n]
            scores = np.asarray(out[2]).reshape(-1)[:n]
            classes = np.asarray(out[3]).reshape(-1)[:n]
            x0, y0, x1, y1 = boxes[:, 1], boxes[:, 0], boxes[:, 3], boxes[:, 2]
            sx, sy = float(img_w), float(img_h)
        else:
            boxes = np.asarray(out[0]).reshape(-1, 4)
            classes = np.asarray(out[1]).reshape(-1)
            scores = np.asarray(out[2]).reshape(-1)
            x0, y0, x1, y1 = boxes[:, 0], boxes[:, 1], boxes[:, 2], boxes[:, 3]
            normalized = boxes.size == 0 or float(np.max(boxes)) <= 1.5
            sx = float(img_w) if normalized else img_w / self.input_w
            sy = float(img_h) if normalized else img_h / self.input_h
        keep = (np.rint(classes).astype(np.int64) == self.person_class_id) & (scores >= self.score_threshold)
        result: list[PersonBox] = []
        for i in np.flatnonzero(keep):
            bx0 = int(np.clip(round(float(x0[i]) * sx), 0, img_w))
            by0 = int(np.clip(round(float(y0[i]) * sy), 0, img_h))
            bx1 = int(np.clip(round(float(x1[i]) * sx), 0, img_w))
            by1 = int(np.clip(round(float(y1[i]) * sy), 0, img_h))
            if bx1 > bx0 and by1 > by0:
                result.append(PersonBox(bx0, by0, bx1 - bx0, by1 - by0, float(scores[i])))
        return result


def _pixels(image: np.ndarray) -> np.ndarray:
    """The detector's view of a frame: 8-bit gray ``(H, W)`` as it is (``input_tensor`` makes it RGB at
    the model's size), anything else as 8-bit BGR."""
    return to_gray(image) if is_gray(image) else to_bgr(image)


def _tile_starts(length: int, side: int) -> list[int]:
    """Where windows of ``side`` start along a frame side of ``length`` so that they cover it, spread
    evenly, neighbours overlapping by at least ``TILE_OVERLAP`` of a window."""
    if length <= side:
        return [0]
    n = 1 + math.ceil((length - side) / (side * (1.0 - TILE_OVERLAP)) - 1e-9)
    return [int(round(x)) for x in np.linspace(0, length - side, n)]


def pad_window(image: np.ndarray, x0: int, y0: int, side: int) -> np.ndarray:
    """The ``side`` x ``side`` window at (x0, y0) of ``image``; the parts outside it are replicated borders."""
    img_h, img_w = image.shape[:2]
    cx0, cy0 = max(0, x0), max(0, y0)
    cx1, cy1 = min(img_w, x0 + side), min(img_h, y0 + side)
    crop = image[cy0:cy1, cx0:cx1]
    return cv2.copyMakeBorder(
        crop, cy0 - y0, y0 + side - cy1, cx0 - x0, x0 + side - cx1, cv2.BORDER_REPLICATE
    )
