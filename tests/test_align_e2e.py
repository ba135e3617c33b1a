"""End to end: the whole graph as real processes over DDS, driven through the /align action.

Each scenario starts puma_sim_node, tracker_node, ellipse_fitter_node and align_server with the
product's own configuration (config/align_demo.yaml through the launcher's loader), clicks the
target hole where the simulator says it is (as an operator would), aligns and inserts, then asks
the simulator's ground truth (evaluation only) for the lateral error and the insertion verdict.
A second group checks the server's contract: bad goals rejected, one goal at a time, cancel.
"""

import math

import pytest
from action_msgs.msg import GoalStatus
from rclpy.qos import DurabilityPolicy, QoSProfile

from harness import align_action, send_goal, sim_truth, spin_until, wait_future
from peg_align_control import names
from peg_align_interfaces.action import Align
from peg_align_interfaces.msg import AlignResult


@pytest.mark.parametrize('seed, target_hole, encoding', [(-1, 0, 'mono8'), (0, 1, 'mono8'), (2, 2, 'rgb8'),
                                                          (3, 3, 'mono8')],
                         ids=['default', 'seed0-hole1', 'seed2-hole2-rgb8', 'seed3-hole3'])
def test_aligns_and_inserts(graph, ros_node, seed, target_hole, encoding):
    # One scene with a colour camera's encoding: the tracker converts it to grey.
    graph(seed=seed, target_hole=target_hole, image_encoding=encoding)
    start = sim_truth(ros_node, target_hole)
    hole = start.holes[target_hole]
    assert start.lateral_error == pytest.approx(0.1, abs=0.002)  # the paper's ~100 mm start
    client = align_action(ros_node)
    handle = send_goal(ros_node, client, feature_u=hole.u, feature_v=hole.v)
    assert handle.accepted
    result = wait_future(ros_node, handle.get_result_async(), 240.0).result
    published = []  # subscribed after the fact: the result topic is latched
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    ros_node.create_subscription(AlignResult, names.RESULT_TOPIC, published.append, latched)
    assert spin_until(ros_node, lambda: published, timeout=5.0)
    # The same result, on the topic bags record, in a message type of its own (rosidl's Python
    # package does not export Align_Result, so `ros2 topic echo` could not resolve that one);
    # compared as text: unmeasured fields are NaN.
    fields = AlignResult.get_fields_and_field_types()
    assert fields.keys() == Align.Result.get_fields_and_field_types().keys()
    assert all(str(getattr(published[-1], f)) == str(getattr(result, f)) for f in fields)
    assert result.outcome == Align.Result.OUTCOME_ALIGNED and result.success, result.message
    assert 1 <= len(result.positions) <= 6
    assert result.positions[0].size_px2 > 1e4 and result.final_size_px2 <= 1.0
    end = sim_truth(ros_node, target_hole)
    assert end.lateral_error <= 0.5e-3, end.verdict
    assert end.inserted and not end.collided, end.verdict


def test_bad_goals_are_rejected_and_one_goal_runs_at_a_time_and_cancel_stops(graph, ros_node):
    graph()
    hole = sim_truth(ros_node, 0).holes[0]
    client = align_action(ros_node)
    good = dict(feature_u=hole.u, feature_v=hole.v)
    for bad in (dict(feature_u=300.0, feature_v=50.0), dict(feature_u=math.nan, feature_v=hole.v),
                dict(good, sweep_angle=0.0), dict(good, sweep_angle=7.0), dict(good, size_tolerance_px2=0.0),
                dict(good, probe_step=-0.005), dict(feature_u=hole.u + 40.0, feature_v=hole.v + 30.0)):
        assert not send_goal(ros_node, client, **bad).accepted, bad

    phases = []
    running = send_goal(ros_node, client, lambda msg: phases.append(msg.feedback.phase), **good)
    assert running.accepted
    assert not send_goal(ros_node, client, **good).accepted  # one goal at a time
    assert spin_until(ros_node, lambda: Align.Feedback.PHASE_SWEEPING in phases, 60.0)
    # planned sweeps: the probes come first, at the sweep's start angle
    assert phases[:3] == [Align.Feedback.PHASE_SELECTING, Align.Feedback.PHASE_PROBING,
                          Align.Feedback.PHASE_SWEEPING]
    wait_future(ros_node, running.cancel_goal_async(), 10.0)
    result = wait_future(ros_node, running.get_result_async(), 30.0)
    assert result.status == GoalStatus.STATUS_CANCELED
    assert result.result.outcome == Align.Result.OUTCOME_CANCELED
    stopped = sim_truth(ros_node, 0).peg_tip.position
    spin_until(ros_node, lambda: False, 1.0)
    assert sim_truth(ros_node, 0).peg_tip.position == stopped  # the arm stays where it stopped

    # after a cancel the server takes a new goal (the hole has moved in the image meanwhile)
    hole = sim_truth(ros_node, 0).holes[0]
    again = send_goal(ros_node, client, feature_u=hole.u, feature_v=hole.v, max_positions=1, insert=False)
    assert again.accepted
    wait_future(ros_node, again.cancel_goal_async(), 10.0)
    wait_future(ros_node, again.get_result_async(), 30.0)


def test_a_simulator_slower_than_real_time_does_not_time_out_its_moves(graph, ros_node):
    # A quarter-turn sweep at 0.5 rad/s is 3.1 s of robot time, 12.6 s of wall time at a quarter
    # of real time: more than twice its duration plus timeout_s on the wall. The server judges a
    # move's duration on the robot's clock, so the sweep completes and the loop goes on.
    graph(real_time_factor=0.25, server={'timeout_s': 2.0})
    hole = sim_truth(ros_node, 0).holes[0]
    feedback = []
    handle = send_goal(ros_node, align_action(ros_node), lambda m: feedback.append(m.feedback),
                       feature_u=hole.u, feature_v=hole.v)
    assert handle.accepted
    result = handle.get_result_async()
    swept = (Align.Feedback.PHASE_FITTING, Align.Feedback.PHASE_STEPPING)
    assert spin_until(ros_node, lambda: result.done() or any(f.phase in swept for f in feedback), 90.0)
    assert not result.done(), result.result().result.message
    wait_future(ros_node, handle.cancel_goal_async(), 10.0)
    assert wait_future(ros_node, result, 30.0).result.outcome == Align.Result.OUTCOME_CANCELED
