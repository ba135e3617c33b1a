"""Who may move the robot: the graph's SROS2 policy and the nodes' enclaves.

The policy file (`launcher --write-policy`) must be one sros2 reads (policy.xsd 0.2.0, checked
here element by element: no schema is downloaded), name every topic, service and action of the
graph (expected from the name constants, not from the generator), and grant the robot's MoveTo
call to align_server and align_client only, /align's to align_client only: checked on the DDS
topics sros2's permissions template turns the grants into (rq/rr/rt). The real node classes are
built in this process (no other processes) and what each creates must be exactly what its
enclave is granted, or under ROS_SECURITY_STRATEGY=Enforce it would not start. No test here
can enforce the policy: the PyPI Fast DDS has no DDS-Security (docs/security.md).
"""

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from harness import launch_file_nodes
from peg_align_bringup import launcher, security
from peg_align_common import contract, vision_names
from peg_align_control import names as control_names
from puma_sim import names as sim_names

SRC = Path(__file__).resolve().parents[1] / 'src'
# policy.xsd's Profile: each child is one of these, with these rule attributes and items.
KINDS = {'topics': ('topic', {'publish', 'subscribe'}), 'services': ('service', {'reply', 'request'}),
         'actions': ('action', {'call', 'execute'})}
ACTION_SERVICES = ('send_goal', 'cancel_goal', 'get_result')  # rcl_action's, under <action>/_action/
ACTION_TOPICS = ('feedback', 'status')
OPERATOR, SERVER = '/peg_align/align_client', '/peg_align/align_server'


def write_policy(tmp_path, namespace='/') -> ET.Element:
    path = tmp_path / 'policy.xml'
    if namespace == '/':  # the command line, as a user writes it
        with pytest.raises(SystemExit) as done:
            launcher.main(['--write-policy', str(path)])
        assert done.value.code == 0
    else:
        security.write_policy(path, namespace)
    return ET.parse(path).getroot()  # raises on a file that is not well formed


def resolve(name: str, ns: str, node: str) -> str:
    """A policy expression as sros2's permissions template resolves it."""
    if name.startswith('/'):
        return name
    base = ns.rstrip('/') + '/'
    return base + node + name[1:] if name.startswith('~') else base + name


def grants(policy: ET.Element) -> dict[str, dict[str, set[str]]]:
    """{enclave path: {rule attribute: resolved names}} for the ALLOW rules."""
    out = {}
    for enclave in policy.iter('enclave'):
        rules = out.setdefault(enclave.get('path'), {a: set() for _, attrs in KINDS.values() for a in attrs})
        for profile in enclave.iter('profile'):
            for group in profile:
                for attribute, value in group.attrib.items():
                    if value == 'ALLOW':
                        rules[attribute] |= {resolve(item.text, profile.get('ns'), profile.get('node'))
                                             for item in group}
    return out


def dds_topics(rules: dict[str, set[str]]) -> tuple[set[str], set[str]]:
    """(written, read) DDS topics of one enclave's rules, as sros2's permissions.xsl maps them."""
    written, read = set(), set()

    def service(name, serves):
        request, reply = f'rq{name}Request', f'rr{name}Reply'
        (written if serves else read).add(reply)
        (read if serves else written).add(request)

    written |= {'rt' + t for t in rules['publish']}
    read |= {'rt' + t for t in rules['subscribe']}
    for name in rules['reply'] | rules['request']:
        service(name, serves=name in rules['reply'])
    for action in rules['execute'] | rules['call']:
        serves = action in rules['execute']
        for s in ACTION_SERVICES:
            service(f'{action}/_action/{s}', serves)
        (written if serves else read).update(f'rt{action}/_action/{t}' for t in ACTION_TOPICS)
    return written, read


@pytest.fixture(scope='module')
def policy(tmp_path_factory):
    return write_policy(tmp_path_factory.mktemp('policy'))


