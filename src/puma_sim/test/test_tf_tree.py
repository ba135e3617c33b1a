"""The TF tree (ROS-free) composes to the kinematics' tip pose and names the URDF's frames."""

import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

from puma_sim import kinematics, names, tf_tree, urdf


@pytest.mark.parametrize('seed', range(5))
def test_the_chain_composes_to_the_tip_pose(seed):
    q = np.random.default_rng(seed).uniform(-2.0, 2.0, 6)
    chain = tf_tree.joint_transforms(q) + tf_tree.static_transforms(0.1)
    T = np.eye(4)
    for _, _, transform in chain:
        T = T @ transform
    assert chain[0][0] == names.BASE_FRAME and chain[-1][1] == names.TOOL_FRAME
    assert all(a[1] == b[0] for a, b in zip(chain, chain[1:]))  # one connected chain
    np.testing.assert_allclose(T, kinematics.tip_pose(q, 0.1), atol=1e-12)


def test_the_frames_are_the_urdfs_links_and_joints():
    robot = ElementTree.fromstring(urdf.generate_urdf())
    links = {link.get('name') for link in robot.iter('link')}
    joints = {(j.find('parent').get('link'), j.find('child').get('link')) for j in robot.iter('joint')}
    moving = tf_tree.joint_transforms(np.zeros(6))
    fixed = tf_tree.static_transforms(0.1)
    assert {(p, c) for p, c, _ in moving + fixed[:1]} == joints
    assert {c for _, c, _ in moving + fixed[:1]} | {names.BASE_FRAME} == links
