"""security: who may move the robot. The graph's SROS2 access-control policy and each node's enclave.

Under DDS-Security every process joins the domain with the identity of its enclave
(`--ros-args --enclave /peg_align/<node>`) and may create only the publishers, subscriptions,
services and actions its enclave's permissions grant; the default is DENY. This module writes the
policy file that `ros2 security generate_artifacts -p FILE` (sros2) turns into signed
permissions, one enclave per node, each granted what that node creates and nothing more:

- only align_server (the method) and align_client (the operator) may call the robot's MoveTo
  action, which is what moves the arm; the driver (puma_sim_node) alone may execute it;
- only align_client may call /align; align_server alone may execute it;
- the vision nodes serve their services to align_server (and detect to the operator);
- bag_record may only read the graph's topics, bag_play may only publish them (a replay stands
  in for the driver, so its key belongs only on a machine where replays happen).

Names are written as the nodes create them (relative, node-private as `~/`, the global ones
absolute), so the profile's namespace (`namespace`, default the root) moves the whole policy with
the graph. docs/security.md says how to make keys and what enforces the policy where.

Plain Python (no rclpy), like the rest of the launcher's configuration.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from peg_align_common import contract, vision_names
from peg_align_control import names as control_names
from puma_sim import names as sim_names

POLICY_VERSION = '0.2.0'  # the sros2 policy schema (policy.xsd) this file follows
ENCLAVE_ROOT = '/peg_align'
ENCLAVE_OVERRIDE_ENV = 'ROS_SECURITY_ENCLAVE_OVERRIDE'  # rcl: wins over every --enclave argument

SIM_NODE, TRACKER_NODE, FITTER_NODE = 'puma_sim_node', 'tracker', 'ellipse_fitter'
CLIENT_NODE, RECORD_NODE, PLAY_NODE = 'align_client', 'bag_record', 'bag_play'

# What every rclpy node of Jazzy creates by itself: its log and parameter-event publishers and
# the services of its parameters and of its types (REP 2016's ~/get_type_description).
ROSOUT_TOPIC, PARAMETER_EVENTS_TOPIC = '/rosout', '/parameter_events'
NODE_SERVICES = tuple('~/' + s for s in ('describe_parameters', 'get_parameter_types', 'get_parameters',
                                         'list_parameters', 'set_parameters', 'set_parameters_atomically',
                                         'get_type_description'))

# The topics behind an action (rcl_action), besides its three services.
ACTION_TOPICS = ('_action/feedback', '_action/status')


def enclave(node: str) -> str:
    """The enclave a node of the graph runs in: what `--ros-args --enclave` is given."""
    return f'{ENCLAVE_ROOT}/{node}'


def _relative(name: str) -> str:
    # as peg_align_common.node_support.relative creates names (that module imports rclpy)
    return name.lstrip('/')


def _private(name: str) -> str:
    # as node_support.private: '/tracker/select' on node 'tracker' is '~/select'
    return '~/' + name.rsplit('/', 1)[1]


@dataclass(frozen=True)
class Profile:
    """What one node may do, in the policy's words, names as the node creates them."""

    node: str
    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    reply: tuple[str, ...] = ()  # services it serves
    request: tuple[str, ...] = ()  # services it calls
    execute: tuple[str, ...] = ()  # actions it serves
    call: tuple[str, ...] = ()  # actions it sends goals to
    sim_time: bool = True  # it subscribes to /clock (use_sim_time)


def _seen_from_outside(name: str, node: str) -> str:
    """A name as another node of the same namespace spells it ('~/feature' -> 'tracker/feature')."""
    return f'{node}/{name[2:]}' if name.startswith('~/') else name


