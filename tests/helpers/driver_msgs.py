"""The messages a robot and camera driver publishes, built one way for the tests' two fake
drivers: helpers/fake_driver.py (a process with MoveTo, on the wall clock) and test_vision's
FakeRobot (in the test process, one frame at a time on a simulated clock)."""

import math

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import Image, JointState


def time_msg(t_s: float) -> Time:
    """A stamp of t_s seconds."""
    sec = int(math.floor(t_s))
    return Time(sec=sec, nanosec=int(round((t_s - sec) * 1e9)))


def image_msg(pixels: np.ndarray, stamp: Time, frame_id: str, encoding: str = 'mono8') -> Image:
    """A camera frame of these raw rows (step: the bytes of one row)."""
    msg = Image(height=pixels.shape[0], width=pixels.shape[1], encoding=encoding, step=pixels.strides[0],
                data=pixels.tobytes())
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    return msg


def joint_state_msg(stamp: Time, names, positions) -> JointState:
    """Joint angles (rad) by name; in no frame, as robot_state_publisher expects."""
    msg = JointState(name=list(names), position=[float(p) for p in positions])
    msg.header.stamp = stamp
    return msg
