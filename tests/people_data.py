"""Real person photos for the pedestrian tests (see tests/data/PROVENANCE.md), with hand-drawn truth boxes:
the benchmark's loaders (bench/people.py), under the names the tests use."""

from __future__ import annotations

import numpy as np

from bench.people import (
    BASKETBALL_MAN,
    DATA,
    KITTI_FX,
    KITTI_WIDE,
    VTEST_WALKERS,
    cutouts,
    kitti_calibration,
    leuven_street,
    load,
    paste_person,
    wide_vtest,
)

__all__ = ["BASKETBALL_MAN", "DATA", "KITTI_FX", "KITTI_WIDE", "VTEST_WALKERS", "heldout_cutouts", "kitti_calibration",
           "leuven_street",
           "load", "paste_person", "person_cutouts", "wide_vtest"]


def person_cutouts() -> list[np.ndarray]:
    """BGRA cut-outs of real people (alpha 0 around them), for photo billboards: the tuning set."""
    return cutouts("tuning")


def heldout_cutouts() -> list[np.ndarray]:
    """BGRA cut-outs of people from other photographs than ``person_cutouts`` (held out from the tuning)."""
    return cutouts("held-out")
