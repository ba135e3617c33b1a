"""Unit tests of the feature/joint-angle join and the sweep intervals (no ROS)."""

import math

import numpy as np
import pytest

from peg_align_vision.image_ellipse import FitRefused
from peg_align_vision.sweep import JointAngleBuffer, OutsideSpan, SweepCollector, SweepError


def test_interpolates_and_refuses_outside_the_span():
    buf = JointAngleBuffer(horizon_s=10.0, max_gap_s=0.5)
    for t in np.arange(0.0, 2.01, 0.1):
        buf.add(float(t), 0.5 * t)
    assert buf.at(1.05) == pytest.approx(0.525)
    assert buf.at(0.0) == 0.0
    with pytest.raises(OutsideSpan, match='outside the buffered'):
        buf.at(2.2)
    with pytest.raises(OutsideSpan, match='outside the buffered'):
        buf.at(-0.1)
    buf.add(3.0, 1.5)  # a 1 s hole in the joint states: not bridged
    with pytest.raises(OutsideSpan, match='apart'):
        buf.at(2.5)
    with pytest.raises(ValueError, match='non-finite'):
        buf.add(3.1, math.nan)


def test_interpolates_the_short_way_across_a_wrapped_angle():
    buf = JointAngleBuffer(max_gap_s=2.0)
    buf.add(0.0, math.pi - 0.1)
    buf.add(1.0, -math.pi + 0.1)
    assert buf.at(0.5) == pytest.approx(math.pi)


def test_horizon_forgets_old_samples():
    buf = JointAngleBuffer(horizon_s=1.0)
    for t in range(5):
        buf.add(float(t), 0.0)
    assert buf.span() == (3.0, 4.0)


def sweep_samples(collector, times, theta_of_t):
    for t in times:
        collector.joints.add(t, theta_of_t(t))
        collector.add_feature(t, 50 + 10 * math.cos(theta_of_t(t)), 60 + 10 * math.sin(theta_of_t(t)))


def test_sweep_collects_only_inside_its_intervals():
    collector = SweepCollector(JointAngleBuffer())
    times = np.arange(0.0, 10.0, 0.1)
    sweep = collector.start(1.0)
    collector.joints.add(0.0, 0.0)
    collector.add_feature(0.5, 0.0, 0.0)  # before START (a frame in flight): ignored
    sweep_samples(collector, times[(times >= 1.0) & (times < 4.0)], lambda t: 0.2 * t)
    collector.pause(sweep.sweep_id, 3.95)
    for t in times[(times >= 4.0) & (times < 6.0)]:  # the probe: translation, not rotation
        collector.joints.add(t, 0.8)
        collector.add_feature(t, 500.0, 500.0)
    collector.resume(0, 6.0)
    sweep_samples(collector, times[(times >= 6.0) & (times < 9.0)], lambda t: 0.8 + 0.2 * (t - 6.0))
    # A feature newer than any joint state waits; at STOP it is dropped and counted.
    collector.add_feature(8.95, 1.0, 1.0)
    closed = collector.stop(sweep.sweep_id, 9.0)
    assert collector.sweep is None
    assert closed.n_dropped == 1 and closed.dropped['no joint state after the stamp'] == 1
    fit = closed.fit()
    assert fit.center == pytest.approx((50, 60)) and fit.rms_px == pytest.approx(0, abs=1e-9)
    assert len(closed.theta) == 60


def test_lost_features_and_old_stamps_are_counted():
    collector = SweepCollector(JointAngleBuffer(horizon_s=1.0))
    sweep = collector.start(0.0)
    for t in np.arange(0.0, 3.0, 0.1):
        collector.joints.add(float(t), 0.0)
    collector.add_feature(0.5, 1.0, 1.0)  # older than the 1 s buffer
    collector.add_feature(2.5, 1.0, 1.0, tracking=False)
    collector.add_feature(2.5, math.nan, 1.0)
    assert dict(sweep.dropped) == {'outside the joint-state span': 1, 'track lost': 1,
                                   'non-finite feature position': 1}
    with pytest.raises(FitRefused, match='at least 5'):
        collector.stop(0, 3.0).fit()


def test_commands_refused_with_reasons():
    collector = SweepCollector(JointAngleBuffer())
    with pytest.raises(SweepError, match='START first'):
        collector.pause(0, 1.0)
    first = collector.start(0.0)
    second = collector.start(1.0)  # START discards the open sweep
    assert second.sweep_id == first.sweep_id + 1
    with pytest.raises(SweepError, match='not the open sweep'):
        collector.stop(first.sweep_id, 2.0)
    with pytest.raises(SweepError, match='not paused'):
        collector.resume(0, 2.0)
    collector.pause(0, 2.0)
    with pytest.raises(SweepError, match='already paused'):
        collector.pause(0, 2.5)



def test_a_running_fit_leaves_the_sweep_open_and_collecting():
    collector = SweepCollector(JointAngleBuffer())
    sweep = collector.start(0.0)
    sweep_samples(collector, np.arange(0.0, 2.0, 0.1), lambda t: 0.2 * t)
    running = collector.open_sweep(sweep.sweep_id).fit()
    assert running.center == pytest.approx((50, 60)) and running.n_samples == 20
    sweep_samples(collector, np.arange(2.0, 4.0, 0.1), lambda t: 0.2 * t)
    assert collector.sweep is sweep and len(collector.stop(0, 4.0).theta) == 40
    with pytest.raises(SweepError, match='START first'):
        collector.open_sweep(0)
