"""Stale input: a sensor stream that stops, or falls behind, while the robot's clock runs.

The loop must never align on old data. The align server notes the stamp of the newest message
of each watched stream (the tracker's features, one per camera frame; the joint states); while
a goal runs, a watched stream whose newest stamp is more than `max_age_s` behind the robot's
clock ends the goal STALE_INPUT, with a message naming the stream. A frozen camera (new stamps,
the same image) is the tracker's to see: it reports STATE_STALE.

A clock that stands still (a stalled simulator) makes nothing stale: the waits' wall-clock
guards end those goals (TIMEOUT). No ROS here.
"""

from __future__ import annotations

import math
import threading

from peg_align_control.protocols import StaleInput


class InputWatch:
    def __init__(self, max_age_s: float, describe: dict[str, str]):
        """`describe`: stream -> what its silence means to the user (its topic, who sends it)."""
        self.max_age_s = max_age_s
        self._describe = dict(describe)
        self._lock = threading.Lock()
        self._newest: dict[str, float] = {}
        self._armed: dict[str, float] = {}  # stream -> clock time it has been watched from
        self._faults: dict[str, str] = {}  # stream -> what its sender says is wrong with it now

    def note(self, stream: str, stamp_s: float) -> None:
        with self._lock:
            self._newest[stream] = max(self._newest.get(stream, -math.inf), stamp_s)

    def fault(self, stream: str, reason: str | None) -> None:
        """The stream's sender says its data is stale (a frozen camera), or no longer (None)."""
        with self._lock:
            if reason is None:
                self._faults.pop(stream, None)
            else:
                self._faults[stream] = reason

    def arm(self, stream: str, now_s: float) -> None:
        """Watch a stream from now on: its age counts from now until something comes, and a
        fault its sender reported before does not count until it says so again."""
        with self._lock:
            self._armed[stream] = now_s
            self._faults.pop(stream, None)
            self._newest.pop(stream, None)  # a restarted robot clock may have run further before

    def disarm(self) -> None:
        with self._lock:
            self._armed.clear()

    def age(self, stream: str, now_s: float) -> float:
        with self._lock:
            return now_s - max(self._newest.get(stream, -math.inf), self._armed.get(stream, -math.inf))

    def check(self, now_s: float, streams=None) -> None:
        """StaleInput for the first armed stream (of `streams`, default all) with a fault, or
        older than max_age_s on the robot's clock."""
        with self._lock:
            armed = [s for s in self._armed if streams is None or s in streams]
            faults = [self._faults[s] for s in armed if s in self._faults]
        if faults:
            raise StaleInput(f'stale input: {faults[0]}')
        for stream in armed:
            age = self.age(stream, now_s)
            if age > self.max_age_s:
                raise StaleInput(f'stale input: {self._describe[stream]}: the newest is {age:.1f} s behind '
                                 f'the robot clock (max_input_age_s {self.max_age_s:g})')
