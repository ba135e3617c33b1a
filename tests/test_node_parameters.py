"""A bad start-up parameter is refused: one line saying which and why, exit code 2, no traceback;
a node's declared defaults are its configuration dataclasses' own (the tracker's, the fitter's,
the simulator's).

The simulator has its own test (test_puma_sim.py); these are the vision and control nodes,
started as their installed executables with a parameters file, as `ros2 run` would. A file rcl
itself cannot read is refused the same way by every executable, the tools included.
"""

from pathlib import Path

import pytest

from harness import get_parameters
from peg_align_common.node_support import BAD_PARAMETERS_EXIT

CASES = [
    ('peg_align_vision', 'tracker_node', {'window_px': 4}, 'window_px'),               # out of range
    ('peg_align_vision', 'tracker_node', {'max_jump_px': 20.0}, 'max_jump_px'),        # > window / 2
    ('peg_align_vision', 'ellipse_fitter_node', {'joint_name': 3.5}, 'joint_name'),    # wrong type
    ('peg_align_control', 'align_server', {'timeout_s': 0.0}, 'timeout_s'),            # out of range
    ('peg_align_control', 'align_server', {'method': 'fastest'}, 'method must be one of'),  # no such loop
]


@pytest.mark.parametrize('package, executable, parameters, name', CASES,
                         ids=[f'{c[1]}-{c[3]}' for c in CASES])
def test_bad_parameter_is_refused_with_a_reason(launch, package, executable, parameters, name):
    node = launch(package, executable, parameters)
    assert node.proc.wait(timeout=30) == BAD_PARAMETERS_EXIT, node.output()
    output = node.output()
    assert 'Traceback' not in output and 'ERROR: bad parameter' in output and name in output, output


DATA = Path(__file__).parent / 'data'
EXECUTABLES = [('puma_sim', 'puma_sim_node', ()), ('peg_align_vision', 'tracker_node', ()),
               ('peg_align_vision', 'ellipse_fitter_node', ()), ('peg_align_control', 'align_server', ()),
               ('peg_align_control', 'align_client', ('--list',)),
               ('peg_align_bag_tools', 'bag_record', ('-o', 'BAG')),
               ('peg_align_bag_tools', 'bag_play', ('BAG',))]


@pytest.mark.parametrize('package, executable, args', EXECUTABLES, ids=[e[1] for e in EXECUTABLES])
def test_a_parameters_file_rcl_cannot_read_is_refused_with_a_reason(launch, tmp_path, package, executable,
                                                                     args):
    # `[-0.06, 0]` mixes a double and an integer: rcl refuses the whole file before any node exists.
    # bag_play gets the CI's recorded bag, so only the arguments are wrong
    bag = DATA / 'alignment_default' if executable == 'bag_play' else tmp_path / 'bag'
    node = launch(package, executable, {'start_offset_xy': [-0.06, 0]},
                  args=[str(bag) if a == 'BAG' else a for a in args])
    assert node.proc.wait(timeout=30) == BAD_PARAMETERS_EXIT, node.output()
    output = node.output()
    assert 'Traceback' not in output and 'ERROR: bad ROS arguments' in output, output
    if executable == 'bag_record':
        assert not bag.exists()  # nothing half-made left behind


def test_the_tracker_declares_the_defaults_of_its_configuration_dataclasses(launch, ros_node):
    from dataclasses import fields

    from peg_align_common import vision_names
    from peg_align_vision.self_mask import SelfMaskConfig
    from peg_align_vision.tracker import TrackerConfig
    from peg_align_vision.tracker_node import MASK_PREFIX

    expected = {f.name: f.default for f in fields(TrackerConfig)}
    expected.update({MASK_PREFIX + f.name: f.default for f in fields(SelfMaskConfig)})
    expected['select_radius_px'] = vision_names.SELECT_RADIUS_PX
    node = launch('peg_align_vision', 'tracker_node')
    node.wait_for_output(vision_names.TRACKER_READY)
    declared = dict(zip(expected, get_parameters(ros_node, '/tracker', expected)))
    assert declared == expected


CONFIGS = [('peg_align_vision', 'ellipse_fitter_node', '/ellipse_fitter', 'peg_align_vision.sweep',
            'FitterConfig', 'peg_align_common.vision_names', 'ELLIPSE_FITTER_READY'),
           ('puma_sim', 'puma_sim_node', '/puma_sim_node', 'puma_sim.params', 'SimParams', 'puma_sim.names',
            'SIM_READY')]


@pytest.mark.parametrize('package, executable, node_name, module, config, names, ready', CONFIGS,
                         ids=[c[1] for c in CONFIGS])
def test_a_node_declares_the_defaults_of_its_configuration_dataclass(launch, ros_node, package, executable,
                                                                     node_name, module, config, names, ready):
    import importlib
    from dataclasses import fields

    defaults = getattr(importlib.import_module(module), config)()
    expected = {f.name: getattr(defaults, f.name) for f in fields(defaults)}
    node = launch(package, executable)
    node.wait_for_output(getattr(importlib.import_module(names), ready))
    declared = dict(zip(expected, get_parameters(ros_node, node_name, expected)))
    assert declared == expected
