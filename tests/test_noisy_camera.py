"""A noisy camera: the whole graph aligns and inserts at read noise 6 on both presets.

In dim light a small camera's read noise reaches 6-8 grey levels. The operator clicks the
target hole where it plainly shows; the tracker must list it (the server checks the click
against the tracker's candidates), must not take the noise of a still scene for motion (its
self-mask, learned from motion, would then cover the still scene and hide the hole), and must
track it through the sweeps, probes and steps. Real node processes over DDS, the product's
own configuration; the scenes are one of bench_align's draws (one where noise can keep the
clicked hole off the tracker's candidates) and the realistic preset's default mount (`launcher
--preset realistic`: a textured block and table under a fixed light, a lens with barrel
distortion and vignetting, motion blur over a 10 ms exposure, shot noise on top of the read
noise).
"""

import numpy as np
import pytest

from harness import align_action, goal_result, send_goal, sim_truth, spin_until
from peg_align_control.protocols import Outcome
from peg_align_interfaces.action import Align

MAX_ERROR_M = 0.2e-3
SCENES = {
    # bench_align's draw: mount 207, 80 deg, 86 mm start, hole 0
    'plain-mount207': ((), dict(seed=207, camera_fov_rad=1.3917755038052706, target_hole=0,
                                start_offset_xy='[0.08575466511301887, 0.0020494669838249523]',
                                noise_sigma=6.0, blur_sigma_px=0.3)),
    'realistic-default': (('realistic',), dict(noise_sigma=6.0, blur_sigma_px=0.8)),
}


@pytest.mark.parametrize('scene', list(SCENES))
def test_a_plainly_visible_hole_in_a_noisy_camera_is_aligned_and_inserted(graph, ros_node, scene):
    presets, sim = SCENES[scene]
    graph(presets=presets, **sim)
    if 'realistic' in presets:
        assert_textured(ros_node)
    truth = sim_truth(ros_node)
    hole = truth.holes[truth.target_hole]
    assert hole.in_view
    handle = send_goal(ros_node, align_action(ros_node), feature_u=hole.u, feature_v=hole.v)
    assert handle.accepted, 'the click on a plainly visible hole was refused (see align_server\'s log)'
    result = goal_result(ros_node, handle, 600.0).result
    assert result.outcome == Align.Result.OUTCOME_ALIGNED, f'{Outcome(result.outcome).name}: {result.message}'
    end = sim_truth(ros_node, truth.target_hole)
    assert end.lateral_error <= MAX_ERROR_M, end.verdict
    assert end.inserted and not end.collided, end.verdict


def assert_textured(ros_node):
    """The realistic preset's frame is not the plain scene: the table is drawn (no white
    background) and textured."""
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    from puma_sim import names as sim_names

    frames = []
    ros_node.create_subscription(Image, sim_names.IMAGE_TOPIC, frames.append, qos_profile_sensor_data)
    assert spin_until(ros_node, lambda: len(frames) >= 2, 20)
    image = np.frombuffer(bytes(frames[-1].data), np.uint8).reshape(frames[-1].height, frames[-1].width)
    assert np.percentile(image, 95) < 200 and image.std() > 10
