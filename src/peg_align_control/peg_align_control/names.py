"""Names of the alignment controller's ROS interface."""

ALIGN_ACTION = '/align'
# Every finished goal's result, latched (transient local, depth 1): a result that a topic
# echo or a bag recorder can see, where the action's own result is a service reply.
RESULT_TOPIC = '/align/result'

# Log lines others wait for or pick up (launcher, tests, align_client).
ALIGN_SERVER_READY = 'align_server ready'
GOAL_REJECTED_LOG = 'goal rejected'  # followed by ': <reasons>' on /rosout
ALIGN_SERVER_NODE = 'align_server'
