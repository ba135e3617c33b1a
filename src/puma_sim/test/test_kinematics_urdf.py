"""Kinematics: closed-form inverse round trip, URDF in pybullet against forward(). No ROS."""

import math
from pathlib import Path

import numpy as np
import pytest

from puma_sim import kinematics as kin
from puma_sim.names import FLANGE_FRAME, JOINT_NAMES
from puma_sim.urdf import generate_urdf

URDF = Path(__file__).resolve().parents[1] / 'urdf' / 'puma560.urdf'


def _random_q(rng):
    return np.array([rng.uniform(lo, hi) for lo, hi in kin.JOINT_LIMITS])


def test_corke_example_and_tool_down():
    # sim-notes.md: flange at (0.5, 0, 0.3) tool down -> (17.5, 7.7, -178.5, 0, -9.2, -162.5) deg
    T = np.eye(4)
    T[:3, :3] = kin.TOOL_DOWN
    T[:3, 3] = (0.5, 0.0, 0.3)
    q = np.degrees(kin.inverse(T))
    assert q == pytest.approx([17.46, 7.67, -178.47, 0.0, -9.20, -162.54], abs=0.02)
    q = kin.tool_down_joints(0.5, 0.02, 0.15, 1.0, probe_length=0.11)
    tip = kin.tip_pose(q, 0.11)
    assert tip[:3, 3] == pytest.approx([0.5, 0.02, 0.15], abs=1e-12)
    assert tip[:3, 2] == pytest.approx([0, 0, -1], abs=1e-12) and q[5] == 1.0


def test_inverse_round_trip_on_random_reachable_poses():
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 300:
        q = _random_q(rng)
        T = kin.forward(q)
        try:
            q2 = kin.inverse(T, q6_near=q[5])
        except kin.KinematicsError:
            continue  # q was in another arm configuration whose "run" twin passes a limit
        checked += 1
        T2 = kin.forward(q2)
        assert np.abs(T2[:3, 3] - T[:3, 3]).max() < 1e-9
        assert np.abs(T2[:3, :3] - T[:3, :3]).max() < 1e-9
    # the tool-down working posture over the whole workspace of sim-notes.md
    for x in np.linspace(0.4, 0.7, 7):
        for y in np.linspace(-0.15, 0.15, 5):
            for z in (0.2, 0.25, 0.3):
                for th in (-math.pi, -math.pi / 2, 0.0, math.pi / 2):
                    q = kin.tool_down_joints(x, y, z - 0.1, th, 0.1)
                    assert np.abs(kin.forward(q)[:3, 3] - (x, y, z)).max() < 1e-9


def test_unreachable_and_joint_limit_are_value_errors_with_reasons():
    far = np.eye(4)
    far[:3, 3] = (1.5, 0.0, 0.5)
    with pytest.raises(kin.UnreachableError, match='out of reach'):
        kin.inverse(far)
    with pytest.raises(kin.JointLimitError, match='joint_6'):
        kin.tool_down_joints(0.5, 0.0, 0.15, math.radians(300), 0.11)
    with pytest.raises(ValueError, match=r'non-finite target \(nan'):
        kin.tool_down_joints(math.nan, 0.0, 0.15, 0.0, 0.11)


def test_urdf_file_is_generated_from_the_dh_table():
    assert URDF.read_text() == generate_urdf(), 'run python -m puma_sim.urdf'


def test_urdf_flange_in_pybullet_equals_forward():
    import pybullet as pb

    client = pb.connect(pb.DIRECT)
    try:
        robot = pb.loadURDF(str(URDF), useFixedBase=True, physicsClientId=client)
        joints, flange = {}, None
        for j in range(pb.getNumJoints(robot, physicsClientId=client)):
            info = pb.getJointInfo(robot, j, physicsClientId=client)
            joints[info[1].decode()] = j
            if info[12].decode() == FLANGE_FRAME:
                flange = j
            if info[1].decode() in JOINT_NAMES:  # limits carried over
                lo, hi = kin.JOINT_LIMITS[JOINT_NAMES.index(info[1].decode())]
                assert (info[8], info[9]) == pytest.approx((lo, hi))
        assert flange is not None and set(JOINT_NAMES) <= set(joints)
        rng = np.random.default_rng(3)
        for _ in range(50):
            q = _random_q(rng)
            for name, value in zip(JOINT_NAMES, q):
                pb.resetJointState(robot, joints[name], value, physicsClientId=client)
            state = pb.getLinkState(robot, flange, computeForwardKinematics=True, physicsClientId=client)
            pos, quat = np.array(state[4]), state[5]
            R = np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
            T = kin.forward(q)
            assert np.abs(pos - T[:3, 3]).max() < 1e-6
            # rotation error angle (rad)
            angle = math.acos(min(1.0, (np.trace(R.T @ T[:3, :3]) - 1) / 2))
            assert angle < 1e-6
    finally:
        pb.disconnect(physicsClientId=client)


def _rotation(q):
    """The rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_quaternions_round_trip_including_the_tool_pointing_down():
    # The tool pointing down is a half turn (w = 0): its quaternion's signs once flipped at random
    # from one joint-6 angle to the next, and /puma/tool_pose jumped between two orientations.
    rng = np.random.default_rng(4)
    tool_down = [kin.tip_pose(kin.tool_down_joints(0.5, 0.0, 0.15, theta6, probe_length=0.11), 0.11)[:3, :3]
                 for theta6 in np.linspace(-3.0, 3.0, 301)]
    general = [kin.forward(_random_q(rng))[:3, :3] for _ in range(300)]
    for R in tool_down + general:
        q = kin.quaternion_xyzw(R)
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
        assert _rotation(q) == pytest.approx(R, abs=1e-9)
