"""Names of the alignment controller's ROS interface."""

ALIGN_ACTION = '/align'
# Every finished goal's result, latched (transient local, depth 1): a result that a topic
# echo or a bag recorder can see, where the action's own result is a service reply.
RESULT_TOPIC = '/align/result'

# Log lines others wait for (launcher, tests).
ALIGN_SERVER_READY = 'align_server ready'
ALIGN_SERVER_NODE = 'align_server'
