"""An emulator of the OAK's on-device StereoDepth: a rectified pair -> depth the way the device makes it.

The device is the test double here, made honest rather than kind.  Each property follows the
Luxonis documentation of the DepthAI StereoDepth node (docs.luxonis.com, "StereoDepth" and
"StereoDepthConfig", DepthAI v3; the "Depth Modes" section of depthai-python's stereo_depth.rst):

* **matching**: the device matches a census transform with semi-global cost aggregation over a
  disparity search of 96 values, 0..95 ("disparityWidth DISPARITY_96"; "the maximum disparity search
  [is] 96"); the stand-in is OpenCV's semi-global matcher over the same 96 disparities (a 5x5
  window, 5 paths, no uniqueness test and no speckle filter: the device has neither by default).
  **Extended disparity** "increases the maximum disparity search from 96 to 191" and so "cuts the
  minimum perceivable distance in half" (focal_length * baseline / 190 instead of / 95).
* **below the minimum depth** (a disparity beyond the search) the device has no right answer and,
  as its users report, returns random depth rather than none.  The stand-in's matcher finds its
  best wrong match there, but its checks leave ~70 % of such a view empty (a brick wall at 0.25 m),
  kinder than the device; so where the frame knows its true depth (a rendered frame's truth) every
  textured pixel nearer than the minimum depth gets a random disparity of the search range before
  the median, as the device's would.
* **sub-pixel**: "a final disparity with 3 fractional bits ... (8 additional steps between the
  integer-pixel depth steps)", configurable to 3..5 bits (``setSubpixelFractionalBits``); the
  disparity is quantised to 1/2**bits px.  The stand-in's matcher resolves 1/16 px: 5 bits give
  its 1/16 steps (the emulator never claims a resolution its matcher does not have).
  Without sub-pixel the disparity is whole pixels.
* **left-right check**: "each pixel d = disparity_LR(x,y) is compared with disparity_RL(x-d,y). If
  the difference is above a threshold, the pixel ... is invalidated" (``setLeftRightCheckThreshold``,
  default 10 in DepthAI v3's StereoDepthConfig.AlgorithmControl).
* **confidence threshold** (``setConfidenceThreshold``, 0..255): disparities whose confidence value
  (0 most confident, 255 least) is above the threshold are invalidated.  The device's value comes
  from its matching costs, which flat surfaces leave indistinct; the stand-in's value is
  ``255 * exp(-texture / 10)`` of the mean absolute horizontal gradient over the window (a rendered
  sky of sensor noise alone, 0.9-2.0 grey levels (5-95 %), gives 209-233, above the default 200;
  the lawn, 5-14 in its median and 95th percentile, 63-155).
* **median filter** (``setMedianFilter``: off, 3x3, 5x5, 7x7) over the disparity, holes (0) included.
* **depth** "output is U16 (in millimeters)", depth = focal_length_in_pixels * baseline / disparity,
  0 where the disparity is invalid, aligned to the rectified left view (``setDepthAlign
  RECTIFIED_LEFT``, what ``camera.depthai_pipeline`` asks the device for).

``open_source("synthetic:NAME?depth=device")`` and ``open_source("replay:PATH?depth=device")`` put the
emulator behind any source of pairs (``EmulatedDeviceSource``); the frames then carry depth, as an
OAK's do, and keep their right image, as the OAK streams it too.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from scipy import ndimage

from camera.depth_units import DEPTH_PNG_MAX_MM, DEPTH_UNIT_M, mm16_to_depth_m
from camera.frames import Calibration, StereoFrame
from camera.source import FrameSource
from mowerd.errors import ConfigError

if TYPE_CHECKING:
    from mowerd.config import CameraConfig, Config

log = logging.getLogger(__name__)

#: the device's disparity search: 0..95 (96 values), extended 0..190 (Luxonis, "Extended Disparity")
MAX_DISPARITY_PX = 95
MAX_DISPARITY_EXTENDED_PX = 190
#: the stand-in matcher's window (the device's census kernel is 5x5 or 7x7 by resolution)
MATCH_WINDOW_PX = 5
#: the stand-in matcher resolves disparities to 1/16 px (OpenCV's fixed point): at most 4 bits
MATCHER_FRACTIONAL_BITS = 4
#: the confidence stand-in: 255 * exp(-texture / this), texture in grey levels per pixel
CONFIDENCE_TEXTURE_SCALE = 10.0
MEDIAN_SIZES = (0, 3, 5, 7)
#: OpenCV's semi-global matcher always runs its left-right check (a non-positive difference is the
#: strictest, not "off", measured: 80.0 % valid at -1, 0 and 1, 84.5 % at 100 and more on a box scene),
#: so "no LR check" is a difference no disparity reaches
_NO_LR_CHECK_PX = 10_000
#: how far the device depth's obstacle mask reaches beyond a face's edges (px), per median size: the
#: matcher's window and the median smear a face into its background.  Measured with the emulator on
#: the bench's boxes (the paper's box at 1.3-9.1 m, 3 lateral offsets x cardboard/brick, 54 frames):
#: the medians of (measured - true) / (2 px) in width and (measured - true) / px in height, with no
#: correction applied, averaged over both (they agree within 0.4 px); host SGBM's is 3 px
DEVICE_MASK_FAT_PX = {0: 3.6, 3: 3.8, 5: 3.8, 7: 3.8}


@dataclass(frozen=True)
class StereoDepthSettings:
    """The StereoDepth settings the device runs with (``[camera] stereo_*``), as ``stereo.json`` records them."""

    subpixel: bool = True
    subpixel_bits: int = 3
    extended_disparity: bool = False
    lr_check: bool = True
    lr_threshold_px: int = 10
    median_px: int = 7
    confidence_threshold: int = 200

    def __post_init__(self) -> None:
        if not 3 <= self.subpixel_bits <= 5:
            raise ConfigError(f"[camera] stereo_subpixel_bits: expected 3, 4 or 5, got {self.subpixel_bits}")
        if self.median_px not in MEDIAN_SIZES:
            raise ConfigError(f"[camera] stereo_median_px: expected 0, 3, 5 or 7, got {self.median_px}")
        if not 0 <= self.confidence_threshold <= 255:
            raise ConfigError(f"[camera] stereo_confidence_threshold: expected 0..255, got {self.confidence_threshold}")
        if not 0 <= self.lr_threshold_px <= 255:
            raise ConfigError(f"[camera] stereo_lr_threshold_px: expected 0..255, got {self.lr_threshold_px}")

    @classmethod
    def from_camera_config(cls, cam: CameraConfig) -> StereoDepthSettings:
        return cls(
            subpixel=bool(cam.stereo_subpixel),
            subpixel_bits=int(cam.stereo_subpixel_bits),
            extended_disparity=bool(cam.stereo_extended_disparity),
            lr_check=bool(cam.stereo_lr_check),
            lr_threshold_px=int(cam.stereo_lr_threshold_px),
            median_px=int(cam.stereo_median_px),
            confidence_threshold=int(cam.stereo_confidence_threshold),
        )

    @property
    def max_disparity_px(self) -> int:
        return MAX_DISPARITY_EXTENDED_PX if self.extended_disparity else MAX_DISPARITY_PX

    @property
    def step_px(self) -> float:
        """The disparity's quantisation step."""
        if not self.subpixel:
            return 1.0
        return 1.0 / 2 ** min(self.subpixel_bits, MATCHER_FRACTIONAL_BITS)

    def min_depth_m(self, calib: Calibration) -> float:
        """The nearest depth the search reaches: focal_length * baseline / max disparity."""
        return calib.fx * calib.baseline_m / self.max_disparity_px

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


