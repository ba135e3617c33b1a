"""InputWatch: a stream that brings nothing new for max_age_s, on the robot's clock and the wall
clock both, is stale; one that is only late (its stamps far behind, but advancing) is not."""

import pytest

from peg_align_control.input_watch import InputWatch
from peg_align_control.protocols import Outcome, StaleInput

DESCRIBE = {'joints': 'no joint_6 on /joint_states', 'features': 'no feature on /tracker/feature'}


class Wall:
    """A wall clock the test moves."""

    def __init__(self, t=1000.0):
        self.t = t

    def __call__(self):
        return self.t


def watch_with(max_age_s=1.0):
    wall = Wall()
    return InputWatch(max_age_s, DESCRIBE, wall=wall), wall


def test_a_stream_that_stopped_is_stale_and_the_message_says_what_was_measured():
    watch, wall = watch_with()
    watch.arm('joints', 10.0)
    watch.note('joints', 10.4, 10.5)  # stamped 10.4, arrived at 10.5
    wall.t += 0.9
    watch.check(11.4)  # 0.9 s of silence on both clocks: fine
    wall.t += 0.2
    with pytest.raises(StaleInput) as err:
        watch.check(11.6)
    assert err.value.outcome == Outcome.STALE_INPUT
    assert str(err.value) == ('stale input: no joint_6 on /joint_states: nothing new for 1.1 s of the robot '
                              'clock and 1.1 s of wall time (max_input_age_s 1 on both); the newest, '
                              'stamped 10.400 s, came 0.10 s after its stamp')


def test_a_late_stream_that_still_advances_is_not_stale():
    # A busy pipeline (a loaded CI machine): every feature 2.1 s behind the robot's clock, but coming.
    watch, wall = watch_with(max_age_s=2.0)
    watch.arm('features', 100.0)
    for k in range(1, 200):
        now = 100.0 + k / 30
        wall.t += 1 / 60  # real-time factor 2
        watch.note('features', now - 2.1, now)
        watch.check(now)
    assert watch.worst_lag_s('features') == pytest.approx(2.1)
    assert watch.lags() == 'features 2.10 s'


def test_the_same_stamp_again_is_no_advance():
    watch, wall = watch_with()
    watch.arm('features', 0.0)
    for k in range(1, 30):  # a sender repeating its last message
        wall.t += 0.1
        watch.note('features', 0.05, 0.1 * k)
    with pytest.raises(StaleInput, match='nothing new for 2.8 s'):
        watch.check(2.9)


def joints_silent_for(wall_s, robot_t):
    """A watch armed on the joints at robot time 0 that hears nothing while wall_s of wall time
    pass, then is checked at robot time robot_t (not stale yet); the watch and its wall clock."""
    watch, wall = watch_with()
    watch.arm('joints', 0.0)
    wall.t += wall_s
    watch.check(robot_t)
    return watch, wall


def test_the_robot_clock_alone_is_not_enough_at_a_high_real_time_factor():
    # At 10x real time, 1 s of the robot's clock is 0.1 s of wall: a busy computer may take longer
    # than that to deliver the next message.
    watch, wall = joints_silent_for(0.3, 3.0)
    wall.t += 0.8
    with pytest.raises(StaleInput, match='nothing new for 11.0 s of the robot clock and 1.1 s of wall time'):
        watch.check(11.0)


def test_the_wall_clock_alone_is_not_enough_with_a_slow_robot():
    # A simulator at a tenth of real time: 5 s of wall is half a second of its time.
    watch, _ = joints_silent_for(5.0, 0.5)
    with pytest.raises(StaleInput, match='nothing came since the goal began watching it'):
        watch.check(1.2)


def test_a_stalled_clock_is_not_stale_input():
    watch, wall = watch_with()
    watch.arm('joints', 5.0)
    watch.note('joints', 5.0, 5.0)
    for _ in range(3):
        wall.t += 10.0
        watch.check(5.5)  # the robot's clock stands still: no silence accrues on it, however long the wall


def test_only_armed_streams_count_and_arming_starts_the_silence_afresh():
    watch, wall = watch_with()
    watch.note('features', 1.0, 1.0)
    wall.t += 60.0
    watch.check(50.0)  # not armed: a tracker with no track publishes nothing, rightly
    watch.arm('features', 50.0)
    wall.t += 0.9
    watch.check(50.9)  # nothing since arming, but armed only 0.9 s ago
    wall.t += 0.3
    with pytest.raises(StaleInput, match='no feature'):
        watch.check(51.2)
    watch.disarm()
    wall.t += 60.0
    watch.check(99.0)


def test_a_fault_reported_by_the_sender_is_stale_at_once_until_cleared_or_rearmed():
    watch, _ = watch_with(max_age_s=10.0)
    watch.arm('features', 0.0)
    watch.note('features', 0.1, 0.1)
    watch.fault('features', 'the camera froze: 3 identical frames')
    with pytest.raises(StaleInput, match='the camera froze: 3 identical frames'):
        watch.check(0.2)
    watch.fault('features', None)  # the images change again
    watch.check(0.3)
    watch.fault('features', 'frozen')
    watch.arm('features', 1.0)  # a new goal: an old fault does not carry over
    watch.check(1.1)


def test_a_restarted_robot_clock_is_an_advance():
    # A restarted simulator's clock starts again at 0: its new stamps are new data.
    watch, wall = watch_with()
    watch.arm('joints', 500.0)
    watch.note('joints', 500.0, 500.0)
    wall.t += 0.5
    watch.note('joints', 0.1, 0.1)
    wall.t += 0.8
    watch.check(1.0)  # 0.9 s of the new clock, 0.8 s of wall since the last advance


def test_a_check_of_some_streams_ignores_the_others():
    watch, wall = watch_with()
    watch.arm('joints', 0.0)
    watch.arm('features', 0.0)
    wall.t += 1.5
    watch.note('joints', 1.4, 1.5)
    watch.fault('features', 'frozen')
    watch.check(1.5, ('joints',))  # the robot's own streams are fine
    with pytest.raises(StaleInput, match='frozen'):
        watch.check(1.5)
