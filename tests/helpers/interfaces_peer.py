"""A second process for the DDS test: answers an Align goal by publishing an ImageEllipse built
from the goal and returning a result that echoes it. Not a product node."""

import sys

from rclpy.action import ActionServer
from rclpy.node import Node

from peg_align_common.node_support import run_node
from peg_align_interfaces.action import Align
from peg_align_interfaces.msg import ImageEllipse, PositionRecord

ACTION = '/interfaces_test/align'
TOPIC = '/interfaces_test/ellipse'


class Peer(Node):
    def __init__(self):
        super().__init__('interfaces_peer')
        self.pub = self.create_publisher(ImageEllipse, TOPIC, 10)
        self.server = ActionServer(self, Align, ACTION, self.execute)
        self.get_logger().info('peer ready')

    def execute(self, goal_handle):
        goal = goal_handle.request
        self.pub.publish(ImageEllipse(
            sweep_id=7, valid=True, center_u=goal.feature_u, center_v=goal.feature_v,
            size_px2=goal.size_tolerance_px2 * 2, sample_theta=[0.0, goal.sweep_angle]))
        goal_handle.succeed()
        row = PositionRecord(position=1, x=goal.probe_step, jacobian=[1.0, 2.0, 3.0, 4.0])
        return Align.Result(success=True, outcome=Align.Result.OUTCOME_ALIGNED, message='echo',
                            final_x=goal.feature_u, final_y=goal.feature_v, positions=[row])


def main():
    sys.exit(run_node(Peer))


if __name__ == '__main__':
    main()
