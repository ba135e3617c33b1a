"""align_client's refusals, as the operator sees them: a command line argparse refuses, a hole
number with no candidate, a goal the server ended as invalid. A stand-in for the ROS side (no graph)."""

from types import SimpleNamespace

import pytest

pytest.importorskip('rclpy')
from action_msgs.msg import GoalStatus  # noqa: E402

from peg_align_control import align_client  # noqa: E402
from peg_align_interfaces.action import Align  # noqa: E402

CANDIDATES = [(120.5, 98.0), (60.0, 50.0)]


class StandIn:
    """What align_client.run uses of AlignClient: /tracker/detect's answer and the /align action
    (its goals recorded; each accepted and aborted at once as INVALID_GOAL with `reason`)."""

    def __init__(self, reason=''):
        self.found = SimpleNamespace(candidates=[SimpleNamespace(u=u, v=v, quality=0.9, radius_px=1.3)
                                                 for u, v in CANDIDATES])
        self.goals = []
        self.action = SimpleNamespace(wait_for_server=lambda timeout_sec: True, send_goal_async=self._send,
                                      server_is_ready=lambda: True)
        self.reason = reason
        self.first_image = None
        self.node = SimpleNamespace(get_clock=lambda: SimpleNamespace(now=lambda: None))

    def detect(self):
        return self.found

    def spin_until(self, predicate, timeout_s):
        return predicate()

    def wait(self, handle, timeout_s, what):
        return handle

    def on_feedback(self, message):
        pass

    def _send(self, goal, feedback_callback=None):
        self.goals.append(goal)
        result = Align.Result(outcome=Align.Result.OUTCOME_INVALID_GOAL, message=self.reason)
        response = SimpleNamespace(status=GoalStatus.STATUS_ABORTED, result=result)
        done = SimpleNamespace(done=lambda: True, result=lambda: response)
        return SimpleNamespace(accepted=True, get_result_async=lambda: done)


def test_a_hole_number_with_no_candidate_is_refused_before_any_goal(capsys):
    client = StandIn()
    assert align_client.run(client, align_client.parse_args(['--hole', '2'])) == 2
    out, err = capsys.readouterr()
    assert err.strip() == 'no candidate 2: 2 found'
    assert 'hole 1: (60.00, 50.00) px' in out  # the candidates there are, listed
    assert client.goals == []


def test_an_invalid_goal_prints_the_servers_reason_from_the_result_and_exits_2(capsys):
    shown = 'invalid goal: pixel (300, 50) is outside the 256x242 image'
    client = StandIn(reason=shown)
    assert align_client.run(client, align_client.parse_args(['--pixel', '300', '50'])) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == shown
    assert [(g.feature_u, g.feature_v) for g in client.goals] == [(300.0, 50.0)]


@pytest.mark.parametrize('argv, method', [([], 255), (['--method', 'paper'], 1),
                                          (['--method', 'product'], 0)])
def test_the_goal_leaves_the_method_to_the_server_unless_told(argv, method):
    client = StandIn(reason='invalid goal: stop here')
    align_client.run(client, align_client.parse_args(['--hole', '0', *argv]))
    assert client.goals[-1].method == method


@pytest.mark.parametrize('argv, words', [
    ([], 'one of the arguments --pixel --hole --list --sim-target is required'),
    (['--hole', '0', '--pixel', '1', '2'], 'argument --pixel: not allowed with argument --hole'),
    (['--hole', 'first'], "argument --hole: invalid int value: 'first'"),
    (['--list', '--stop-rule', 'fast'], "argument --stop-rule: invalid choice: 'fast'"),
], ids=['no target', 'two targets', 'hole not a number', 'unknown stop rule'])
def test_a_bad_command_line_is_refused_with_usage_and_exit_2(capsys, argv, words):
    with pytest.raises(SystemExit) as done:
        align_client.parse_args(argv)
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith('usage: align_client') and f'align_client: error: {words}' in err, err
