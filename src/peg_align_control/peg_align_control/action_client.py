"""An rclpy ActionClient whose requests cannot race their own responses.

rclpy 7.1.6 (the Jazzy wheels) sends a goal, cancel or result request and only then records its
sequence number. On a MultiThreadedExecutor another thread can take the response in between:
it logs "Ignoring unexpected goal response. There may be more than one action server" and the
request's future never completes (ros2/rclpy#1123, fixed upstream by ros2/rclpy#1519, not in
these wheels). The align server sends dozens of moves per goal from its execute thread, so
under load this shows as a move_to that "did not answer". One lock around sending-and-recording
and around taking responses closes the gap; on an rclpy with the fix it costs nothing. Only
public rclpy API: a goal's cancel and result requests go through `cancel` and `result` here,
which take the lock around the goal handle's own calls.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Any

from rclpy.action import ActionClient

if TYPE_CHECKING:
    from rclpy.action.client import ClientGoalHandle
    from rclpy.task import Future


class SerializedActionClient(ActionClient):
    def __init__(self, *args: Any, **kwargs: Any):
        self._request_lock = threading.RLock()
        super().__init__(*args, **kwargs)

    def send_goal_async(self, *args: Any, **kwargs: Any) -> Future:
        with self._request_lock:
            return super().send_goal_async(*args, **kwargs)

    def cancel(self, handle: ClientGoalHandle) -> Future:
        """handle.cancel_goal_async(), serialised with the responses."""
        with self._request_lock:
            return handle.cancel_goal_async()

    def result(self, handle: ClientGoalHandle) -> Future:
        """handle.get_result_async(), serialised with the responses."""
        with self._request_lock:
            return handle.get_result_async()

    def take_data(self) -> dict[str, Any]:
        with self._request_lock:
            return super().take_data()
