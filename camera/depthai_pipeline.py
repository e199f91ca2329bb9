"""The DepthAI v3 pieces of the OAK backend: pipeline wiring, device calibration, frame conversion.

Each function takes the ``dai`` module as a parameter (the real ``depthai`` or a
test fake of the small API surface used here), so the backend's logic is
tested without a device.

Pipeline (everything on the device)::

    Camera CAM_B --requestOutput(W x H)--> StereoDepth.left    rectifiedLeft  --> Sync["left"]
    Camera CAM_C --requestOutput(W x H)--> StereoDepth.right   rectifiedRight --> Sync["right"]
                                                               depth (mm, in the rectified left view) --> Sync["depth"]
    Camera CAM_A --requestOutput(BGR)--> ImageAlign(to depth) ----------------> Sync["color"] (optional)
    Sync.out --> host queue (small, non-blocking)

The depth is aligned to the *rectified left* image, the image the perception
measures in; the rectified right image is streamed too, so ``mowerd record``
writes a full stereo pair that replays with host SGBM.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

import numpy as np

from camera.depth_units import mm16_to_depth_m
from camera.device_depth import StereoDepthSettings
from camera.frames import Calibration, Mount, StereoFrame
from mowerd.config import CameraConfig
from mowerd.errors import CameraError, ConfigError

log = logging.getLogger(__name__)

#: Sync group member names
LEFT, RIGHT, DEPTH, COLOR = "left", "right", "depth", "color"
#: the Sync node groups messages whose timestamps are within this of each other; half a frame period
#: at the highest fps we run (30) - frames of one capture are hardware-synchronized to well under 1 ms
SYNC_THRESHOLD_S = 1.0 / 60.0
#: the rectified images' borders (no sensor pixel maps there) are filled black, not smeared edge pixels
RECTIFY_EDGE_FILL = 0

_MEDIAN = {0: "MEDIAN_OFF", 3: "KERNEL_3x3", 5: "KERNEL_5x5", 7: "KERNEL_7x7"}


@dataclass
class StereoPipeline:
    """A started pipeline and its host queue."""

    pipeline: Any
    queue: Any
    with_color: bool


def _enum(owner: Any, name: str, field: str, known: list[str]) -> Any:
    try:
        return getattr(owner, name)
    except AttributeError:
        raise ConfigError(f"[camera] {field}: unknown value {name!r} (known: {', '.join(known)})") from None


def _enum_names(owner: Any) -> list[str]:
    members = getattr(owner, "__members__", None)
    if isinstance(members, dict):
        return sorted(members)
    return sorted(n for n in dir(owner) if n.isupper())


def check_camera_config(dai: Any, cfg: CameraConfig) -> None:
    """Raise ``ConfigError`` for [camera] settings the pipeline cannot use (before any device is touched)."""
    StereoDepthSettings.from_camera_config(cfg)  # median, confidence, sub-pixel bits, LR threshold
    presets = dai.node.StereoDepth.PresetMode
    _enum(presets, cfg.stereo_preset.upper(), "stereo_preset", _enum_names(presets))
    for name in ("mono_ae_max_exposure_us", "mono_ae_max_iso", "mono_manual_exposure_us", "mono_manual_iso"):
        if getattr(cfg, name) < 0:
            raise ConfigError(f"[camera] {name}: must not be negative (0 = the device's own), got {getattr(cfg, name)}")
    if (cfg.mono_manual_exposure_us > 0) != (cfg.mono_manual_iso > 0):
        raise ConfigError("[camera] mono_manual_exposure_us/mono_manual_iso: set both for a fixed exposure, or neither")
    for name in ("ir_projector_intensity", "ir_flood_intensity"):
        if not 0.0 <= getattr(cfg, name) <= 1.0:
            raise ConfigError(f"[camera] {name}: expected 0..1, got {getattr(cfg, name)}")
    if cfg.temperature_period_s <= 0:
        raise ConfigError(f"[camera] temperature_period_s: must be positive, got {cfg.temperature_period_s}")
    for name in ("device_width_px", "device_height_px", "queue_frames"):
        if getattr(cfg, name) < 1:
            raise ConfigError(f"[camera] {name}: must be at least 1, got {getattr(cfg, name)}")
    if cfg.frame_timeout_s <= 0:
        raise ConfigError(f"[camera] frame_timeout_s: must be positive, got {cfg.frame_timeout_s}")
    if cfg.reconnect_min_s <= 0 or cfg.reconnect_max_s < cfg.reconnect_min_s:
        raise ConfigError(
            f"[camera] reconnect_min_s/reconnect_max_s: need 0 < min <= max, got "
            f"{cfg.reconnect_min_s}/{cfg.reconnect_max_s}"
        )


def build_pipeline(dai: Any, device: Any, cfg: CameraConfig) -> StereoPipeline:
    """Wire the stereo (and optional colour) pipeline on ``device`` and start it."""
    check_camera_config(dai, cfg)
    presets = dai.node.StereoDepth.PresetMode
    preset = getattr(presets, cfg.stereo_preset.upper())
    size = (int(cfg.device_width_px), int(cfg.device_height_px))
    fps = float(cfg.fps) if cfg.fps > 0 else None

    pipeline = dai.Pipeline(device)
    left_cam = pipeline.create(dai.node.Camera).build(dai.CameraBoardSocket.CAM_B)
    right_cam = pipeline.create(dai.node.Camera).build(dai.CameraBoardSocket.CAM_C)
    for cam in (left_cam, right_cam):
        set_exposure(cam.initialControl, cfg)
    stereo = pipeline.create(dai.node.StereoDepth).build(
        left_cam.requestOutput(size, fps=fps), right_cam.requestOutput(size, fps=fps), presetMode=preset
    )
    stereo.setSubpixel(bool(cfg.stereo_subpixel))
    if cfg.stereo_subpixel:
        stereo.setSubpixelFractionalBits(int(cfg.stereo_subpixel_bits))
    stereo.setExtendedDisparity(bool(cfg.stereo_extended_disparity))
    stereo.setLeftRightCheck(bool(cfg.stereo_lr_check))
    stereo.initialConfig.setLeftRightCheckThreshold(int(cfg.stereo_lr_threshold_px))
    stereo.setRectifyEdgeFillColor(RECTIFY_EDGE_FILL)
    stereo.setDepthAlign(dai.StereoDepthConfig.AlgorithmControl.DepthAlign.RECTIFIED_LEFT)
    stereo.initialConfig.setMedianFilter(getattr(dai.StereoDepthConfig.MedianFilter, _MEDIAN[cfg.stereo_median_px]))
    stereo.initialConfig.setConfidenceThreshold(int(cfg.stereo_confidence_threshold))

    sync = pipeline.create(dai.node.Sync)
    sync.setSyncThreshold(timedelta(seconds=SYNC_THRESHOLD_S))
    stereo.rectifiedLeft.link(sync.inputs[LEFT])
    stereo.rectifiedRight.link(sync.inputs[RIGHT])
    stereo.depth.link(sync.inputs[DEPTH])
    if cfg.color:
        color_cam = pipeline.create(dai.node.Camera).build(dai.CameraBoardSocket.CAM_A)
        align = pipeline.create(dai.node.ImageAlign)
        align.setOutputSize(size[0], size[1])  # colour pixel (u, v) = depth pixel (u, v)
        color_cam.requestOutput(size, type=dai.ImgFrame.Type.BGR888i, fps=fps).link(align.input)
        stereo.depth.link(align.inputAlignTo)
        align.outputAligned.link(sync.inputs[COLOR])
    queue = sync.out.createOutputQueue(maxSize=int(cfg.queue_frames), blocking=False)
    pipeline.start()
    log.info(
        "OAK pipeline started: %dx%d, %s fps, preset %s, median %d px, confidence %d, subpixel %s (%d bits), "
        "extended %s, LR check %s (%d px)%s",
        size[0], size[1], fps or "max", cfg.stereo_preset, cfg.stereo_median_px, cfg.stereo_confidence_threshold,
        cfg.stereo_subpixel, cfg.stereo_subpixel_bits, cfg.stereo_extended_disparity, cfg.stereo_lr_check,
        cfg.stereo_lr_threshold_px, ", colour aligned" if cfg.color else "",
    )
    return StereoPipeline(pipeline=pipeline, queue=queue, with_color=bool(cfg.color))


def set_exposure(control: Any, cfg: CameraConfig) -> None:
    """The mono cameras' exposure on a ``dai.CameraControl``: fixed, or auto within the configured caps."""
    if cfg.mono_manual_exposure_us > 0:
        control.setManualExposure(int(cfg.mono_manual_exposure_us), int(cfg.mono_manual_iso))
        return
    if cfg.mono_ae_max_exposure_us > 0:
        control.setAutoExposureLimit(int(cfg.mono_ae_max_exposure_us))
    if cfg.mono_ae_max_iso > 0:
        control.setAutoExposureMaxISO(int(cfg.mono_ae_max_iso))


