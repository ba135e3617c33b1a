"""FrozenCameraCheck: the same image while the robot moves is a frozen camera; while it stands, not."""

import math

import numpy as np

from peg_align_vision.frozen_camera import FROZEN_REPEATS, FROZEN_SHIFT_M, FROZEN_TURN_RAD, FrozenCameraCheck


def frame(seed):
    return np.random.default_rng(seed).integers(0, 255, (24, 32), dtype=np.uint8)


def test_identical_frames_while_joint_6_turns_are_frozen():
    check = FrozenCameraCheck()
    still = frame(1)
    assert check.update(still, 0.0, (0.5, 0.0, 0.2)) is None
    assert check.update(still.copy(), 0.5 * FROZEN_TURN_RAD, (0.5, 0.0, 0.2)) is None  # not yet
    assert check.update(still.copy(), 1.5 * FROZEN_TURN_RAD, (0.5, 0.0, 0.2)) is None  # one buffer twice
    reason = check.update(still.copy(), 2.0 * FROZEN_TURN_RAD, (0.5, 0.0, 0.2))
    turned = math.degrees(2.0 * FROZEN_TURN_RAD)
    assert reason == f'4 identical frames while joint 6 turned {turned:.1f} deg and the tool moved 0.0 mm'


def test_identical_frames_while_the_tool_translates_are_frozen():
    check = FrozenCameraCheck()
    assert check.update(frame(2), None, (0.5, 0.0, 0.2)) is None
    for k in range(1, FROZEN_REPEATS):
        assert check.update(frame(2), None, (0.5 + k * FROZEN_SHIFT_M, 0.0, 0.2)) is None
    assert check.update(frame(2), None, (0.5 + 2 * FROZEN_SHIFT_M, 0.0, 0.2)) is not None


def test_a_reference_frame_without_its_pose_takes_the_first_pose_that_comes():
    check = FrozenCameraCheck()
    assert check.update(frame(5), None, None) is None  # before its joint state arrived
    for k in range(FROZEN_REPEATS - 1):
        assert check.update(frame(5), 0.1 * k, None) is None
    assert check.update(frame(5), 2 * FROZEN_TURN_RAD, None) is not None


def test_a_still_robot_may_repeat_its_frames_and_a_changing_image_is_live():
    check = FrozenCameraCheck()
    for _ in range(50):  # no noise, no motion: the same image is the truth
        assert check.update(frame(3), 0.2, (0.5, 0.0, 0.2)) is None
    for k in range(20):  # the robot turns and the image changes every frame
        assert check.update(frame(100 + k), 0.2 + k * FROZEN_TURN_RAD, (0.5, 0.0, 0.2)) is None


def test_without_any_pose_nothing_is_called_frozen():
    check = FrozenCameraCheck()  # a bag without joint states or tool pose
    for _ in range(10):
        assert check.update(frame(4), None, None) is None
