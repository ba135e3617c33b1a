"""ros_adapters.wait_on_clock: a move's time limit is judged on the robot's clock, which a
simulator may run far slower than the wall; a clock that stands still ends the wait. Fakes for
the future and the clock, no ROS graph."""

import threading
import time
from concurrent.futures import Future
from types import SimpleNamespace

import pytest

pytest.importorskip('rclpy')
from peg_align_control.protocols import WaitTimeout  # noqa: E402
from peg_align_control.ros_adapters import wait_on_clock  # noqa: E402


class ScaledClock:
    """A clock that runs at `rate` times the wall (0: stopped)."""

    def __init__(self, rate):
        self.rate, self.t0 = rate, time.monotonic()

    def now(self):
        return SimpleNamespace(nanoseconds=int((time.monotonic() - self.t0) * self.rate * 1e9))


def done_after(wall_s, value='moved'):
    future = Future()
    timer = threading.Timer(wall_s, future.set_result, (value,))
    timer.daemon = True
    timer.start()
    return future


def test_a_slow_clock_gives_a_slow_move_its_time():
    # 0.6 s of wall at a tenth of real time is 0.06 s of robot time: inside a 0.2 s limit.
    assert wait_on_clock(done_after(0.6), ScaledClock(0.1), 0.2, 5.0, 'move', poll_s=0.01) == 'moved'


def test_the_limit_is_robot_time():
    # 0.5 s of wall at ten times real time is 5 s of robot time: past a 1 s limit, which a
    # wall-clock limit would not be.
    start = time.monotonic()
    with pytest.raises(WaitTimeout, match='within 1 s of robot time'):
        wait_on_clock(done_after(0.5), ScaledClock(10.0), 1.0, 5.0, 'move', poll_s=0.01)
    assert time.monotonic() - start < 0.4


def test_a_stopped_clock_ends_the_wait():
    with pytest.raises(WaitTimeout, match='clock stood still for 0.3 s'):
        wait_on_clock(done_after(3.0), ScaledClock(0.0), 10.0, 0.3, 'move', poll_s=0.01)


def test_a_done_future_returns_at_once():
    future = Future()
    future.set_result(7)
    assert wait_on_clock(future, ScaledClock(0.0), 0.0, 0.0, 'move') == 7