def graph_profiles() -> tuple[Profile, ...]:
    """The driver, the vision, the method and the operator, each what it creates (the node
    modules are the reference; tests/test_security.py checks them against each other)."""
    move_to, align = _relative(contract.MOVE_TO_ACTION), _relative(control_names.ALIGN_ACTION)
    joints, tool = _relative(contract.JOINT_STATES_TOPIC), _relative(contract.TOOL_POSE_TOPIC)
    image, truth = _relative(contract.IMAGE_TOPIC), _relative(contract.SIM_TRUTH_SERVICE)
    feature, ellipse = _relative(vision_names.FEATURE_TOPIC), _relative(vision_names.ELLIPSE_TOPIC)
    select, detect = _relative(vision_names.SELECT_SERVICE), _relative(vision_names.DETECT_SERVICE)
    sweep, mask = _relative(vision_names.SWEEP_SERVICE), _relative(vision_names.SELF_MASK_TOPIC)
    description = _relative(contract.ROBOT_DESCRIPTION_TOPIC)
    return (
        Profile(SIM_NODE, sim_time=False, reply=(truth,), execute=(move_to,),
                publish=(contract.CLOCK_TOPIC, joints, tool, image,
                         description, sim_names.TF_TOPIC,
                         sim_names.TF_STATIC_TOPIC)),
        Profile(TRACKER_NODE, subscribe=(joints, tool, image),
                publish=(_private(vision_names.FEATURE_TOPIC), _private(vision_names.SELF_MASK_TOPIC)),
                reply=(_private(vision_names.SELECT_SERVICE), _private(vision_names.DETECT_SERVICE))),
        Profile(FITTER_NODE, subscribe=(joints, feature), publish=(_private(vision_names.ELLIPSE_TOPIC),),
                reply=(_private(vision_names.SWEEP_SERVICE),)),
        Profile(control_names.ALIGN_SERVER_NODE, subscribe=(tool, joints, description, feature, mask),
                publish=(_relative(control_names.RESULT_TOPIC),), request=(select, detect, sweep),
                execute=(align,), call=(move_to,)),
        # The operator: goals, the candidate list, the figures' inputs, and for evaluation the
        # simulator's truth and target hole.
        Profile(CLIENT_NODE, subscribe=(image, feature, ellipse),
                request=(detect, truth, f'{SIM_NODE}/get_parameters'), call=(align, move_to)),
    )


def bag_profiles(graph: tuple[Profile, ...]) -> tuple[Profile, ...]:
    """The recorder may read, and the player publish, every topic the graph publishes and the
    actions' feedback and status (what bag_record records by default); neither calls anything."""
    topics, actions = [], []
    for profile in graph:
        topics += [_seen_from_outside(t, profile.node) for t in profile.publish]
        actions += profile.execute
    topics += [f'{a}/{t}' for a in actions for t in ACTION_TOPICS]
    recorded = tuple(dict.fromkeys(topics))
    return (Profile(RECORD_NODE, subscribe=recorded),
            Profile(PLAY_NODE, publish=recorded, reply=('~/pause', '~/resume'), sim_time=False))


def profiles() -> tuple[Profile, ...]:
    graph = graph_profiles()
    return graph + bag_profiles(graph)


_GRANTS = (  # (element, item, rule attribute = Profile field), in the schema's words
    ('topics', 'topic', 'publish'), ('topics', 'topic', 'subscribe'),
    ('services', 'service', 'reply'), ('services', 'service', 'request'),
    ('actions', 'action', 'execute'), ('actions', 'action', 'call'),
)


def _with_node_defaults(profile: Profile) -> dict[str, tuple[str, ...]]:
    grants = {rule: getattr(profile, rule) for *_, rule in _GRANTS}
    grants['publish'] = (ROSOUT_TOPIC, PARAMETER_EVENTS_TOPIC) + grants['publish']
    if profile.sim_time:
        grants['subscribe'] = (contract.CLOCK_TOPIC,) + grants['subscribe']
    grants['reply'] = NODE_SERVICES + grants['reply']
    return grants


def policy_element(namespace: str = '/') -> ET.Element:
    """<policy version="0.2.0"><enclaves><enclave path=...><profiles><profile ns= node=>..."""
    if not namespace.startswith('/'):
        raise ValueError(f"namespace '{namespace}' must be absolute (start with '/')")
    policy = ET.Element('policy', version=POLICY_VERSION)
    enclaves = ET.SubElement(policy, 'enclaves')
    for profile in profiles():
        grants = _with_node_defaults(profile)
        entry = ET.SubElement(ET.SubElement(ET.SubElement(enclaves, 'enclave', path=enclave(profile.node)),
                                            'profiles'), 'profile', ns=namespace, node=profile.node)
        for element, item, rule in _GRANTS:
            if grants[rule]:
                group = ET.SubElement(entry, element, {rule: 'ALLOW'})
                for name in dict.fromkeys(grants[rule]):
                    ET.SubElement(group, item).text = name
    return policy


# The file's header (an XML comment, so no double hyphen in it).
COMMENT = ("The peg-alignment graph's SROS2 policy, written by the launcher (docs/security.md). Only "
           'align_server and align_client may call the robot\'s MoveTo; only align_client may call /align. '
           'Make the keys and signed permissions with: ros2 security generate_artifacts -k KEYSTORE -p FILE')


def policy_xml(namespace: str = '/') -> str:
    policy = policy_element(namespace)
    ET.indent(policy)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<!-- {COMMENT} -->\n'
            + ET.tostring(policy, encoding='unicode') + '\n')


def write_policy(path: Path, namespace: str = '/') -> int:
    """Write the policy file; returns the number of enclaves."""
    Path(path).write_text(policy_xml(namespace))
    return len(profiles())
