"""Field scenes: what cameras and lawns vary, drawn from the seed, with the truth kept exact.

Each family is a ``Scenario`` named ``field_*`` (``mowerd make-recording DIR --scene field_ladder
--seed 7``, ``synthetic:field_garden?seed=3``).  The recording's seed draws its look once (so a
seed names a recording): the camera (``camera.sensor_model.draw_faults``: gains, exposure,
vignetting and defocus per camera, motion blur, shot and read noise of sigma 0.5-6, gamma, JPEG),
the declared mount, the lawn (six grass textures, bare-soil patches of three soils, dappled shade),
the sun (its direction and the objects' cast shadows) and, behind the lawn at 14-19 m, hedges,
trees, fences and walls (periodic bricks) instead of a clean sky.  These are ``scenery``: rendered,
never obstacles of the truth.

Frames are independent scenes of the family (like the judge's recordings, not a drive):

* ``field_ladder`` - the paper's box (58.9 x 55.8 cm, 40 cm deep) on a flat lawn, one rung of
  2.6-10.6 m per frame (10 rungs; an even seed starts at the near end, an odd one at the far half,
  see ``ladder_rung``), jittered in distance and laterally;
* ``field_empty`` - empty lawns: flat, sloped 3-10 degrees in any direction, or seen by a camera
  pitched 1-3 degrees off its calibration (in turn);
* ``field_terrain`` - sloped or mis-pitched lawns, a carton (0.50 x 0.45 m) at 2.5-7 m on every
  other frame;
* ``field_garden`` - a brick wall and hedges at 14-19 m always, a box or a stone on every other frame;
* ``field_faults`` - the paper's box at 2-9.5 m with a fixed faulty rig (``CAMERA_FAULTS``: right
  gain +12 %, different vignetting, a soft lens, noise sigma 4).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from camera.frames import Mount
from camera.sensor_model import CAMERA_FAULTS, StereoFaults, draw_faults
from camera.synthetic import Billboard, Box, Scenario, Scene, SceneObject, Stone

#: lawn textures (real photos at several scales and tints, procedural blades) and bare soils
GRASSES = ("grass", "dry_grass", "lawn_fine", "lawn_coarse", "grass_blades", "grass_blades_dry")
SOILS = ("soil", "soil_moon", "soil_gravel")
WALLS = ("brick_wall", "block_wall", "brick")
HEDGES = ("hedge", "hedge_dark")
FENCES = ("fence", "fence_dark")
TREES = ("tree", "tree_wide")
OBSTACLE_TEXTURES = ("cardboard", "cardboard", "brick", "stone", "gravel")
#: where the backdrop stands (metres ahead)
BACKDROP_M = (14.0, 19.0)
#: the paper's box (Table III) and a carton
PAPER_BOX_M = (0.589, 0.558)
BOX_DEPTH_M = 0.40
CARTON_M = (0.50, 0.45)
#: the ladder's rungs: 2.6 to 10.6 m
LADDER_M = tuple(float(d) for d in np.linspace(2.6, 10.6, 10))
FAULTS_LADDER_M = tuple(float(d) for d in np.linspace(2.0, 9.5, 8))
#: one family per scenario: its index keeps the families' random streams apart
FAMILIES = ("field_ladder", "field_empty", "field_terrain", "field_garden", "field_faults")


@dataclass(frozen=True)
class Look:
    """What a recording seed draws once: the rig, the lawn, the light and the backdrop."""

    mount: Mount
    faults: StereoFaults
    grass: str
    grass_tint_bgr: tuple[float, float, float]
    soil: str | None
    soil_cover: float
    shade_cover: float
    sun_direction: tuple[float, float, float]
    backdrop: tuple[SceneObject, ...]


def _rng(family: str, seed: int, *more: int) -> np.random.Generator:
    return np.random.default_rng([FAMILIES.index(family), int(seed), *more])


def declared_mount(family: str, seed: int) -> Mount:
    """The calibration's mount of a recording: 0.25-0.5 m high, pitched 3-12 degrees down."""
    rng = _rng(family, seed, 1)
    return Mount(round(float(rng.uniform(0.25, 0.5)), 3), round(float(rng.uniform(3.0, 12.0)), 2), 0.0)