def test_the_policy_file_has_the_structure_sros2s_schema_requires(policy):
    assert policy.tag == 'policy' and policy.get('version') == '0.2.0'
    assert [child.tag for child in policy] == ['enclaves']
    enclaves = list(policy[0])
    assert enclaves and {e.tag for e in enclaves} == {'enclave'}
    for enclave in enclaves:
        assert enclave.get('path', '').startswith('/peg_align/'), enclave.attrib
        assert list(enclave) and {p.tag for p in enclave} == {'profiles'}
        for profiles in enclave:
            tags = [p.tag for p in profiles]  # one or more profile, then at most one metadata
            profile_count = tags.count('profile')
            assert profile_count and tags[profile_count:] in ([], ['metadata']), tags
            for profile in profiles.iter('profile'):
                assert profile.get('ns') == '/' and profile.get('node'), profile.attrib
                for group in profile:
                    item, attributes = KINDS[group.tag]
                    assert group.attrib and set(group.attrib) <= attributes, (group.tag, group.attrib)
                    assert set(group.attrib.values()) <= {'ALLOW', 'DENY'}
                    assert list(group) and {i.tag for i in group} == {item}
                    for name in group:
                        assert name.text and name.text == name.text.strip(), (group.tag, name.text)
                        # a pattern in a DDS permissions file matches many topics: none is wanted
                        assert not set(name.text) & set('*?[]{}'), name.text


def test_every_node_of_the_graph_has_its_enclave_named_after_it(policy):
    from rclpy.validate_namespace import validate_namespace

    expected = [spec.name for spec in launcher.GRAPH] + ['align_client', 'bag_record', 'bag_play']
    paths = [e.get('path') for e in policy.iter('enclave')]
    assert paths == [f'/peg_align/{name}' for name in expected]
    assert paths == [security.enclave(name) for name in expected]
    for enclave in policy.iter('enclave'):
        assert validate_namespace(enclave.get('path'))  # what sros2 checks of an enclave name
        assert [p.get('node') for p in enclave.iter('profile')] == [enclave.get('path').rsplit('/', 1)[1]]


def test_the_policy_names_every_topic_service_and_action_of_the_graph(policy):
    rules = grants(policy)
    names = {kind: set().union(*(r[a] for r in rules.values() for a in KINDS[kind][1])) for kind in KINDS}
    actions = {contract.MOVE_TO_ACTION, control_names.ALIGN_ACTION}
    assert names['actions'] == actions
    topics = {contract.IMAGE_TOPIC, contract.JOINT_STATES_TOPIC, contract.TOOL_POSE_TOPIC,
              contract.CLOCK_TOPIC, vision_names.FEATURE_TOPIC, vision_names.ELLIPSE_TOPIC,
              vision_names.SELF_MASK_TOPIC, control_names.RESULT_TOPIC,
              sim_names.ROBOT_DESCRIPTION_TOPIC, sim_names.TF_TOPIC, sim_names.TF_STATIC_TOPIC,
              '/rosout', '/parameter_events'}
    recorded = {f'{a}/_action/{t}' for a in actions for t in ACTION_TOPICS}  # what bag_record records
    assert names['topics'] == topics | recorded
    services = {vision_names.SELECT_SERVICE, vision_names.DETECT_SERVICE, vision_names.SWEEP_SERVICE,
                contract.SIM_TRUTH_SERVICE, '/puma_sim_node/get_parameters'}
    assert services <= names['services']
    # every other service is one a node serves under its own name (its parameters, its types)
    own = set()
    for path, rule in rules.items():
        node = path.rsplit('/', 1)[1]
        mine = {s for s in rule['reply'] if s.startswith(f'/{node}/')}
        assert {f'/{node}/get_parameters', f'/{node}/set_parameters', f'/{node}/get_type_description'} <= mine
        own |= mine
    assert names['services'] == services | own


def test_what_is_read_or_called_is_written_or_served_by_some_enclave(policy):
    rules = grants(policy)
    written = set().union(*(dds_topics(r)[0] for r in rules.values()))
    for path, rule in rules.items():
        # a topic read, a reply awaited (a service or action called); a server's requests may
        # have no caller (nobody may set the nodes' parameters)
        _, read = dds_topics(rule)
        awaited = {t for t in read if not t.startswith('rq')}
        assert awaited <= written, (path, sorted(awaited - written))  # a typo in a name shows here


