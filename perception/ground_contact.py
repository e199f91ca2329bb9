"""Where a blob meets the ground in the image: the ground's disparity through a pixel, the rows between a
blob's lowest pixels and the row where the ground reaches its range (its ``contact_gap``), and the
disparity at which it would stand where its foot is (``foot_disparity``).  An obstacle's distance must
agree with where it meets the ground; one that floats above the ground its reading puts it on is a
mismatch or needs more evidence (``perception.obstacles``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camera.frames import Calibration
from perception.geometry import GroundPlane, ray_dot_pixels
from perception.order_stats import percentiles


def ground_disparity(u: np.ndarray, v: np.ndarray, plane: GroundPlane, calib: Calibration, floor_px: float) -> np.ndarray:
    """Disparity of the ground plane seen through pixels (u, v); ``floor_px`` above the horizon."""
    down = ray_dot_pixels(calib, plane.normal, u, v)  # negative where the ray goes down to the ground
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(down < 0, -plane.offset_m / down, np.inf)
    return np.maximum(calib.fx * calib.baseline_m / z, floor_px)


def column_bottoms(sub: np.ndarray, box: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The columns of ``sub`` (in ``box``) that hold any of it, as indices into ``sub``, and its lowest
    row in each, in image rows."""
    x, y, w, h = box
    cols = np.flatnonzero(sub.any(axis=0))
    return cols, y + h - 1 - np.argmax(sub[::-1, cols], axis=0)


def forward_per_depth(u: np.ndarray, v: np.ndarray, plane: GroundPlane, calib: Calibration) -> np.ndarray:
    """How far ahead along the ground (``GroundPlane.ground_coordinates``' forward) the point seen through
    pixels (u, v) lies per metre of z-depth.  An upright face, one forward distance F, reads the disparity
    ``fx B forward_per_depth / F`` at each of its pixels: a camera pitched down sees its foot farther in z
    than its top (a box 0.9 m ahead of a camera 0.5 m up at 15 degrees: 33.3 px at its foot, 38.7 at its
    top)."""
    fwd, _ = plane.axes()
    return ray_dot_pixels(calib, fwd, u, v)


def contact_gap(
    sub: np.ndarray, box: tuple[int, int, int, int], plane: GroundPlane, calib: Calibration, forward_m: float,
    image_rows: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The pixels between an obstacle's lowest pixels and where the ground at its range is.

    An obstacle standing on the ground meets it at the row where the ground's disparity reaches its
    own (the contact row); between its lowest pixels and that row the view shows its own foot (the
    height band's lower metres) or something nearer in front of it.  A blob whose disparity is wrong
    (a mismatch on a repetitive texture, a face smeared along the horizon) floats instead: there the
    view shows the ground *behind* it.  The obstacle is an upright face ``forward_m`` ahead
    (``forward_per_depth``).  Per column of ``sub`` (in ``box``), the pixels from one row below its
    lowest one down to its contact row: (rows, columns, the ground's disparity there, the face's).
    """
    x = box[0]
    cols, bottom = column_bottoms(sub, box)
    if cols.size == 0:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty, np.zeros(0), np.zeros(0)
    top = int(bottom.min()) + 2  # no gap begins higher
    rows = np.arange(top, image_rows, dtype=np.float64)
    u = (x + cols).astype(np.float64)
    ground = ground_disparity(u[None, :], rows[:, None], plane, calib, 0.0)  # (rows from the top one, columns)
    face = calib.fx * calib.baseline_m / forward_m * forward_per_depth(u[None, :], rows[:, None], plane, calib)
    gap = (rows[:, None] > bottom[None, :] + 1) & (ground < face)  # below the blob, above the contact row
    gy, gc = np.nonzero(gap)
    return gy + top, cols[gc] + x, ground[gy, gc], face[gy, gc]


def foot_disparity(
    sub: np.ndarray, box: tuple[int, int, int, int], plane: GroundPlane, calib: Calibration, blur_rows: float,
    band_m: float,
) -> float:
    """The disparity at which a blob would stand on the ground where its foot is in the image: at its
    lowest-reaching columns (the 90th percentile of its columns' lowest rows' ground disparity; a
    column whose foot has no depth ends higher), ``blur_rows`` below them (SGBM's window blurs a foot
    up by half its width), with its lowest points the height band ``band_m`` above the ground (a point
    on the ray to ground at disparity g, at disparity d, is ``h (1 - g / d)`` above it, h the camera's
    height).  0 where the foot is at or above the horizon."""
    cols, bottom = column_bottoms(sub, box)
    if cols.size == 0:
        return 0.0
    ground = ground_disparity((box[0] + cols).astype(np.float64), bottom + 0.5 + blur_rows, plane, calib, 0.0)
    (g,) = percentiles(ground, [90.0])
    return float(g) / max(1.0 - band_m / plane.offset_m, 1e-3)


#: where a blob meets the ground: (its foot's disparity, its face's there, a depth jump there) in px
#: (``ObstacleExtractor._foot_readings``)
Feet = tuple[float, float, float]


@dataclass(frozen=True)
class Contact:
    """A blob's median disparity, the forward distance of the upright face that reads it, and its
    ``contact_gap`` there (rows, columns, the ground's disparity, the face's)."""

    disparity_px: float
    forward_m: float
    rows: np.ndarray
    cols: np.ndarray
    ground_px: np.ndarray
    face_px: np.ndarray


def ground_visible_below(
    disparity: np.ndarray, gap_rows: np.ndarray, gap_cols: np.ndarray, obstacle_px: np.ndarray | float,
    tolerance_px: float,
) -> tuple[int, int, int]:
    """What the depth shows in a blob's ``contact_gap`` (its pixels' rows and columns, the obstacle's
    disparity at each): (pixels in the gap, of them with a disparity, of those farther than
    ``obstacle_px - tolerance_px``)."""
    d = disparity[gap_rows, gap_cols]
    known = d > 0
    behind = known & (d < obstacle_px - tolerance_px)
    return int(gap_rows.size), int(known.sum()), int(behind.sum())
