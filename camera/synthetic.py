"""Synthetic stereo scenes with exact ground truth: a ray-cast lawn with boxes, stones and billboards.

The renderer casts, for every (super-sampled) pixel of each rectified camera,
a ray into a scene made of

* a textured ground plane (a real grass photo, tinted, tiled in world metres),
  optionally sloped (``ground_slope_deg`` rising towards ``ground_slope_dir_deg``);
* ``Box`` es (upright, axis-aligned, slab-method intersection),
* ``Stone`` s (half ellipsoids sitting on the ground),
* ``Billboard`` s (upright flat quads facing the mower, an image stretched over
  them; a BGRA image's alpha cuts the shape out, e.g. a person);
* a smooth, textureless sky gradient where nothing is hit (stereo cannot match
  it; it must not turn into invented obstacles).

Textures are looked up at world coordinates, so both views see the same
surface; shading is Lambertian (view independent).  Super-sampling
anti-aliases edges, Gaussian noise imitates the sensor.

Coordinates (see ``camera.mount_geometry``): ground frame X right, Y forward,
Z up with the origin under the left camera; the right camera sits ``baseline_m``
along the left camera's +x axis.  Object positions are given in the ground
frame of the mower at ``camera_forward_m = 0``; moving the camera forward
(``Scene.camera_forward_m``) brings them closer.

Ground truth per visible object (``TruthObstacle``), in the mower's ground frame:

* ``distance_m`` - horizontal distance from the origin to the nearest point of
  the object's footprint (front face of a box straight ahead);
* ``bearing_deg`` - ``atan2(X_centre, Y_front)``: the direction of the middle
  of the footprint's front edge (X of the footprint centre, Y of its nearest
  edge), 0 ahead, positive right;
* ``width_m`` - the footprint's extent along X (across the heading), the
  whole object even when the image cuts it;
* ``height_m`` - the top above the ground under the object's centre;
* ``bbox`` - (x, y, w, h) of the pixels of the left image where the object is
  visible (any sub-sample), after occlusion.

Only objects with at least one visible sub-sample are in the truth.  On a
sloped lawn an object's base sits at the ground height under its centre.
Mowable clutter (``clutter`` scenario: tufts, twigs) is in the truth too,
named ``tuft N`` / ``twig N``, with its (small) height.

Also usable as a frame source: ``open_source("synthetic:demo?frames=30&seed=1&fps=10")``,
and as ``mowerd make-recording DIR --scene NAME --frames N --seed S``.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import logging
import math
import os
import time
import urllib.parse
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from camera import shadows as shadow_rays
from camera import textures
from camera.frames import Calibration, Mount, SceneTruth, StereoFrame, TruthObstacle
from camera.mount_geometry import camera_to_ground
from camera.sensor_model import StereoFaults
from camera.source import FrameSource
from camera.textures import Texture
from mowerd.errors import ConfigError, RecordingError

if TYPE_CHECKING:
    from mowerd.config import Config

log = logging.getLogger(__name__)

TextureLike = str | np.ndarray | Texture

#: OAK-D (OV9282 mono pair) rectified intrinsics at 640x400: fx ~ 441 px, baseline 7.5 cm
OAKD_FX_640 = 441.25
OAKD_BASELINE_M = 0.075
#: a typical mower mount: 35 cm high, 8 degrees down
DEFAULT_MOUNT = Mount(height_m=0.35, pitch_deg=8.0, roll_deg=0.0)

#: direction towards the sun (ground frame): high, behind and left, so box faces differ in brightness
SUN_DIRECTION = np.array([-0.3, -0.4, 0.87]) / np.linalg.norm([-0.3, -0.4, 0.87])
AMBIENT = 0.45
DIFFUSE = 0.6
#: sky colours (BGR, [0, 1]) at the horizon and straight up; a smooth gradient with no texture
SKY_HORIZON_BGR = (0.93, 0.90, 0.86)
SKY_ZENITH_BGR = (0.90, 0.72, 0.55)
#: the lawn texture's orientation and origin in the ground frame (an arbitrary, non-axis angle)
GRASS_ANGLE_DEG = 27.0
GRASS_COS = math.cos(math.radians(GRASS_ANGLE_DEG))
GRASS_SIN = math.sin(math.radians(GRASS_ANGLE_DEG))
GRASS_OFFSET_TEXELS = (377.0, 211.0)
#: fraction of a pedestrian billboard's height counted as the head (for TruthObstacle.head_visible)
HEAD_FRACTION = 0.13


def oakd_calibration(width: int = 640, height: int = 400, mount: Mount = DEFAULT_MOUNT) -> Calibration:
    """Rectified OAK-D geometry at ``width`` x ``height`` (fx scales with the width: 882.5 at 1280x800)."""
    fx = OAKD_FX_640 * width / 640.0
    return Calibration(
        width=width,
        height=height,
        fx=fx,
        fy=fx,
        cx=(width - 1) / 2.0,
        cy=(height - 1) / 2.0,
        baseline_m=OAKD_BASELINE_M,
        mount=mount,
    )


# --------------------------------------------------------------------------- scene description


@dataclass(frozen=True)
class Box:
    """An upright box standing on the ground; footprint centre at (lateral_m, center_forward_m)."""

    center_forward_m: float
    lateral_m: float
    width_m: float  # along X, across the heading
    depth_m: float  # along Y, the heading
    height_m: float
    texture: TextureLike = "cardboard"
    name: str = "box"
    pedestrian: bool = False
    #: background (a wall or hedge behind the lawn): rendered, but not an obstacle of the truth
    scenery: bool = False

    @classmethod
    def at_distance(
        cls, distance_m: float, lateral_m: float, width_m: float, depth_m: float, height_m: float, **kw: object
    ) -> Box:
        """A box whose front face is ``distance_m`` ahead (the paper's distance for a box straight ahead)."""
        return cls(distance_m + depth_m / 2.0, lateral_m, width_m, depth_m, height_m, **kw)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Stone:
    """A half ellipsoid on the ground (a stone or a molehill); semi-axes width/2, depth/2, height."""

    center_forward_m: float
    lateral_m: float
    width_m: float
    depth_m: float
    height_m: float
    texture: TextureLike = "stone"
    name: str = "stone"
    pedestrian: bool = False
    scenery: bool = False


@dataclass(frozen=True)
class Billboard:
    """An upright flat quad facing the mower (plane Y = forward_m), its image stretched over it.

    ``texture`` is a registered name or an 8-bit gray/BGR/BGRA image; alpha < 128
    is cut out (a person photo standing on the lawn).  ``bottom_m`` lifts the
    quad's lower edge above the ground.
    """

    forward_m: float
    lateral_m: float
    width_m: float
    height_m: float
    texture: TextureLike = "person"
    pedestrian: bool = False
    name: str = "billboard"
    bottom_m: float = 0.0
    scenery: bool = False


SceneObject = Box | Stone | Billboard


@dataclass(frozen=True)
class Scene:
    """What to render.  ``mount`` is the true camera mount (None = the calibration's)."""

    objects: Sequence[SceneObject] = ()
    mount: Mount | None = None
    ground_slope_deg: float = 0.0
    #: direction of steepest ascent, degrees from ahead, positive right
    ground_slope_dir_deg: float = 0.0
    grass: TextureLike = "grass"
    #: multiplies the grass colour (BGR), e.g. (0.8, 1.0, 1.1) for a yellower lawn
    grass_tint_bgr: tuple[float, float, float] = (1.0, 1.0, 1.0)
    #: Gaussian sensor noise, 8-bit grey levels (OV9282 in daylight: ~1-3)
    noise_sigma: float = 2.0
    seed: int = 0
    #: render BGR images instead of grayscale
    color: bool = False
    #: also render the left view in colour into ``StereoFrame.color`` (an OAK-D: mono stereo pair
    #: plus a colour camera, here aligned with the left view); the stereo pair stays as ``color`` says
    color_frame: bool = False
    #: overall brightness gain
    exposure: float = 1.0
    #: extra gain of the right camera (real pairs differ by a few percent in exposure)
    right_gain: float = 1.0
    #: the lens's point spread function, a Gaussian sigma in pixels (0 = a perfect lens), applied
    #: to the textures (see ``sample_footprint_px``).  An inexpensive M12 lens on 3 um pixels
    #: (OAK-D OV9282) reaches MTF50 near 0.3 cycles/pixel together with the pixel's own area
    #: integration, i.e. a Gaussian of ~0.5 px.  Without it, texture detail just above the
    #: sample rate (the brick photo's fine grain) aliases differently in the left and right views
    optics_blur_px: float = 0.5
    #: the mower's travel along its heading since the start (objects come closer, grass scrolls)
    camera_forward_m: float = 0.0
    # ---- the field scenes' nuisances (the defaults render exactly as before they existed)
    #: the cameras' faults and image pipeline (``camera.sensor_model``); None: ``exposure``,
    #: ``right_gain`` and Gaussian ``noise_sigma`` only
    faults: StereoFaults | None = None
    #: unit vector towards the sun in the ground frame (None: ``SUN_DIRECTION``)
    sun_direction: tuple[float, float, float] | None = None
    #: objects cast shadows on the ground
    shadows: bool = False
    #: share of the lawn in the dappled shade of trees outside the view (0-1), and the size of its patches
    shade_cover: float = 0.0
    shade_scale_m: float = 6.0
    #: bare soil in patches through the lawn: the texture and the share of the lawn it covers (0-1)
    soil: TextureLike | None = None
    soil_cover: float = 0.0
    soil_scale_m: float = 9.0
    #: shifts the lawn's pattern (soil, shade) under the scene, metres (X, Y): another stretch of lawn
    lawn_offset_m: tuple[float, float] = (0.0, 0.0)


# --------------------------------------------------------------------------- ray casting


@dataclass
class _Cast:
    """Nearest hit per ray: t (metres along the unit ray), object id (-2 sky, -1 ground, k object k)."""

    t: np.ndarray
    ids: np.ndarray
    face: np.ndarray  # box face axis (0 X, 1 Y, 2 Z) for box hits
    #: object index -> the sub-sample window its hits can lie in
    windows: dict[int, tuple[slice, slice]] = field(default_factory=dict)


@dataclass
class _Prepared:
    """Objects in the mower frame of this render, with their resolved textures and ground base heights."""

    obj: SceneObject
    x0: float
    y0: float
    zb: float
    texture: Texture
    lo: np.ndarray = field(default_factory=lambda: np.zeros(3))
    hi: np.ndarray = field(default_factory=lambda: np.zeros(3))


class _Ground:
    def __init__(self, slope_deg: float, dir_deg: float) -> None:
        a = math.radians(slope_deg)
        d = math.radians(dir_deg)
        self.grad = (math.tan(a) * math.sin(d), math.tan(a) * math.cos(d))  # dZ/dX, dZ/dY
        n = np.array([-self.grad[0], -self.grad[1], 1.0])
        self.normal = n / np.linalg.norm(n)

    def height_at(self, x: float, y: float) -> float:
        return self.grad[0] * x + self.grad[1] * y


def _ray_grid(calib: Calibration, mount: Mount, s: int) -> np.ndarray:
    """Unit ray directions in the ground frame, shape (H*s, W*s, 3) float32, sub-samples at pixel fractions.

    Cached (read-only) per intrinsics, mount and super-sampling: scenes of one rig reuse them."""
    return _ray_grid_cached(calib.width, calib.height, calib.fx, calib.fy, calib.cx, calib.cy, mount, s)


@functools.lru_cache(maxsize=4)
def _ray_grid_cached(
    width: int, height: int, fx: float, fy: float, cx: float, cy: float, mount: Mount, s: int
) -> np.ndarray:
    rot = camera_to_ground(mount)
    calib = Calibration(width, height, fx, fy, cx, cy, 0.0, mount)
    us = (np.arange(calib.width * s, dtype=np.float64) + 0.5) / s - 0.5
    vs = (np.arange(calib.height * s, dtype=np.float64) + 0.5) / s - 0.5
    xc = (us - calib.cx) / calib.fx
    yc = (vs - calib.cy) / calib.fy
    d = (
        xc[None, :, None] * rot[:, 0][None, None, :]
        + yc[:, None, None] * rot[:, 1][None, None, :]
        + rot[:, 2][None, None, :]
    )
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    out = d.astype(np.float32)
    out.flags.writeable = False
    return out


def _window(
    corners: np.ndarray, origin: np.ndarray, rot: np.ndarray, calib: Calibration, s: int
) -> tuple[slice, slice] | None:
    """Sub-sample pixel window covering the projection of ground-frame ``corners``; None if out of view."""
    cam = (corners - origin) @ rot  # camera-frame coordinates
    h, w = calib.height * s, calib.width * s
    if np.any(cam[:, 2] <= 1e-3):
        return slice(0, h), slice(0, w)
    u = ((cam[:, 0] / cam[:, 2]) * calib.fx + calib.cx + 0.5) * s - 0.5
    v = ((cam[:, 1] / cam[:, 2]) * calib.fy + calib.cy + 0.5) * s - 0.5
    u0, u1 = int(math.floor(u.min())) - 2, int(math.ceil(u.max())) + 3
    v0, v1 = int(math.floor(v.min())) - 2, int(math.ceil(v.max())) + 3
    u0, v0 = max(u0, 0), max(v0, 0)
    u1, v1 = min(u1, w), min(v1, h)
    if u0 >= u1 or v0 >= v1:
        return None
    return slice(v0, v1), slice(u0, u1)


def _corners(p: _Prepared) -> np.ndarray:
    lo, hi = p.lo, p.hi
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _prepare(scene: Scene, ground: _Ground) -> list[_Prepared]:
    out = []
    for obj in scene.objects:
        if isinstance(obj, Billboard):
            x0, y0 = obj.lateral_m, obj.forward_m - scene.camera_forward_m
            zb = ground.height_at(x0, y0) + obj.bottom_m
            lo = np.array([x0 - obj.width_m / 2, y0, zb])
            hi = np.array([x0 + obj.width_m / 2, y0, zb + obj.height_m])
        else:
            x0, y0 = obj.lateral_m, obj.center_forward_m - scene.camera_forward_m
            zb = ground.height_at(x0, y0)
            lo = np.array([x0 - obj.width_m / 2, y0 - obj.depth_m / 2, zb if isinstance(obj, Box) else zb - 1e-3])
            hi = np.array([x0 + obj.width_m / 2, y0 + obj.depth_m / 2, zb + obj.height_m])
        tex = textures.resolve(obj.texture)
        out.append(_Prepared(obj, x0, y0, zb, tex, lo, hi))
    return out


def _cast(
    origin: np.ndarray,
    dirs: np.ndarray,
    ground: _Ground,
    objs: list[_Prepared],
    rot: np.ndarray,
    calib: Calibration,
    s: int,
) -> _Cast:
    hgt, wid = dirs.shape[:2]
    t = np.full((hgt, wid), np.inf, dtype=np.float32)
    ids = np.full((hgt, wid), -2, dtype=np.int16)
    face = np.zeros((hgt, wid), dtype=np.int8)
    # ground plane n . p = 0 through the origin
    n = ground.normal.astype(np.float32)
    denom = dirs @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        tg = -float(n @ origin) / denom
    hit = (denom < -1e-6) & (tg > 0)
    t[hit] = tg[hit]
    ids[hit] = -1
    windows: dict[int, tuple[slice, slice]] = {}
    for k, p in enumerate(objs):
        win = _window(_corners(p), origin, rot, calib, s)
        if win is None:
            continue
        windows[k] = win
        d = dirs[win]
        if isinstance(p.obj, Box):
            tk, fk = _hit_box(origin, d, p.lo, p.hi)
        elif isinstance(p.obj, Stone):
            tk, fk = _hit_stone(origin, d, p)
        else:
            tk, fk = _hit_billboard(origin, d, p)
        tw = t[win]
        closer = tk < tw
        tw[closer] = tk[closer]
        ids[win][closer] = k
        face[win][closer] = fk[closer]
    return _Cast(t, ids, face, windows)


def _hit_box(o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (lo.astype(np.float32) - o.astype(np.float32)) * inv
        t2 = (hi.astype(np.float32) - o.astype(np.float32)) * inv
    tnear = np.minimum(t1, t2)
    tfar = np.maximum(t1, t2)
    tnear = np.nan_to_num(tnear, nan=-np.inf)
    tfar = np.nan_to_num(tfar, nan=np.inf)
    tmin = tnear.max(axis=-1)
    tmax = tfar.min(axis=-1)
    ok = (tmax >= tmin) & (tmin > 0)
    tk = np.where(ok, tmin, np.inf).astype(np.float32)
    return tk, tnear.argmax(axis=-1).astype(np.int8)


def _hit_stone(o: np.ndarray, d: np.ndarray, p: _Prepared) -> tuple[np.ndarray, np.ndarray]:
    axes = np.array([p.obj.width_m / 2, p.obj.depth_m / 2, p.obj.height_m], dtype=np.float32)  # type: ignore[union-attr]
    centre = np.array([p.x0, p.y0, p.zb], dtype=np.float32)
    po = (o.astype(np.float32) - centre) / axes
    dd = d / axes
    a = np.einsum("...i,...i->...", dd, dd)
    b = 2.0 * (dd @ po)
    c = float(po @ po) - 1.0
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore"):
        tk = (-b - np.sqrt(disc)) / (2 * a)
    ok = (disc >= 0) & (tk > 0)
    return np.where(ok, tk, np.inf).astype(np.float32), np.zeros(tk.shape, np.int8)


def _billboard_uv(p: _Prepared, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tw, th = p.texture.size
    u = (x - p.lo[0]) / (p.hi[0] - p.lo[0]) * tw
    v = (p.hi[2] - z) / (p.hi[2] - p.lo[2]) * th
    return u, v


def _hit_billboard(o: np.ndarray, d: np.ndarray, p: _Prepared) -> tuple[np.ndarray, np.ndarray]:
    dy = d[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        tk = (p.y0 - float(o[1])) / dy
    x = o[0] + tk * d[..., 0]
    z = o[2] + tk * d[..., 2]
    ok = (dy > 1e-6) & (tk > 0) & (x >= p.lo[0]) & (x <= p.hi[0]) & (z >= p.lo[2]) & (z <= p.hi[2])
    if p.texture.alpha is not None and np.any(ok):
        u, v = _billboard_uv(p, x[ok], z[ok])
        sub = ok[ok]
        sub &= p.texture.alpha_at(u, v)
        ok[ok] = sub
    return np.where(ok, tk, np.inf).astype(np.float32), np.zeros(tk.shape, np.int8)


def _object_hits(
    cast: _Cast, objs: list[_Prepared]
) -> Iterator[tuple[_Prepared, tuple[slice, slice], np.ndarray]]:
    """(object, its sub-sample window, mask of the window's sub-samples it owns) for every
    object that ``cast`` hit at least once (after occlusion)."""
    for k, p in enumerate(objs):
        win = cast.windows.get(k)
        if win is None:
            continue
        mask = cast.ids[win] == k
        if np.any(mask):
            yield p, win, mask


# --------------------------------------------------------------------------- shading


def _shade(
    cast: _Cast,
    origin: np.ndarray,
    dirs: np.ndarray,
    scene: Scene,
    ground: _Ground,
    objs: list[_Prepared],
    sample_angle: float,
    color: bool,
) -> np.ndarray:
    """Colour (BGR, or gray when not ``color``) of every sub-sample, (H*s, W*s, C) float32 in [0, ~1]."""
    sun = _sun(scene)
    ch = 3 if color else 1
    hgt, wid = cast.t.shape
    out = np.empty((hgt, wid, ch), dtype=np.float32)
    # sky: smooth gradient by elevation, identical in both views for the same direction
    sky = cast.ids == -2
    if np.any(sky):
        elev = np.clip(dirs[..., 2][sky], 0.0, 1.0)[:, None]
        horizon = np.array(SKY_HORIZON_BGR, np.float32)
        zenith = np.array(SKY_ZENITH_BGR, np.float32)
        col = horizon[None, :] + (zenith - horizon)[None, :] * elev
        out[sky] = col if color else (col @ textures.GRAY_WEIGHTS_BGR)[:, None]

    def hits(t: np.ndarray, d: np.ndarray, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tt = t[sel]
        dd = d[sel]
        return origin[None, :].astype(np.float32) + tt[:, None] * dd, tt, dd

    # ground
    sel = cast.ids == -1
    if np.any(sel):
        pts, tt, dd = hits(cast.t, dirs, sel)
        tex = textures.resolve(scene.grass)
        tw, th = tex.size
        texel_m = tex.tile_m / tw
        cos_inc = np.abs(dd @ ground.normal.astype(np.float32))
        foot = tt * sample_angle / np.sqrt(np.maximum(cos_inc, 0.02)) / texel_m
        # lawn coordinates turned and shifted against the view axes, so the (mirrored) tiles do not
        # line up with the heading or put a mirror seam straight ahead
        gx = pts[:, 0]
        gy = pts[:, 1] + scene.camera_forward_m
        if scene.lawn_offset_m != (0.0, 0.0):
            gx = gx + scene.lawn_offset_m[0]
            gy = gy + scene.lawn_offset_m[1]
        u = (GRASS_COS * gx - GRASS_SIN * gy) / texel_m + GRASS_OFFSET_TEXELS[0]
        v = (GRASS_SIN * gx + GRASS_COS * gy) / (tex.tile_m / th) + GRASS_OFFSET_TEXELS[1]
        col = tex.sample(u, v, foot, color)
        tint = np.array(scene.grass_tint_bgr, np.float32)
        col = col * (tint if color else float(tint @ textures.GRAY_WEIGHTS_BGR))
        if scene.soil is not None and scene.soil_cover > 0:
            col = _with_soil(col, gx, gy, tt * sample_angle / np.sqrt(np.maximum(cos_inc, 0.02)), scene, color)
        light = _lambert(ground.normal, sun)
        if scene.shadows or scene.shade_cover > 0:
            lit = _ground_lit(pts, gx, gy, scene, objs, sun)
            out[sel] = col * (AMBIENT + (light - AMBIENT) * lit)[:, None]
        else:
            out[sel] = col * light
    for p, win, sel in _object_hits(cast, objs):
        pts, tt, dd = hits(cast.t[win], dirs[win], sel)
        out_w = out[win]
        tex = p.texture
        tw, th = tex.size
        if isinstance(p.obj, Billboard):
            u, v = _billboard_uv(p, pts[:, 0], pts[:, 2])
            foot = tt * sample_angle * tw / p.obj.width_m
            col = tex.sample(u, v, foot, color, wrap=False)
            out_w[sel] = col * _lambert(np.array([0.0, -1.0, 0.0]), sun) / _lambert(np.array([0.0, 0.0, 1.0]), sun)
            continue
        texel_m = tex.tile_m / tw
        rel = pts - p.lo[None, :].astype(np.float32)
        if isinstance(p.obj, Box):
            fa = cast.face[win][sel]
            # texture plane per face: X faces (Y, Z), Y faces (X, Z), top (X, Y)
            a_coord = np.where(fa == 0, rel[:, 1], rel[:, 0])
            b_coord = np.where(fa == 2, rel[:, 1], -rel[:, 2])
            normals = np.zeros((len(tt), 3), np.float32)
            sign = -np.sign(dd[np.arange(len(tt)), fa])
            normals[np.arange(len(tt)), fa] = sign
        else:
            centre = np.array([p.x0, p.y0, p.zb], np.float32)
            axes = np.array([p.obj.width_m / 2, p.obj.depth_m / 2, p.obj.height_m], np.float32)
            normals = (pts - centre) / axes**2
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            a_coord = rel[:, 0] + 0.5 * rel[:, 1]
            b_coord = -rel[:, 2] + 0.5 * rel[:, 1]
        cos_inc = np.abs(np.einsum("ij,ij->i", normals, dd))
        foot = tt * sample_angle / np.sqrt(np.maximum(cos_inc, 0.05)) / texel_m
        col = tex.sample(a_coord / texel_m, b_coord / texel_m, foot, color)
        shade = AMBIENT + DIFFUSE * np.clip(normals @ sun.astype(np.float32), 0.0, 1.0)
        out_w[sel] = col * shade[:, None]
    return out


def _lambert(normal: np.ndarray, sun: np.ndarray = SUN_DIRECTION) -> float:
    return float(AMBIENT + DIFFUSE * max(0.0, float(np.asarray(normal) @ sun)))


def _sun(scene: Scene) -> np.ndarray:
    if scene.sun_direction is None:
        return SUN_DIRECTION
    d = np.asarray(scene.sun_direction, np.float64)
    return d / np.linalg.norm(d)


#: the soil patches and the dappled shade: texture orientations and origins (arbitrary, apart)
SOIL_ANGLE_DEG = 61.0
SHADE_OFFSET_M = (3.7, 11.3)
#: the soft edge of a patch, in units of the patch field (0-1)
PATCH_EDGE = 0.06


def _patch_weight(gx: np.ndarray, gy: np.ndarray, scale_m: float, cover: float,
                  offset_m: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Soft mask (0-1) of world-fixed patches covering ``cover`` of the ground, ``scale_m`` across."""
    tex = textures.get_texture("patches")
    field = tex.pyramid(False)[0]
    thr = float(np.quantile(field, 1.0 - cover))
    tw, th = tex.size
    u = (gx + offset_m[0]) / scale_m * tw
    v = (gy + offset_m[1]) / scale_m * th
    m = tex.lookup(u, v)[:, 0]
    return np.clip((m - thr) / PATCH_EDGE + 0.5, 0.0, 1.0)


def _with_soil(col: np.ndarray, gx: np.ndarray, gy: np.ndarray, foot_m: np.ndarray, scene: Scene,
               color: bool) -> np.ndarray:
    """The lawn colour with bare soil blended in where the soil patches are."""
    assert scene.soil is not None
    tex = textures.resolve(scene.soil)
    tw, _ = tex.size
    texel_m = tex.tile_m / tw
    c, s = math.cos(math.radians(SOIL_ANGLE_DEG)), math.sin(math.radians(SOIL_ANGLE_DEG))
    w = _patch_weight(gx, gy, scene.soil_scale_m, scene.soil_cover)
    on = np.nonzero(w > 0)[0]
    if len(on) == 0:
        return col
    x, y = gx[on], gy[on]
    soil = tex.sample((c * x - s * y) / texel_m, (s * x + c * y) / texel_m, foot_m[on] / texel_m, color)
    out = col.copy()
    out[on] = col[on] * (1.0 - w[on, None]) + soil * w[on, None]
    return out


def _ground_lit(pts: np.ndarray, gx: np.ndarray, gy: np.ndarray, scene: Scene, objs: list[_Prepared],
                sun: np.ndarray) -> np.ndarray:
    """How much direct sun (0-1) each ground point gets: dappled shade, the objects' cast shadows."""
    lit = np.ones(len(pts), np.float32)
    if scene.shade_cover > 0:
        lit -= _patch_weight(gx, gy, scene.shade_scale_m, scene.shade_cover, SHADE_OFFSET_M)
    if scene.shadows and sun[2] > 0:
        sun32 = sun.astype(np.float32)
        for p in objs:
            idx = shadow_rays.footprint_filter(pts, _corners(p), sun, float(p.lo[2]) - 2.0)
            if len(idx) == 0:
                continue
            q = pts[idx]
            if isinstance(p.obj, Box):
                hit = shadow_rays.hits_box(q, sun32, p.lo.astype(np.float32), p.hi.astype(np.float32))
            elif isinstance(p.obj, Stone):
                centre = np.array([p.x0, p.y0, p.zb], np.float32)
                axes = np.array([p.obj.width_m / 2, p.obj.depth_m / 2, p.obj.height_m], np.float32)
                hit = shadow_rays.hits_half_ellipsoid(q, sun32, centre, axes)
            else:
                tex = p.texture

                def opaque(x: np.ndarray, z: np.ndarray, p: _Prepared = p, tex: Texture = tex) -> np.ndarray:
                    u, v = _billboard_uv(p, x, z)
                    return tex.alpha_at(u, v)

                hit = shadow_rays.hits_quad(q, sun32, p.y0, (p.lo[0], p.hi[0]), (p.lo[2], p.hi[2]),
                                            opaque if tex.alpha is not None else None)
            lit[idx[hit]] = 0.0
    return np.clip(lit, 0.0, 1.0)


# --------------------------------------------------------------------------- ground truth


def _truth_geometry(p: _Prepared) -> tuple[float, float, float, float]:
    """distance_m, bearing_deg, width_m, height_m of a prepared object (definitions in the module doc)."""
    obj = p.obj
    half_w = obj.width_m / 2
    half_d = 0.0 if isinstance(obj, Billboard) else obj.depth_m / 2
    if isinstance(obj, Stone):
        ang = np.linspace(0, 2 * np.pi, 3600, endpoint=False)
        xs = p.x0 + half_w * np.cos(ang)
        ys = p.y0 + half_d * np.sin(ang)
        inside = (p.x0 / half_w) ** 2 + (p.y0 / half_d) ** 2 <= 1.0
        dist = 0.0 if inside else float(np.min(np.hypot(xs, ys)))
    else:
        dx = max(abs(p.x0) - half_w, 0.0)
        dy = max(abs(p.y0) - half_d, 0.0)
        dist = math.hypot(dx, dy)
    bearing = math.degrees(math.atan2(p.x0, p.y0 - half_d))
    return dist, bearing, obj.width_m, obj.height_m + (obj.bottom_m if isinstance(obj, Billboard) else 0.0)


def _bbox(mask: np.ndarray, s: int, win: tuple[slice, slice]) -> tuple[int, int, int, int]:
    """Pixel bbox of the sub-samples set in ``mask`` (which covers the sub-sample window ``win``)."""
    rows = np.nonzero(mask.any(axis=1))[0] + (win[0].start or 0)
    cols = np.nonzero(mask.any(axis=0))[0] + (win[1].start or 0)
    y0, y1 = int(rows[0]) // s, int(rows[-1]) // s
    x0, x1 = int(cols[0]) // s, int(cols[-1]) // s
    return x0, y0, x1 - x0 + 1, y1 - y0 + 1


# --------------------------------------------------------------------------- render


def sample_footprint_px(supersample: int, optics_blur_px: float) -> float:
    """Width (pixels) of the box whose integral a texture lookup of one sub-sample must return.

    A sub-sample stands for 1/``supersample`` of the pixel (the s x s box average then makes the
    pixel's area integral), and the lens's Gaussian PSF adds its variance: a box w wide has
    variance w**2 / 12, so the combined box is sqrt((1/s)**2 + 12 sigma**2) wide.  The lens is
    applied in texture space, before the sub-samples are taken, because that is where the texture
    detail above the sample rate still exists to be removed (blurring the image afterwards would
    only smear what has already aliased)."""
    return math.hypot(1.0 / supersample, math.sqrt(12.0) * optics_blur_px)



def render(
    scene: Scene, calib: Calibration, supersample: int = 2, index: int = 0, timestamp_ns: int = 0
) -> StereoFrame:
    """Render the rectified stereo pair of ``scene`` for ``calib`` (which must be rectified).

    The frame carries ``calib`` unchanged (the mount the perception believes);
    the scene is rendered with ``scene.mount`` when set (the true mount, for
    pitch-error tests), else with ``calib.mount``.  ``truth.depth_m`` is the
    exact z-depth of the left view at pixel centres (0 for sky).
    """
    if not calib.rectified:
        raise ValueError("render() needs a rectified calibration")
    s = max(1, int(supersample))
    mount = scene.mount or calib.mount
    rot = camera_to_ground(mount)
    ground = _Ground(scene.ground_slope_deg, scene.ground_slope_dir_deg)
    objs = _prepare(scene, ground)
    left_o = np.array([0.0, 0.0, mount.height_m])
    right_o = left_o + calib.baseline_m * rot[:, 0]
    sample_angle = sample_footprint_px(s, scene.optics_blur_px) / calib.fx

    dirs = _ray_grid(calib, mount, s)
    rng = np.random.default_rng(scene.seed)
    images = []
    left_cast: _Cast | None = None
    color_image: np.ndarray | None = None

    def to8(img: np.ndarray) -> np.ndarray:
        if scene.noise_sigma > 0:
            img = img + rng.normal(0.0, scene.noise_sigma, img.shape).astype(np.float32)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    for view, origin in enumerate((left_o, right_o)):
        cast = _cast(origin, dirs, ground, objs, rot, calib, s)
        if left_cast is None:
            left_cast = cast
        want_color = scene.color or (view == 0 and scene.color_frame)
        col = _shade(cast, origin, dirs, scene, ground, objs, sample_angle, want_color)
        h, w = calib.height, calib.width
        gain = scene.exposure * (scene.right_gain if view == 1 else 1.0)
        img = col.reshape(h, s, w, s, col.shape[2]).mean(axis=(1, 3)) * (255.0 * gain)
        if want_color and not scene.color:
            color_image = to8(img)
            img = (img @ textures.GRAY_WEIGHTS_BGR)[..., None]
        img8 = to8(img) if scene.faults is None else scene.faults.apply(img, view, rng)
        images.append(img8 if scene.color else img8[..., 0])
    assert left_cast is not None
    if scene.color and scene.color_frame:
        color_image = images[0]

    # exact depth at pixel centres of the left view
    centre_dirs = _ray_grid(calib, mount, 1)
    centre = _cast(left_o, centre_dirs, ground, objs, rot, calib, 1)
    zdepth = np.where(centre.ids == -2, 0.0, centre.t * (centre_dirs @ rot[:, 2].astype(np.float32)))

    truths = []
    for p, win, mask in _object_hits(left_cast, objs):
        if p.obj.scenery:
            continue
        dist, bearing, width, height = _truth_geometry(p)
        head = True
        if p.obj.pedestrian:
            tt = left_cast.t[win][mask]
            z = left_o[2] + tt * dirs[win][mask][:, 2]
            head = bool(np.any(z >= p.hi[2] - HEAD_FRACTION * (p.hi[2] - p.lo[2])))
        truths.append(
            TruthObstacle(
                name=p.obj.name,
                distance_m=dist,
                bearing_deg=bearing,
                width_m=width,
                height_m=height,
                pedestrian=p.obj.pedestrian,
                bbox=_bbox(mask, s, win),
                head_visible=head,
                x_m=p.x0,
            )
        )
    return StereoFrame(
        index=index,
        timestamp_ns=timestamp_ns,
        left=images[0],
        right=images[1],
        calibration=calib,
        color=color_image,
        truth=SceneTruth(obstacles=truths, depth_m=zdepth.astype(np.float32)),
    )


# --------------------------------------------------------------------------- scenarios


@dataclass(frozen=True)
class Scenario:
    """A named, animated scene: ``scene_at(i, seed)`` is frame i; the rig moves at ``speed_mps``."""

    name: str
    description: str
    build: Callable[[int, float, int], Scene]  # (frame index, fps, seed) -> Scene
    mount: Mount = DEFAULT_MOUNT
    default_frames: int = 30
    #: the declared (calibrated) mount of a recording seed, when it varies with the seed
    mount_for_seed: Callable[[int], Mount] | None = None

    def scene_at(self, index: int, fps: float, seed: int) -> Scene:
        return self.build(index, fps, seed)

    def mount_at(self, seed: int) -> Mount:
        """The mount the calibration declares for ``seed``."""
        return self.mount if self.mount_for_seed is None else self.mount_for_seed(seed)


#: the demo mower drives at 0.4 m/s (a typical robotic-mower speed)
DEMO_SPEED_MPS = 0.4
#: the "stop" pedestrian walks across at 1.2 m/s, starting just outside the right edge of the view
#: (36 degrees half field of view at 5.5 m: 4.0 m) and crossing the heading after ~3.8 s
WALK_SPEED_MPS = 1.2
STOP_START_LATERAL_M = 4.6


def _demo(i: int, fps: float, seed: int) -> Scene:
    objects: list[SceneObject] = [
        Box.at_distance(4.0, -0.4, 0.589, 0.40, 0.558, texture="cardboard", name="box"),  # the paper's box
        Stone(2.6, 0.55, 0.30, 0.26, 0.20, name="stone"),  # a 20 cm stone
        Box(7.5, 1.6, 0.50, 0.50, 1.10, texture="plastic", name="trash can"),
        Box(9.0, -2.5, 1.2, 0.3, 0.8, texture="brick", name="wall"),
    ]
    return Scene(objects, mount=DEFAULT_MOUNT, seed=seed * 100003 + i, camera_forward_m=DEMO_SPEED_MPS * i / fps)


def _empty(i: int, fps: float, seed: int) -> Scene:
    return Scene((), mount=DEFAULT_MOUNT, seed=seed * 100003 + i, camera_forward_m=DEMO_SPEED_MPS * i / fps)


def _slope(deg: float) -> Callable[[int, float, int], Scene]:
    def build(i: int, fps: float, seed: int) -> Scene:
        return Scene(
            (), mount=DEFAULT_MOUNT, ground_slope_deg=deg, seed=seed * 100003 + i,
            camera_forward_m=DEMO_SPEED_MPS * i / fps,
        )

    return build


def _stop(i: int, fps: float, seed: int) -> Scene:
    lateral = STOP_START_LATERAL_M - WALK_SPEED_MPS * i / fps  # walks in from the right
    person = Billboard(5.5, lateral, 0.70, 1.75, texture="person", pedestrian=True, name="pedestrian")
    return Scene([person], mount=Mount(0.35, 5.0, 0.0), seed=seed * 100003 + i, color=True)


def _pitch_error(delta_deg: float) -> Callable[[int, float, int], Scene]:
    """An empty lawn seen by a camera pitched ``delta_deg`` more than the calibration says."""
    true_mount = Mount(DEFAULT_MOUNT.height_m, DEFAULT_MOUNT.pitch_deg + delta_deg, DEFAULT_MOUNT.roll_deg)

    def build(i: int, fps: float, seed: int) -> Scene:
        return Scene((), mount=true_mount, seed=seed * 100003 + i, camera_forward_m=DEMO_SPEED_MPS * i / fps)

    return build


#: mowable clutter: grass tufts 3-4 cm high and twigs 1.5 cm thick (below the default 5 cm band)
CLUTTER_TUFT_HEIGHT_M = 0.035
CLUTTER_TWIG_THICKNESS_M = 0.015


def _clutter(i: int, fps: float, seed: int) -> Scene:
    rng = np.random.default_rng(seed + 7)
    objects: list[SceneObject] = []
    for k in range(10):
        fwd, lat = float(rng.uniform(1.2, 6.0)), float(rng.uniform(-1.5, 1.5))
        size = float(rng.uniform(0.08, 0.2))
        objects.append(Stone(fwd, lat, size, size, CLUTTER_TUFT_HEIGHT_M, texture="dry_grass", name=f"tuft {k}"))
    for k in range(4):
        fwd, lat = float(rng.uniform(1.2, 5.0)), float(rng.uniform(-1.2, 1.2))
        length = float(rng.uniform(0.2, 0.5))
        w, d = (length, CLUTTER_TWIG_THICKNESS_M) if k % 2 else (CLUTTER_TWIG_THICKNESS_M, length)
        objects.append(Box(fwd, lat, w, d, CLUTTER_TWIG_THICKNESS_M, texture="cardboard", name=f"twig {k}"))
    objects.append(Stone(3.0, 0.4, 0.28, 0.25, 0.20, name="stone"))  # the one real obstacle
    return Scene(objects, mount=DEFAULT_MOUNT, seed=seed * 100003 + i, camera_forward_m=DEMO_SPEED_MPS * i / fps)


SCENARIOS: dict[str, Scenario] = {
    "demo": Scenario("demo", "a cardboard box, a 20 cm stone, a trash can and a wall; the mower drives forward",
                     _demo),
    "empty": Scenario("empty", "an empty flat lawn; the mower drives forward", _empty),
    "slope5": Scenario("slope5", "an empty lawn rising 5 degrees ahead", _slope(5.0)),
    "slope10": Scenario("slope10", "an empty lawn rising 10 degrees ahead", _slope(10.0)),
    "stop": Scenario("stop", "a pedestrian walks in from the right, 5.5 m ahead (colour frames)", _stop,
                     mount=Mount(0.35, 5.0, 0.0), default_frames=45),
    "pitch_err+2": Scenario("pitch_err+2", "an empty lawn, the camera pitched 2 degrees more than calibrated",
                            _pitch_error(2.0)),
    "pitch_err-2": Scenario("pitch_err-2", "an empty lawn, the camera pitched 2 degrees less than calibrated",
                            _pitch_error(-2.0)),
    "clutter": Scenario("clutter", "grass tufts and twigs (mowable, 1.5-3.5 cm) around one 20 cm stone", _clutter),
}


def all_scenarios() -> dict[str, Scenario]:
    """``SCENARIOS`` and the field scenes (``camera.field_scenes``, which build on this module)."""
    from camera.field_scenes import FIELD_SCENARIOS

    return {**SCENARIOS, **FIELD_SCENARIOS}


def get_scenario(name: str) -> Scenario:
    scenarios = all_scenarios()
    try:
        return scenarios[name]
    except KeyError:
        known = ", ".join(sorted(scenarios))
        raise ConfigError(f"synthetic scene '{name}': unknown scenario (known: {known})") from None


# --------------------------------------------------------------------------- frame source


class SyntheticSource(FrameSource):
    """Frames of a named scenario, rendered on the fly (timestamps 1/fps apart).

    ``frames`` = 0 renders forever; ``loop`` restarts after ``frames``;
    ``pace`` sleeps so frames come out at ``fps`` in real time.
    """

    def __init__(
        self,
        scenario: str = "demo",
        frames: int | None = None,
        seed: int = 0,
        fps: float = 10.0,
        width: int = 640,
        height: int = 400,
        supersample: int = 2,
        loop: bool = False,
        pace: bool = False,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        mount: Mount | None = None,
        declared_mount: Mount | None = None,
    ) -> None:
        if fps <= 0:
            raise ConfigError(f"synthetic source: fps must be positive, got {fps}")
        self.scenario = get_scenario(scenario)
        self.frames = self.scenario.default_frames if frames is None else int(frames)
        self.seed = seed
        self.fps = fps
        self.supersample = supersample
        self.loop = loop
        self.pace = pace
        #: the true mount the scenes are rendered with (None: the scenario's) and the one the calibration
        #: declares (None: the true one); they differ to test a mis-calibrated mount
        self.mount = mount
        self.calibration = oakd_calibration(width, height, declared_mount or mount or self.scenario.mount_at(seed))
        self._i = 0
        self._n = 0
        self._clock = clock
        self._sleep = sleep
        self._t0: float | None = None

    @classmethod
    def from_spec(cls, arg: str, config: Config | None = None) -> SyntheticSource:
        """``NAME?frames=N&seed=S&fps=F&width=W&height=H&loop=1&pace=1``."""
        name, _, query = arg.partition("?")
        params = dict(urllib.parse.parse_qsl(query, keep_blank_values=True))
        known = {"frames", "seed", "fps", "width", "height", "loop", "pace", "supersample"}
        for key in params:
            if key not in known:
                raise ConfigError(f"synthetic source: unknown parameter '{key}' (known: {', '.join(sorted(known))})")
        def number(key: str, default: float | None, kind: type = int, minimum: float = 1) -> Any:
            text = params.get(key)
            if text is None:
                return default
            try:
                value = kind(text)
            except ValueError:
                raise ConfigError(f"synthetic source '{arg}': parameter '{key}' must be a number, got '{text}'") from None
            if not value >= minimum:  # also refuses nan
                raise ConfigError(f"synthetic source '{arg}': parameter '{key}' must be >= {minimum}, got {text}")
            return value

        default_fps = config.camera.fps if config and config.camera.fps > 0 else 10.0
        return cls(
            name or "demo",
            frames=number("frames", None, minimum=0),  # 0 = endless
            seed=number("seed", 0, minimum=0),
            fps=number("fps", default_fps, float, minimum=0.1),
            width=number("width", 640, minimum=16),
            height=number("height", 400, minimum=16),
            supersample=number("supersample", 2),
            loop=params.get("loop", "0") not in ("0", "", "false"),
            pace=params.get("pace", "0") not in ("0", "", "false"),
        )

    def read(self, timeout_s: float | None = None) -> StereoFrame | None:
        if self.frames and self._i >= self.frames:
            if not self.loop:
                return None
            self._i = 0
        i = self._i
        if self.pace:
            now = self._clock()
            if self._t0 is None:
                self._t0 = now
            due = self._t0 + self._n / self.fps
            if due > now:
                self._sleep(due - now)
        scene = self.scenario.scene_at(i, self.fps, self.seed)
        if self.mount is not None:
            scene = dataclasses.replace(scene, mount=self.mount)
        ts = int(round(self._n * 1e9 / self.fps))
        frame = render(scene, self.calibration, self.supersample, index=self._n, timestamp_ns=ts)
        self._i += 1
        self._n += 1
        return frame


# --------------------------------------------------------------------------- mowerd make-recording


def write_recording(out_dir: str, scenario: str, frames: int, seed: int = 0, fps: float = 10.0,
                    mount: Mount | None = None, declared_mount: Mount | None = None) -> int:
    """Render ``frames`` frames of ``scenario`` into a recording folder; returns the number written.
    ``mount`` renders with another true mount, ``declared_mount`` writes another into calibration.json."""
    from camera.recording import RecordingWriter
    from mowerd.progress import progress

    src = SyntheticSource(scenario, frames=frames, seed=seed, fps=fps, mount=mount, declared_mount=declared_mount)
    truth: list[list[dict[str, float | bool]]] = []
    with RecordingWriter(out_dir, src.calibration) as writer:
        for frame in progress(src, total=frames, desc="make-recording"):
            writer.write(frame)
            truth.append([t.to_json() for t in frame.truth.obstacles] if frame.truth else [])
    write_truth(os.path.join(out_dir, TRUTH_FILE), truth)
    return len(truth)


#: the recording's ground truth, one list of obstacles in view per frame (``TruthObstacle.to_json``)
TRUTH_FILE = "truth.json"


def write_truth(path: str, truth: list[list[dict[str, float | bool]]]) -> None:
    try:
        with open(path, "w", encoding="utf-8") as f:
            json.dump(truth, f, indent=1)
            f.write("\n")
    except OSError as exc:
        raise RecordingError(f"{path}: cannot write the truth ({exc.strerror or exc})") from exc


def main(args: argparse.Namespace) -> int:
    """``mowerd make-recording DIR --scene NAME --frames N --seed S`` (also writes ``truth.json``)."""
    if args.frames <= 0:
        raise ConfigError(f"make-recording: --frames must be positive, got {args.frames}")
    get_scenario(args.scene)
    mount = parse_mount(args.mount, "--mount") if getattr(args, "mount", None) else None
    declared = parse_mount(args.declared_mount, "--declared-mount") if getattr(args, "declared_mount", None) else None
    n = write_recording(args.out, args.scene, args.frames, args.seed, mount=mount, declared_mount=declared)
    log.info("wrote %d frames of scene '%s' to %s", n, args.scene, args.out)
    return 0



def parse_mount(text: str, option: str) -> Mount:
    """``HEIGHT_M,PITCH_DEG,ROLL_DEG`` (e.g. ``0.42,10,-1.5``) -> Mount; a ConfigError naming the option."""
    parts = text.split(",")
    try:
        h, p, r = (float(x) for x in parts)
    except ValueError:
        raise ConfigError(f"{option}: expected HEIGHT_M,PITCH_DEG,ROLL_DEG (e.g. 0.35,8,0), got '{text}'") from None
    if not (0.05 <= h <= 3.0 and -45.0 <= p <= 60.0 and -30.0 <= r <= 30.0):
        raise ConfigError(f"{option}: height 0.05-3 m, pitch -45..60 deg, roll -30..30 deg, got '{text}'")
    return Mount(h, p, r)
