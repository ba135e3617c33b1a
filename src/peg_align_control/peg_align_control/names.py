"""Names of the alignment controller's ROS interface."""

ALIGN_ACTION = '/align'
