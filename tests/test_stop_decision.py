"""Stop hysteresis and resume timing, driven with explicit frame timestamps (no sleeps)."""

from __future__ import annotations

import pytest
from people_data import person_cutouts

from camera.synthetic import Billboard, Box, Scene, oakd_calibration, render
from mowerd.config import Config, StopConfig
from perception.pipeline import Perception
from perception.stop_decision import StopDecision

FRAME_NS = 100_000_000  # 10 fps


def run(decision: StopDecision, seen: list[float | None | list[float | None]], start: int = 0) -> list[bool]:
    out = []
    for i, s in enumerate(seen):
        dists = s if isinstance(s, list) else ([] if s is None else [s])
        out.append(decision.update((start + i) * FRAME_NS, dists))
    return out


def test_default_stops_on_the_first_frame_with_a_pedestrian() -> None:
    # 10 fps: the first frame that sees the person already stops -> latency = one frame's processing,
    # inside the 150 ms target (N=2 would need a second frame, 100 ms later)
    d = StopDecision(StopConfig())
    assert run(d, [None, None, 5.0]) == [False, False, True]


def test_enter_after_n_of_m_frames() -> None:
    d = StopDecision(StopConfig(enter_frames=2, window_frames=3))
    # isolated single sightings (a flicker) never reach 2 of 3
    assert run(d, [4.0, None, None, 4.0, None, None, 4.0]) == [False] * 7
    d = StopDecision(StopConfig(enter_frames=2, window_frames=3))
    assert run(d, [4.0, None, 4.0]) == [False, False, True]


def test_only_pedestrians_within_the_stop_distance_count() -> None:
    d = StopDecision(StopConfig(stop_distance_m=8.0))
    assert run(d, [9.5, 8.01, [12.0, 10.0]]) == [False, False, False]
    assert run(d, [[12.0, 7.9]], start=3) == [True]


def test_an_unknown_distance_counts_as_within_range() -> None:
    d = StopDecision(StopConfig())
    assert d.update(0, [None]) is True


def test_clears_exactly_after_resume_after_s_without_a_pedestrian() -> None:
    d = StopDecision(StopConfig(resume_after_s=3.0))
    assert d.update(0, [5.0]) is True
    # 2.9 s later still stopped; 3.0 s after the last sighting it clears
    assert d.update(29 * FRAME_NS, []) is True
    assert d.update(30 * FRAME_NS, []) is False


def test_a_new_sighting_restarts_the_resume_clock() -> None:
    d = StopDecision(StopConfig(resume_after_s=1.0))
    seen: list[float | None | list[float | None]] = [5.0, *[None] * 8, 6.0, *[None] * 10]
    out = run(d, seen)
    assert all(out[:19])  # the sighting at 0.9 s keeps the stop until 1.9 s
    assert out[19] is False


def test_after_clearing_the_hysteresis_starts_again() -> None:
    d = StopDecision(StopConfig(enter_frames=2, window_frames=2, resume_after_s=0.5))
    out = run(d, [5.0, 5.0, None, None, None, None, None, 5.0, 5.0])
    assert out == [False, True, True, True, True, True, False, False, True]


def test_time_going_backwards_keeps_the_stop() -> None:
    d = StopDecision(StopConfig(resume_after_s=1.0))
    d.update(50 * FRAME_NS, [3.0])
    assert d.update(0, []) is True  # a replay loop restarts the timestamps: still stopped
    assert d.update(9 * FRAME_NS, []) is True
    assert d.update(10 * FRAME_NS, []) is False


@pytest.mark.parametrize(
    ("kw", "field"),
    [({"enter_frames": 0}, "enter_frames"), ({"enter_frames": 3, "window_frames": 2}, "window_frames"),
     ({"resume_after_s": -1.0}, "resume_after_s")],
)
def test_invalid_hysteresis_is_a_config_error(kw: dict[str, float], field: str) -> None:
    # StopConfig checks itself; from a file the loader turns this into a ConfigError naming file and key
    with pytest.raises(ValueError, match=field):
        StopDecision(StopConfig(**kw))  # type: ignore[arg-type]


def test_the_pipeline_stops_on_the_first_frame_that_shows_a_person() -> None:
    """Rendered stereo at 10 fps: a carton, then a real person's photo appears 5 m ahead at frame 3."""
    calib = oakd_calibration(640, 400)
    perception = Perception(Config(), calib)
    carton = Box.at_distance(3.5, -1.0, 0.59, 0.40, 0.56, texture="cardboard", name="carton")
    person = Billboard(5.0, 0.4, 0.62, 1.75, texture=person_cutouts()[2], pedestrian=True, name="person")
    stops = []
    for i in range(5):
        objects: list[Box | Billboard] = [carton, person] if i >= 3 else [carton]
        frame = render(Scene(objects, seed=i), calib, supersample=1, index=i, timestamp_ns=i * FRAME_NS)
        stops.append(perception.process(frame).stop)
    assert stops == [False, False, False, True, True]
