"""What real stereo cameras do to the light: per-camera gain and exposure, vignetting and defocus,
shared motion blur, shot and read noise, gamma and JPEG-like compression.

``StereoFaults`` turns the renderer's linear image of one view (grey levels, float) into the 8-bit
image the camera would deliver.  ``draw_faults(rng)`` draws a plausible camera from a generator
(the field scenes draw one per recording seed, so a seed names a camera); ``CAMERA_FAULTS`` is
a fixed rig with the faults the issue names (right gain +12 %, different vignetting, a soft lens,
noise sigma 4).  None of it moves a pixel: the ground truth stays exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

#: the grey level at which ``noise_sigma_dn`` is quoted (shot noise grows with the signal)
NOISE_REFERENCE_DN = 128.0


@dataclass(frozen=True)
class SensorFaults:
    """One camera's own faults."""

    #: multiplies the light (exposure time and analogue gain together)
    gain: float = 1.0
    #: added after the gain, grey levels (black level, flare)
    offset_dn: float = 0.0
    #: relative fall-off in the image corners (0.3: the corners get 30 % less light); cos**4-like
    vignetting: float = 0.0
    #: the vignetting's centre, as a fraction of the image size (lens decentred from the sensor)
    vignetting_centre: tuple[float, float] = (0.5, 0.5)
    #: defocus / a soft lens: Gaussian sigma in pixels
    defocus_px: float = 0.0


@dataclass(frozen=True)
class StereoFaults:
    """The two cameras and what they share (motion, sensor type, image pipeline)."""

    left: SensorFaults = field(default_factory=SensorFaults)
    right: SensorFaults = field(default_factory=SensorFaults)
    #: length (pixels) and direction (degrees from the image x axis) of a linear motion blur
    motion_blur_px: float = 0.0
    motion_blur_deg: float = 0.0
    #: total noise sigma (grey levels) at ``NOISE_REFERENCE_DN``: read noise plus shot noise
    noise_sigma_dn: float = 2.0
    #: the read noise's share of the variance at the reference level (the rest is shot noise)
    read_share: float = 0.4
    #: the image pipeline's gamma: out = 255 * (in / 255) ** (1 / gamma)
    gamma: float = 1.0
    #: JPEG quality of a lossy link (1-100), 0 for none
    jpeg_quality: int = 0

    def sensor(self, view: int) -> SensorFaults:
        return self.right if view == 1 else self.left

    def apply(self, linear: np.ndarray, view: int, rng: np.random.Generator) -> np.ndarray:
        """The 8-bit image of ``view`` (0 left, 1 right) from its linear grey levels (H, W) or (H, W, C)."""
        s = self.sensor(view)
        img: np.ndarray = np.asarray(linear, np.float32)
        squeeze = img.ndim == 3 and img.shape[2] == 1
        if squeeze:
            img = img[..., 0]
        light = s.gain * vignetting_gain(img.shape[:2], s.vignetting, s.vignetting_centre)
        img = img * (light[..., None] if img.ndim == 3 else light)
        if s.defocus_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), s.defocus_px, borderType=cv2.BORDER_REFLECT)
        if self.motion_blur_px >= 1.0:
            img = cv2.filter2D(img, -1, motion_kernel(self.motion_blur_px, self.motion_blur_deg),
                               borderType=cv2.BORDER_REFLECT)
        if self.noise_sigma_dn > 0:
            var_ref = self.noise_sigma_dn**2
            read_var = self.read_share * var_ref
            shot_per_dn = (1.0 - self.read_share) * var_ref / NOISE_REFERENCE_DN
            sigma = np.sqrt(read_var + shot_per_dn * np.maximum(img, 0.0))
            img = img + sigma * rng.standard_normal(img.shape).astype(np.float32)
        img = img + s.offset_dn
        if self.gamma != 1.0:
            img = 255.0 * np.power(np.clip(img, 0.0, 255.0) / 255.0, 1.0 / self.gamma)
        out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        if self.jpeg_quality > 0:
            ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(self.jpeg_quality)])
            if ok:
                out = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
        return out[..., None] if squeeze else out


def vignetting_gain(shape: tuple[int, int], strength: float, centre: tuple[float, float]) -> np.ndarray:
    """(H, W) float32 light fall-off: 1 at ``centre``, 1 - ``strength`` at the farthest corner (cos**4 law)."""
    h, w = shape
    if strength <= 0:
        return np.ones((h, w), np.float32)
    cx, cy = centre[0] * (w - 1), centre[1] * (h - 1)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = (xx - cx) ** 2 + (yy - cy) ** 2
    r2_max = max((x - cx) ** 2 + (y - cy) ** 2 for x in (0, w - 1) for y in (0, h - 1))
    # cos**4 of an angle whose tangent grows with the radius, scaled so the corner gets 1 - strength
    k = (1.0 - strength) ** -0.5 - 1.0  # (1 + k)**-2 = 1 - strength at the corner
    return (1.0 + k * r2 / max(r2_max, 1.0)) ** -2.0


def motion_kernel(length_px: float, angle_deg: float) -> np.ndarray:
    """A normalised line kernel ``length_px`` long at ``angle_deg`` (anti-aliased)."""
    size = int(math.ceil(length_px)) | 1
    k: np.ndarray = np.zeros((size * 4, size * 4), np.float32)
    c = size * 2
    dx = math.cos(math.radians(angle_deg)) * length_px * 2
    dy = math.sin(math.radians(angle_deg)) * length_px * 2
    cv2.line(k, (int(round(c - dx)), int(round(c - dy))), (int(round(c + dx)), int(round(c + dy))), 1.0, 1,
             cv2.LINE_AA)
    k = cv2.resize(k, (size, size), interpolation=cv2.INTER_AREA)
    return k / max(float(k.sum()), 1e-6)


def draw_faults(rng: np.random.Generator) -> StereoFaults:
    """A random camera: gains and exposures within +-15 %, vignetting 0-45 % per camera, defocus
    0-1.2 px, motion blur up to 3 px, noise sigma 0.5-6 grey levels, gamma 0.75-1.35, JPEG 35-95
    (on one recording in three)."""

    def one() -> SensorFaults:
        return SensorFaults(
            gain=float(rng.uniform(0.85, 1.15)),
            offset_dn=float(rng.uniform(-6.0, 6.0)),
            vignetting=float(rng.uniform(0.0, 0.45)),
            vignetting_centre=(float(rng.uniform(0.45, 0.55)), float(rng.uniform(0.45, 0.55))),
            defocus_px=float(rng.uniform(0.0, 1.2)),
        )

    left, right = one(), one()
    blur = float(rng.uniform(0.0, 3.0)) if rng.random() < 0.5 else 0.0
    return StereoFaults(
        left=left,
        right=right,
        motion_blur_px=blur,
        motion_blur_deg=float(rng.uniform(-20.0, 20.0)),
        noise_sigma_dn=float(rng.uniform(0.5, 6.0)),
        read_share=float(rng.uniform(0.2, 0.8)),
        gamma=float(rng.uniform(0.75, 1.35)),
        jpeg_quality=int(rng.integers(35, 96)) if rng.random() < 1 / 3 else 0,
    )


#: the camera faults a real rig has (issue 9): right-camera gain +12 %, different vignetting,
#: a slightly soft lens and noise sigma 4
CAMERA_FAULTS = StereoFaults(
    left=SensorFaults(gain=1.0, vignetting=0.15, defocus_px=0.6),
    right=SensorFaults(gain=1.12, vignetting=0.35, vignetting_centre=(0.45, 0.55), defocus_px=0.9),
    noise_sigma_dn=4.0,
)
