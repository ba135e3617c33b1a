"""Names of the robot driver's ROS interface: the one place other packages import them from."""

JOINT_NAMES = tuple(f'joint_{i}' for i in range(1, 7))
THETA_JOINT = 'joint_6'  # the final axis the wrist camera turns with

BASE_FRAME = 'base_link'
FLANGE_FRAME = 'flange'
CAMERA_OPTICAL_FRAME = 'wrist_camera_optical_frame'

JOINT_STATES_TOPIC = '/joint_states'
IMAGE_TOPIC = '/wrist_camera/image_raw'
CLOCK_TOPIC = '/clock'
MOVE_TO_ACTION = '/puma/move_to'
GET_TRUTH_SERVICE = '/puma_sim/get_truth'  # evaluation only: the controller never calls it
