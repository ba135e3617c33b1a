"""Every node's names are relative (services node-private): a namespace applies to all of them.

Two cells on one network run one graph each under its own namespace (`__ns:=`, or
PushRosNamespace in a launch file). Here each node is started under /cell1, as `ros2 run ...
--ros-args -r __ns:=/cell1` would, and the graph must show its interfaces there and nothing at
the root names, except /clock, which is global by ROS convention.
"""

from rclpy.node import NodeNameNonExistentError

from harness import spin_until
from puma_sim import names as sim_names

NS = '/cell1'
ARGS = ['--ros-args', '-r', f'__ns:={NS}']
NODES = [('puma_sim', 'puma_sim_node'), ('peg_align_vision', 'tracker_node'),
         ('peg_align_vision', 'ellipse_fitter_node'), ('peg_align_control', 'align_server')]


def test_a_namespace_applies_to_every_name(launch, ros_node):
    nodes = [launch(package, executable, args=ARGS) for package, executable in NODES]
    nodes[0].wait_for_output(sim_names.SIM_READY, timeout=60)
    for node in nodes[1:]:
        node.wait_for_output('ready', timeout=30)
    want_topics = {f'{NS}/joint_states', f'{NS}/puma/tool_pose', f'{NS}/wrist_camera/image_raw',
                   f'{NS}/tracker/feature', f'{NS}/ellipse_fitter/ellipse', f'{NS}/align/result', '/clock'}
    want_services = {f'{NS}/tracker/select', f'{NS}/tracker/detect', f'{NS}/ellipse_fitter/sweep',
                     f'{NS}/puma_sim/get_truth', f'{NS}/align/_action/send_goal',
                     f'{NS}/puma/move_to/_action/send_goal'}

    def seen():
        topics = {name for name, _ in ros_node.get_topic_names_and_types()}
        services = {name for name, _ in ros_node.get_service_names_and_types()}
        return want_topics <= topics and want_services <= services
    assert spin_until(ros_node, seen, timeout=20), (
        sorted(want_topics - {n for n, _ in ros_node.get_topic_names_and_types()}),
        sorted(want_services - {n for n, _ in ros_node.get_service_names_and_types()}))
    # Every name each of these nodes created is under the namespace, but for the global ones
    # (asked by node: endpoints of an earlier test's graph may linger in this domain's cache).
    global_names = {'/clock', '/tf', '/tf_static', '/rosout', '/parameter_events'}
    for name in ('puma_sim_node', 'tracker', 'ellipse_fitter', 'align_server'):
        for query in (ros_node.get_publisher_names_and_types_by_node,
                      ros_node.get_service_names_and_types_by_node):
            outside = {n for n in by_node(ros_node, query, name) if not n.startswith(NS + '/')} - global_names
            assert not outside, (name, sorted(outside))
    # and the consumers look for them there too
    assert {f'{NS}/wrist_camera/image_raw', f'{NS}/joint_states'} <= by_node(
        ros_node, ros_node.get_subscriber_names_and_types_by_node, 'tracker')
    assert {f'{NS}/puma/tool_pose', f'{NS}/tracker/feature'} <= by_node(
        ros_node, ros_node.get_subscriber_names_and_types_by_node, 'align_server')
    assert {f'{NS}/tracker/select', f'{NS}/ellipse_fitter/sweep', f'{NS}/puma/move_to/_action/send_goal'} \
        <= by_node(ros_node, ros_node.get_client_names_and_types_by_node, 'align_server')


def by_node(ros_node, query, name) -> set[str]:
    """The names a query by node returns, once the node itself is discovered (which can lag
    its topics)."""
    found = set()

    def answered():
        try:
            found.update(n for n, _ in query(name, NS))
        except NodeNameNonExistentError:
            return False
        return True
    assert spin_until(ros_node, answered, timeout=20), f'node {NS}/{name} not discovered'
    return found
