"""The pedestrian stop decision, with hysteresis.

``stop`` turns on when at least ``enter_frames`` of the last ``window_frames``
frames saw a pedestrian within ``stop_distance_m``, and turns off only after
``resume_after_s`` without one.  Time is the frames' own timestamps, so a
replay decides exactly as the live run did.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Iterable

from mowerd.config import StopConfig

log = logging.getLogger(__name__)


class StopDecision:
    def __init__(self, config: StopConfig) -> None:
        self.config = config
        self._window: deque[bool] = deque(maxlen=config.window_frames)
        self.stopped = False
        self._last_seen_ns: int | None = None

    def in_range(self, distances_m: Iterable[float | None]) -> bool:
        """True when a pedestrian is within the stop distance (an unknown distance counts as within)."""
        return any(d is None or d <= self.config.stop_distance_m for d in distances_m)

    def update(self, timestamp_ns: int, pedestrian_distances_m: Iterable[float | None]) -> bool:
        """Feed one frame: the distances of the pedestrians it saw; returns whether to stop."""
        seen = self.in_range(pedestrian_distances_m)
        if self._last_seen_ns is not None and timestamp_ns < self._last_seen_ns:
            self._last_seen_ns = timestamp_ns  # time went backwards (a replay loop): keep the state, restart the clock
        self._window.append(seen)
        if seen and (self.stopped or sum(self._window) >= self.config.enter_frames):
            if not self.stopped:
                log.info("stop: pedestrian within %.1f m", self.config.stop_distance_m)
            self.stopped = True
            self._last_seen_ns = timestamp_ns
        elif self.stopped and self._last_seen_ns is not None:
            if (timestamp_ns - self._last_seen_ns) * 1e-9 >= self.config.resume_after_s:
                log.info("stop cleared: no pedestrian for %.1f s", self.config.resume_after_s)
                self.stopped = False
                self._window.clear()
        return self.stopped
