"""The Robot and Vision protocols over ROS: the robot contract (move_to, tool pose, joint states),
the tracker, the fitter.

The alignment procedure is sequential and blocking, so it runs inside the action's execute
callback on a MultiThreadedExecutor with a ReentrantCallbackGroup: while that thread waits
here (on a threading.Event, always with a timeout), the executor's other threads deliver the
responses, results and messages it waits for. Nothing here may be used from a
single-threaded executor.

What the robot "knows" is what its driver reports (the tool pose, the final joint's angle, the
results of its moves), never the simulator's ground truth.

Both adapters share the server's InputWatch: a goal ends STALE_INPUT when the joint states, the
tool pose or the tracker's features stop (nothing new on the robot's clock and the wall clock
both), or the camera freezes; and its ClockWatch: every wait that times out says what the
robot's clock did meanwhile (it stood still: the robot stalled; or it ran).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import String

from peg_align_common import contract, vision_names
from peg_align_common.node_support import LATCHED, RESEND_S, TimeBaseCheck, call_with_resend, relative
from peg_align_common.robot_description import joint_limits
from peg_align_control.action_client import SerializedActionClient
from peg_align_control.clock_watch import CLOCK_STILL_S, ClockWatch
from peg_align_control.input_watch import InputWatch
from peg_align_control.protocols import (
    Canceled,
    FeatureLost,
    FeatureOccluded,
    FeatureView,
    FitFailed,
    JointLimit,
    OutsideWorkspace,
    Pose,
    RobotRefused,
    StaleInput,
    Sweep,
    WaitTimeout,
)
from peg_align_interfaces.action import MoveTo
from peg_align_interfaces.msg import FeaturePoint
from peg_align_interfaces.srv import DetectFeatures, SelectFeature, SweepControl

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time
    from rclpy.callback_groups import CallbackGroup
    from rclpy.client import Client
    from rclpy.node import Node
    from rclpy.task import Future

JOINTS_STREAM, TOOL_STREAM, FEATURES_STREAM = 'joints', 'tool', 'features'
# The tracker's features, reliable but shallow: a server that falls behind (a busy computer)
# takes the newest frames, not a second and a half of old ones queued behind them (as a queue
# 50 deep holds at 30 frames a second). Every wait wants frames from after it began; the fitter, which
# needs every sample, keeps its own deep queue.
FEATURES_DEPTH = 10


def stream_descriptions(joint_name: str) -> dict[str, str]:
    """What each watched stream's silence tells the user (InputWatch's `describe`)."""
    return {JOINTS_STREAM: f'no {joint_name} angle on {contract.JOINT_STATES_TOPIC} (the robot driver '
                           f'stopped publishing its joint states?)',
            TOOL_STREAM: f'no tool pose on {contract.TOOL_POSE_TOPIC} (the robot driver stopped '
                         f'publishing it?)',
            FEATURES_STREAM: f'no tracked feature on {vision_names.FEATURE_TOPIC} (the camera stopped, '
                             f'or the tracker: see its log)'}


POLL_S = 0.05  # wall s between looks at the robot's clock while a wait blocks


def _done_within(future, timeout_s: float, clock: ClockWatch | None = None) -> bool:
    """Block (bounded) until an rclpy future is done (the executor's other threads complete it),
    sampling `clock` meanwhile."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    deadline = time.monotonic() + timeout_s
    while not (future.done() or done.is_set()):
        left = deadline - time.monotonic()
        if left <= 0:
            return False
        done.wait(min(left, POLL_S))
        if clock is not None:
            clock.sample()
    return True


def wait_for(future: Future, timeout_s: float, what: str, clock: ClockWatch) -> Any:
    """Block (bounded) until an rclpy future is done; its result, or WaitTimeout saying what the
    robot's clock did meanwhile."""
    start = clock.begin()
    if not _done_within(future, timeout_s, clock):
        raise clock.timeout(f'{what} did not answer within {timeout_s:g} s', start)
    return future.result()


def wait_on_clock(future: Future, clock: ClockWatch, limit_s: float, stall_s: float, what: str,
                  poll_s: float = POLL_S, check: Callable[[], None] | None = None) -> Any:
    """Block until an rclpy future is done, `limit_s` judged on the robot's clock (sim time
    under use_sim_time, which may run far slower than the wall), or WaitTimeout. A clock that
    stands still for `stall_s` of wall time (a stalled simulator) also ends the wait. `check` is
    called at every poll and may raise (stale input)."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    start = clock.begin()
    while not (future.done() or done.wait(poll_s)):
        now = clock.sample()
        if clock.still_for() > stall_s:
            raise clock.timeout(f'{what} did not come', start)
        if now - start.robot_s > limit_s:
            raise clock.timeout(f'{what} did not come within {limit_s:g} s of robot time', start)
        if check is not None:
            check()
    return future.result()


def call_service(client: Client, request: object, timeout_s: float, what: str, clock: ClockWatch,
                 resend: bool = True) -> Any:
    """The service's response, or WaitTimeout saying what the robot's clock did meanwhile. A
    fresh client's request is resent while unanswered (call_with_resend), unless `resend` is
    False: for one that must not run twice."""
    start = clock.begin()
    if not client.wait_for_service(timeout_sec=timeout_s):
        raise clock.timeout(f'service {client.srv_name} ({what}) is not available after {timeout_s:g} s: '
                            f'is the node running?', start)
    try:
        return call_with_resend(client, request, timeout_s,
                                lambda future, left: _done_within(future, left, clock),
                                RESEND_S if resend else None)
    except TimeoutError as err:
        raise clock.timeout(f'{what} did not answer: {err}', start) from err


CLOCK_JUMP_BACK_S = 5.0  # a stamp this much older than the newest: the robot's clock restarted


def clock_s(node: Node) -> float:
    return node.get_clock().now().nanoseconds * 1e-9


def node_clock(node: Node, timeout_s: float) -> ClockWatch:
    """A ClockWatch on the node's clock (the robot's), a stall being CLOCK_STILL_S of it standing
    still, or most of `timeout_s` when that is shorter (a wait must be able to say so)."""
    return ClockWatch(lambda: clock_s(node), min(CLOCK_STILL_S, 0.9 * timeout_s))


def stamp_s(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class RosRobot:
    """Robot protocol over the robot contract (peg_align_common.contract, docs/robot-driver.md):
    MoveTo goals for motion; the driver's tool pose (PoseStamped) and the final joint's angle
    (JointState) for the pose; the final joint's limits from the driver's URDF, where it publishes
    one. No kinematics: the driver knows its arm and its tool."""

    def __init__(self, node: Node, group: CallbackGroup, *, joint_name: str, linear_speed: float,
                 turn_rate: float, timeout_s: float, watch: InputWatch, clock: ClockWatch | None = None):
        self._node = node
        self._watch = watch
        self._clock = clock or node_clock(node, timeout_s)
        self._joint_name = joint_name
        self._linear_speed, self._turn_rate = linear_speed, turn_rate
        self._timeout_s = timeout_s
        self._client = SerializedActionClient(node, MoveTo, relative(contract.MOVE_TO_ACTION),
                                              callback_group=group)
        self._lock = threading.Lock()
        self._tool: PoseStamped | None = None
        self._theta: float | None = None
        self._newest_s = -math.inf  # the newest tool-pose stamp (robot clock)
        self._frame_warned = False
        self._goal_handle = None
        self._canceled = False
        self._time_base = TimeBaseCheck(node)
        node.create_subscription(PoseStamped, relative(contract.TOOL_POSE_TOPIC), self._on_tool,
                                 qos_profile_sensor_data, callback_group=group)
        node.create_subscription(JointState, relative(contract.JOINT_STATES_TOPIC), self._on_joints,
                                 qos_profile_sensor_data, callback_group=group)
        self._limits: tuple[float, float] | None = None
        self._described = threading.Event()  # a robot description arrived (with limits or none)
        node.create_subscription(String, relative(contract.ROBOT_DESCRIPTION_TOPIC), self._on_description,
                                 LATCHED, callback_group=group)

    def _on_description(self, msg: String):
        topic = self._node.resolve_topic_name(relative(contract.ROBOT_DESCRIPTION_TOPIC))
        try:
            limits = joint_limits(msg.data, self._joint_name)
        except ValueError as err:
            self._node.get_logger().warning(f'{topic}: {err}; the driver\'s refusals alone bound the sweeps')
            limits = None
        with self._lock:
            changed, self._limits = limits != self._limits or not self._described.is_set(), limits
        self._described.set()
        if changed:
            said = (f'[{math.degrees(limits[0]):.1f}, {math.degrees(limits[1]):.1f}] deg' if limits else
                    'none (the driver\'s refusals alone bound the sweeps)')
            self._node.get_logger().info(f'{self._joint_name} limits from {topic}: {said}')

    def joint_limits(self) -> tuple[float, float] | None:
        with self._lock:
            return self._limits

    def _on_tool(self, msg: PoseStamped):
        self._time_base.check(msg.header.stamp, contract.TOOL_POSE_TOPIC)
        with self._lock:
            self._tool = msg
            stamp = stamp_s(msg.header.stamp)  # (a restarted robot clock starts afresh)
            restarted = stamp < self._newest_s - CLOCK_JUMP_BACK_S
            self._newest_s = stamp if restarted else max(self._newest_s, stamp)
        self._watch.note(TOOL_STREAM, stamp_s(msg.header.stamp), clock_s(self._node))

    def _on_joints(self, msg: JointState):
        names = list(msg.name)
        index = names.index(self._joint_name) if self._joint_name in names else len(msg.position)
        if index < len(msg.position):
            theta = float(msg.position[index])
            if math.isfinite(theta):  # a NaN angle is no pose: the last good one stands
                with self._lock:
                    self._theta = theta
                self._watch.note(JOINTS_STREAM, stamp_s(msg.header.stamp), clock_s(self._node))

    def now_s(self) -> float:
        """The robot's clock now: this node's, or the newest stamp the driver sent if that is
        later (a node whose first /clock has not arrived yet, as under load just after start-up,
        reads 0)."""
        with self._lock:
            newest = self._newest_s
        return max(clock_s(self._node), newest)

    def check_inputs(self) -> None:
        """StaleInput when a watched stream stopped or froze (input_watch)."""
        self._watch.check(clock_s(self._node))

    def pose(self) -> Pose:
        """Where the driver says the tool is: StaleInput if its own streams are stale (not for a
        frozen camera, so that a goal ended by one still reports where the arm is)."""
        self._watch.check(clock_s(self._node), (JOINTS_STREAM, TOOL_STREAM))
        start = self._clock.begin()
        deadline = time.monotonic() + self._timeout_s
        while True:
            with self._lock:
                tool, theta = self._tool, self._theta
            if tool is not None and theta is not None:
                break
            if time.monotonic() > deadline:
                missing, resolve = [], self._node.resolve_topic_name
                if tool is None:
                    missing.append(f'tool pose on {resolve(relative(contract.TOOL_POSE_TOPIC))}')
                if theta is None:
                    missing.append(f'{self._joint_name} on {resolve(relative(contract.JOINT_STATES_TOPIC))}')
                raise self._clock.timeout(f'no {" and no ".join(missing)} within {self._timeout_s:g} s: '
                                          f'is the robot driver running?', start)
            time.sleep(0.02)
            self._clock.sample()
        if tool.header.frame_id != contract.BASE_FRAME and not self._frame_warned:
            self._frame_warned = True  # goals go out in the driver's frame all the same
            self._node.get_logger().warning(
                f'the tool pose is in frame {tool.header.frame_id!r}, not {contract.BASE_FRAME!r}: goals are '
                f'sent in that frame (the robot contract: docs/robot-driver.md)')
        p = tool.pose.position
        return Pose(float(p.x), float(p.y), float(p.z), theta)

    def begin(self) -> None:
        """A new goal: forget an earlier cancel; watch the joint states and the tool pose from now
        on. A driver that publishes a robot description not yet heard (just after start-up) is
        waited for, up to the timeout."""
        self._canceled = False
        topic = relative(contract.ROBOT_DESCRIPTION_TOPIC)
        if not self._described.is_set() and self._node.count_publishers(topic) > 0:
            self._described.wait(self._timeout_s)
        now = clock_s(self._node)
        self._watch.arm(JOINTS_STREAM, now)
        self._watch.arm(TOOL_STREAM, now)

    def move_to(self, x: float, y: float, z: float, theta6: float,
                linear_speed: float | None = None) -> Pose:
        if self._canceled:
            raise Canceled('canceled by request')
        start = self._clock.begin()
        if not self._client.wait_for_server(timeout_sec=self._timeout_s):
            raise self._clock.timeout(f'action {contract.MOVE_TO_ACTION} is not available after '
                                      f'{self._timeout_s:g} s: is the robot driver running?', start)
        speed = linear_speed or self._linear_speed
        here = self.pose()  # before the goal goes out: a stale stream stops nothing half-sent
        goal = MoveTo.Goal(x=x, y=y, z=z, theta6=theta6, max_linear_speed=speed,
                           max_turn_rate=self._turn_rate)
        handle = wait_for(self._client.send_goal_async(goal), self._timeout_s, 'move_to goal', self._clock)
        if not handle.accepted:
            raise RobotRefused(f'the robot rejected the move to ({x:.4f}, {y:.4f}, {z:.4f}) m, '
                               f'theta6 {math.degrees(theta6):.1f} deg (see the driver log)')
        with self._lock:
            self._goal_handle = handle
        if self._canceled:  # canceled while the goal was on its way
            self.stop()
        # Bounded by the motion's own duration at the commanded speeds, plus slack, on the
        # robot's clock (a simulator may run slower than real time).
        duration = (math.dist((here.x, here.y, here.z), (x, y, z)) / speed
                    + abs(theta6 - here.theta6) / self._turn_rate)
        limit = 2.0 * duration + self._timeout_s
        try:
            response = wait_on_clock(self._client.result(handle), self._clock, limit,
                                     self._timeout_s, 'move_to result', check=self.check_inputs)
        except StaleInput:
            self.stop()  # nothing to steer by: the arm stops where it is
            raise
        finally:
            with self._lock:
                self._goal_handle = None
        result = response.result
        if response.status == GoalStatus.STATUS_CANCELED or result.error_code == MoveTo.Result.ERROR_CANCELED:
            raise Canceled('canceled by request: the arm stopped where it was')
        if result.error_code == MoveTo.Result.ERROR_OUTSIDE_WORKSPACE:
            raise OutsideWorkspace(f'move refused: {result.message}')
        if result.error_code == MoveTo.Result.ERROR_JOINT_LIMIT:
            raise JointLimit(f'move refused: {result.message}')
        if not result.success:
            raise RobotRefused(f'move refused or failed: {result.message}')
        return Pose(result.x, result.y, result.z, result.theta6)

    def stop(self) -> None:
        """Cancel the move in progress (the driver stops the arm where it is); safe to call any time."""
        self._canceled = True
        with self._lock:
            handle = self._goal_handle
        if handle is not None:
            self._client.cancel(handle)


class RosVision:
    """Vision protocol: the tracker's select service and feature stream, the fitter's sweeps."""

    def __init__(self, node: Node, group: CallbackGroup, *, probe_frames: int, settle_frames: int,
                 timeout_s: float, select_radius_px: float, watch: InputWatch,
                 clock: ClockWatch | None = None):
        self._node = node
        self._watch = watch
        self._clock = clock or node_clock(node, timeout_s)
        self._frames, self._settle = probe_frames, settle_frames
        self._timeout_s = timeout_s
        self._select_radius_px = select_radius_px
        self._select = node.create_client(SelectFeature, relative(vision_names.SELECT_SERVICE),
                                          callback_group=group)
        self._detect = node.create_client(DetectFeatures, relative(vision_names.DETECT_SERVICE),
                                          callback_group=group)
        self._sweep = node.create_client(SweepControl, relative(vision_names.SWEEP_SERVICE),
                                         callback_group=group)
        self._features: deque[FeaturePoint] = deque(maxlen=200)
        self._arrived = threading.Condition()
        self._sweep_id = 0
        self._track_start_s = -math.inf  # the stamp of the frame the goal's track started on
        self._image_size: tuple[int, int] | None = None
        node.create_subscription(FeaturePoint, relative(vision_names.FEATURE_TOPIC), self._on_feature,
                                 FEATURES_DEPTH, callback_group=group)
        self._mask: Image | None = None  # the tracker's newest self-mask message
        node.create_subscription(Image, relative(vision_names.SELF_MASK_TOPIC), self._on_mask, LATCHED,
                                 callback_group=group)

    def _on_mask(self, msg: Image):
        self._mask = msg

    def self_mask(self) -> np.ndarray | None:
        """The tracker's self-mask of this goal's track (0/255 mono8 as an array), or None: none
        learned yet, or one from before the select (the tracker learns one per track)."""
        msg = self._mask
        if (msg is None or msg.encoding != 'mono8' or msg.width * msg.height == 0
                or len(msg.data) < msg.step * msg.height or stamp_s(msg.header.stamp) < self._track_start_s):
            return None
        rows = np.frombuffer(msg.data, np.uint8)[:msg.step * msg.height].reshape(msg.height, msg.step)
        return rows[:, :msg.width]

    def _on_feature(self, msg: FeaturePoint):
        if msg.state != FeaturePoint.STATE_CANDIDATE:  # a track's frame (candidates answer detect)
            self._watch.note(FEATURES_STREAM, stamp_s(msg.header.stamp), clock_s(self._node))
            self._watch.fault(FEATURES_STREAM, f'the camera froze: {msg.message}'
                              if msg.state == FeaturePoint.STATE_STALE else None)
        with self._arrived:
            self._features.append(msg)
            self._arrived.notify_all()

    def detect(self) -> DetectFeatures.Response:
        response = call_service(self._detect, DetectFeatures.Request(), self._timeout_s, 'tracker detect',
                                self._clock)
        if not response.success:
            raise FeatureLost(f'the tracker cannot list features: {response.message}')
        self._image_size = (response.image_width, response.image_height)
        return response

    def image_size(self) -> tuple[int, int]:
        if self._image_size is None:
            self.detect()
        return self._image_size

    def select(self, u: float, v: float) -> tuple[float, float]:
        request = SelectFeature.Request(u=float(u), v=float(v), max_distance_px=self._select_radius_px)
        response = call_service(self._select, request, self._timeout_s, 'tracker select', self._clock)
        if not response.success:
            raise FeatureLost(f'feature not selected: {response.message}')
        # Until the select, the tracker went on publishing its last track's state (a LOST on every
        # frame), up to the very frame the new track starts on; this clock may lag those stamps.
        self._track_start_s = stamp_s(response.feature.header.stamp)
        self._watch.arm(FEATURES_STREAM, clock_s(self._node))  # a track publishes every frame from now
        return response.feature.u, response.feature.v

    def _fresh(self, enough) -> list[FeaturePoint]:
        """Features of this goal's track from frames captured after this call began, until
        `enough(fresh)` or one is LOST (bounded wait)."""
        start, track_start = self._clock.begin(), self._track_start_s
        since = start.robot_s
        deadline = time.monotonic() + self._timeout_s
        with self._arrived:
            while True:
                now = self._clock.sample()
                self._watch.check(now)
                fresh = [f for f in self._features
                         if stamp_s(f.header.stamp) >= since and stamp_s(f.header.stamp) > track_start]
                if enough(fresh) or any(f.state == FeaturePoint.STATE_LOST for f in fresh):
                    return fresh
                left = deadline - time.monotonic()
                if left <= 0:
                    # (A robot that stalled part-way through the wait: frames stopped with its clock.)
                    timeout = self._clock.timeout(
                        f'{len(fresh)} frames, not enough tracked ones, on {vision_names.FEATURE_TOPIC} '
                        f'within {self._timeout_s:g} s', start)
                    if now <= track_start:  # the track's frames are all ahead of this clock
                        raise WaitTimeout(f'{timeout}; the robot clock ({now:.3f} s) is back before the '
                                          f'frame the track started on ({track_start:.3f} s): was the robot '
                                          f'restarted?')
                    raise timeout
                self._arrived.wait(min(left, 0.1))

    def feature(self) -> tuple[float, float]:
        """Mean of `probe_frames` tracked positions from frames captured after this call began,
        the first `settle_frames` of them skipped. A stray OCCLUDED frame (a dip in the hole's
        darkness) is skipped; as many occluded frames as are needed raise FeatureOccluded."""
        need = self._settle + self._frames

        def states(fresh, state):
            return [f for f in fresh if f.state == state]

        fresh = self._fresh(lambda fresh: len(states(fresh, FeaturePoint.STATE_TRACKING)) >= need
                            or len(states(fresh, FeaturePoint.STATE_OCCLUDED)) >= need)
        lost = states(fresh, FeaturePoint.STATE_LOST)
        if lost:
            raise FeatureLost(f'feature lost: {lost[0].message or "the tracker says so"}')
        tracked = states(fresh, FeaturePoint.STATE_TRACKING)
        if len(tracked) < need:
            hidden = states(fresh, FeaturePoint.STATE_OCCLUDED)
            raise FeatureOccluded(f'feature occluded: {hidden[-1].message or "the tracker says so"}')
        used = tracked[self._settle:need]
        return (sum(f.u for f in used) / len(used), sum(f.v for f in used) / len(used))

    def peek(self) -> FeatureView:
        """The feature in the newest frames captured after this call began (one settle frame
        skipped): occluded only when the newest two say so, a single dip is not an occlusion."""
        fresh = self._fresh(lambda fresh: len(fresh) > self._settle + 1)
        latest = fresh[-1]
        if latest.state == FeaturePoint.STATE_OCCLUDED and fresh[-2].state == FeaturePoint.STATE_TRACKING:
            latest = fresh[-2]
        state = {FeaturePoint.STATE_TRACKING: 'tracking', FeaturePoint.STATE_OCCLUDED: 'occluded'}.get(
            latest.state, 'lost')
        return FeatureView(state, latest.u, latest.v, latest.mask_clearance_px, latest.message)

    def _command(self, command: int) -> SweepControl.Response:
        names = {0: 'START', 1: 'PAUSE', 2: 'RESUME', 3: 'STOP', 4: 'FIT'}
        request = SweepControl.Request(command=command, sweep_id=self._sweep_id)
        # STOP and FIT wait for frames still in flight on the fitter's side: extra time. Never
        # resent: a second START would open another sweep than the one whose id is taken.
        response = call_service(self._sweep, request, self._timeout_s + 2.0, f'sweep {names[command]}',
                                self._clock, resend=False)
        if not response.success:
            lost = (f' (it no longer has sweep {self._sweep_id}: was it restarted?)'
                    if command != SweepControl.Request.START and self._sweep_id else '')
            raise FitFailed(f'the fitter refused sweep {names[command]}{lost}: {response.message}')
        return response

    def start_sweep(self) -> int:
        self._sweep_id = 0
        self._sweep_id = self._command(SweepControl.Request.START).sweep_id
        return self._sweep_id

    def pause_sweep(self) -> None:
        self._command(SweepControl.Request.PAUSE)

    def resume_sweep(self) -> None:
        self._command(SweepControl.Request.RESUME)

    def stop_sweep(self) -> Sweep:
        return self._fitted(self._command(SweepControl.Request.STOP).ellipse)

    @staticmethod
    def _fitted(ellipse) -> Sweep:
        if not ellipse.valid:
            raise FitFailed(f'sweep {ellipse.sweep_id}: {ellipse.message}')
        # The fitter's message carries every field the loop reads: no re-fit here.
        return Sweep(ellipse.sweep_id, ellipse, tuple(ellipse.sample_theta), tuple(ellipse.sample_u),
                     tuple(ellipse.sample_v))