def backdrop(rng: np.random.Generator, garden: bool) -> tuple[SceneObject, ...]:
    """Hedges, trees, fences and walls along a line 14-19 m ahead, across the whole view; a garden
    always has a brick wall in the middle and hedges."""
    line = float(rng.uniform(*BACKDROP_M))
    out: list[SceneObject] = []
    x = -15.0
    k = 0
    while x < 15.0:
        width = float(rng.uniform(3.0, 8.0))
        centre = x + width / 2
        kind = str(rng.choice(["wall", "hedge", "fence", "trees", "gap"], p=[0.25, 0.3, 0.15, 0.2, 0.1]))
        if garden and abs(centre) < 4.0:
            kind = "wall"
        elif garden and kind in ("fence", "gap"):
            kind = "hedge"
        fwd = line + float(rng.uniform(-0.6, 0.6))
        fwd = min(max(fwd, BACKDROP_M[0]), BACKDROP_M[1])
        name = f"{kind} {k}"
        if kind == "wall":
            h = float(rng.uniform(1.0, 2.2))
            tex = "block_wall" if garden and abs(centre) < 4.0 else str(rng.choice(WALLS))
            out.append(Box(fwd + 0.15, centre, width, 0.3, h, texture=tex, name=name, scenery=True))
        elif kind == "hedge":
            h = float(rng.uniform(0.9, 2.4))
            out.append(Box(fwd + 0.5, centre, width, 1.0, h, texture=str(rng.choice(HEDGES)), name=name,
                           scenery=True))
        elif kind == "fence":
            out.append(Billboard(fwd, centre, width, float(rng.uniform(0.9, 1.5)), texture=str(rng.choice(FENCES)),
                                 name=name, scenery=True))
        elif kind == "trees":
            for j in range(int(rng.integers(1, 3))):
                h = float(rng.uniform(3.5, 8.0))
                out.append(Billboard(fwd + float(rng.uniform(0.0, 3.0)), centre + float(rng.uniform(-1.5, 1.5)),
                                     h * 0.7, h, texture=str(rng.choice(TREES)), name=f"{name}.{j}", scenery=True))
        x += width
        k += 1
    return tuple(out)


def draw_look(family: str, seed: int, faults: StereoFaults | None = None, garden: bool = False,
              backdrop_chance: float = 0.7) -> Look:
    rng = _rng(family, seed, 2)
    sun_az = math.radians(float(rng.uniform(0.0, 360.0)))
    sun_el = math.radians(float(rng.uniform(25.0, 70.0)))
    sun = (math.cos(sun_el) * math.sin(sun_az), math.cos(sun_el) * math.cos(sun_az), math.sin(sun_el))
    has_soil = rng.random() < 0.5
    has_shade = rng.random() < 0.5
    drawn_faults = draw_faults(rng)
    has_backdrop = garden or rng.random() < backdrop_chance
    tint = tuple(float(t) for t in rng.uniform(0.85, 1.15, 3))
    return Look(
        mount=declared_mount(family, seed),
        faults=faults or drawn_faults,
        grass=str(rng.choice(GRASSES)),
        grass_tint_bgr=(tint[0], tint[1], tint[2]),
        soil=str(rng.choice(SOILS)) if has_soil else None,
        soil_cover=float(rng.uniform(0.05, 0.3)) if has_soil else 0.0,
        shade_cover=float(rng.uniform(0.1, 0.4)) if has_shade else 0.0,
        sun_direction=sun,
        backdrop=backdrop(rng, garden) if has_backdrop else (),
    )


def _scene(look: Look, objects: list[SceneObject], seed: int, i: int, rng: np.random.Generator,
           mount: Mount | None = None, slope_deg: float = 0.0, slope_dir_deg: float = 0.0) -> Scene:
    return Scene(
        objects=(*objects, *look.backdrop),
        mount=mount or look.mount,
        ground_slope_deg=slope_deg,
        ground_slope_dir_deg=slope_dir_deg,
        grass=look.grass,
        grass_tint_bgr=look.grass_tint_bgr,
        seed=seed * 100003 + i + 7,
        faults=look.faults,
        sun_direction=look.sun_direction,
        shadows=True,
        shade_cover=look.shade_cover,
        soil=look.soil,
        soil_cover=look.soil_cover,
        # each frame sees another stretch of lawn
        lawn_offset_m=(float(rng.uniform(-50.0, 50.0)), float(rng.uniform(-50.0, 50.0))),
    )


def _lateral(rng: np.random.Generator, distance_m: float, limit_m: float = 1.2) -> float:
    """A lateral offset that keeps an object well inside the view (+-25 degrees at most)."""
    return float(rng.uniform(-1.0, 1.0)) * min(limit_m, 0.45 * distance_m)


