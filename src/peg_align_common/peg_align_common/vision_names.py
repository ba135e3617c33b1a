"""Names of the vision nodes' ROS interface (tracker_node, ellipse_fitter_node): the one place
they and their clients (the align server, the client, the bag tools) take them from, here so
that the controller does not depend on the vision package."""

FEATURE_TOPIC = '/tracker/feature'
SELECT_SERVICE = '/tracker/select'
DETECT_SERVICE = '/tracker/detect'
SELF_MASK_TOPIC = '/tracker/self_mask'  # sensor_msgs/Image mono8, 255 on the peg's image; latched
ELLIPSE_TOPIC = '/ellipse_fitter/ellipse'
SWEEP_SERVICE = '/ellipse_fitter/sweep'

# Inputs (camera image, joint states, the joint's name) are the robot and camera contract's:
# peg_align_common.contract.

SELECT_RADIUS_PX = 10.0  # px, default: a selected pixel must be this close to a detected hole

TRACKER_READY = 'tracker ready'
ELLIPSE_FITTER_READY = 'ellipse_fitter ready'
NO_IMAGE_YET = 'no camera image received yet'  # the tracker's detect answer before its first frame
