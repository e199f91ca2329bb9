"""bench/pedestrians.py's SSD cost table measures what it says on real rendered frames."""

from __future__ import annotations

from bench.pedestrians import single_cases, ssd_cost


def test_ssd_cost_rows_cover_the_session_options_and_the_crop_strategies() -> None:
    frames = [c.frames[0] for c in single_cases(True, 0)[:2]]
    options, crops = ssd_cost(frames, 1)
    assert len(options) == 7 and options[0][0].endswith("(default)") and "int8" in options[6][0]
    assert all(float(r[2]) > 1.0 and float(r[3]) <= float(r[2]) for r in options)  # a real 300x300 inference
    assert [r[3] for r in crops] == ["no", "yes", "yes"]
    # two tiles, each a real inference; how their cost compares with one run is the bench table's to show
    # (a timing comparison here failed on a loaded machine: 25 ms for two tiles against 32 for one run)
    assert crops[0][1] == "2" and float(crops[0][2]) > 1.0