class DeviceDepthEmulator:
    """Depth of rectified pairs as the OAK's StereoDepth computes it (uint16 mm, rectified left view)."""

    def __init__(self, settings: StereoDepthSettings, calib: Calibration) -> None:
        self.settings = settings
        self.calib = calib
        # the search covers 0..max (max + 1 values), rounded up to OpenCV's multiple of 16
        self.num_disparities = int(np.ceil((settings.max_disparity_px + 1) / 16.0)) * 16
        area = MATCH_WINDOW_PX * MATCH_WINDOW_PX
        self.matcher = cv2.StereoSGBM.create(
            minDisparity=0,
            numDisparities=self.num_disparities,
            blockSize=MATCH_WINDOW_PX,
            P1=8 * area,
            P2=32 * area,
            disp12MaxDiff=settings.lr_threshold_px if settings.lr_check else _NO_LR_CHECK_PX,
            preFilterCap=63,
            uniquenessRatio=0,
            speckleWindowSize=0,
            speckleRange=0,
            mode=cv2.STEREO_SGBM_MODE_SGBM,
        )

    def confidence(self, left_gray: np.ndarray) -> np.ndarray:
        """The stand-in's confidence value per pixel, 0 (sure) .. 255 (flat: no telling)."""
        gx = cv2.Sobel(left_gray, cv2.CV_32F, 1, 0, ksize=3, scale=0.25)
        texture = cv2.blur(np.abs(gx), (MATCH_WINDOW_PX, MATCH_WINDOW_PX))
        return np.asarray(255.0 * np.exp(-texture / CONFIDENCE_TEXTURE_SCALE), dtype=np.float32)

    def disparity(
        self, left_gray: np.ndarray, right_gray: np.ndarray, true_depth_m: np.ndarray | None = None, seed: int = 0
    ) -> np.ndarray:
        """float32 disparity in pixels on the device's grid of 1/2**bits px, 0 = invalid.

        ``true_depth_m`` (a rendered frame's exact depth, 0 = sky) marks where the truth is nearer than
        the search reaches: there the device's random values replace the stand-in's answer."""
        s = self.settings
        pad = self.num_disparities
        # black columns on the left let the search cover every disparity a pixel can have (up to its
        # column): the device searches 0..95 for every pixel
        lp = cv2.copyMakeBorder(left_gray, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)
        rp = cv2.copyMakeBorder(right_gray, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)
        raw = self.matcher.compute(lp, rp)[:, pad:].astype(np.float32) / np.float32(16.0)
        cols = np.arange(raw.shape[1], dtype=np.float32)[None, :]
        valid = (raw > 0) & (raw <= s.max_disparity_px) & (cols - raw >= 0)
        confident = self.confidence(left_gray) <= s.confidence_threshold
        valid &= confident
        if true_depth_m is not None:
            focal = self.calib.fx * self.calib.baseline_m
            too_near = (true_depth_m > 0) & (true_depth_m < focal / s.max_disparity_px) & confident
            rng = np.random.default_rng(seed)
            raw = np.where(too_near, rng.uniform(0.0, s.max_disparity_px, raw.shape), raw)
            valid |= too_near
        steps = 1.0 / s.step_px
        fixed = np.where(valid, np.rint(raw * steps), 0.0).astype(np.uint16)  # the device's fixed point
        if s.median_px:
            fixed = ndimage.median_filter(fixed, size=s.median_px, mode="nearest")
        return fixed.astype(np.float32) / np.float32(steps)

    def depth_mm(
        self, left_gray: np.ndarray, right_gray: np.ndarray, true_depth_m: np.ndarray | None = None, seed: int = 0
    ) -> np.ndarray:
        """uint16 millimetres of the rectified left view, 0 where unknown."""
        d = self.disparity(left_gray, right_gray, true_depth_m, seed)
        focal_mm = self.calib.fx * self.calib.baseline_m / DEPTH_UNIT_M
        with np.errstate(divide="ignore"):
            mm = np.where(d > 0, np.rint(focal_mm / np.maximum(d, 1e-6)), 0.0)
        mm[mm > DEPTH_PNG_MAX_MM] = 0
        return mm.astype(np.uint16)

    def apply(self, frame: StereoFrame) -> StereoFrame:
        """The frame with the device's depth (``depth_m``); the right image stays, as the OAK streams it."""
        right = frame.right_gray
        if right is None:
            raise ConfigError(f"depth=device: frame {frame.index} has no right image to match")
        truth = None if frame.truth is None else frame.truth.depth_m
        depth = mm16_to_depth_m(self.depth_mm(frame.left_gray, right, truth, seed=frame.index))
        return dataclasses.replace(frame, depth_m=depth)


