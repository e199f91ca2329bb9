"""A held-out real person (not one the parameters were tuned on) crossing the path in gray frames is
labelled a pedestrian in at least 90 % of the frames (issue 9), through the whole pipeline."""

from __future__ import annotations

import math

import pytest
from people_data import heldout_cutouts

from bench.pedestrians import (
    BENCH_MOUNT,
    FPS,
    FRAME_NS,
    WALK_SPEED_MPS,
    labelled_as_pedestrian,
    person_billboard,
    person_truth,
)
from camera.synthetic import Scene, oakd_calibration, render
from mowerd.config import Config
from perception.pipeline import Perception


@pytest.mark.slow
def test_held_out_player_crossing_at_6_m_in_gray_is_labelled() -> None:
    """The messi5 player (mid-kick, 1.75 m tall) crosses 6 m ahead at 1.4 m/s, 10 fps, from where the whole
    of them comes into view at the left to where they leave it at the right (44 frames); the first frames,
    the outstretched hand at the image's edge, are the hard ones (40 of 44 are labelled)."""
    player = heldout_cutouts()[1]
    calib = oakd_calibration(640, 400, BENCH_MOUNT)
    assert render(Scene([]), calib, supersample=1).color is None  # gray frames, as the OAK-D's mono cameras
    half_view = 6.0 * math.tan(math.radians(calib.hfov_deg / 2))
    width = 1.75 * player.shape[1] / player.shape[0]
    perception = Perception(Config(), calib)
    hits = n = 0
    try:
        while (lateral := -half_view + width / 2 + n * WALK_SPEED_MPS / FPS) <= half_view - width / 2:
            i, n = n, n + 1
            scene = Scene([person_billboard(player, 6.0, lateral, 1.75)], seed=900 + i)
            frame = render(scene, calib, supersample=1, index=i, timestamp_ns=i * FRAME_NS)
            truth = person_truth(frame)
            assert truth is not None
            hits += labelled_as_pedestrian(perception.process(frame), truth)
    finally:
        perception.close()
    assert n > 40 and hits >= 0.9 * n, f"labelled in {hits} of {n} frames"
