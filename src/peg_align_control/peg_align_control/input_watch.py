"""Stale input: a sensor stream that stopped while the robot's clock runs, told from one that is late.

The loop must never align on old data; it does not: every wait for features takes only frames
captured after the wait began (ros_adapters). What this watch adds is the end of a goal whose
input stopped. A stream has stopped when nothing new has come on it for `max_age_s`, measured
both on the robot's clock and on the wall clock: the align server notes, for each watched
stream (the tracker's features, one per camera frame; the joint states; the tool pose), when
its stamp last advanced, on both clocks; a stream silent for longer than `max_age_s` on both
ends the goal STALE_INPUT, with a message naming the stream and the silence it measured.

Why not the age of the newest stamp: that age is the whole pipeline's lag (the
driver stamps a frame before rendering it, DDS, the tracker's processing, the queues), which a
busy computer stretches while the stream still flows; judged against 2 s of the robot's clock,
which at real-time factor 2 is 1 s of wall time, it ended goals on a slow machine whose every
frame still came. A stream that still advances is late, not stopped; how late it runs is kept
(`worst_lag_s`) for the log. Why both clocks: the robot's clock alone, at a high real-time
factor, gives a busy computer a fraction of a second to deliver the next message; the wall
clock alone, with a simulator far slower than real time, ends goals whose sensors are only as
slow as the robot. A clock that stands still (a stalled simulator) makes nothing stale: the
waits' wall-clock guards end those goals (TIMEOUT) and say the clock stood still.

A frozen camera (new stamps, the same image) is the tracker's to see: it reports STATE_STALE,
which is stale at once (`fault`). No ROS here.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from peg_align_control.protocols import StaleInput

if TYPE_CHECKING:
    from collections.abc import Collection


@dataclass
class _Stream:
    robot_s: float  # robot clock when the stream last advanced (or was armed)
    wall_s: float   # wall clock (monotonic) then
    stamp_s: float = math.nan  # the newest stamp (nan: nothing since arming)
    worst_lag_s: float = 0.0  # the largest (robot clock at arrival - stamp) since arming


class InputWatch:
    def __init__(self, max_age_s: float, describe: dict[str, str],
                 wall: Callable[[], float] = time.monotonic) -> None:
        """`describe`: stream -> what its silence means to the user (its topic, who sends it).
        `wall`: the wall clock, s (monotonic; a test's fake)."""
        self.max_age_s = max_age_s
        self._describe = dict(describe)
        self._wall = wall
        self._lock = threading.Lock()
        self._streams: dict[str, _Stream] = {}  # the armed ones
        self._faults: dict[str, str] = {}  # stream -> what its sender says is wrong with it now

    def note(self, stream: str, stamp_s: float, now_s: float) -> None:
        """A message of `stream` stamped `stamp_s` arrived at robot-clock time `now_s`. A stamp
        other than the newest (later, or earlier: a restarted robot clock) is an advance; the
        same stamp again is not."""
        with self._lock:
            watched = self._streams.get(stream)
            if watched is None or stamp_s == watched.stamp_s:
                return
            watched.robot_s, watched.wall_s, watched.stamp_s = now_s, self._wall(), stamp_s
            watched.worst_lag_s = max(watched.worst_lag_s, now_s - stamp_s)

    def fault(self, stream: str, reason: str | None) -> None:
        """The stream's sender says its data is stale (a frozen camera), or no longer (None)."""
        with self._lock:
            if reason is None:
                self._faults.pop(stream, None)
            else:
                self._faults[stream] = reason

    def arm(self, stream: str, now_s: float) -> None:
        """Watch a stream from now on: its silence counts from now until something comes, and a
        fault its sender reported before does not count until it says so again."""
        with self._lock:
            self._streams[stream] = _Stream(now_s, self._wall())
            self._faults.pop(stream, None)

    def disarm(self) -> None:
        with self._lock:
            self._streams.clear()

    def silence(self, stream: str, now_s: float) -> tuple[float, float]:
        """How long the armed `stream` has brought nothing new: (robot-clock s, wall s)."""
        with self._lock:
            watched = self._streams[stream]
            return now_s - watched.robot_s, self._wall() - watched.wall_s

    def worst_lag_s(self, stream: str) -> float:
        """The largest lag (robot clock at arrival minus stamp) of the armed `stream` so far."""
        with self._lock:
            watched = self._streams.get(stream)
            return watched.worst_lag_s if watched is not None else math.nan

    def lags(self) -> str:
        """How late each armed stream ran at worst, for the log: 'features 0.12 s, joints 0.03 s'."""
        with self._lock:
            return ', '.join(f'{name} {watched.worst_lag_s:.2f} s' for name, watched in self._streams.items()
                             if not math.isnan(watched.stamp_s))

    def check(self, now_s: float, streams: Collection[str] | None = None) -> None:
        """StaleInput for the first armed stream (of `streams`, default all) with a fault, or
        silent for more than max_age_s on the robot's clock and on the wall clock both."""
        with self._lock:
            armed = [s for s in self._streams if streams is None or s in streams]
            faults = [self._faults[s] for s in armed if s in self._faults]
        if faults:
            raise StaleInput(f'stale input: {faults[0]}')
        for stream in armed:
            robot_s, wall_s = self.silence(stream, now_s)
            if robot_s > self.max_age_s and wall_s > self.max_age_s:
                with self._lock:
                    watched = self._streams[stream]
                    newest = ('nothing came since the goal began watching it' if math.isnan(watched.stamp_s)
                              else f'the newest, stamped {watched.stamp_s:.3f} s, came '
                                   f'{watched.robot_s - watched.stamp_s:.2f} s after its stamp')
                raise StaleInput(f'stale input: {self._describe[stream]}: nothing new for {robot_s:.1f} s of '
                                 f'the robot clock and {wall_s:.1f} s of wall time (max_input_age_s '
                                 f'{self.max_age_s:g} on both); {newest}')
