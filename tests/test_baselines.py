"""The baselines of benchmarks/bench_versus.py, without ROS: the simulator's camera
bump and chessboard, the calibrated pipeline (A) and the taught Broyden servo (B).

The calibration runs on frames rendered by SimWorld from the poses bench_versus.py sends the
robot to, and is judged against the simulator's mount (ground truth, evaluation only).
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'benchmarks'))

import calibrated_pipeline as cal  # noqa: E402
import taught_servo  # noqa: E402
import versus_plan as plan  # noqa: E402

from peg_align_vision.tracker import detect, nearest  # noqa: E402
from puma_sim import camera, presets  # noqa: E402
from puma_sim.params import SimParams  # noqa: E402
from puma_sim.world import SimWorld  # noqa: E402

# bench_versus's first scene: mount 348, 89 deg field of view, start 101 mm from hole 0 at 162 deg
SCENE = dict(seed=348, camera_fov_rad=math.radians(89.0),
             start_offset_xy=[0.101 * math.cos(math.radians(162.0)), 0.101 * math.sin(math.radians(162.0))])
PATTERN = plan.BOARD.inner_corners
OBJECT = cal.board_points(PATTERN, plan.BOARD.square_m)


@pytest.fixture
def world():
    w = SimWorld(SimParams(**SCENE))
    yield w
    w.close()


def _show_board(world, xyz, rpy):
    world.update(world.params.with_updates(calibration_target=True, calibration_target_xyz_m=list(xyz),
                                           calibration_target_rpy_rad=list(rpy)))


def _corners_truth(world, xyz, rpy):
    T = camera.pose_matrix(rpy, xyz)
    u, v, _ = world.project((T[:3, :3] @ OBJECT.T).T + T[:3, 3])
    return np.column_stack([u, v])


def _hole_pixel(world):
    hole = world.hole_truth()[world.params.target_hole]
    found, distance = nearest(detect(world.render()), hole.u, hole.v)
    assert found is not None and distance < 1.0
    return (found.u, found.v), hole


# --- the simulator: camera bump and chessboard ------------------------------------------------

def test_a_bump_turns_and_shifts_the_camera_in_its_optical_frame(world):
    mount = world.truth().camera_mount
    (u0, v0), _ = _hole_pixel(world)
    rpy, xyz = [0.0, 0.02, 0.0], [0.0, 0.0, 0.0]
    world.update(world.params.with_updates(camera_bump_rpy_rad=rpy, camera_bump_xyz_m=xyz))
    expected = mount @ camera.bump_transform(rpy, xyz)
    np.testing.assert_allclose(world.truth().camera_mount, expected, atol=1e-12)
    (u1, v1), hole = _hole_pixel(world)
    # A pitch (about the optical y axis) of 0.02 rad moves the image by about f * 0.02 towards -u
    # (more away from the image's centre).
    assert 0.8 < (u0 - u1) / (world.intrinsics.focal_px * 0.02) < 1.6 and abs(v1 - v0) < 1.0
    assert math.hypot(u1 - hole.u, v1 - hole.v) < 0.3  # the frame shows what the truth says
    world.update(world.params.with_updates(camera_bump_rpy_rad=[0.0] * 3))
    np.testing.assert_allclose(world.truth().camera_mount, mount, atol=1e-12)
    # The probe is modelled up to the camera's plane: a knock moves that, and undoing it restores it.
    top = world.probe_top_m
    world.update(world.params.with_updates(camera_bump_rpy_rad=[0.0, -0.3, 0.0],
                                           camera_bump_xyz_m=[0.02, 0.0, 0.0]))
    assert world.probe_top_m != top
    world.update(world.params.with_updates(camera_bump_rpy_rad=[0.0] * 3, camera_bump_xyz_m=[0.0] * 3))
    assert world.probe_top_m == top


@pytest.mark.parametrize('values, reason', [
    (dict(camera_bump_rpy_rad=[0.0, 0.0, 0.51]), 'more than 0.5 rad'),
    (dict(camera_bump_xyz_m=[0.03, 0.03, 0.03]), 'more than 0.05 m'),
    (dict(camera_bump_xyz_m=[0.0, math.inf, 0.0]), 'must be finite'),
    (dict(camera_bump_rpy_rad=[0.0, 0.0]), 'must have 3 values'),
    (dict(calibration_target_xyz_m=[0.5, 0.0]), 'must have 3 values'),
])
def test_bad_bumps_and_boards_are_refused(values, reason):
    problems = SimParams(**values).problems()
    assert any(reason in p for p in problems), problems


@pytest.mark.parametrize('preset', ['plain', 'realistic'])
def test_the_chessboard_is_found_in_its_own_order(preset):
    """Corners within a fraction of a pixel of the truth, in the board's order, whichever way
    round the board lies (OpenCV may list them from any end)."""
    w = SimWorld(SimParams(**SCENE, **(presets.preset_parameters(preset) if preset != 'plain' else {})))
    try:
        surface = w.geometry.block_top_z
        xyz = [*w.params.block_center_xy, surface + plan.BOARD.thickness_m]
        pose = plan.aim_clear(w, camera.pose_matrix([0, 0, 0], xyz), 0.18, 0.0)
        assert pose is not None
        errors = []
        for yaw in (0.0, math.pi / 2 + 0.3, math.pi, -2.5):
            _show_board(w, xyz, [0.0, 0.0, yaw])
            w.set_joints(w.tool_down_joints(pose.x, pose.y, pose.z, pose.theta6))
            corners = cal.detect_board(w.render(), PATTERN)
            assert corners is not None, yaw
            errors.append(np.max(np.hypot(*(corners - _corners_truth(w, xyz, [0.0, 0.0, yaw])).T)))
        assert max(errors) < 1.0, errors
    finally:
        w.close()


# --- baseline A -------------------------------------------------------------------------------

def test_the_calibrated_pipeline_is_accurate_until_the_camera_is_bumped(world):
    """Intrinsics, then the hand-eye from tool-down poses: OpenCV's rotation-first methods are
    degenerate there (every turn is about the vertical), the tool-down solution is not; with it
    the hole back-projects to within half a millimetre, and a knock of about a degree and a
    millimetre moves that by more than twice the peg's clearance."""
    surface = world.geometry.block_top_z
    pose, placements = plan.intrinsics_views(world, surface)
    assert pose is not None and len(placements) >= 10
    views = []
    for xyz, rpy in placements:
        _show_board(world, xyz, rpy)
        world.set_joints(world.tool_down_joints(pose.x, pose.y, pose.z, pose.theta6))
        corners = cal.detect_board(world.render(), PATTERN)
        if corners is not None:
            views.append(corners)
    board_xyz = [*world.params.block_center_xy, surface + plan.BOARD.thickness_m]
    _show_board(world, board_xyz, [0.0, 0.0, 0.0])
    tool_poses, he_views = [], []
    for p in plan.hand_eye_poses(world, board_xyz):
        world.set_joints(world.tool_down_joints(p.x, p.y, p.z, p.theta6))
        corners = cal.detect_board(world.render(), PATTERN)
        if corners is not None:
            he_views.append(corners)
            tool_poses.append(world.tip_pose())
    assert len(views) >= 10 and len(he_views) >= 8
    size = (world.params.image_width, world.params.image_height)
    intr = cal.calibrate_intrinsics(views + he_views, OBJECT, size)
    assert intr.rms_px < 0.4
    assert abs(intr.K[0, 0] / world.intrinsics.focal_px - 1.0) < 0.01
    boards = [cal.board_pose(c, OBJECT, intr) for c in he_views]
    candidates = {c.method: c for c in cal.calibrate_hand_eye(tool_poses, boards, he_views, OBJECT, intr,
                                                             board_xyz[2])}
    assert candidates['Tsai'].spread_mm > 10.0  # degenerate: the board "moves" by centimetres
    chosen = cal.choose_hand_eye(list(candidates.values()))
    assert chosen.method == cal.TOOL_DOWN and chosen.spread_mm < 0.5
    X_true = np.linalg.inv(world.tip_pose()) @ world.camera_pose()
    X = chosen.T_tool_cam
    assert np.degrees(np.linalg.norm(Rotation.from_matrix(X[:3, :3] @ X_true[:3, :3].T).as_rotvec())) < 1.0
    assert np.linalg.norm(X[:3, 3] - X_true[:3, 3]) < 2e-3

    world.update(world.params.with_updates(calibration_target=False))
    world.set_joints(world.start_joints())
    (u, v), hole = _hole_pixel(world)
    xy = cal.back_project(u, v, intr, world.tip_pose() @ X, surface)
    assert math.hypot(xy[0] - hole.x, xy[1] - hole.y) < 0.5e-3
    world.update(world.params.with_updates(camera_bump_rpy_rad=[0.02, 0.0, 0.0],
                                           camera_bump_xyz_m=[0.0, 0.001, 0.0]))
    (u, v), hole = _hole_pixel(world)
    xy = cal.back_project(u, v, intr, world.tip_pose() @ X, surface)
    assert math.hypot(xy[0] - hole.x, xy[1] - hole.y) > 1e-3  # twice the peg's 0.5 mm clearance


