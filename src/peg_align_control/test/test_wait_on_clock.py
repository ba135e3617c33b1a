"""ros_adapters' waits: a move's time limit is judged on the robot's clock, which a simulator may
run far slower than the wall; a clock that stands still ends the wait; and whichever wait times
out says what the robot's clock did meanwhile (clock_watch), the same way. Fakes for the future
and the clocks (stepped at every look, so no verdict depends on how busy the machine is), no
ROS graph."""

from concurrent.futures import Future

import pytest

pytest.importorskip('rclpy')
from peg_align_control.clock_watch import ClockWatch  # noqa: E402
from peg_align_control.protocols import WaitTimeout  # noqa: E402
from peg_align_control.ros_adapters import wait_for, wait_on_clock  # noqa: E402


class Stepped:
    """A clock that moves `step` s each time it is read, and stops after `stop_after` reads."""

    def __init__(self, step, stop_after=None):
        self.t, self.step, self.reads, self.stop_after = 0.0, step, 0, stop_after

    def __call__(self):
        self.reads += 1
        if self.stop_after is None or self.reads <= self.stop_after:
            self.t += self.step
        return self.t


def done_when(clock, robot_s, value='moved'):
    """A future that completes once the robot `clock` reads past robot_s (as a move would), and
    the clock to read."""
    future = Future()

    def read():
        t = clock()
        if t >= robot_s and not future.done():
            future.set_result(value)
        return t

    return future, read


def test_a_slow_clock_gives_a_slow_move_its_time():
    # The robot's clock moves 1 ms per look, the wall 50 ms: 0.15 s of robot time is 7.5 s of
    # wall; a move that takes it comes inside a 0.2 s limit of robot time.
    robot = Stepped(0.001)
    future, read = done_when(robot, 0.15)
    clock = ClockWatch(read, still_s=5.0, wall=Stepped(0.05))
    assert wait_on_clock(future, clock, 0.2, 5.0, 'move', poll_s=0.001) == 'moved'


def test_the_limit_is_robot_time():
    # The robot's clock runs ten times the wall: 1 s of robot time is 0.1 s of wall, and the
    # wait ends there, which a wall-clock limit would not.
    clock = ClockWatch(Stepped(0.1), still_s=5.0, wall=Stepped(0.01))
    with pytest.raises(WaitTimeout, match=r'move did not come within 1 s of robot time, and the robot '
                                          r'clock ran [\d.]+ s in the 0\.\d s of wall time waited'):
        wait_on_clock(Future(), clock, 1.0, 5.0, 'move', poll_s=0.001)


def test_a_stopped_clock_ends_the_wait_and_says_it_stood_still():
    clock = ClockWatch(Stepped(0.0), still_s=0.3, wall=Stepped(0.01))
    stood_still = r'move did not come, and the robot clock stood still for 0\.[3-4] s'
    with pytest.raises(WaitTimeout, match=stood_still):
        wait_on_clock(Future(), clock, 10.0, 0.3, 'move', poll_s=0.001)


def test_a_done_future_returns_at_once():
    future = Future()
    future.set_result(7)
    assert wait_on_clock(future, ClockWatch(Stepped(0.0)), 0.0, 0.0, 'move') == 7


def test_a_clock_that_stops_part_way_through_an_unanswered_goal_is_called_stalled():
    # The race a stalled simulator met: the clock ticked once or twice after the goal went out,
    # then stood still; the goal's acceptance wait must say so (before, it said so only for a
    # clock that had not moved at all since the goal was sent).
    clock = ClockWatch(Stepped(0.01, stop_after=3), still_s=0.05, wall=Stepped(0.1))
    with pytest.raises(WaitTimeout, match=r'timeout: move_to goal did not answer within 0\.2 s, and the '
                                          r'robot clock stood still for'):
        wait_for(Future(), 0.2, 'move_to goal', clock)


def test_a_stall_that_began_before_the_wait_is_measured_from_its_start():
    robot, wall = [5.0], [100.0]
    clock = ClockWatch(lambda: robot[0], still_s=2.0, wall=lambda: wall[0])
    for _ in range(8):  # the server's timer looks at the clock, every 0.5 s here
        wall[0] += 0.5
        robot[0] += 0.5 if wall[0] <= 101.0 else 0.0  # it stopped 1 s in
        clock.sample()
    assert clock.still_for() == 3.0 and clock.stalled()
    start = clock.begin()  # a wait that began long after the stall did
    wall[0] += 0.1
    assert clock.measured(start) == ('the robot clock stood still for 3.1 s (the robot driver or '
                                     'simulator is stalled)')


def test_a_running_clock_is_not_called_stalled():
    clock = ClockWatch(Stepped(0.02), still_s=0.05, wall=Stepped(0.01))
    with pytest.raises(WaitTimeout) as timeout:
        wait_for(Future(), 0.05, 'tracker select', clock)
    assert 'stood still' not in str(timeout.value) and 'the robot clock ran' in str(timeout.value)
