"""Obstacles on an independent renderer's lawns (tests/data/foreign_renders, provenance there).

Nothing in the perception was made on these frames: they check that it holds beyond the project's own
renderer, with the production defaults (the SSD, tracking and the evidence gate, as `mowerd replay`).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.foreign import BUNDLED, PAPER_SIZE_ERROR_M, Evaluation, evaluate
from mowerd.config import GroundConfig


@pytest.fixture(scope="module")
def evaluations() -> dict[str, Evaluation]:
    return {name: evaluate(BUNDLED / name) for name in ("ladder", "lawn", "terrain")}


def test_the_sample_is_bundled() -> None:
    for name in ("ladder", "lawn", "terrain"):
        assert (Path(BUNDLED) / name / "truth.json").is_file()


def test_no_false_obstacles_on_empty_lawns_slopes_and_beside_boxes(evaluations: dict[str, Evaluation]) -> None:
    for name, ev in evaluations.items():
        assert ev.false == [], (name, [(f, o.to_json()) for _, f, o in ev.false])


def test_every_obstacle_is_found_and_near_ones_within_the_papers_error(evaluations: dict[str, Evaluation]) -> None:
    matches = evaluations["ladder"].matches + evaluations["terrain"].matches
    assert len(matches) == 8 and all(m.found is not None for m in matches)
    # within 4 m the distance is inside the paper's Table I error (bench foreign prints the far ones)
    near = [m for m in matches if m.truth["distance_m"] <= 4.0]
    assert near and all(m.x_paper <= 1.0 for m in near), [(m.truth["distance_m"], m.x_paper) for m in near]
    for m in near:
        assert m.found is not None
        assert abs(m.found.width_m - m.truth["width_m"]) <= PAPER_SIZE_ERROR_M
        assert abs(m.found.height_m - m.truth["height_m"]) <= PAPER_SIZE_ERROR_M


def test_the_box_at_8_to_9_m_is_not_widened_by_the_lawn_beside_it(evaluations: dict[str, Evaluation]) -> None:
    # near the horizon the lawn's texture is finer than the matcher resolves, and half of it passed the
    # silhouette test as the face: the box at 8.0 and 9.3 m came out 12 and 20 cm too wide; its width is
    # now taken from the rows where the test is decisive (obstacles.decisive_rows)
    far = [m for m in evaluations["ladder"].matches if 7.5 <= m.truth["distance_m"] <= 9.5]
    assert len(far) == 2
    for m in far:
        assert m.found is not None
        assert abs(m.found.width_m - m.truth["width_m"]) <= 0.08, m.truth["distance_m"]


def test_reported_obstacles_keep_their_invariants(evaluations: dict[str, Evaluation]) -> None:
    band = GroundConfig().min_height_m
    for ev in evaluations.values():
        for m in ev.matches:
            if m.found is not None:
                assert m.found.distance_m > 0 and m.found.width_m > 0 and m.found.height_m >= band


def test_the_box_at_10_m_is_placed_and_sized_by_its_silhouette_edges(evaluations: dict[str, Evaluation]) -> None:
    # at 10.2 m no face model fitted the box and its width came from SGBM's mask, fattened into the sky
    # (+28 cm), its distance from the smear (-5.2 %, 1.2x the paper's error); its silhouette edges,
    # located in both views, now give both (perception/silhouette_edges.py)
    far = [m for m in evaluations["ladder"].matches if m.truth["distance_m"] > 10.0]
    assert len(far) == 1 and far[0].found is not None
    assert far[0].x_paper <= 1.0
    assert abs(far[0].found.width_m - far[0].truth["width_m"]) <= PAPER_SIZE_ERROR_M
