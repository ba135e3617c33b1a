"""The operator's envelope (docs/design.md section 6.5): starts a user would choose, each with a
hazard the paper does not foresee.

The whole graph runs as real processes over DDS (the `graph` fixture in conftest.py). Each
scene is a concrete simulator parameter set, found with the simulator's ground truth
(`examine()` in benchmarks/bench_align.py: the target hole is at least 10 px inside the first
frame and clear of the peg's image, the start is in the workspace):

    behind-peg      the hole passes behind the peg's image during the first sweep turned the
                    default way (+theta6 from 0, a quarter turn: hidden from about 22 to 37 deg)
    over-border     the first sweep turned the default way carries the hole over the image
                    border (out from about 13 deg on); turned the other way it stays >= 22 px in
    workspace-edge  the start is 2 mm inside the workspace's +X face (x = 0.698 m), so a +X
                    probe move of 5 mm would leave the workspace
    beside-peg      on the realistic preset (read noise 3.4), the hole starts beside the peg's
                    image: a probe hides it, back at the probes' base the self-mask just learned
                    leaves it partly hidden, and no sweep side can turn from there
    axis-outside    a camera mount (tilted away from the peg, narrow field of view) whose axis
                    image lies about 43 px outside the image; the hole stays in view during a
                    first sweep turned the default way

The first four must align and insert; the last must end after one sweep with its own outcome.
Each scene needs a departure from the paper (docs/design.md section 6), without which the goal
ends FEATURE_LOST (ROBOT_REFUSED at the workspace edge): behind-peg and over-border sweeps
planned to stay in view, workspace-edge a probe made the other way (section 6.10), axis-outside
the axis image judged after the first sweep, and beside-peg a base hidden after the probes that
keeps its earlier measurement and a hole no sweep can turn from stepped clear of the peg's
image.
"""

import math

import pytest

from harness import align_action, call_service, goal_result, send_goal, sim_truth
from peg_align_interfaces.action import Align

SCENES = {
    'behind-peg': dict(seed=8540, camera_fov_rad=1.333, start_offset_xy=[0.028, -0.045], target_hole=4),
    'over-border': dict(seed=9533, camera_fov_rad=1.332, start_offset_xy=[-0.071, -0.062], target_hole=0),
    'workspace-edge': dict(seed=82, camera_fov_rad=1.535, start_offset_xy=[0.108, 0.0], target_hole=3),
    # one of bench_align's realistic draws: mount 4582, 82 deg, 52 mm start, hole 0
    'beside-peg': dict(presets=('realistic',), seed=4582, camera_fov_rad=1.4353455389372443,
                       start_offset_xy=[0.04121619617567047, -0.03250263861240715], target_hole=0,
                       noise_sigma=3.441859992395309, blur_sigma_px=0.5),
    'axis-outside': dict(seed=-1, camera_offset_m=0.07, camera_tilt_rad=-0.11, camera_roll_rad=0.18,
                         camera_fov_rad=0.954, start_offset_xy=[-0.05, 0.052], target_hole=1),
}
IMAGE_W, IMAGE_H = 256, 242  # puma_sim's default camera
CLICK_MARGIN_PX = 10.0


def start_and_send(graph, ros_node, scene, feedback=None):
    """Start the graph on the scene, click the target hole where the simulator shows it (as an
    operator would) and send the default goal; returns the goal's result."""
    params = SCENES[scene]
    graph(**params)
    hole = sim_truth(ros_node, params['target_hole']).holes[params['target_hole']]
    # The scene is the one described: the target is clickable in the first frame.
    assert hole.in_view and min(hole.u, IMAGE_W - 1 - hole.u, hole.v, IMAGE_H - 1 - hole.v) >= CLICK_MARGIN_PX
    handle = send_goal(ros_node, align_action(ros_node), feedback, feature_u=hole.u, feature_v=hole.v)
    assert handle.accepted
    return goal_result(ros_node, handle, 300.0).result


@pytest.mark.parametrize('scene', ['behind-peg', 'over-border', 'workspace-edge', 'beside-peg'])
def test_aligns_and_inserts_from_a_start_an_operator_would_choose(graph, ros_node, scene):
    feedback = []
    result = start_and_send(graph, ros_node, scene, lambda msg: feedback.append(msg.feedback))
    assert result.outcome == Align.Result.OUTCOME_ALIGNED and result.success, result.message
    end = sim_truth(ros_node, SCENES[scene]['target_hole'])
    assert end.lateral_error <= 0.2e-3, end.verdict
    assert end.inserted and not end.collided, end.verdict
    messages = [f.message for f in feedback]
    if scene == 'workspace-edge':  # a probe reversed (or a step clipped) at the edge, and said so
        assert any('workspace' in m for m in messages), messages


def test_a_mount_that_cannot_see_the_axis_image_ends_after_one_sweep(graph, ros_node):
    result = start_and_send(graph, ros_node, 'axis-outside')
    assert result.outcome == Align.Result.OUTCOME_AXIS_NOT_VISIBLE and not result.success, result.message
    assert 'mount' in result.message, result.message
    assert len(result.positions) <= 1


def test_the_tracker_follows_the_hole_behind_the_peg_and_picks_it_up_again(launch, ros_node):
    """The tracker alone, on the simulator's behind-peg scene, joint 6 turned through the part
    of the sweep where the hole is hidden: TRACKING, then OCCLUDED (not LOST), then TRACKING
    again on the same hole, with the peg's self-mask learned on the way."""
    from harness import move_to, spin_until, stamp_s, start_graph_nodes
    from peg_align_common import vision_names
    from peg_align_interfaces.msg import FeaturePoint
    from peg_align_interfaces.srv import SelectFeature

    params = SCENES['behind-peg']
    # Real time, not the suite's 2x: at 2x, in a fresh-clone CI run, the track is not always
    # picked up again (cause not found).
    overrides = [f'puma_sim_node.{k}={v}' for k, v in {'real_time_factor': 1.0, **params}.items()]
    start_graph_nodes(launch, overrides, camera_side_only=True)
    features = []
    ros_node.create_subscription(FeaturePoint, vision_names.FEATURE_TOPIC, features.append, 100)
    hole = sim_truth(ros_node, params['target_hole']).holes[params['target_hole']]
    select = ros_node.create_client(SelectFeature, vision_names.SELECT_SERVICE)
    assert select.wait_for_service(timeout_sec=10.0)
    assert spin_until(ros_node, lambda: call_service(ros_node, select, SelectFeature.Request(
        u=hole.u, v=hole.v), 10.0).success, timeout=30.0)
    tip = sim_truth(ros_node).peg_tip.position
    # hidden from about 22 to 37 deg of this turn (ground truth, see the module docstring)
    turned = move_to(ros_node, tip.x, tip.y, tip.z, math.radians(50.0), rate=0.5).result
    assert turned.success, turned.message
    stopped_s = stamp_s(sim_truth(ros_node).stamp)  # the last frames: the tracker's, from after the turn
    assert spin_until(ros_node, lambda: features and stamp_s(features[-1].header.stamp) >= stopped_s, 10.0)
    states = [f.state for f in features]
    runs = [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]
    assert runs == [FeaturePoint.STATE_TRACKING, FeaturePoint.STATE_OCCLUDED, FeaturePoint.STATE_TRACKING], (
        runs, [f.message for f in features if f.message][:5])
    end = sim_truth(ros_node, params['target_hole']).holes[params['target_hole']]
    assert math.hypot(features[-1].u - end.u, features[-1].v - end.v) < 0.5  # the same hole, measured
    assert math.isfinite(features[-1].mask_clearance_px)  # the peg's mask was learned on the way
