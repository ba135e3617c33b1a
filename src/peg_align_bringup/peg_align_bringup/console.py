"""console: the operator console, a web page on this machine (wiring only).

    ros2 run peg_align_bringup console                        view only, http://127.0.0.1:8080/
    ros2 run peg_align_bringup console --ros-args -p enable_motion:=true -p port:=8081

The page shows the wrist camera live with the tracker's candidates, the tracked hole and its
state, the peg's self-mask, the open sweep's samples and every fitted image-ellipse with its
centre; the alignment's phase, position, size and step; and at the end the positions table and
the outcome. With enable_motion true a click on a hole starts an /align goal (the nearest
candidate within select_radius_px, as align_client --pixel takes it) and the page can cancel it.
The model is console_state.py, the web side console_web.py.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import sys
import threading
import time
from collections import deque
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

from peg_align_bringup import console_state as model
from peg_align_bringup.console_web import WebServer, make_app
from peg_align_common import contract, grey_image, vision_names
from peg_align_common.grey_image import BadImage
from peg_align_common.node_support import (
    LATCHED,
    Spec,
    ThrottledWarnings,
    declare,
    relative,
    run_node,
)
from peg_align_control import names
from peg_align_control.protocols import outcome_name
from peg_align_interfaces.action import Align
from peg_align_interfaces.msg import AlignResult, FeaturePoint, ImageEllipse
from peg_align_interfaces.srv import DetectFeatures

PARAMS = (
    Spec('host', '127.0.0.1', 'address to serve on (localhost only unless told otherwise)', read_only=True),
    Spec('port', 8080, 'TCP port of the page (0: any free port, said in the ready line)', 0, 65535,
         read_only=True),
    Spec('enable_motion', False, 'true: a click on the page may start an alignment (false: view only)',
         read_only=True),
    Spec('max_fps', 15.0, 'camera frames a second sent to each page, at most', 1.0, 60.0, read_only=True),
    Spec('select_radius_px', vision_names.SELECT_RADIUS_PX,
         "px, a click takes the nearest candidate this close (align_server's own select_radius_px decides "
         "the goal)", 0.5, 100.0, read_only=True),
    Spec('candidates_period_s', 1.0, 's (wall) between /tracker/detect calls while no alignment runs',
         0.1, 60.0, read_only=True),
)
GOAL_ANSWER_S = 10.0  # s (wall) for align_server to accept a goal
CANCEL_ANSWER_S = 5.0
DETECT_ANSWER_S = 10.0  # s (wall): a detect call unanswered this long is dropped (a tracker restarted)
RESULT_TOPIC_GRACE_S = 5.0  # s (wall): the latched /align/result ends the goal if the action's reply is lost


def _summary(result) -> dict:
    return model.result_summary(outcome_name(result.outcome), result.success,
                                result.message, result.positions, result.probe_moves, result.swept_angle,
                                result.duration, result.final_x, result.final_y)


class ConsoleNode(Node):
    def __init__(self):
        super().__init__('console')
        p = declare(self, PARAMS)
        self.state = model.ConsoleState(p['enable_motion'], p['select_radius_px'])
        self._warnings = ThrottledWarnings(self.get_logger())
        self._goal_lock = threading.Lock()
        self._handle = None
        self._topic_result: tuple[float, object] | None = None  # (monotonic s, AlignResult) of this goal
        # rclpy's action client is not safe to call from another thread (a reply can come before
        # its future is registered): the page's requests run on the executor, queued here.
        self._calls: deque = deque()
        self._wake = self.create_guard_condition(self._run_calls)
        self.create_subscription(Image, relative(contract.IMAGE_TOPIC), self._on_image,
                                 qos_profile_sensor_data)
        self.create_subscription(Image, relative(vision_names.SELF_MASK_TOPIC), self._on_mask, LATCHED)
        self.create_subscription(FeaturePoint, relative(vision_names.FEATURE_TOPIC), self._on_feature, 50)
        self.create_subscription(ImageEllipse, relative(vision_names.ELLIPSE_TOPIC), self._on_ellipse, 10)
        self.create_subscription(AlignResult, relative(names.RESULT_TOPIC), self._on_result, LATCHED)
        self._action = ActionClient(self, Align, relative(names.ALIGN_ACTION))
        self._detect = self.create_client(DetectFeatures, relative(vision_names.DETECT_SERVICE))
        self._detecting: tuple[float, object] | None = None  # (monotonic s, future) of the open call
        self.create_timer(p['candidates_period_s'], self._ask_candidates)
        self.create_timer(1.0, self._check_result_topic)
        page = Path(get_package_share_directory('peg_align_bringup')) / 'console' / 'index.html'
        self._web = WebServer(make_app(self.state, self, page, p['max_fps'], p['host']), p['host'], p['port'])
        self._web.start()
        mode = 'motion enabled' if p['enable_motion'] else 'view only'
        self.get_logger().info(f'{model.CONSOLE_READY}: http://{p["host"]}:{self._web.port}/ ({mode})')

    def destroy_node(self) -> None:
        self._web.stop()
        super().destroy_node()

    # --- what the graph says ---------------------------------------------------------------------
    def _on_image(self, msg):
        try:
            self.state.set_frame(grey_image.from_message(msg).copy())
        except BadImage as err:
            self._warnings.warn(f'camera image not shown: {err}')

    def _on_mask(self, msg):
        if not msg.width:
            self.state.set_mask(None)
            return
        try:
            self.state.set_mask(grey_image.from_message(msg) > 0)
        except BadImage as err:
            self._warnings.warn(f'self-mask not shown: {err}')

    def _on_feature(self, msg):
        self.state.set_feature(msg.u, msg.v, msg.state, msg.message)

    def _on_ellipse(self, msg):
        self.state.add_fit(msg.sweep_id, msg.final, msg.valid, (msg.a, msg.b, msg.c, msg.d, msg.e, msg.f),
                           msg.size_px2, msg.center_sigma_px, zip(msg.sample_u, msg.sample_v))

    def _on_result(self, msg):
        if self._handle is None:  # a goal from elsewhere (align_client), or the last one before this console
            self.state.finished(_summary(msg))
        else:
            self._topic_result = (time.monotonic(), msg)

    def _check_result_topic(self):
        """The server publishes the result before it answers the action: if that answer is lost,
        the topic's copy ends the goal on the page."""
        seen = self._topic_result
        late = seen is not None and time.monotonic() - seen[0] > RESULT_TOPIC_GRACE_S
        if self._handle is not None and late:
            self.get_logger().warning('no action result for the goal: its /align/result is shown instead')
            self.state.finished(_summary(seen[1]))
            self._handle, self._topic_result = None, None

    def _ask_candidates(self):
        if self._detecting is not None:
            since, future = self._detecting
            if time.monotonic() - since < DETECT_ANSWER_S:
                return
            self._detect.remove_pending_request(future)  # the tracker went away mid-call
            self._detecting = None
        if self.state.running or not self._detect.service_is_ready():
            return
        future = self._detect.call_async(DetectFeatures.Request())
        self._detecting = (time.monotonic(), future)
        future.add_done_callback(self._on_candidates)

    def _on_candidates(self, future):
        self._detecting = None
        with contextlib.suppress(Exception):  # a detect that failed: the next period asks again
            response = future.result()
            if response.success:
                self.state.set_candidates([(c.u, c.v, c.radius_px) for c in response.candidates])

    # --- what the page asks (console_web.Actions; on the web's worker threads) -------------------
    def _run_calls(self):
        while self._calls:
            self._calls.popleft()()

    def _on_executor(self, make_future) -> concurrent.futures.Future:
        """make_future() (an rclpy call) run on the executor; a future of its done rclpy future."""
        answer = concurrent.futures.Future()

        def call():
            try:
                future = make_future()
            except Exception as err:  # noqa: BLE001 (the page gets the reason)
                answer.set_exception(err)
                return
            future.add_done_callback(lambda done: answer.done() or answer.set_result(done))

        self._calls.append(call)
        self._wake.trigger()
        return answer

    def _cancel_if_accepted(self, answer: concurrent.futures.Future) -> None:
        """A goal accepted after the page was told it failed: nobody follows it, so it is canceled."""
        with contextlib.suppress(Exception):
            handle = answer.result().result()
            if handle.accepted:
                self.get_logger().warning('a goal accepted after its answer timed out: canceling it')
                self._calls.append(handle.cancel_goal_async)
                self._wake.trigger()

    def start(self, request: model.AlignRequest) -> tuple[bool, str]:
        with self._goal_lock:
            if self.state.running:
                return False, 'an alignment is running (one goal at a time)'
            if not self._action.server_is_ready():
                return False, f'{names.ALIGN_ACTION} is not available: is align_server running?'
            goal = Align.Goal(feature_u=request.u, feature_v=request.v, insert=request.insert,
                              stop_rule=(Align.Goal.STOP_RULE_PAPER if request.stop_rule == 'paper'
                                         else Align.Goal.STOP_RULE_NOISE_AWARE))
            self.state.goal_sent(request)
            answer = self._on_executor(lambda: self._action.send_goal_async(
                goal, feedback_callback=self._on_feedback))
            try:
                handle = answer.result(GOAL_ANSWER_S).result()
            except concurrent.futures.TimeoutError:
                answer.add_done_callback(self._cancel_if_accepted)
                reason = f'align_server did not answer within {GOAL_ANSWER_S:g} s'
                self.state.goal_answered(False, reason)
                return False, reason
            if not handle.accepted:  # (align_server accepts every goal and aborts a bad one with its reason)
                reason = 'align_server rejected the goal'
                self.state.goal_answered(False, reason)
                return False, reason
            self._handle, self._topic_result = handle, None
            self.state.goal_answered(True)
            self._calls.append(lambda: handle.get_result_async().add_done_callback(
                lambda done: self._on_goal_done(handle, done)))
            self._wake.trigger()
            self.get_logger().info(f'alignment started from the page at ({request.u:.1f}, '
                                   f'{request.v:.1f}) px')
            return True, ''

    def cancel(self) -> tuple[bool, str]:
        handle = self._handle
        if handle is None or not self.state.running:
            return False, 'no alignment of this console is running'
        try:
            answer = self._on_executor(handle.cancel_goal_async).result(CANCEL_ANSWER_S).result()
        except concurrent.futures.TimeoutError:
            return False, f'align_server did not answer the cancel within {CANCEL_ANSWER_S:g} s'
        if not answer.goals_canceling:
            return False, 'align_server refused the cancel (the goal may have just ended)'
        self.state.notice('cancel requested: the arm stops')
        return True, ''

    def _on_feedback(self, message):
        fb = message.feedback
        self.state.feedback(fb.position, fb.phase, fb.phase_name, fb.message, fb.x, fb.y, fb.last_size_px2)

    def _on_goal_done(self, handle, future):
        if handle is not self._handle:
            return  # ended already (its /align/result was shown)
        try:
            self.state.finished(_summary(future.result().result))
        except Exception as err:  # the server went away mid-goal
            self.state.finished(dict(outcome='UNKNOWN', success=False, message=f'no result: {err}',
                                     positions=[], probe_moves=0, swept_angle_rad=None, duration_s=None,
                                     final_x=None, final_y=None))
        self._handle = None


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(ConsoleNode, args))


if __name__ == '__main__':
    main()
