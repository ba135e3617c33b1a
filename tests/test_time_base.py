"""A node started by hand without use_sim_time, against the simulator, says so in one log line.

The simulator stamps everything with its /clock. A vision node or the align server started with
`ros2 run` and no `-p use_sim_time:=true` reads the wall clock: stamps and clock never match,
sweeps collect nothing and goals time out. Each of them names the mismatch once, and how to fix it.
"""

import pytest

from harness import wait_for_camera
from puma_sim import names as sim_names

MISMATCH = 'use_sim_time is false'
FIX = '-p use_sim_time:=true'


@pytest.fixture
def sim(launch):
    node = launch('puma_sim', 'puma_sim_node')
    node.wait_for_output(sim_names.SIM_READY, timeout=60)
    return node


@pytest.mark.parametrize('package, executable, topic', [
    ('peg_align_vision', 'tracker_node', '/wrist_camera/image_raw'),
    ('peg_align_vision', 'ellipse_fitter_node', '/joint_states'),
    ('peg_align_control', 'align_server', '/puma/tool_pose'),
])
def test_a_node_on_wall_time_names_the_mismatch_once(launch, sim, package, executable, topic):
    node = launch(package, executable)  # as `ros2 run` starts it: use_sim_time defaults to false
    node.wait_for_output(MISMATCH, timeout=30)
    output = node.output()
    lines = [line for line in output.splitlines() if MISMATCH in line]
    assert len(lines) == 1 and topic in lines[0] and FIX in lines[0], output
    assert 'Traceback' not in output


def test_no_such_line_when_the_clocks_agree(launch, sim, ros_node):
    node = launch('peg_align_vision', 'tracker_node', {'use_sim_time': True})
    node.wait_for_output('tracker ready', timeout=30)
    # The tracker has a camera image: its image callback, which judges every frame's stamp
    # against its clock before it keeps the frame, has run on the simulator's frames.
    answer = wait_for_camera(ros_node)
    assert answer.image_width > 0
    assert 'two different clocks' not in node.output(), node.output()
