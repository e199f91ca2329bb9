"""``bench.field``'s matching of detections to the truth (bearing within 6 degrees) and its tallies."""

from __future__ import annotations

import pytest

from bench.field import (
    Tally,
    band_of,
    match_frame,
    noise_band,
    recording_noise_dn,
    verdict,
)
from bench.foreign import PAPER_TABLE_I_M, paper_error
from bench.splits import HELD_OUT_SEEDS, SPLITS, TUNING_SEEDS, split_of


def _ob(bearing: float, distance: float = 5.0, width: float = 0.589, height: float = 0.558) -> dict:
    return {"bearing_deg": bearing, "distance_m": distance, "width_m": width, "height_m": height}


def test_detections_match_the_truth_by_bearing_one_to_one_closest_first():
    truth = [_ob(0.0), _ob(10.0)]
    near, split_piece, far_off, ghost = _ob(5.0), _ob(1.0), _ob(16.5), _ob(-30.0)
    pairs, false = match_frame(truth, [near, split_piece, far_off, ghost])
    assert pairs == [(truth[0], split_piece), (truth[1], near)]
    assert false == [far_off, ghost]  # a second piece of a face and a ghost are false obstacles
    pairs, false = match_frame(truth, [_ob(6.5)])
    assert pairs == [(truth[0], None), (truth[1], _ob(6.5))] and false == []
    pairs, false = match_frame([], [_ob(1.0)])
    assert pairs == [] and false == [_ob(1.0)]


def test_tally_bands_errors_and_the_verdict():
    t = Tally()
    t.add([_ob(0.0, distance=2.6)], [_ob(0.5, distance=2.70, width=0.62)])
    t.add([_ob(0.0, distance=10.4)], [])
    t.add([], [_ob(3.0)])
    assert band_of(2.6) == 1 and band_of(10.4) == len(PAPER_TABLE_I_M) - 1
    assert t.frames == 3 and t.truths == 2 and t.found == 1 and t.false == 1
    assert t.bands[1].dist_rel == [pytest.approx(0.1 / 2.6)] and t.bands[1].width_m == [pytest.approx(0.031)]
    assert t.bands[len(PAPER_TABLE_I_M) - 1].missed == 1
    assert t.worst_ratio == pytest.approx(0.1 / 2.6 / paper_error(2.6))
    checks = {name: ok for name, ok, _ in verdict({"field_ladder": t})}
    assert checks == {"field_ladder: worst distance error <= the paper's at its distance": False,
                      "sizes within 6 cm": True, "no obstacle missed": False, "no false obstacle": False}


def test_a_miss_beyond_the_range_its_frame_declared_is_told_apart():
    t = Tally()
    t.add([_ob(0.0, distance=9.0)], [], range_m=6.5)  # the frame said it resolves obstacles to 6.5 m only
    t.add([_ob(0.0, distance=5.0)], [], range_m=6.5)  # within it: a miss the frame did not own up to
    t.add([_ob(0.0, distance=9.0)], [_ob(0.0, distance=9.1)], range_m=6.5)  # a tall one beyond R still found
    assert t.truths - t.found == 2 and t.missed_beyond_range == 1
    measured = {name: value for name, _, value in verdict({"field_ladder": t})}
    assert measured["no obstacle missed"] == "2 missed (1 beyond the range R their frame declared, 1 within it)"


def test_the_splits_do_not_overlap():
    assert not set(TUNING_SEEDS) & set(HELD_OUT_SEEDS)
    assert list(SPLITS) == ["tuning", "held-out"]
    assert split_of(3) == "tuning" and split_of(107) == "held-out" and split_of(50) is None


def test_noise_bands_cover_the_drawn_range():
    assert [noise_band(s) for s in (0.5, 1.99, 2.0, 5.9, 6.0)] == ["0.5-2", "0.5-2", "2-4", "4-6", "4-6"]
    assert recording_noise_dn("field_faults", 3) == pytest.approx(4.0)  # the faulty rig's fixed sigma
    assert 0.5 <= recording_noise_dn("field_ladder", 3) <= 6.0


def test_a_missing_foreign_folder_is_one_line_and_status_2(tmp_path, capsys):
    from mowerd.cli import main

    assert main(["bench", "field", "--foreign", str(tmp_path / "nope"), "--log-level", "ERROR"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"mowerd bench: error: --foreign {tmp_path / 'nope'}: not a folder"]
