"""The honest split: the seeds the perception may be tuned on, and the seeds it never saw.

Tune on ``TUNING_SEEDS`` only (look at their frames, fit thresholds to them).  ``HELD_OUT_SEEDS``
are for reporting: ``mowerd bench field`` decides pass or fail on them alone.  A seed names a whole
recording of a ``camera.field_scenes`` family (its camera, lawn, light, backdrop and layout), so a
held-out seed is material no one here has looked at while tuning.
"""

from __future__ import annotations

#: seeds 0-9 from the start; 10-29 added when the noisy and compressed cameras of 0-9 proved too few to
#: tune on (one JPEG camera of ten, while the held-out seeds' false obstacles came from those)
TUNING_SEEDS: tuple[int, ...] = tuple(range(0, 30))
HELD_OUT_SEEDS: tuple[int, ...] = tuple(range(100, 120))
#: split name -> seeds, in the order the benchmark prints them (the verdict is on "held-out")
SPLITS: dict[str, tuple[int, ...]] = {"tuning": TUNING_SEEDS, "held-out": HELD_OUT_SEEDS}
VERDICT_SPLIT = "held-out"

#: frames per recording of each field family in the benchmark (the ladders cover their near or far
#: half per seed, see ``camera.field_scenes.ladder_rung``)
FIELD_FRAMES: dict[str, int] = {
    "field_ladder": 5,
    "field_faults": 4,
    "field_empty": 6,
    "field_terrain": 4,
    "field_garden": 6,
}
#: ``--quick``: one seed of each split, two frames of three families
QUICK_SPLITS: dict[str, tuple[int, ...]] = {"tuning": TUNING_SEEDS[:1], "held-out": HELD_OUT_SEEDS[:1]}
QUICK_FRAMES: dict[str, int] = {"field_ladder": 2, "field_empty": 2, "field_garden": 2}


def split_of(seed: int) -> str | None:
    """The split a seed belongs to (None: neither)."""
    for name, seeds in SPLITS.items():
        if seed in seeds:
            return name
    return None
