"""SerializedActionClient: a goal response that arrives before rclpy has recorded the request
still completes the goal's future (ros2/rclpy#1123). Real rclpy, one process, no simulator."""

import threading
import uuid

import pytest

rclpy = pytest.importorskip('rclpy')
from rclpy.action import ActionClient, ActionServer  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402

from peg_align_control.action_client import SerializedActionClient  # noqa: E402
from peg_align_interfaces.action import MoveTo  # noqa: E402

RESPONSE_WAIT_S = 10.0  # bound on waiting for the server's answer (it comes in milliseconds)


class RecordAfter(dict):
    """rclpy's table of pending goal requests, recording a request only once `event` is set: the
    response has been taken by another thread (the race happens every time, not by chance)."""

    def __init__(self, event: threading.Event):
        super().__init__()
        self.event = event

    def __setitem__(self, key, value):
        assert self.event.wait(RESPONSE_WAIT_S), 'the goal response never reached the executor'
        super().__setitem__(key, value)


def goal_answered(client_type) -> bool:
    """Whether a goal's future completes when its response is taken between the request being
    sent and it being recorded."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('action_race', context=context)
    name = f'race_{uuid.uuid4().hex}'  # no other process can serve it
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    try:
        def execute(handle):
            handle.succeed()
            return MoveTo.Result(success=True)

        ActionServer(node, MoveTo, name, execute_callback=execute)
        client = client_type(node, MoveTo, name)
        taking, handled = threading.Event(), threading.Event()
        take_data, execute_data = client.take_data, client.execute

        def take():
            taking.set()  # an executor thread has the response (the serialised client blocks here)
            return take_data()

        async def handle(data):
            await execute_data(data)
            if 'goal' in data:
                handled.set()

        client.take_data, client.execute = take, handle
        executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()
        assert client.wait_for_server(timeout_sec=10.0)
        # rclpy's own client handles the response at once: record after it did; the serialised
        # one cannot take it before the request is recorded: record once a thread is trying.
        client._pending_goal_requests = RecordAfter(taking if hasattr(client, '_request_lock') else handled)
        future = client.send_goal_async(MoveTo.Goal())
        assert handled.wait(RESPONSE_WAIT_S), 'the goal response was never handled'
        return future.done()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_fast_goal_response_still_completes_the_future():
    assert goal_answered(SerializedActionClient)


def test_rclpy_own_client_has_the_race():
    # If this starts failing, the installed rclpy has ros2/rclpy#1519 and the subclass can go.
    assert not goal_answered(ActionClient)
