"""What a wait that timed out measured: the wall time it waited, and what the robot's clock did.

A wait that ends a goal (a move's acceptance or result, a service call, the frames of a probe)
is bounded on the wall clock, because a robot that stalled stops its own clock. When one times
out, the user needs to know which of the two it was: the robot stalled (its clock stood still:
the simulator or driver is stuck), or the robot ran and the answer did not come (a node that
is gone or overloaded). Several waits may be the one that notices a stall, depending on where
the goal was when it began (the goal acceptance, the move's result, the frame wait); each
reports it the same way, from one `ClockWatch` that knows when the robot's clock last moved,
however long before the wait that began. No ROS here: the clock is a function.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from peg_align_control.protocols import WaitTimeout

# A robot clock that has not moved for this long (wall) is stalled: a simulator or driver
# ticks it many times a second.
CLOCK_STILL_S = 2.0


def stalled(seconds: float) -> str:
    """What a wait that saw the robot's clock stand still tells the user."""
    return f'the robot clock stood still for {seconds:.1f} s (the robot driver or simulator is stalled)'


@dataclass(frozen=True)
class WaitStart:
    robot_s: float
    wall_s: float


class ClockWatch:
    def __init__(self, robot: Callable[[], float], still_s: float = CLOCK_STILL_S,
                 wall: Callable[[], float] = time.monotonic) -> None:
        """`robot`: the robot's clock, s; `still_s`: wall s without a tick that make a stall."""
        self._robot, self._wall, self.still_s = robot, wall, still_s
        self._lock = threading.Lock()
        self._last_robot = robot()
        self._moved_wall = wall()

    def sample(self) -> float:
        """The robot's clock now; notes when it moved. Call it often (a timer), so that a stall
        that began before a wait is measured from its start."""
        robot = self._robot()
        with self._lock:
            if robot != self._last_robot:
                self._last_robot, self._moved_wall = robot, self._wall()
        return robot

    def still_for(self) -> float:
        """Wall seconds since the robot's clock last moved."""
        self.sample()
        with self._lock:
            return self._wall() - self._moved_wall

    def stalled(self) -> bool:
        return self.still_for() >= self.still_s

    def begin(self) -> WaitStart:
        return WaitStart(self.sample(), self._wall())

    def measured(self, start: WaitStart) -> str:
        """What the robot's clock did since `start`: it stood still (a stall), or it ran."""
        still = self.still_for()
        if still >= self.still_s:
            return stalled(still)
        ran, waited = self.sample() - start.robot_s, self._wall() - start.wall_s
        return f'the robot clock ran {ran:.1f} s in the {waited:.1f} s of wall time waited'

    def timeout(self, what: str, start: WaitStart) -> WaitTimeout:
        """WaitTimeout 'timeout: {what}, and {what the robot clock did}'."""
        return WaitTimeout(f'timeout: {what}, and {self.measured(start)}')
