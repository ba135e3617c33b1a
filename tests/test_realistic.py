"""The realistic preset (issue 10): the product on a scene and camera as hard as a real cell's.

The whole graph runs as real processes over DDS with `launcher --preset realistic`'s
configuration (the `graph` fixture): a textured block and table under a fixed light, a lens
with barrel distortion and vignetting, motion blur over a 10 ms exposure, shot and read
noise. The operator clicks the target hole where the simulator shows it.
"""

import numpy as np

from harness import align_action, goal_result, send_goal, sim_truth, spin_until
from peg_align_interfaces.action import Align


def test_the_realistic_camera_aligns_and_inserts(graph, ros_node):
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    from puma_sim import names as sim_names

    graph(presets=['realistic'])
    frames = []
    ros_node.create_subscription(Image, sim_names.IMAGE_TOPIC, frames.append, qos_profile_sensor_data)
    assert spin_until(ros_node, lambda: len(frames) >= 2, 20)
    image = np.frombuffer(bytes(frames[-1].data), np.uint8).reshape(frames[-1].height, frames[-1].width)
    # Not the plain scene: the table is drawn (no white background) and textured.
    assert np.percentile(image, 95) < 200 and image.std() > 10
    target = 0  # the default scene's target_hole
    hole = sim_truth(ros_node, target).holes[target]
    feedback = []
    handle = send_goal(ros_node, align_action(ros_node), lambda m: feedback.append(m.feedback),
                       feature_u=hole.u, feature_v=hole.v)
    assert handle.accepted
    result = goal_result(ros_node, handle, 300.0).result
    assert result.outcome == Align.Result.OUTCOME_ALIGNED and result.success, result.message
    end = sim_truth(ros_node, target)
    assert end.lateral_error <= 0.2e-3, end.verdict
    assert end.inserted and not end.collided, end.verdict
