"""The robot contract (docs/design.md section 5): the method and the vision nodes know a robot only through
peg_align_common.contract, never the simulator; the simulator serves that contract, and so does
a driver that is not the simulator (helpers/fake_driver.py): the whole graph aligns against it."""

import ast
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from harness import align_action, goal_result, send_goal, wait_for_camera
from peg_align_common import vision_names
from peg_align_control import names as control_names
from peg_align_interfaces.action import Align
from peg_align_vision import synthetic

SRC = Path(__file__).resolve().parents[1] / 'src'
# What each package's run-time modules must not import: the method and the vision nodes run
# against any robot driver, and neither node package depends on the other.
FORBIDDEN = {
    'peg_align_common': {'puma_sim', 'peg_align_vision', 'peg_align_control'},
    'peg_align_vision': {'puma_sim', 'peg_align_control'},
    'peg_align_control': {'puma_sim', 'peg_align_vision'},
}


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return found


@pytest.mark.parametrize('package', sorted(FORBIDDEN))
def test_the_import_graph_keeps_the_robot_out(package):
    sources = sorted((SRC / package / package).rglob('*.py'))  # the installed modules, not the tests
    assert sources
    offenders = {str(p.relative_to(SRC)): [m for m in sorted(imported_modules(p))
                                           if m.split('.')[0] in FORBIDDEN[package]] for p in sources}
    assert not {path: modules for path, modules in offenders.items() if modules}


def test_the_contracts_final_joint_is_the_simulators_joint_6():
    from peg_align_common import contract
    from puma_sim import names as sim_names

    # (The simulator's topic and action names are the contract's by import; the graph tests
    # show it serves them.)
    assert contract.THETA_JOINT == sim_names.JOINT_NAMES[-1]


def test_the_servers_demo_cell_defaults_are_the_simulators():
    from peg_align_control import align_server
    from puma_sim.params import SimParams

    sim = SimParams()
    assert align_server.DEMO_HOLE_TOP_Z_M == pytest.approx(sim.table_height_m + sim.block_height_m)
    assert list(align_server.DEMO_WORKSPACE_MIN_M) == pytest.approx(sim.workspace_min)
    assert list(align_server.DEMO_WORKSPACE_MAX_M) == pytest.approx(sim.workspace_max)


FAKE_DRIVER = Path(__file__).parent / 'helpers' / 'fake_driver.py'
HOLES = [(0.5, 0.0), (0.53, 0.025), (0.47, -0.03)]  # on the table (Z 0), the target first
WORKSPACE_LOW, WORKSPACE_HIGH = (0.3, -0.2, -0.05), (0.7, 0.2, 0.3)  # m, peg tip (down into the holes)


def start_in_view(mount, x, y, z, hole, margin_px=12.0):
    """A joint-6 angle from which the hole stays margin_px inside the image over a quarter turn
    either way (the operator's contract)."""
    def inside(theta):
        uv = mount.project(x, y, z, theta, (*hole, 0.0))
        return uv is not None and min(uv[0], synthetic.IMAGE_WIDTH - 1 - uv[0], uv[1],
                                      synthetic.IMAGE_HEIGHT - 1 - uv[1]) >= margin_px
    for theta0 in np.radians(np.arange(-180, 180, 5)):
        if all(inside(t) for t in theta0 + np.linspace(-math.pi / 2, math.pi / 2, 37)):
            return float(theta0)
    raise AssertionError('no start angle keeps the hole in view')


def test_the_graph_aligns_against_a_driver_that_is_not_the_simulator(launch, ros_node):
    mount = synthetic.CameraMount()
    x, y = HOLES[0][0] + 0.1 * math.cos(2.0), HOLES[0][1] + 0.1 * math.sin(2.0)  # 100 mm away
    z = 0.30 - synthetic.TIP_TO_FLANGE_M - mount.height_m  # the camera about 0.3 m above the table
    theta0 = start_in_view(mount, x, y, z, HOLES[0])
    driver = launch(None, 'fake_driver', command=[
        sys.executable, str(FAKE_DRIVER), '--start', *map(str, (x, y, z, theta0)),
        '--holes', *(str(c) for hole in HOLES for c in hole),
        '--workspace', *map(str, WORKSPACE_LOW + WORKSPACE_HIGH)])
    driver.wait_for_output('fake_driver ready')
    wall_clock = {'use_sim_time': False}  # a real robot: no /clock
    nodes = [launch('peg_align_vision', 'tracker_node', wall_clock),
             launch('peg_align_vision', 'ellipse_fitter_node', wall_clock),
             launch('peg_align_control', 'align_server', {**wall_clock, 'hole_top_z_m': 0.0,
                                                          'workspace_min_m': list(WORKSPACE_LOW),
                                                          'workspace_max_m': list(WORKSPACE_HIGH)})]
    for node, ready in zip(nodes, (vision_names.TRACKER_READY, vision_names.ELLIPSE_FITTER_READY,
                                   control_names.ALIGN_SERVER_READY)):
        node.wait_for_output(ready, timeout=60)
    wait_for_camera(ros_node)
    u, v = mount.project(x, y, z, theta0, (*HOLES[0], 0.0))  # where the operator clicks
    handle = send_goal(ros_node, align_action(ros_node), feature_u=float(u), feature_v=float(v))
    assert handle.accepted
    result = goal_result(ros_node, handle, 240.0).result
    assert result.outcome == Align.Result.OUTCOME_ALIGNED and result.success, result.message
    error_m = math.hypot(result.final_x - HOLES[0][0], result.final_y - HOLES[0][1])
    assert error_m <= 0.5e-3, (error_m, result.message)
    assert 'inserted' in result.message
