"""Names of the alignment controller's ROS interface."""

ALIGN_ACTION = '/align'

# Log lines others wait for or pick up (launcher, tests, align_client).
ALIGN_SERVER_READY = 'align_server ready'
GOAL_REJECTED_LOG = 'goal rejected'  # followed by ': <reasons>' on /rosout
ALIGN_SERVER_NODE = 'align_server'
