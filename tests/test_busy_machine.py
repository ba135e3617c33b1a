"""A busy computer: the whole graph aligns and inserts with busy processes beside it.

A robot's computer is never idle (the arm's driver, the cell's logic, a browser). Here two
processes spin the CPU (benchmarks/cpu_load.py, one per core of a 2-core machine) from before
the graph starts until the test ends; the product's graph (real node processes over DDS, its
own configuration) aligns and inserts from the paper's 100 mm start, and no goal ends because
the computer was busy: not STALE_INPUT, not TIMEOUT, not FEATURE_LOST.
"""

import sys
from pathlib import Path

import pytest

from harness import align_action, goal_result, send_goal, sim_truth
from peg_align_control import names
from peg_align_control.protocols import Outcome
from peg_align_interfaces.action import Align

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'benchmarks'))

from cpu_load import CpuLoad  # noqa: E402

BUSY_PROCS = 2
LOAD_LIMIT_S = 900  # cpu_load's own bound, should this process die without stopping it
MAX_ERROR_M = 0.2e-3
BUSY_OUTCOMES = ('STALE_INPUT', 'TIMEOUT', 'FEATURE_LOST')  # what a busy computer can end goals with


@pytest.fixture
def busy():
    with CpuLoad(BUSY_PROCS, LOAD_LIMIT_S) as load:
        yield load


@pytest.mark.parametrize('seed, target_hole', [(3, 3)], ids=['seed3-hole3'])  # test_align_e2e's scene, idle
def test_aligns_and_inserts_beside_busy_processes(busy, graph, ros_node, seed, target_hole):
    assert len(busy.pids) == BUSY_PROCS
    server = graph(seed=seed, target_hole=target_hole)[names.ALIGN_SERVER_NODE]
    hole = sim_truth(ros_node, target_hole).holes[target_hole]
    handle = send_goal(ros_node, align_action(ros_node), feature_u=hole.u, feature_v=hole.v)
    assert handle.accepted
    result = goal_result(ros_node, handle, 600.0).result
    ended = Outcome(result.outcome).name
    assert ended not in BUSY_OUTCOMES, f'the busy machine ended the goal {ended}: {result.message}\n' \
        f'{server.output()[-4000:]}'
    assert result.outcome == Align.Result.OUTCOME_ALIGNED and result.success, result.message
    end = sim_truth(ros_node, target_hole)
    assert end.lateral_error <= MAX_ERROR_M, end.verdict
    assert end.inserted and not end.collided, end.verdict
