"""Real textures for the synthetic scenes, mip-mapped and sampled in world metres.

Textures are photographs shipped with scikit-image (``skimage.data.grass``,
``brick``, ``gravel``, ``astronaut`` ...), tinted, stored as float32 BGR in
[0, 1] with a mip pyramid.  The renderer looks them up at world coordinates,
so the left and right views see the same surface pattern (what stereo needs),
and picks the mip level from each sample's footprint so distant grass does
not alias into view-dependent noise.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from camera import procedural

#: BGR -> gray weights, the same as cv2.COLOR_BGR2GRAY
GRAY_WEIGHTS_BGR = np.array([0.114, 0.587, 0.299], dtype=np.float32)
#: Gaussian sigma (in footprints) that integrates like a box one footprint wide: 1 / sqrt(12),
#: the box's standard deviation (a pixel integrates the radiance over its area)
FOOTPRINT_SIGMA = 1.0 / math.sqrt(12.0)
#: pre-filtered levels keep 4 texels per footprint (2**2): the level's blur is then >= 1.15 of its
#: texels, so nothing is left near its Nyquist frequency and bilinear lookups are phase-independent
LEVEL_OVERSAMPLING_LOG2 = 2
#: the coarsest level is at least this many texels across
MIN_LEVEL_TEXELS = 4


def level_spacing(k: int) -> int:
    """Level-0 texels between two texels of pre-filtered level ``k``."""
    return 2 ** max(0, k - LEVEL_OVERSAMPLING_LOG2)


@dataclass(eq=False)
class Texture:
    """A tileable (or stretched) image: float32 BGR in [0, 1], optional alpha.

    ``tile_m`` is the world size of one repeat of the image (tiled textures
    on the ground and on boxes); billboards stretch the image over their
    face instead and ignore it.
    """

    bgr: np.ndarray
    tile_m: float = 0.5
    alpha: np.ndarray | None = None
    name: str = "custom"
    _pyramids: dict[bool, list[np.ndarray]] = field(default_factory=dict, repr=False)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in texels."""
        return int(self.bgr.shape[1]), int(self.bgr.shape[0])

    def pyramid(self, color: bool) -> list[np.ndarray]:
        """Pre-filtered levels, each (H, W, C) float32 with C = 3 (BGR) or 1 (gray).

        Level k is the image blurred with a Gaussian of ``FOOTPRINT_SIGMA * 2**k`` level-0 texels
        (what a sample covering 2**k texels integrates), stored ``LEVEL_OVERSAMPLING`` times denser
        than that footprint (level k has a texel every ``level_spacing(k)`` level-0 texels), so a
        bilinear lookup between its texels neither aliases nor depends on the sub-texel phase.
        """
        if color not in self._pyramids:
            base = self.bgr if color else (self.bgr @ GRAY_WEIGHTS_BGR)[..., None]
            levels: list[np.ndarray] = [np.ascontiguousarray(base, dtype=np.float32)]
            while min(levels[-1].shape[:2]) > MIN_LEVEL_TEXELS:
                k = len(levels)
                prev_spacing = level_spacing(k - 1)
                sigma_prev = FOOTPRINT_SIGMA * 2.0 ** (k - 1) if k > 1 else 0.0
                decimate = level_spacing(k) > prev_spacing  # blurred enough to drop every other texel
                # variances add; halving by averaging texel pairs adds (spacing / 2)**2 of its own
                var = (FOOTPRINT_SIGMA * 2.0**k) ** 2 - sigma_prev**2 - (0.25 * prev_spacing**2 if decimate else 0.0)
                # BORDER_REFLECT continues a mirror-tiled (seamless) texture exactly
                blurred = cv2.GaussianBlur(levels[-1], (0, 0), math.sqrt(var) / prev_spacing,
                                           borderType=cv2.BORDER_REFLECT)
                if decimate:
                    blurred = cv2.resize(blurred, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
                levels.append(blurred if blurred.ndim == 3 else blurred[..., None])
            self._pyramids[color] = levels
        return self._pyramids[color]

    def sample(
        self, u: np.ndarray, v: np.ndarray, footprint_texels: np.ndarray, color: bool, wrap: bool = True
    ) -> np.ndarray:
        """Trilinear lookup at level-0 texel coordinates (u right, v down) -> (N, C) float32.

        ``footprint_texels`` is the size of one sample on the texture (level-0 texels); its log2 is
        the level of detail: the two nearest levels are looked up bilinearly and blended by the
        fraction, so the pre-filter follows the footprint smoothly.  ``wrap`` tiles the texture,
        otherwise coordinates are clamped to the edge.
        """
        levels = self.pyramid(color)
        channels = levels[0].shape[2]
        lod = np.clip(np.log2(np.maximum(footprint_texels, 1.0)), 0.0, len(levels) - 1.0)
        lo = np.minimum(lod.astype(np.int32), len(levels) - 2) if len(levels) > 1 else np.zeros(lod.shape, np.int32)
        frac = (lod - lo).astype(np.float32)
        out = np.zeros((u.shape[0], channels), dtype=np.float32)
        for k in np.unique(lo):
            sel = np.nonzero(lo == k)[0]
            for level, weight in ((int(k), 1.0 - frac[sel]), (int(k) + 1, frac[sel])):
                if level >= len(levels):
                    continue
                scale = 1.0 / level_spacing(level)
                # texel centres: level texel i covers level-0 texels [i, i + 1) * spacing
                off = 0.5 * (1.0 - scale)
                out[sel] += weight[:, None] * _bilinear(levels[level], u[sel] * scale - off, v[sel] * scale - off,
                                                        wrap)
        return out

    def lookup(self, u: np.ndarray, v: np.ndarray, color: bool = False) -> np.ndarray:
        """Plain bilinear lookup of the full-resolution image (tiled) -> (N, C): for smooth fields."""
        return _bilinear(self.pyramid(color)[0], u, v, True)

    def alpha_at(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Nearest-texel alpha (True = opaque) at level-0 texel coordinates, clamped."""
        if self.alpha is None:
            return np.ones(u.shape, dtype=bool)
        h, w = self.alpha.shape
        iu = np.clip(u.astype(np.int64), 0, w - 1)
        iv = np.clip(v.astype(np.int64), 0, h - 1)
        return self.alpha[iv, iu]


#: cv2.remap wants maps narrower than SHRT_MAX: samples are laid out in rows of this many
_REMAP_ROW = 4096


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray, wrap: bool) -> np.ndarray:
    """Bilinear samples of ``img`` (H, W, C) at float texel coordinates -> (N, C), with cv2.remap."""
    h, w, ch = img.shape
    n = u.shape[0]
    if wrap:  # fold into the texture first: remap's fixed-point maps cannot hold large coordinates
        u = np.mod(u, w)
        v = np.mod(v, h)
    rows = -(-n // _REMAP_ROW)
    mu = np.zeros(rows * _REMAP_ROW, np.float32)
    mv = np.zeros(rows * _REMAP_ROW, np.float32)
    mu[:n] = u
    mv[:n] = v
    border = cv2.BORDER_WRAP if wrap else cv2.BORDER_REPLICATE
    src = img[..., 0] if ch == 1 else img
    out = cv2.remap(src, mu.reshape(rows, _REMAP_ROW), mv.reshape(rows, _REMAP_ROW), cv2.INTER_LINEAR,
                    borderMode=border)
    return out.reshape(rows * _REMAP_ROW, ch)[:n]


def from_array(image: np.ndarray, tile_m: float = 0.5, name: str = "custom") -> Texture:
    """A texture from an 8-bit image: gray (H, W), BGR (H, W, 3) or BGRA (H, W, 4) with alpha cut-out."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"texture '{name}': expected uint8 image, got {img.dtype}")
    alpha = None
    if img.ndim == 2:
        bgr = np.repeat(img[..., None], 3, axis=2)
    elif img.ndim == 3 and img.shape[2] in (3, 4):
        bgr = img[..., :3]
        if img.shape[2] == 4:
            alpha = img[..., 3] >= 128
    else:
        raise ValueError(f"texture '{name}': expected (H, W), (H, W, 3) or (H, W, 4), got {img.shape}")
    return Texture(bgr.astype(np.float32) / 255.0, tile_m=tile_m, alpha=alpha, name=name)


def _tinted(gray: np.ndarray, tint_bgr: tuple[float, float, float], contrast: float, mean: float) -> np.ndarray:
    """Normalize a gray photo to the given mean and contrast, then colour it."""
    g = gray.astype(np.float32) / 255.0
    g = (g - g.mean()) / max(float(g.std()), 1e-6)
    g = np.clip(mean + contrast * g, 0.0, 1.0)
    tint = np.array(tint_bgr, dtype=np.float32)
    return np.clip(g[..., None] * tint[None, None, :], 0.0, 1.0)


def _seamless(img: np.ndarray) -> np.ndarray:
    """Mirror-tile a photo 2x2 so it repeats without seams (the repeat doubles: tile_m covers the 2x2)."""
    top = np.concatenate([img, img[:, ::-1]], axis=1)
    return np.ascontiguousarray(np.concatenate([top, top[::-1]], axis=0))


def _skimage(name: str) -> np.ndarray:
    import skimage.data

    img: np.ndarray = getattr(skimage.data, name)()
    return img


@dataclass(frozen=True)
class _TintedPhoto:
    """A scikit-image photo, normalized, tinted and mirror-tiled: one recipe for the surface textures."""

    photo: str
    tint_bgr: tuple[float, float, float]
    contrast: float
    mean: float
    tile_m: float

    def __call__(self, name: str) -> Texture:
        rgb = _tinted(_skimage(self.photo), self.tint_bgr, self.contrast, self.mean)
        return Texture(_seamless(rgb), tile_m=self.tile_m, name=name)


#: the surface textures: name -> recipe
_SURFACES: dict[str, _TintedPhoto] = {
    # skimage grass photo: blades ~8 px wide -> 512 px ~ 0.5 m of lawn (blades ~ 8 mm), mirrored 2x2
    "grass": _TintedPhoto("grass", (0.45, 1.0, 0.62), 0.16, 0.5, tile_m=1.0),
    "dry_grass": _TintedPhoto("grass", (0.45, 0.85, 0.95), 0.14, 0.5, tile_m=1.0),
    # bricks ~ 40 px tall in the photo -> 512 px ~ 0.6 m (a 7 cm brick course)
    "brick": _TintedPhoto("brick", (0.55, 0.62, 1.0), 0.18, 0.5, tile_m=1.2),
    "gravel": _TintedPhoto("gravel", (0.9, 0.95, 1.0), 0.18, 0.5, tile_m=0.6),
    # pebble-sized grain (~1 cm) so the stone keeps texture at a few metres, like lichen and mottling
    "stone": _TintedPhoto("gravel", (0.92, 0.92, 0.95), 0.2, 0.45, tile_m=0.8),
    # corrugated-cardboard look: weak fibre texture (gravel, low contrast) in a brown tint
    "cardboard": _TintedPhoto("gravel", (0.45, 0.65, 0.85), 0.1, 0.62, tile_m=1.6),
    # a grey plastic trash can: very weak texture (a hard case for stereo)
    "plastic": _TintedPhoto("camera", (0.55, 0.58, 0.55), 0.08, 0.5, tile_m=3.0),
    # more lawns and soils for the field scenes: the grass photo at other scales and tints, the moon's
    # craters and gravel as bare soil
    "lawn_fine": _TintedPhoto("grass", (0.40, 0.95, 0.75), 0.22, 0.45, tile_m=0.6),
    "lawn_coarse": _TintedPhoto("grass", (0.50, 1.0, 0.55), 0.12, 0.55, tile_m=1.6),
    "soil_moon": _TintedPhoto("moon", (0.45, 0.62, 0.85), 0.2, 0.42, tile_m=2.0),
    "soil_gravel": _TintedPhoto("gravel", (0.55, 0.7, 0.85), 0.16, 0.45, tile_m=0.9),
}


@dataclass(frozen=True)
class _Procedural:
    """An image from ``camera.procedural`` as a texture ``tile_m`` wide (wrap-periodic or a cut-out)."""

    make: Callable[[], np.ndarray]
    tile_m: float = 1.0

    def __call__(self, name: str) -> Texture:
        return from_array(self.make(), tile_m=self.tile_m, name=name)


def _procedural_surfaces() -> dict[str, _Procedural]:
    def image(fn: Callable[..., np.ndarray], **kw: int) -> Callable[[], np.ndarray]:
        return functools.partial(fn, **kw)

    return {
        "grass_blades": _Procedural(image(procedural.grass_blades, variant=0), tile_m=0.7),
        "grass_blades_dry": _Procedural(image(procedural.grass_blades, variant=3), tile_m=0.9),
        "soil": _Procedural(image(procedural.soil, variant=0), tile_m=1.2),
        # bricks 21.5 cm x 8 cm (8 per 512 px row), concrete blocks 44 x 21.5 cm: periodic along the wall
        "brick_wall": _Procedural(image(procedural.brick_wall, brick_px=64, course_px=24, variant=0), tile_m=8 * 0.215),
        "block_wall": _Procedural(image(procedural.brick_wall, brick_px=64, course_px=32, mortar_px=4, variant=1,
                                        courses=12), tile_m=8 * 0.44),
        "hedge": _Procedural(image(procedural.hedge, variant=0), tile_m=1.0),
        "hedge_dark": _Procedural(image(procedural.hedge, variant=1), tile_m=1.4),
        # cut-outs, stretched over a billboard
        "fence": _Procedural(image(procedural.picket_fence, pickets=40, variant=0)),
        "fence_dark": _Procedural(image(procedural.picket_fence, pickets=40, variant=1)),
        "tree": _Procedural(image(procedural.tree, variant=0)),
        "tree_wide": _Procedural(image(procedural.tree, variant=1)),
        # a smooth field (grey 0-1) for soil patches and dappled shade
        "patches": _Procedural(lambda: (procedural.patches() * 255).astype(np.uint8)),
    }


def _astronaut() -> Texture:
    rgb = _skimage("astronaut")
    return from_array(np.ascontiguousarray(rgb[..., ::-1]), name="astronaut")


def person_texture(height_px: int = 360) -> Texture:
    """A standing-person cut-out (BGRA): a head, torso, arms and legs silhouette filled with
    the ``astronaut`` photograph (a real person's clothes and face) for billboards."""
    w_px = height_px * 2 // 5
    rgb = _skimage("astronaut")
    photo = cv2.resize(np.ascontiguousarray(rgb[:, 64:448, ::-1]), (w_px, height_px), interpolation=cv2.INTER_AREA)
    mask = np.zeros((height_px, w_px), np.uint8)
    cxp = w_px // 2
    u = height_px / 100.0  # one percent of the body height
    cv2.ellipse(mask, (cxp, int(7 * u)), (int(5.5 * u), int(7 * u)), 0, 0, 360, 255, -1)  # head
    cv2.rectangle(mask, (cxp - int(3 * u), int(13 * u)), (cxp + int(3 * u), int(17 * u)), 255, -1)  # neck
    torso = np.array(
        [[cxp - 11 * u, 17 * u], [cxp + 11 * u, 17 * u], [cxp + 9 * u, 52 * u], [cxp - 9 * u, 52 * u]], np.int32
    )
    cv2.fillPoly(mask, [torso], 255)
    for side in (-1, 1):  # arms and legs
        arm = np.array(
            [[cxp + side * 10 * u, 18 * u], [cxp + side * 15 * u, 20 * u], [cxp + side * 17 * u, 50 * u],
             [cxp + side * 12 * u, 50 * u]],
            np.int32,
        )
        cv2.fillPoly(mask, [arm], 255)
        leg = np.array(
            [[cxp + side * 1 * u, 50 * u], [cxp + side * 9 * u, 50 * u], [cxp + side * 8 * u, 99 * u],
             [cxp + side * 2 * u, 99 * u]],
            np.int32,
        )
        cv2.fillPoly(mask, [leg], 255)
    bgra = np.dstack([photo, mask])
    return from_array(bgra, name="person")


#: name -> factory; textures are built once per process
TEXTURES: dict[str, Callable[[], Texture]] = {
    **{name: functools.partial(recipe, name) for name, recipe in _SURFACES.items()},
    **{name: functools.partial(recipe, name) for name, recipe in _procedural_surfaces().items()},
    "astronaut": _astronaut,
    "person": person_texture,
}


@functools.cache
def get_texture(name: str) -> Texture:
    try:
        factory = TEXTURES[name]
    except KeyError:
        raise ValueError(f"unknown texture '{name}' (known: {', '.join(sorted(TEXTURES))})") from None
    return factory()


def resolve(texture: str | np.ndarray | Texture, tile_m: float | None = None) -> Texture:
    """A Texture from a registered name, an 8-bit image array or a Texture."""
    if isinstance(texture, Texture):
        return texture
    if isinstance(texture, str):
        return get_texture(texture)
    return _cached_array_texture(texture, 0.5 if tile_m is None else tile_m)


_ARRAY_CACHE: dict[int, tuple[np.ndarray, Texture]] = {}


def _cached_array_texture(image: np.ndarray, tile_m: float) -> Texture:
    key = id(image)
    hit = _ARRAY_CACHE.get(key)
    if hit is not None and hit[0] is image and math.isclose(hit[1].tile_m, tile_m):
        return hit[1]
    tex = from_array(image, tile_m=tile_m)
    if len(_ARRAY_CACHE) > 64:
        _ARRAY_CACHE.clear()
    _ARRAY_CACHE[key] = (image, tex)
    return tex