def _box_at(rng: np.random.Generator, distance_m: float, size: tuple[float, float], name: str) -> Box:
    return Box.at_distance(distance_m, _lateral(rng, distance_m), size[0], BOX_DEPTH_M, size[1],
                           texture=str(rng.choice(OBSTACLE_TEXTURES)), name=name)


def ladder_rung(seed: int, i: int, rungs: int) -> int:
    """The rung of frame ``i``: half a ladder per seed from the seed's half onwards (short recordings of
    consecutive seeds cover the near and the far half), the whole ladder in ``rungs`` frames."""
    return (seed * (rungs // 2) + i) % rungs


def _ladder(family: str, rungs: tuple[float, ...], faults: StereoFaults | None) -> Callable[[int, float, int], Scene]:
    def build(i: int, fps: float, seed: int) -> Scene:
        look = draw_look(family, seed, faults)
        rng = _rng(family, seed, 3, i)
        dist = rungs[ladder_rung(seed, i, len(rungs))] + float(rng.uniform(-0.15, 0.15))
        return _scene(look, [_box_at(rng, dist, PAPER_BOX_M, "paper box")], seed, i, rng)

    return build


def _uneven(rng: np.random.Generator, look: Look, kind: int) -> dict[str, object]:
    """A flat (0), sloped (1) or mis-pitched (2) lawn: the slope and the true mount."""
    if kind == 1:
        return {"slope_deg": float(rng.uniform(3.0, 10.0)), "slope_dir_deg": float(rng.uniform(-180.0, 180.0))}
    if kind == 2:
        delta = float(rng.uniform(1.0, 3.0)) * (1 if rng.random() < 0.5 else -1)
        m = look.mount
        return {"mount": Mount(m.height_m, m.pitch_deg + delta, float(rng.uniform(-1.5, 1.5)))}
    return {}


def _empty(i: int, fps: float, seed: int) -> Scene:
    look = draw_look("field_empty", seed)
    rng = _rng("field_empty", seed, 3, i)
    return _scene(look, [], seed, i, rng, **_uneven(rng, look, i % 3))  # type: ignore[arg-type]


def _terrain(i: int, fps: float, seed: int) -> Scene:
    look = draw_look("field_terrain", seed)
    rng = _rng("field_terrain", seed, 3, i)
    uneven = _uneven(rng, look, 1 + int(rng.integers(0, 2)))
    objects: list[SceneObject] = []
    if i % 2 == 1:
        objects.append(_box_at(rng, float(rng.uniform(2.5, 7.0)), CARTON_M, "carton"))
    return _scene(look, objects, seed, i, rng, **uneven)  # type: ignore[arg-type]


def _garden(i: int, fps: float, seed: int) -> Scene:
    look = draw_look("field_garden", seed, garden=True)
    rng = _rng("field_garden", seed, 3, i)
    objects: list[SceneObject] = []
    if i % 2 == 1:
        dist = float(rng.uniform(2.5, 9.0))
        if rng.random() < 0.3:
            size = float(rng.uniform(0.25, 0.4))
            objects.append(Stone(dist + size / 2, _lateral(rng, dist), size, size * 0.9, size * 0.7, name="stone"))
        else:
            objects.append(_box_at(rng, dist, (float(rng.uniform(0.3, 0.7)), float(rng.uniform(0.3, 0.7))), "box"))
    return _scene(look, objects, seed, i, rng)


def _mount_of(family: str) -> Callable[[int], Mount]:
    def mount(seed: int) -> Mount:
        return declared_mount(family, seed)

    return mount


def _scenario(name: str, description: str, build: Callable[[int, float, int], Scene], frames: int) -> Scenario:
    return Scenario(name, description, build, default_frames=frames, mount_for_seed=_mount_of(name))


FIELD_SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        _scenario("field_ladder", "the paper's box at 2.6-10.6 m (a rung per frame), random camera, lawn, backdrop",
                  _ladder("field_ladder", LADDER_M, None), len(LADDER_M)),
        _scenario("field_empty", "empty lawns, flat / sloped / mis-pitched in turn, random camera, lawn, backdrop",
                  _empty, 6),
        _scenario("field_terrain", "sloped or mis-pitched lawns, a carton on every other frame", _terrain, 6),
        _scenario("field_garden", "a brick wall and hedges at 14-19 m, a box or a stone on every other frame",
                  _garden, 6),
        _scenario("field_faults", "the paper's box at 2-9.5 m, right gain +12 %, vignetting, soft lens, noise 4",
                  _ladder("field_faults", FAULTS_LADDER_M, CAMERA_FAULTS), len(FAULTS_LADDER_M)),
    )
}
