"""Fixed-step simulated time paced against the wall clock at a real-time factor. No ROS here.

Steps are never skipped: when a step (rendering, mostly) takes longer than its share of wall
time, the simulation simply runs slower than requested, and the pacing restarts from there
instead of bursting to catch up.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Callable


class Pacer:
    def __init__(self, real_time_factor: float, max_lag_s: float = 0.1,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._max_lag_s = max_lag_s
        self.set_rate(real_time_factor, 0.0)

    def set_rate(self, real_time_factor: float, sim_now_s: float) -> None:
        self.real_time_factor = real_time_factor
        self._anchor_wall, self._anchor_sim = self._clock(), sim_now_s

    def wait(self, sim_now_s: float) -> float:
        """Sleep until the wall time that sim_now_s maps to; returns the lag (s, >= 0)."""
        due = self._anchor_wall + (sim_now_s - self._anchor_sim) / self.real_time_factor
        lag = self._clock() - due
        if lag < 0:
            time.sleep(-lag)
            return 0.0
        if lag > self._max_lag_s:  # fell behind: go on from here at the requested rate
            self._anchor_wall, self._anchor_sim = self._clock(), sim_now_s
        return lag


class RateMeter:
    """Achieved real-time factor over a sliding window of steps."""

    def __init__(self, window_s: float = 2.0, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock, self._window = clock, window_s
        self._samples: list[tuple[float, float]] = []

    def add(self, sim_now_s: float) -> None:
        now = self._clock()
        self._samples.append((now, sim_now_s))
        while len(self._samples) > 2 and now - self._samples[0][0] > self._window:
            self._samples.pop(0)

    def factor(self) -> float:
        if len(self._samples) < 2:
            return float('nan')
        (w0, s0), (w1, s1) = self._samples[0], self._samples[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else float('nan')
