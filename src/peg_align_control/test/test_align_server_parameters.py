"""align_server's parameters, refused as a user sees it: a bad workspace box at start-up is one
`ERROR: bad parameter` line and exit code 2 (its main is run_node), and every parameter set live
(`ros2 param set`) is refused as read-only, not taken and ignored. The node is built in this
process, in a namespace of its own, and never spun: no graph."""

import uuid

import pytest

rclpy = pytest.importorskip('rclpy')
from rclpy.parameter import Parameter  # noqa: E402

from peg_align_common.node_support import BAD_PARAMETERS_EXIT, run_node  # noqa: E402
from peg_align_control.align_server import PARAMS, AlignServer  # noqa: E402


def own_namespace() -> list[str]:
    return ['align_server', '--ros-args', '-r', f'__ns:=/unit_{uuid.uuid4().hex}']


def must_not_start():
    node = AlignServer()
    node.destroy_node()
    raise AssertionError('align_server started with a bad parameter')


@pytest.mark.parametrize('low, high, words', [
    ('[0.8, 0.0, 0.1]', '[0.7, 0.15, 0.22]', 'workspace_min_m [0.8, 0.0, 0.1] must be finite and below '
                                             'workspace_max_m [0.7, 0.15, 0.22] on every axis'),
    ('[0.4, 0.0]', '[0.7, 0.15, 0.22]', 'workspace_min_m and workspace_max_m need 3 values (X, Y, Z), got 2 '
                                        'and 3'),
], ids=['min above max', 'two values'])
def test_a_bad_workspace_box_is_refused_at_start_with_a_reason(capsys, low, high, words):
    args = own_namespace() + ['-p', f'workspace_min_m:={low}', '-p', f'workspace_max_m:={high}']
    assert run_node(must_not_start, args) == BAD_PARAMETERS_EXIT
    assert capsys.readouterr().err.strip() == f'ERROR: bad parameter: {words}'


def test_an_unknown_method_is_refused_at_start_with_the_choices(capsys):
    args = own_namespace() + ['-p', 'method:=fastest']
    assert run_node(must_not_start, args) == BAD_PARAMETERS_EXIT
    words = "method must be one of ['product', 'paper'] (got 'fastest')"
    assert capsys.readouterr().err.strip() == f'ERROR: bad parameter: {words}'


def test_at_most_twelve_parameters_none_of_which_picks_an_old_loop():
    names = [spec.name for spec in PARAMS]
    assert len(names) <= 12, names
    assert 'method' in names


def test_every_parameter_set_live_is_refused_as_read_only():
    rclpy.init(args=own_namespace())
    try:
        node = AlignServer()
        try:
            for spec in PARAMS:
                before = node.get_parameter(spec.name).value
                (result,) = node.set_parameters([Parameter(spec.name, value=spec.default)])
                assert not result.successful, spec.name
                assert result.reason == f'Trying to set a read-only parameter: {spec.name}.'
                assert node.get_parameter(spec.name).value == before
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
