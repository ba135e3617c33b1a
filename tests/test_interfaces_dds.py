"""An Align goal and an ImageEllipse cross DDS between two separate processes."""

import sys
from pathlib import Path

from rclpy.action import ActionClient

from harness import goal_result, spin_until, wait_future
from peg_align_interfaces.action import Align
from peg_align_interfaces.msg import ImageEllipse

PEER = Path(__file__).parent / 'helpers' / 'interfaces_peer.py'


def test_align_goal_and_image_ellipse_cross_processes(launch, ros_node):
    peer = launch(None, 'interfaces_peer', command=[sys.executable, str(PEER)])
    peer.wait_for_output('peer ready', timeout=30)
    ellipses = []
    ros_node.create_subscription(ImageEllipse, '/interfaces_test/ellipse', ellipses.append, 10)
    client = ActionClient(ros_node, Align, '/interfaces_test/align')
    assert spin_until(ros_node, lambda: client.server_is_ready()
                      and ros_node.count_publishers('/interfaces_test/ellipse') > 0, 20), peer.output()

    goal = Align.Goal(feature_u=101.5, feature_v=77.25, size_tolerance_px2=0.5)
    handle = wait_future(ros_node, client.send_goal_async(goal), 10)
    assert handle.accepted
    result = goal_result(ros_node, handle, 10).result
    assert (result.final_x, result.final_y, result.message) == (101.5, 77.25, 'echo')
    assert list(result.positions[0].jacobian) == [1.0, 2.0, 3.0, 4.0]
    assert result.positions[0].x == goal.probe_step  # the default travelled with the goal

    assert spin_until(ros_node, lambda: ellipses, 10)
    msg = ellipses[0]
    assert (msg.sweep_id, msg.center_u, msg.center_v, msg.size_px2) == (7, 101.5, 77.25, 1.0)
    assert list(msg.sample_theta) == [0.0, goal.sweep_angle]
    client.destroy()
    assert peer.stop() == 0  # SIGINT ends the peer cleanly