def test_only_align_server_and_the_operator_may_call_move_to_and_only_the_operator_align(policy):
    dds = {path: dds_topics(rule) for path, rule in grants(policy).items()}

    def writers(topic):
        return {path for path, (written, _) in dds.items() if topic in written}
    for s in ACTION_SERVICES:
        assert writers(f'rq{contract.MOVE_TO_ACTION}/_action/{s}Request') == {SERVER, OPERATOR}, s
        assert writers(f'rr{contract.MOVE_TO_ACTION}/_action/{s}Reply') == {'/peg_align/puma_sim_node'}, s
        assert writers(f'rq{control_names.ALIGN_ACTION}/_action/{s}Request') == {OPERATOR}, s
        assert writers(f'rr{control_names.ALIGN_ACTION}/_action/{s}Reply') == {SERVER}, s
    # nor may any other enclave ask for a sweep or a selection behind the server's back
    assert writers(f'rq{vision_names.SWEEP_SERVICE}Request') == {SERVER}
    assert writers(f'rq{vision_names.SELECT_SERVICE}Request') == {SERVER}
    # the recorder only reads; the player replays topics but calls nothing and serves no action
    (recorder, _), (player, _) = dds['/peg_align/bag_record'], dds['/peg_align/bag_play']
    own_replies = {t for t in recorder if t.startswith('rr/bag_record/')}
    assert recorder - own_replies == {'rt/rosout', 'rt/parameter_events'}
    assert not {t for t in player if t.startswith('rq')}  # no request: it calls nothing
    assert not {t for t in player if t.startswith('rr') and '/_action/' in t}  # it serves no action


def test_a_namespace_moves_every_relative_name_and_leaves_the_global_ones(tmp_path):
    rules = grants(write_policy(tmp_path, '/cell1'))
    server = rules[SERVER]
    assert server['call'] == {'/cell1/puma/move_to'} and server['execute'] == {'/cell1/align'}
    assert '/cell1/tracker/select' in rules['/peg_align/tracker']['reply']
    assert '/clock' in server['subscribe'] and '/rosout' in server['publish']
    assert '/tf' in rules['/peg_align/puma_sim_node']['publish']
    with pytest.raises(ValueError, match='absolute'):
        security.policy_xml('cell1')


def test_enclaves_put_each_nodes_enclave_on_its_command_line(tmp_path):
    params = tmp_path / 'parameters.yaml'
    for spec in launcher.GRAPH:
        plain = launcher.node_command(spec, params)
        assert '--enclave' not in plain and plain[1:] == ['--ros-args', '--params-file', str(params)]
        cmd = launcher.node_command(spec, params, enclaves=True)
        assert cmd[:len(plain)] == plain  # after --ros-args, where rcl reads it
        assert cmd[len(plain):] == ['--enclave', f'/peg_align/{spec.name}']
    assert launcher.parse_args(['--enclaves', '--', 'align_client']).enclaves
    assert not launcher.parse_args([]).enclaves


def test_enclaves_run_the_command_as_the_operator_and_each_node_as_itself(monkeypatch):
    override = 'ROS_SECURITY_ENCLAVE_OVERRIDE'
    monkeypatch.delenv(override, raising=False)
    assert launcher.security_environment(True, operator=True)[override] == OPERATOR
    assert override not in launcher.security_environment(False, operator=True)
    monkeypatch.setenv(override, '/peg_align/other')  # rcl lets it win over every --enclave
    assert override not in launcher.security_environment(True)
    assert launcher.security_environment(True, operator=True)[override] == '/peg_align/other'
    assert launcher.security_environment(False)[override] == '/peg_align/other'  # not asked: as it was


def test_the_launch_file_gives_each_node_its_enclave_when_asked(monkeypatch):
    """launch/align_demo.launch.py with stand-ins for launch and launch_ros (not installed here)."""
    made = launch_file_nodes(monkeypatch, enclaves='true')
    assert [(n['name'], n['ros_arguments']) for n in made] == [
        (s.name, ['--enclave', f'/peg_align/{s.name}']) for s in launcher.GRAPH]
    made = launch_file_nodes(monkeypatch, enclaves='false')
    assert [n['ros_arguments'] for n in made] == [None] * len(launcher.GRAPH)


def test_bag_record_may_read_every_topic_it_records_by_default(policy):
    from peg_align_bag_tools.bag_record import DEFAULT_TOPICS

    rules = grants(policy)
    assert set(DEFAULT_TOPICS) <= rules['/peg_align/bag_record']['subscribe']
    assert set(DEFAULT_TOPICS) <= rules['/peg_align/bag_play']['publish']