def test_the_pipeline_knows_the_board_the_simulator_draws():
    np.testing.assert_array_equal(OBJECT, plan.BOARD.corner_points())


def test_back_projection_meets_the_plane():
    K = np.array([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]])
    intr = cal.Intrinsics(K, np.zeros(5), 0.0, 0)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down
    T[:3, 3] = (0.5, 0.1, 0.3)
    np.testing.assert_allclose(cal.back_project(60.0, 40.0, intr, T, 0.1), (0.52, 0.1), atol=1e-12)
    with pytest.raises(ValueError, match='behind the camera'):
        cal.back_project(60.0, 40.0, intr, T, 0.5)


# --- baseline B -------------------------------------------------------------------------------

HOLE = np.array([0.03, -0.02, -0.15])


def _pinhole(tool_xy, hole=HOLE, f=150.0, tilt=0.3):
    """The hole's pixel for a camera translated with the tool (tilted, so the map is not linear)."""
    R = Rotation.from_rotvec([tilt, 0.1, 0.2]).as_matrix()
    p = R.T @ (hole - np.array([tool_xy[0], tool_xy[1], 0.0]))
    return f * p[:2] / -p[2] + 128.0


def test_the_taught_servo_converges_with_broyden_updates():
    target = _pinhole((0.03, -0.02))  # taught with the tool over the hole
    servo = taught_servo.BroydenServo(target, taught_servo.ServoSettings(tolerance_px=0.05))
    x = np.array([-0.05, 0.06])
    now = _pinhole(x)
    h = servo.settings.probe_step_m
    servo.probe_jacobian(now, _pinhole(x + (h, 0)), _pinhole(x + (0, h)))
    steps = 0
    while (step := servo.step(now)) is not None:
        predicted_error = np.linalg.norm(now + servo.J @ step - _pinhole(x + step))
        x = x + step
        servo.broyden_update(step, _pinhole(x) - now)
        assert np.allclose(now + servo.J @ step, _pinhole(x))  # the update explains the step exactly
        now = _pinhole(x)
        steps += 1
        assert steps <= 12, 'no convergence'
    assert predicted_error < 1.0  # the last steps were predicted well: J is right near the target
    np.testing.assert_allclose(x, (0.03, -0.02), atol=2e-4)


