"""Fixtures for system tests: real node processes over DDS, one domain per test module.

    def test_x(launch, ros_node):
        sim = launch('puma_sim', 'puma_sim_node', {'seed': 3})
        ...   # ros_node is an rclpy node in this process, on the same domain

`graph(**puma_sim_params)` starts the product's whole graph (the end-to-end tests).
Everything a test starts is stopped when the test ends, pass or fail; on failure each
process's output is attached to the report.
"""

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from harness import DomainLease, NodeProcess, start_graph_nodes, wait_for_camera  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]
REAL_TIME_FACTOR = 2.0  # the simulator is kinematic; faster than real time keeps system tests short


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, 'rep_' + rep.when, rep)


@pytest.fixture(scope='module')
def ros_domain():
    """A ROS_DOMAIN_ID of this module's own; this process's environment is switched to it."""
    lease = DomainLease()
    saved = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')}
    os.environ.update(lease.env({}))
    yield lease
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
    lease.release()


@pytest.fixture
def launch(request, ros_domain):
    """Start a node executable: launch(package, executable, parameters=None, args=(), name=None).

    `command=[...]` instead starts a test helper script the same way (same domain, same stop).
    """
    started = []

    def _launch(package, executable, parameters=None, args=(), name=None, command=None):
        node = NodeProcess(package, executable, ros_domain.env(), parameters, args, name, command)
        started.append(node)
        return node

    yield _launch
    failed = any(getattr(request.node, 'rep_' + w, None) is not None
                 and getattr(request.node, 'rep_' + w).failed for w in ('setup', 'call'))
    for node in reversed(started):
        code = node.stop()
        if failed:
            request.node.add_report_section(
                'teardown', node.label, f'exit code {code}\n$ {" ".join(node.cmd)}\n{node.output()}')
        node.cleanup_log()


@pytest.fixture(scope='module')
def ros_context(ros_domain):
    """rclpy initialised in this process on the module's domain."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def ros_node(ros_context, request):
    """A plain rclpy node in the test process with its own executor thread-free spinning helper."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node('test_' + request.node.name.replace('[', '_').replace(']', '_')[:40]
                             .replace('-', '_').replace('.', '_'), context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    node.executor_for_test = executor
    yield node
    executor.remove_node(node)
    executor.shutdown()
    node.destroy_node()


@pytest.fixture
def graph(launch, ros_node):
    """start(presets=(), server=None, **sim_overrides): the product's graph (puma_sim_node,
    tracker, fitter, align_server) with its own configuration (config/align_demo.yaml through the
    launcher's loader), the simulator presets named, these align_server parameters (a dict) and
    these puma_sim_node parameters; each node waited
    for until it logged its ready line, then until the tracker has camera images (before that
    the server rejects every goal). Returns the node processes by node name (their output is
    each node's log)."""
    def start(presets=(), server=None, **sim):
        sim = {'real_time_factor': REAL_TIME_FACTOR, **sim}
        overrides = ([f'puma_sim_node.{k}={v}' for k, v in sim.items()]
                     + [f'align_server.{k}={v}' for k, v in (server or {}).items()])
        nodes = start_graph_nodes(launch, overrides, presets)
        wait_for_camera(ros_node)
        return nodes

    return start
