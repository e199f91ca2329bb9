"""Cast shadows for the synthetic renderer: which ground points see the sun past the scene's objects.

Each test takes the ground points (N, 3) and the unit direction towards the sun, and returns a
mask of the points whose ray towards the sun hits the primitive (boxes by the slab method, half
ellipsoids, upright quads with an optional alpha cut-out).  Only the points inside the shadow's
bounding rectangle on the ground are tested.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: a shadow ray starts this far above its ground point (no self-shadowing of the ground)
EPS_M = 1e-4


def footprint_filter(points: np.ndarray, corners: np.ndarray, sun: np.ndarray, z_floor: float) -> np.ndarray:
    """Indices of ``points`` inside the rectangle that holds the shadow of ``corners`` (k, 3) cast onto
    the levels between ``z_floor`` and the corners' own heights, plus the corners' footprint."""
    if sun[2] <= 1e-3:
        return np.arange(len(points))
    drops = (corners[:, 2] - z_floor) / sun[2]
    cast = np.vstack([corners[:, :2], corners[:, :2] - drops[:, None] * sun[None, :2]])
    lo, hi = cast.min(axis=0) - 0.05, cast.max(axis=0) + 0.05
    inside = (points[:, 0] >= lo[0]) & (points[:, 0] <= hi[0]) & (points[:, 1] >= lo[1]) & (points[:, 1] <= hi[1])
    return np.nonzero(inside)[0]


def hits_box(points: np.ndarray, sun: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """True where the ray from a point towards the sun crosses the axis-aligned box [lo, hi]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / sun
        t1 = (lo[None, :] - points) * inv[None, :]
        t2 = (hi[None, :] - points) * inv[None, :]
    tnear = np.nan_to_num(np.minimum(t1, t2), nan=-np.inf).max(axis=1)
    tfar = np.nan_to_num(np.maximum(t1, t2), nan=np.inf).min(axis=1)
    return (tfar >= np.maximum(tnear, EPS_M)) & (tfar > EPS_M)


def hits_half_ellipsoid(points: np.ndarray, sun: np.ndarray, centre: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """True where the ray towards the sun crosses the upper half of the ellipsoid (``centre`` at its base)."""
    po = (points - centre[None, :]) / axes[None, :]
    dd = sun / axes
    a = float(dd @ dd)
    b = 2.0 * (po @ dd)
    c = np.einsum("ij,ij->i", po, po) - 1.0
    disc = b * b - 4.0 * a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    t_far = (-b + root) / (2.0 * a)
    # the far crossing's height decides for a ray leaving the ground under the dome's rim
    z_far = points[:, 2] + t_far * sun[2]
    return (disc >= 0) & (t_far > EPS_M) & (z_far >= centre[2])


def hits_quad(
    points: np.ndarray, sun: np.ndarray, y: float, x_range: tuple[float, float], z_range: tuple[float, float],
    opaque: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """True where the ray towards the sun crosses the upright quad in the plane Y = ``y``;
    ``opaque(x, z)`` cuts it out (alpha)."""
    if abs(float(sun[1])) < 1e-6:
        return np.zeros(len(points), bool)
    t = (y - points[:, 1]) / sun[1]
    x = points[:, 0] + t * sun[0]
    z = points[:, 2] + t * sun[2]
    ok = (t > EPS_M) & (x >= x_range[0]) & (x <= x_range[1]) & (z >= z_range[0]) & (z <= z_range[1])
    if opaque is not None and np.any(ok):
        sub = ok[ok]
        sub &= opaque(x[ok], z[ok])
        ok[ok] = sub
    return ok
