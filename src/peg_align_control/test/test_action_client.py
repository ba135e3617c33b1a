"""SerializedActionClient: a goal response that arrives before rclpy has recorded the request
still completes the goal's future (ros2/rclpy#1123). Real rclpy, one process, no simulator."""

import threading
import time
import uuid

import pytest

rclpy = pytest.importorskip('rclpy')
from rclpy.action import ActionClient, ActionServer  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402

from peg_align_control.action_client import SerializedActionClient  # noqa: E402
from peg_align_interfaces.action import MoveTo  # noqa: E402


class SlowToRecord(dict):
    """rclpy's table of pending goal requests, slow to record one: widens the race's window."""

    def __setitem__(self, key, value):
        time.sleep(0.3)
        super().__setitem__(key, value)


def goal_answered(client_type) -> bool:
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
        executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()
        assert client.wait_for_server(timeout_sec=10.0)
        client._pending_goal_requests = SlowToRecord()
        done = threading.Event()
        client.send_goal_async(MoveTo.Goal()).add_done_callback(lambda _f: done.set())
        return done.wait(5.0)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_fast_goal_response_still_completes_the_future():
    assert goal_answered(SerializedActionClient)


def test_rclpy_own_client_has_the_race():
    # If this starts failing, the installed rclpy has ros2/rclpy#1519 and the subclass can go.
    assert not goal_answered(ActionClient)
