"""Names of the vision nodes' ROS interface: the one place other packages import them from."""

FEATURE_TOPIC = '/tracker/feature'
SELECT_SERVICE = '/tracker/select'
DETECT_SERVICE = '/tracker/detect'
ELLIPSE_TOPIC = '/ellipse_fitter/ellipse'
SWEEP_SERVICE = '/ellipse_fitter/sweep'

# Inputs, as defaults only: vision must run on a real robot, so it does not import the simulator.
# The image topic is remappable (--ros-args -r /wrist_camera/image_raw:=...), the joint a
# parameter of the fitter. A unit test checks these still equal puma_sim's names.
IMAGE_TOPIC = '/wrist_camera/image_raw'
JOINT_STATES_TOPIC = '/joint_states'
THETA_JOINT = 'joint_6'

TRACKER_READY = 'tracker ready'
ELLIPSE_FITTER_READY = 'ellipse_fitter ready'
