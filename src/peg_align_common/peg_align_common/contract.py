"""The robot and camera contract: what the alignment needs from a robot driver and a camera
driver, by default name. docs/robot-driver.md says what each carries (types, units, frames,
QoS, rates, the motion). A driver publishes under these names or the nodes are remapped to its
names (`--ros-args -r joint_states:=...`); the simulator (puma_sim) is one such driver.
"""

# Robot driver.
MOVE_TO_ACTION = '/puma/move_to'  # peg_align_interfaces/action/MoveTo: straight tool-down moves
TOOL_POSE_TOPIC = '/puma/tool_pose'  # geometry_msgs/PoseStamped: the peg tip in BASE_FRAME
JOINT_STATES_TOPIC = '/joint_states'  # sensor_msgs/JointState: THETA_JOINT's angle, for the fit
THETA_JOINT = 'joint_6'  # the final axis the wrist camera turns with (a node parameter)
# std_msgs/String, latched, optional: the URDF, whose limits of THETA_JOINT bound the sweeps
ROBOT_DESCRIPTION_TOPIC = '/robot_description'
BASE_FRAME = 'base_link'  # the frame of the tool pose and of every goal position

# Camera driver.
IMAGE_TOPIC = '/wrist_camera/image_raw'  # sensor_msgs/Image, any encoding grey_image.py takes

# Simulated time: with use_sim_time the nodes take their clock from here.
CLOCK_TOPIC = '/clock'

# Evaluation only, not part of the contract: a simulator's ground truth
# (peg_align_interfaces/srv/GetSimTruth), which align_client --sim-truth reports and the
# controller never calls.
SIM_TRUTH_SERVICE = '/puma_sim/get_truth'