class EmulatedDeviceSource(FrameSource):
    """Any source of pairs, its frames given the depth the OAK's StereoDepth would compute."""

    def __init__(self, inner: FrameSource, settings: StereoDepthSettings) -> None:
        self.inner = inner
        self.settings = settings
        self.calibration = inner.calibration
        self._emulators: dict[Calibration, DeviceDepthEmulator] = {}
        log.info(
            "on-device depth emulated: %d disparities%s, sub-pixel %s (%d bits), LR check %s (%d px), "
            "median %d, confidence %d", settings.max_disparity_px + 1,
            " (extended)" if settings.extended_disparity else "", settings.subpixel, settings.subpixel_bits,
            settings.lr_check, settings.lr_threshold_px, settings.median_px, settings.confidence_threshold,
        )

    @classmethod
    def from_spec(cls, arg: str, config: Config | None = None) -> FrameSource:
        raise ConfigError("depth=device is an option of another source (synthetic:NAME?depth=device)")

    def emulator(self, calib: Calibration) -> DeviceDepthEmulator:
        em = self._emulators.get(calib)
        if em is None:
            em = self._emulators[calib] = DeviceDepthEmulator(self.settings, calib)
        return em

    def read(self, timeout_s: float | None = None) -> StereoFrame | None:
        frame = self.inner.read(timeout_s)
        if frame is None:
            return None
        return self.emulator(frame.calibration).apply(frame)

    @property
    def stereo_settings(self) -> dict[str, object] | None:
        return {"emulated": True, **self.settings.as_dict()}

    @property
    def is_live(self) -> bool:
        return self.inner.is_live

    def close(self) -> None:
        self.inner.close()