# --- the real nodes, built in this process: what each creates is what its enclave grants ---

def allowed(rules: dict[str, set[str]]) -> dict[str, set[str]]:
    """The graph API's view (publishers, subscribers, services, clients) of one enclave's rules."""
    def action(kind, names):
        return {f'{a}/_action/{x}' for a in names for x in kind}
    return {'publisher': rules['publish'] | action(ACTION_TOPICS, rules['execute']),
            'subscriber': rules['subscribe'] | action(ACTION_TOPICS, rules['call']),
            'service': rules['reply'] | action(ACTION_SERVICES, rules['execute']),
            'client': rules['request'] | action(ACTION_SERVICES, rules['call'])}


def created(node) -> dict[str, set[str]]:
    name, ns = node.get_name(), node.get_namespace()
    return {kind: {n for n, _ in getattr(node, f'get_{kind}_names_and_types_by_node')(name, ns)}
            for kind in ('publisher', 'subscriber', 'service', 'client')}


@pytest.fixture(scope='module')
def rclpy_with_the_graphs_parameters(ros_domain, tmp_path_factory):
    """rclpy's default context (the node classes use it) with the launcher's parameters file."""
    import rclpy

    params = tmp_path_factory.mktemp('params') / 'parameters.yaml'
    params.write_text(yaml.safe_dump(launcher.load_config(launcher.default_config())))
    rclpy.init(args=['--ros-args', '--params-file', str(params)])
    yield
    rclpy.try_shutdown()


def test_each_graph_node_creates_exactly_what_its_enclave_grants(policy, rclpy_with_the_graphs_parameters):
    from peg_align_control.align_server import AlignServer
    from peg_align_vision.ellipse_fitter_node import EllipseFitterNode
    from peg_align_vision.tracker_node import TrackerNode
    from puma_sim import sim_node

    rules = grants(policy)
    for make in (sim_node.PumaSimNode, TrackerNode, EllipseFitterNode, AlignServer):
        node = make()
        name = node.get_name()
        try:
            seen, grant = created(node), allowed(rules[security.enclave(name)])
        finally:
            getattr(node, 'shutdown', lambda: None)()  # the simulator's stepping thread
            node.destroy_node()
        if make is sim_node.PumaSimNode and sim_node.TFMessage is None:  # the PyPI wheels lack tf2_msgs
            grant['publisher'] -= {sim_names.TF_TOPIC, sim_names.TF_STATIC_TOPIC}
        for kind in seen:
            assert seen[kind] <= grant[kind], (name, kind, 'not granted', sorted(seen[kind] - grant[kind]))
            assert grant[kind] <= seen[kind], (name, kind, 'unused', sorted(grant[kind] - seen[kind]))


def test_the_operators_client_creates_what_its_enclave_grants(policy, rclpy_with_the_graphs_parameters,
                                                              monkeypatch):
    import rclpy
    from rclpy.client import Client
    from rclpy.parameter import Parameter

    from peg_align_control.align_client import AlignClient

    monkeypatch.setattr(Client, 'wait_for_service', lambda self, timeout_sec=None: False)  # no simulator here
    node = rclpy.create_node('align_client')
    try:
        client = AlignClient(node)
        assert client.sim_truth() is None  # what --sim-truth and --sim-target create on demand
        with pytest.raises(TimeoutError, match='parameters are not available: is the simulator running'):
            client.sim_target_hole()
        node.set_parameters([Parameter('use_sim_time', value=True)])  # as main() does against /clock
        seen = created(node)
    finally:
        node.destroy_node()
    grant = allowed(grants(policy)[OPERATOR])
    for kind in seen:
        assert seen[kind] <= grant[kind], (kind, 'not granted', sorted(seen[kind] - grant[kind]))
    # all it is granted and does not use: the robot's MoveTo, for an operator's own tools (jogging)
    unused = {kind: grant[kind] - seen[kind] for kind in grant}
    move_to = contract.MOVE_TO_ACTION + '/_action/'
    assert unused == {'publisher': set(), 'service': set(),
                      'subscriber': {move_to + t for t in ACTION_TOPICS},
                      'client': {move_to + s for s in ACTION_SERVICES}}
