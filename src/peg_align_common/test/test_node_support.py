"""Unit tests of call_with_resend (a fake service client whose responses are lost or late at will)
and of config_specs (no ROS graph)."""

import re
import threading
import time
from dataclasses import dataclass

import pytest
from rclpy.task import Future

from peg_align_common.node_support import Described, call_with_resend, config_specs


class FakeClient:
    """Answers the requests numbered (from 0) in `answered`, each `delay_s` after it was sent;
    the other responses are lost."""

    srv_name = '/fake/service'

    def __init__(self, answered, delay_s=0.0):
        self.answered, self.delay_s = set(answered), delay_s
        self.sent: list[tuple[str, Future]] = []
        self.sent_at: list[float] = []
        self.removed: list[Future] = []
        self.timers: list[threading.Timer] = []

    def call_async(self, request):
        future = Future()
        n = len(self.sent)
        self.sent.append((request, future))
        self.sent_at.append(time.monotonic())
        if n in self.answered:
            timer = threading.Timer(self.delay_s, future.set_result, [f'response {n}'])
            self.timers.append(timer)
            timer.start()
        return future

    def remove_pending_request(self, future):
        self.removed.append(future)

    @staticmethod
    def wait(future, timeout_s):
        """The `wait` callable (as the nodes' executor thread would complete the future)."""
        deadline = time.monotonic() + timeout_s
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.002)
        return future.done()

    def futures(self):
        for timer in self.timers:
            timer.join()
        return [f for _, f in self.sent]


def test_a_lost_first_answer_is_resent_after_the_resend_interval():
    client = FakeClient(answered={1})
    assert call_with_resend(client, 'request', 5.0, client.wait, resend_s=0.05) == 'response 1'
    assert [r for r, _ in client.sent] == ['request', 'request']
    assert client.removed == client.futures()[:1]  # the lost one no longer pending


def test_a_slow_server_is_answered_by_its_first_response():
    # Each answer comes 0.3 s after its request, after the resends at 0.05, 0.15 and 0.35 s:
    # dropping a request at its resend would take a later answer, not the first.
    client = FakeClient(answered=range(100), delay_s=0.3)
    assert call_with_resend(client, 'request', 5.0, client.wait, resend_s=0.05) == 'response 0'
    assert 3 <= len(client.sent) <= 4
    futures = client.futures()
    # the later ones dropped (those still unanswered when the first answer came)
    assert client.removed and {id(f) for f in client.removed} <= {id(f) for f in futures[1:]}


def test_a_client_answered_before_is_resent_to_when_its_server_was_restarted():
    # The first call was answered; the server then restarted, and its new response writer has
    # not matched the client yet, so the next call's first answer is lost (a respawned tracker).
    client = FakeClient(answered={0, 2})
    assert call_with_resend(client, 'first', 5.0, client.wait, resend_s=0.05) == 'response 0'
    assert call_with_resend(client, 'detect', 5.0, client.wait, resend_s=0.05) == 'response 2'
    assert [r for r, _ in client.sent] == ['first', 'detect', 'detect']
    assert client.removed == client.futures()[1:2]


def test_a_never_answered_client_gives_up_at_the_timeout_resending_ever_less_often():
    client = FakeClient(answered=())
    start = time.monotonic()
    # sends due at 0, 0.05, 0.15, 0.35 and 0.75 s; the next would be at 1.55 s
    with pytest.raises(TimeoutError, match=r'/fake/service: no answer within 1.2 s \(5 requests sent\)'):
        call_with_resend(client, 'request', 1.2, client.wait, resend_s=0.05)
    assert time.monotonic() - start >= 1.2
    gaps = [b - a for a, b in zip(client.sent_at, client.sent_at[1:])]
    assert all(gap >= 0.05 * 2 ** k - 0.005 for k, gap in enumerate(gaps)), gaps  # doubling
    assert client.removed == client.futures()  # none left pending


def test_no_resend_when_asked_for_none():
    client = FakeClient(answered={1})
    with pytest.raises(TimeoutError, match=r'\(1 request sent\)'):
        call_with_resend(client, 'start', 0.1, client.wait, resend_s=None)
    assert len(client.sent) == 1


@dataclass(frozen=True)
class _Config:
    size_px: int = 15
    gain: float = 0.5
    on: bool = True


def test_config_specs_take_names_and_defaults_from_the_dataclass():
    specs = config_specs(_Config, {'size_px': Described('side, px', 7, 101, step=2),
                                   'gain': Described('gain', 0.0, 1.0, read_only=True),
                                   'on': Described('switch')}, prefix='x_')
    assert [(s.name, s.default) for s in specs] == [('x_size_px', 15), ('x_gain', 0.5), ('x_on', True)]
    assert (specs[0].low, specs[0].high, specs[0].step) == (7, 101, 2) and specs[1].read_only


@pytest.mark.parametrize('described, words', [
    ({'size_px': Described('side'), 'gain': Described('gain')}, "not described: ['on']"),
    ({'size_px': Described('s'), 'gain': Described('g'), 'on': Described('o'), 'old': Described('x')},
     "described but not fields: ['old']"),
])
def test_config_specs_refuse_a_field_left_out_or_one_that_is_not_there(described, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        config_specs(_Config, described)
