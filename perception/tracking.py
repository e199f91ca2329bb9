"""Obstacle tracking across frames: stable ids, and a pedestrian label that sticks to its track.

Each obstacle is a point on the ground (from its distance and bearing); a
track predicts its next position with a constant velocity and takes the
nearest obstacle within ``gate_m`` (greedy, nearest pairs first).  A track
whose obstacle was called a pedestrian in ``confirm_frames`` frames keeps the
label while it lives: a person walking up to a low camera soon shows only
legs, which no detector calls a person.  One stray detection (a carton that
looked like a person once) labels only its own frame.  A track also sums its
obstacles' confidences over the frames: the evidence that something stands
there, which a weak blob must gather before it is reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from perception.fusion import overlap
from perception.result import Obstacle

#: weight of a new velocity measurement in the smoothed track velocity (a light low-pass)
VELOCITY_GAIN = 0.5
#: velocities above this (m/s) are measurement jumps, not motion (a running person is ~4 m/s)
MAX_SPEED_MPS = 6.0


def ground_position(o: Obstacle) -> tuple[float, float]:
    """(right, forward) metres of an obstacle on the ground plane, from its distance and bearing."""
    b = math.radians(o.bearing_deg)
    return (o.distance_m * math.sin(b), o.distance_m * math.cos(b))


@dataclass
class Track:
    id: int
    x_m: float
    y_m: float
    timestamp_ns: int
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    missed: int = 0
    hits: int = 1
    #: frames in which this track's obstacle was detected as a person
    person_hits: int = 0
    #: the track is a confirmed pedestrian (sticky label)
    pedestrian: bool = False
    #: the evidence that something stands there: the sum of its obstacles' confidences over the frames
    evidence: float = 0.0

    def predict(self, timestamp_ns: int) -> tuple[float, float]:
        dt = max(0.0, (timestamp_ns - self.timestamp_ns) * 1e-9)
        return (self.x_m + self.vx_mps * dt, self.y_m + self.vy_mps * dt)

    def update(self, x: float, y: float, timestamp_ns: int) -> None:
        dt = (timestamp_ns - self.timestamp_ns) * 1e-9
        if dt > 0:
            vx, vy = (x - self.x_m) / dt, (y - self.y_m) / dt
            if math.hypot(vx, vy) <= MAX_SPEED_MPS:
                self.vx_mps += VELOCITY_GAIN * (vx - self.vx_mps)
                self.vy_mps += VELOCITY_GAIN * (vy - self.vy_mps)
        self.x_m, self.y_m, self.timestamp_ns = x, y, timestamp_ns
        self.missed = 0
        self.hits += 1


class ObstacleTracker:
    """Gives each obstacle a stable ``id`` and carries the pedestrian label along its track."""

    def __init__(
        self, gate_m: float = 1.0, max_missed_frames: int = 5, fragment_overlap: float = 0.5, confirm_frames: int = 2
    ) -> None:
        self.gate_m = float(gate_m)
        self.confirm_frames = max(1, int(confirm_frames))
        self.fragment_overlap = float(fragment_overlap)
        self.max_missed_frames = int(max_missed_frames)
        self.tracks: list[Track] = []
        self._next_id = 1
        #: the tracks ``associate`` paired with this frame's obstacles (and those it began), for ``label``
        self._unlabelled: tuple[list[tuple[Track, Obstacle]], list[tuple[Track, Obstacle]]] = ([], [])

    def reset(self) -> None:
        self.tracks.clear()
        self._unlabelled = ([], [])

    def update(self, obstacles: list[Obstacle], timestamp_ns: int) -> list[Obstacle]:
        """Set ``id`` (and ``pedestrian`` from the track) of this frame's obstacles, in place; returns them:
        ``associate`` then ``label``."""
        self.associate(obstacles, timestamp_ns)
        return self.label(obstacles)

    def associate(self, obstacles: list[Obstacle], timestamp_ns: int) -> list[Obstacle]:
        """The first half of ``update``, which needs no pedestrian label: each obstacle's track (its ``id``),
        the tracks' positions and evidence (``evidence``); ``label`` then carries the labels along the tracks
        it paired (so the stereo's part is known before the person detector has looked at the frame)."""
        if self.tracks and timestamp_ns < min(t.timestamp_ns for t in self.tracks):
            self.reset()  # time went backwards: a new recording or a replay loop
        positions = [ground_position(o) for o in obstacles]
        pairs = []
        for ti, t in enumerate(self.tracks):
            px, py = t.predict(timestamp_ns)
            for oi, (x, y) in enumerate(positions):
                d = math.hypot(x - px, y - py)
                if d <= self.gate_m:
                    pairs.append((d, ti, oi))
        pairs.sort()
        used_t: set[int] = set()
        used_o: set[int] = set()
        matched: list[tuple[Track, Obstacle]] = []
        for _, ti, oi in pairs:
            if ti in used_t or oi in used_o:
                continue
            used_t.add(ti)
            used_o.add(oi)
            t, o = self.tracks[ti], obstacles[oi]
            t.update(*positions[oi], timestamp_ns)
            t.evidence += o.confidence
            o.id = t.id
            matched.append((t, o))
        survivors = []
        for ti, t in enumerate(self.tracks):
            if ti not in used_t:
                t.missed += 1
            if t.missed <= self.max_missed_frames:
                survivors.append(t)
        self.tracks = survivors
        born: list[tuple[Track, Obstacle]] = []
        for oi, o in enumerate(obstacles):
            if oi in used_o:
                continue
            t = Track(self._next_id, *positions[oi], timestamp_ns, evidence=o.confidence)
            self._next_id += 1
            self.tracks.append(t)
            o.id = t.id
            born.append((t, o))
        self._unlabelled = (matched, born)
        return obstacles

    def label(self, obstacles: list[Obstacle]) -> list[Obstacle]:
        """The second half of ``update``, once the frame's obstacles carry this frame's detections
        (``pedestrian``): count them on their tracks, and give every obstacle of a pedestrian track the
        label (and the fragments inside a pedestrian, ``_label_fragments``)."""
        matched, born = self._unlabelled
        self._unlabelled = ([], [])
        for t, o in matched:
            self._count_person(t, o.pedestrian)
            o.pedestrian = o.pedestrian or t.pedestrian
        self._label_fragments(obstacles)
        for t, o in born:
            self._count_person(t, o.pedestrian)
        return obstacles

    def labelled_before(self, track_id: int) -> bool:
        """Whether the track with this id was a confirmed pedestrian before this frame's ``label`` (its
        obstacles keep the label whatever the detector finds now)."""
        return any(t.pedestrian for t in self.tracks if t.id == track_id)

    def evidence(self, track_id: int) -> float:
        """The accumulated evidence of the track with this id (0 for none)."""
        return next((t.evidence for t in self.tracks if t.id == track_id), 0.0)

    def _count_person(self, track: Track, detected: bool) -> None:
        if detected:
            track.person_hits += 1
            track.pedestrian = track.pedestrian or track.person_hits >= self.confirm_frames

    def _label_fragments(self, obstacles: list[Obstacle]) -> None:
        """A piece of a person (an arm, a leg the stereo split off) is a pedestrian too: an obstacle lying
        inside a pedestrian's image box at about the same distance takes the label."""
        people = [o for o in obstacles if o.pedestrian]
        for o in obstacles:
            if o.pedestrian:
                continue
            for p in people:
                if abs(o.distance_m - p.distance_m) <= self.gate_m and overlap(o.bbox, p.bbox) >= self.fragment_overlap:
                    o.pedestrian = True
                    break
