"""Unit tests of call_with_resend: a fake service client whose responses are lost at will (no ROS graph)."""

import time

import pytest
from rclpy.task import Future

from peg_align_vision.node_support import call_with_resend


class LossyClient:
    """Answers the requests numbered (from 0) in `answered`; the other responses are lost."""

    srv_name = '/fake/service'

    def __init__(self, answered):
        self.answered = set(answered)
        self.sent: list[tuple[str, Future]] = []
        self.removed: list[Future] = []
        self.waits: list[float] = []

    def call_async(self, request):
        future = Future()
        self.sent.append((request, future))
        return future

    def remove_pending_request(self, future):
        self.removed.append(future)

    def wait(self, future, timeout_s):
        """The `wait` callable: the answer at once, or nothing after timeout_s."""
        self.waits.append(timeout_s)
        n = [f for _, f in self.sent].index(future)
        if n in self.answered:
            future.set_result(f'response {n}')
            return True
        time.sleep(timeout_s)
        return False

    def futures(self):
        return [f for _, f in self.sent]


def test_a_lost_first_answer_is_resent_after_the_resend_interval():
    client = LossyClient(answered={1})
    assert call_with_resend(client, 'request', 5.0, client.wait, resend_s=0.05) == 'response 1'
    assert [r for r, _ in client.sent] == ['request', 'request']
    assert client.removed == client.futures()[:1]  # the lost one no longer pending
    assert client.waits[0] == pytest.approx(0.05)


def test_after_the_first_answer_nothing_is_resent():
    client = LossyClient(answered={0})
    assert call_with_resend(client, 'first', 5.0, client.wait, resend_s=0.05) == 'response 0'
    with pytest.raises(TimeoutError, match=r'/fake/service: no answer within 0.2 s \(1 request sent\)'):
        call_with_resend(client, 'stop', 0.2, client.wait, resend_s=0.05)
    assert [r for r, _ in client.sent] == ['first', 'stop']
    assert client.waits[1] == pytest.approx(0.2, abs=0.01)  # the whole timeout, on one request
    assert client.removed == client.futures()[1:]


def test_a_never_answered_client_gives_up_at_the_timeout():
    client = LossyClient(answered=())
    start = time.monotonic()
    with pytest.raises(TimeoutError, match=r'/fake/service: no answer within 0.3 s \(\d+ requests sent\)'):
        call_with_resend(client, 'request', 0.3, client.wait, resend_s=0.1)
    assert 0.3 <= time.monotonic() - start < 0.6
    assert 3 <= len(client.sent) <= 4
    assert client.removed == client.futures()  # none left pending
    assert all(t <= 0.1 + 1e-9 for t in client.waits)


def test_no_resend_when_asked_for_none():
    client = LossyClient(answered={1})
    with pytest.raises(TimeoutError, match=r'\(1 request sent\)'):
        call_with_resend(client, 'start', 0.1, client.wait, resend_s=None)
    assert len(client.sent) == 1


def test_an_answer_arriving_as_the_wait_gives_up_is_taken():
    client = LossyClient(answered=())

    def late(future, timeout_s):
        future.set_result('just in time')
        return False

    assert call_with_resend(client, 'request', 1.0, late, resend_s=0.05) == 'just in time'
    assert len(client.sent) == 1
