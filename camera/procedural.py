"""Procedural images for the field scenes: lawns, soil, periodic walls, hedges, fences and trees.

Each generator returns an 8-bit BGR (or BGRA, for cut-out billboards) image drawn from a fixed
seed (``variant``), so a texture name always names the same pixels.  ``camera.textures`` turns
them into mip-mapped textures (``TEXTURES``); the field scenes pick among them per seed.

The images tile by wrapping (their content is periodic across the edges) except the cut-outs,
which are stretched over a billboard.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

#: BGR colours
_GRASS_GREENS = ((40, 120, 60), (50, 150, 80), (30, 95, 55), (70, 160, 110), (45, 130, 105))
_SOIL_BROWN = (55, 85, 120)
_MORTAR = (175, 185, 190)


def fractal_noise(size: int, seed: int, octaves: int = 5, base_cells: int = 4) -> np.ndarray:
    """Wrap-periodic value noise in [0, 1], (size, size) float32: octaves of random grids
    resized with cubic interpolation, each twice as fine and half as strong as the last."""
    rng = np.random.default_rng(seed)
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for k in range(octaves):
        cells = base_cells * 2**k
        if cells > size:
            break
        grid = rng.random((cells, cells)).astype(np.float32)
        # tile 3x3 and crop the middle so the cubic interpolation wraps around the edges
        big = cv2.resize(np.tile(grid, (3, 3)), (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
        out += amp * big[size : 2 * size, size : 2 * size]
        total += amp
        amp *= 0.5
    out /= total
    lo, hi = float(out.min()), float(out.max())
    return (out - lo) / max(hi - lo, 1e-6)


def _offsets(size: int) -> tuple[tuple[int, int], ...]:
    """The 9 wrapped positions of a shape, so one that crosses an edge comes back on the other side."""
    return tuple((dx, dy) for dx in (-size, 0, size) for dy in (-size, 0, size))


def grass_blades(variant: int = 0, size: int = 512, blades: int = 9000) -> np.ndarray:
    """A lawn seen from above: short strokes at random angles over a dark, mottled base."""
    rng = np.random.default_rng(1000 + variant)
    base = fractal_noise(size, 2000 + variant, octaves=4)
    greens = np.array(_GRASS_GREENS, np.float32)
    tone = greens[variant % len(greens)]
    img = (tone[None, None, :] * (0.45 + 0.35 * base[..., None])).astype(np.float32)
    for _ in range(blades):
        x, y = rng.uniform(0, size, 2)
        ang = rng.uniform(0, math.pi)
        length = rng.uniform(6, 22)
        dx, dy = math.cos(ang) * length, math.sin(ang) * length
        col = tuple(float(c) for c in greens[rng.integers(len(greens))] * rng.uniform(0.6, 1.35))
        thick = int(rng.integers(1, 3))
        for ox, oy in _offsets(size):
            p0 = (int(x + ox), int(y + oy))
            p1 = (int(x + dx + ox), int(y + dy + oy))
            cv2.line(img, p0, p1, col, thick, cv2.LINE_AA)
    return np.clip(img, 0, 255).astype(np.uint8)


def soil(variant: int = 0, size: int = 512, pebbles: int = 900) -> np.ndarray:
    """Bare soil: fractal brown mottling with clods and pale pebbles."""
    rng = np.random.default_rng(3000 + variant)
    n = fractal_noise(size, 4000 + variant, octaves=6, base_cells=3)
    brown = np.array(_SOIL_BROWN, np.float32) * rng.uniform(0.8, 1.2)
    img = brown[None, None, :] * (0.55 + 0.9 * n[..., None])
    for _ in range(pebbles):
        x, y = rng.uniform(0, size, 2)
        ax = rng.uniform(1.0, 4.5)
        shade = float(rng.uniform(0.6, 1.6))
        col = tuple(float(c) for c in np.clip(brown * shade + 25, 0, 255))
        for ox, oy in _offsets(size):
            cv2.ellipse(img, (int(x + ox), int(y + oy)), (int(ax + 1), int(ax * rng.uniform(0.5, 1) + 1)),
                        float(rng.uniform(0, 180)), 0, 360, col, -1, cv2.LINE_AA)
    return np.clip(img, 0, 255).astype(np.uint8)


def brick_wall(brick_px: int = 64, course_px: int = 24, mortar_px: int = 3, bricks: int = 8, courses: int = 16,
               variant: int = 0, jitter: float = 0.06) -> np.ndarray:
    """A running-bond wall: ``bricks`` x ``courses`` bricks, every other course shifted by half a
    brick.  The pattern is periodic along the wall with the brick's length (what fools a stereo
    matcher); ``jitter`` is the brick-to-brick brightness spread (small: bricks look alike)."""
    rng = np.random.default_rng(5000 + variant)
    w, h = brick_px * bricks, course_px * courses
    base = np.array((60, 80, 150), np.float32) * rng.uniform(0.85, 1.15, 3)
    img = np.empty((h, w, 3), np.float32)
    img[:] = _MORTAR
    grain = fractal_noise(max(w, h), 6000 + variant, octaves=6, base_cells=8)[:h, :w]
    for r in range(courses):
        shift = (brick_px // 2) * (r % 2)
        for c in range(-1, bricks + 1):
            x0 = c * brick_px + shift + mortar_px // 2
            y0 = r * course_px + mortar_px // 2
            col = base * (1.0 + rng.normal(0.0, jitter))
            xa, xb = max(x0, 0), min(x0 + brick_px - mortar_px, w)
            if xa < xb:
                img[y0 : y0 + course_px - mortar_px, xa:xb] = col
    img *= (0.8 + 0.4 * grain)[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


def hedge(variant: int = 0, size: int = 512, leaves: int = 14000) -> np.ndarray:
    """A clipped hedge's face: small leaves in many greens over dark gaps, with clumps."""
    rng = np.random.default_rng(7000 + variant)
    clumps = fractal_noise(size, 8000 + variant, octaves=4, base_cells=3)
    img = np.zeros((size, size, 3), np.float32)
    img[:] = (15, 35, 20)
    dark_green = np.array((30, 80, 35), np.float32)
    for _ in range(leaves):
        x, y = rng.uniform(0, size, 2)
        light = clumps[int(y) % size, int(x) % size]
        col = tuple(float(c) for c in dark_green * rng.uniform(0.5, 1.5) * (0.6 + 0.8 * light))
        axes = (int(rng.uniform(2, 6)), int(rng.uniform(1, 3)))
        ang = float(rng.uniform(0, 180))
        for ox, oy in _offsets(size):
            cv2.ellipse(img, (int(x + ox), int(y + oy)), axes, ang, 0, 360, col, -1, cv2.LINE_AA)
    return np.clip(img, 0, 255).astype(np.uint8)