def set_ir(device: Any, cfg: CameraConfig) -> None:
    """The IR dot projector and flood light (an OAK-D Pro's; off by default): an OAK without them says no."""
    for what, call, value in (
        ("dot projector", device.setIrLaserDotProjectorIntensity, cfg.ir_projector_intensity),
        ("flood light", device.setIrFloodLightIntensity, cfg.ir_flood_intensity),
    ):
        try:
            ok = call(float(value))
        except RuntimeError as exc:  # (an XLinkError is one too: the caller's next read reports the loss)
            log.debug("IR %s: %s", what, exc)
            continue
        if not ok and value > 0:
            log.warning("IR %s: this OAK has none (intensity %.2f ignored)", what, value)


def stereo_settings(cfg: CameraConfig) -> dict[str, object]:
    """The StereoDepth settings a pipeline built from ``cfg`` runs with (``stereo.json`` of a recording)."""
    return {
        "emulated": False, "preset": cfg.stereo_preset, "size": [cfg.device_width_px, cfg.device_height_px],
        **StereoDepthSettings.from_camera_config(cfg).as_dict(),
    }


def read_calibration(dai: Any, device: Any, width: int, height: int, mount: Mount) -> Calibration:
    """The rectified stereo calibration stored on the device, for ``width`` x ``height`` outputs.

    DepthAI rectifies both mono images to the right camera's (CAM_C) intrinsics,
    so those are the rectified left image's; the baseline is CAM_C <-> CAM_B.
    """
    handler = device.readCalibration()
    try:
        k = np.asarray(handler.getCameraIntrinsics(dai.CameraBoardSocket.CAM_C, width, height), dtype=np.float64)
        baseline_cm = float(handler.getBaselineDistance(dai.CameraBoardSocket.CAM_C, dai.CameraBoardSocket.CAM_B))
    except Exception as exc:  # an OAK without stereo calibration in its EEPROM
        raise CameraError(f"OAK camera: cannot read the stereo calibration from the device ({exc})") from exc
    if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise CameraError(f"OAK camera: the device's intrinsics are invalid: {k.tolist()}")
    baseline_m = abs(baseline_cm) / 100.0
    if not baseline_m > 0:
        raise CameraError(f"OAK camera: the device's stereo baseline is invalid: {baseline_cm} cm")
    return Calibration(
        width=int(width),
        height=int(height),
        fx=float(k[0, 0]),
        fy=float(k[1, 1]),
        cx=float(k[0, 2]),
        cy=float(k[1, 2]),
        baseline_m=baseline_m,
        mount=mount,
    )


