"""Names of the simulated robot's ROS interface: the one place other packages import them from.

The simulator is a robot driver and a camera driver: it serves the robot and camera contract
(peg_align_common.contract) under its default names, and adds its own evaluation service.
"""

from peg_align_common.contract import (  # noqa: F401  (the driver's names are the contract's)
    BASE_FRAME,
    CLOCK_TOPIC,
    IMAGE_TOPIC,
    JOINT_STATES_TOPIC,
    MOVE_TO_ACTION,
    ROBOT_DESCRIPTION_TOPIC,
    THETA_JOINT,
    TOOL_POSE_TOPIC,
)
from peg_align_common.contract import SIM_TRUTH_SERVICE as GET_TRUTH_SERVICE  # noqa: F401  (evaluation only)

JOINT_NAMES = tuple(f'joint_{i}' for i in range(1, 7))

LINK_FRAMES = ('base_link', *(f'link_{i}' for i in range(1, 7)))  # the URDF's links, joint i moves link i
FLANGE_FRAME = 'flange'
TOOL_FRAME = 'peg_tip'  # the peg's tip on the joint-6 axis: the tool pose's frame
TF_TOPIC, TF_STATIC_TOPIC = '/tf', '/tf_static'  # global, as tf2 listens
CAMERA_OPTICAL_FRAME = 'wrist_camera_optical_frame'

SIM_READY = 'puma_sim ready'  # the start of the simulator's ready log line