def picket_fence(pickets: int = 40, picket_px: int = 24, gap_px: int = 12, height_px: int = 160,
                 variant: int = 0) -> np.ndarray:
    """BGRA: painted pickets with pointed tops and two rails; gaps are cut out (alpha 0)."""
    rng = np.random.default_rng(9000 + variant)
    period = picket_px + gap_px
    w = pickets * period
    img = np.zeros((height_px, w, 4), np.uint8)
    paint = np.array((200, 205, 210) if variant % 2 == 0 else (60, 90, 120), np.float32)
    grain = fractal_noise(max(w, height_px), 9500 + variant, octaves=6, base_cells=16)[:height_px, :w]
    color = np.clip(paint[None, None, :] * (0.8 + 0.35 * grain[..., None]), 0, 255).astype(np.uint8)
    mask = np.zeros((height_px, w), np.uint8)
    tip = picket_px // 2
    for k in range(pickets):
        x0 = k * period + gap_px // 2
        top = int(rng.integers(0, 3))
        pts = np.array([[x0, height_px], [x0, tip + top], [x0 + picket_px // 2, top],
                        [x0 + picket_px, tip + top], [x0 + picket_px, height_px]], np.int32)
        cv2.fillPoly(mask, [pts], 255)
    for frac in (0.3, 0.75):
        y = int(frac * height_px)
        mask[y : y + max(2, height_px // 20)] = 255
    img[..., :3] = color
    img[..., 3] = mask
    return img


def tree(variant: int = 0, height_px: int = 400) -> np.ndarray:
    """BGRA: a deciduous tree's silhouette (trunk and a crown of leaf clusters), leaf-textured."""
    rng = np.random.default_rng(11000 + variant)
    w = int(height_px * 0.7)
    leaves = hedge(variant + 100, size=max(w, height_px), leaves=9000)[:height_px, :w].astype(np.float32)
    img = np.zeros((height_px, w, 4), np.uint8)
    mask = np.zeros((height_px, w), np.uint8)
    cx = w // 2
    trunk_w = max(4, w // 12)
    bark = np.array((50, 70, 90), np.float32)
    grain = fractal_noise(max(w, height_px), 12000 + variant, octaves=6, base_cells=16)[:height_px, :w]
    color = leaves.copy()
    trunk = np.zeros((height_px, w), np.uint8)
    cv2.rectangle(trunk, (cx - trunk_w // 2, int(0.45 * height_px)), (cx + trunk_w // 2, height_px), 255, -1)
    crown_cy, crown_r = int(0.38 * height_px), int(0.34 * w)
    for _ in range(22):
        ox, oy = rng.normal(0, crown_r * 0.45, 2)
        r = int(rng.uniform(0.35, 0.6) * crown_r)
        cv2.circle(mask, (int(cx + ox), int(crown_cy + oy)), r, 255, -1, cv2.LINE_AA)
    color[trunk > 0] = (bark[None, :] * (0.7 + 0.6 * grain[trunk > 0, None]))
    mask = np.maximum(mask, trunk)
    img[..., :3] = np.clip(color, 0, 255).astype(np.uint8)
    img[..., 3] = mask
    return img


def patches(variant: int = 0, size: int = 256) -> np.ndarray:
    """A smooth wrap-periodic field in [0, 1] (float32) for blending soil into grass and for
    the dappled shade of trees outside the view."""
    return fractal_noise(size, 13000 + variant, octaves=3, base_cells=3)