def timestamp_ns(msg: Any) -> int:
    """A message's host-clock timestamp (DepthAI's dai::Clock = the host steady clock) in nanoseconds."""
    ts: timedelta = msg.getTimestamp()
    return (ts // timedelta(microseconds=1)) * 1000


def _gray_u8(img: Any, what: str) -> np.ndarray:
    arr = np.asarray(img)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.dtype != np.uint8 or arr.ndim != 2:
        raise CameraError(f"OAK camera: {what} image is {arr.dtype} {arr.shape}, expected 8-bit gray")
    return np.ascontiguousarray(arr)


def frame_from_group(group: Any, index: int, calibration: Calibration, with_color: bool) -> StereoFrame:
    """One synchronized message group -> ``StereoFrame`` (left, right, depth in metres, colour)."""
    left_msg = group[LEFT]
    left = _gray_u8(left_msg.getCvFrame(), "rectified left")
    right = _gray_u8(group[RIGHT].getCvFrame(), "rectified right")
    depth_raw = np.asarray(group[DEPTH].getFrame())
    if depth_raw.dtype != np.uint16 or depth_raw.ndim != 2:
        raise CameraError(f"OAK camera: depth frame is {depth_raw.dtype} {depth_raw.shape}, expected uint16 mm")
    shape = (calibration.height, calibration.width)
    for what, arr in (("rectified left", left), ("rectified right", right), ("depth", depth_raw)):
        if arr.shape != shape:
            raise CameraError(
                f"OAK camera: {what} frame is {arr.shape[1]}x{arr.shape[0]}, expected "
                f"{calibration.width}x{calibration.height}"
            )
    depth_m = mm16_to_depth_m(depth_raw)  # 0 mm (unknown) stays 0
    color = None
    if with_color:
        color = np.ascontiguousarray(np.asarray(group[COLOR].getCvFrame()))
    return StereoFrame(
        index=index,
        timestamp_ns=timestamp_ns(left_msg),
        left=left,
        right=right,
        calibration=calibration,
        depth_m=depth_m,
        color=color,
    )
