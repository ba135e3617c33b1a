"""InputWatch: a stream silent, lagging or frozen while the robot's clock runs is stale."""

import pytest

from peg_align_control.input_watch import InputWatch
from peg_align_control.protocols import Outcome, StaleInput

DESCRIBE = {'joints': 'no joint_6 on /joint_states', 'features': 'no feature on /tracker/feature'}


def test_an_armed_stream_older_than_max_age_is_stale_and_named():
    watch = InputWatch(1.0, DESCRIBE)
    watch.arm('joints', 10.0)
    watch.note('joints', 10.5)
    watch.check(11.4)  # 0.9 s behind: fine
    with pytest.raises(StaleInput, match=r'no joint_6 on /joint_states: the newest is 1\.1 s behind') as err:
        watch.check(11.6)
    assert err.value.outcome == Outcome.STALE_INPUT


def test_only_armed_streams_count_and_arming_starts_the_age_afresh():
    watch = InputWatch(1.0, DESCRIBE)
    watch.note('features', 1.0)
    watch.check(50.0)  # not armed: a tracker with no track publishes nothing, rightly
    watch.arm('features', 50.0)
    watch.check(50.9)  # nothing since arming, but armed only 0.9 s ago
    with pytest.raises(StaleInput, match='no feature'):
        watch.check(51.2)
    watch.disarm()
    watch.check(99.0)


def test_a_stalled_clock_is_not_stale_input():
    watch = InputWatch(1.0, DESCRIBE)
    watch.arm('joints', 5.0)
    watch.note('joints', 5.0)
    for _ in range(3):
        watch.check(5.5)  # the robot's clock stands still: no age accrues, however long the wall wait


def test_a_fault_reported_by_the_sender_is_stale_at_once_until_cleared_or_rearmed():
    watch = InputWatch(10.0, DESCRIBE)
    watch.arm('features', 0.0)
    watch.note('features', 0.1)
    watch.fault('features', 'the camera froze: 3 identical frames')
    with pytest.raises(StaleInput, match='the camera froze: 3 identical frames'):
        watch.check(0.2)
    watch.fault('features', None)  # the images change again
    watch.check(0.3)
    watch.fault('features', 'frozen')
    watch.arm('features', 1.0)  # a new goal: an old fault does not carry over
    watch.check(1.1)


def test_arming_forgets_a_newest_stamp_from_before_a_clock_restart():
    # A restarted simulator's clock starts again at 0: the old run's stamps must not hide a
    # stream that stopped in the new one.
    watch = InputWatch(1.0, DESCRIBE)
    watch.note('joints', 500.0)
    watch.arm('joints', 3.0)
    with pytest.raises(StaleInput, match='no joint_6'):
        watch.check(4.5)


def test_a_check_of_some_streams_ignores_the_others():
    watch = InputWatch(1.0, DESCRIBE)
    watch.arm('joints', 0.0)
    watch.arm('features', 0.0)
    watch.note('joints', 0.9)
    watch.fault('features', 'frozen')
    watch.check(1.5, ('joints',))  # the robot's own streams are fine
    with pytest.raises(StaleInput, match='frozen'):
        watch.check(1.5)
