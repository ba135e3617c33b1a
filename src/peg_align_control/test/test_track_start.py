"""ros_adapters.RosVision reads only its own track's features: until a select, the tracker goes
on publishing its last track's state (LOST on every frame), up to the frame the new track starts
on, and the server's clock may lag those stamps. Fakes for the node and the select service, no
ROS graph."""

import time
from types import SimpleNamespace

import pytest

pytest.importorskip('rclpy')
from builtin_interfaces.msg import Time  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from peg_align_control import ros_adapters  # noqa: E402
from peg_align_control.clock_watch import CLOCK_STILL_S, ClockWatch  # noqa: E402
from peg_align_control.input_watch import InputWatch  # noqa: E402
from peg_align_interfaces.msg import FeaturePoint  # noqa: E402
from peg_align_interfaces.srv import SelectFeature  # noqa: E402

CLOCK_S = 100.0      # the server's clock: behind the frames, as under load
SELECT_FRAME_S = 100.5  # the frame the tracker started the new track on


class FakeNode:
    def __init__(self):
        self.on_feature = None

    def create_client(self, *args, **kwargs):
        return object()

    def create_subscription(self, msg_type, topic, callback, *args, **kwargs):
        if msg_type is FeaturePoint:  # (the self-mask's subscription is not exercised here)
            self.on_feature = callback

    def get_clock(self):
        return SimpleNamespace(now=lambda: SimpleNamespace(nanoseconds=int(CLOCK_S * 1e9)))


def feature(t, state, u=50.0, message=''):
    stamp = Time(sec=int(t), nanosec=int(round((t % 1) * 1e9)))
    return FeaturePoint(header=Header(stamp=stamp), u=u, v=40.0, quality=0.9, state=state, message=message)


def selected(monkeypatch, timeout_s, before=(), still_s=CLOCK_STILL_S):
    """A RosVision on a fake node whose track was just selected on the frame at SELECT_FRAME_S,
    the features `before` having come first, a stall being `still_s` of its clock standing
    still; (node, vision)."""
    node = FakeNode()
    clock = ClockWatch(lambda: ros_adapters.clock_s(node), still_s)
    vision = ros_adapters.RosVision(node, None, probe_frames=2, settle_frames=1, timeout_s=timeout_s,
                                    select_radius_px=10.0, watch=InputWatch(2.0, {}), clock=clock)
    for msg in before:
        node.on_feature(msg)
    started = feature(SELECT_FRAME_S, FeaturePoint.STATE_TRACKING)
    answer = SelectFeature.Response(success=True, feature=started)
    monkeypatch.setattr(ros_adapters, 'call_service', lambda *args, **kwargs: answer)
    assert vision.select(50.0, 40.0) == (50.0, 40.0)
    return node, vision


def test_the_last_tracks_lost_on_the_select_frame_does_not_end_the_new_goal(monkeypatch):
    lost = 'occluded for 4.0 s, longer than 4 s'
    node, vision = selected(monkeypatch, 1.0, before=(
        feature(SELECT_FRAME_S - 0.1, FeaturePoint.STATE_LOST, message=lost),
        feature(SELECT_FRAME_S, FeaturePoint.STATE_LOST, message=lost)))
    for k, u in enumerate((50.0, 51.0, 53.0), start=1):  # the new track's frames
        node.on_feature(feature(SELECT_FRAME_S + k / 30, FeaturePoint.STATE_TRACKING, u=u))
    assert vision.feature() == (52.0, 40.0)  # the settle frame skipped, the next two averaged
    assert vision.peek().state == 'tracking'
    # The new track's own LOST still ends the goal.
    node.on_feature(feature(SELECT_FRAME_S + 0.2, FeaturePoint.STATE_LOST, message='jumped 6 px'))
    with pytest.raises(ros_adapters.FeatureLost, match='jumped 6 px'):
        vision.feature()


def test_a_clock_gone_back_before_the_track_says_so(monkeypatch):
    node, vision = selected(monkeypatch, 0.2)
    monkeypatch.setattr(node, 'get_clock', lambda: SimpleNamespace(now=lambda: SimpleNamespace(
        nanoseconds=int(3.0 * 1e9))))  # a restarted simulator: its clock from zero again
    node.on_feature(feature(3.0, FeaturePoint.STATE_TRACKING))
    with pytest.raises(ros_adapters.WaitTimeout, match='back before the frame the track started on'):
        vision.feature()


def test_a_robot_that_stalls_part_way_through_a_feature_wait_is_named_as_the_cause(monkeypatch):
    """Two frames came, then the simulator stopped with its clock: the timeout says it stalled
    (before, only a wait whose clock never moved at all said so)."""
    node, vision = selected(monkeypatch, 1.0, still_s=0.3)  # of the 0.85 s it stands still
    began = time.monotonic()

    def robot_clock():  # ticks for 0.15 s, then stands still
        return SimpleNamespace(nanoseconds=int((SELECT_FRAME_S + min(time.monotonic() - began, 0.15)) * 1e9))

    monkeypatch.setattr(node, 'get_clock', lambda: SimpleNamespace(now=robot_clock))
    node.on_feature(feature(SELECT_FRAME_S + 0.05, FeaturePoint.STATE_TRACKING))
    node.on_feature(feature(SELECT_FRAME_S + 0.1, FeaturePoint.STATE_TRACKING))
    stalled = r'not enough tracked ones.*robot clock stood still for'
    with pytest.raises(ros_adapters.WaitTimeout, match=stalled):
        vision.feature()


def test_a_clock_that_keeps_moving_is_not_called_stalled(monkeypatch):
    node, vision = selected(monkeypatch, 0.4, still_s=0.2)
    began = time.monotonic()
    monkeypatch.setattr(node, 'get_clock', lambda: SimpleNamespace(now=lambda: SimpleNamespace(
        nanoseconds=int((SELECT_FRAME_S + time.monotonic() - began) * 1e9))))
    with pytest.raises(ros_adapters.WaitTimeout) as timeout:
        vision.feature()  # no frames at all, the clock running: the camera, not the robot
    assert 'stood still' not in str(timeout.value)
