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


def image_msg(grey: np.ndarray, stamp: Time, frame_id: str, encoding: str = 'mono8') -> Image:
    """A grey frame as a camera driver sends it in `encoding` (raw rows; step: one row's bytes)."""
    rows = encoded(grey, encoding)
    msg = Image(height=grey.shape[0], width=grey.shape[1], encoding=encoding, step=rows.strides[0],
                data=rows.tobytes())
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    return msg


def encoded(grey: np.ndarray, encoding: str) -> np.ndarray:
    """A grey frame as a camera driver would send it in `encoding` (raw rows)."""
    if encoding in ('rgb8', 'bgr8', 'rgba8', 'bgra8'):
        return np.dstack([grey] * 3 + ([np.full_like(grey, 255)] if encoding.endswith('a8') else []))
    if encoding in ('mono16', '16UC1'):
        return grey.astype(np.uint16) * 256
    if encoding == 'yuv422_yuy2':  # Y U Y V, no colour
        packed = np.full((grey.shape[0], 2 * grey.shape[1]), 128, np.uint8)
        packed[:, 0::2] = grey
        return packed
    return grey  # mono8, and the bytes of encodings the tracker refuses


def joint_state_msg(stamp: Time, names, positions) -> JointState:
    """Joint angles (rad) by name; in no frame, as robot_state_publisher expects."""
    msg = JointState(name=list(names), position=[float(p) for p in positions])
    msg.header.stamp = stamp
    return msg