def test_the_taught_servo_refuses_a_singular_jacobian():
    servo = taught_servo.BroydenServo((100.0, 100.0))
    with pytest.raises(RuntimeError, match='probe first'):
        servo.step((90.0, 90.0))
    servo.probe_jacobian((90.0, 90.0), (91.0, 91.0), (92.0, 92.0))  # both probes move the image alike
    with pytest.raises(np.linalg.LinAlgError, match='the image Jacobian is singular'):
        servo.step((90.0, 90.0))


def test_the_taught_servo_takes_signed_probes_at_the_workspace_edge():
    # Probed -X and -Y (a start at the +X, +Y faces of the workspace), J is the same.
    x = np.array([-0.05, 0.06])
    h = taught_servo.ServoSettings().probe_step_m
    now = _pinhole(x)
    forward = taught_servo.BroydenServo(now).probe_jacobian(now, _pinhole(x + (h, 0)), _pinhole(x + (0, h)))
    back = taught_servo.BroydenServo(now).probe_jacobian(now, _pinhole(x - (h, 0)), _pinhole(x - (0, h)),
                                                         steps_m=(-h, -h))
    assert np.allclose(back, forward, rtol=0.05)
    assert not np.allclose(taught_servo.BroydenServo(now).probe_jacobian(
        now, _pinhole(x - (h, 0)), _pinhole(x - (0, h))), forward, rtol=0.5)  # unsigned: the wrong J
