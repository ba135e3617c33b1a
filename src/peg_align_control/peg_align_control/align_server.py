"""align_server: the /align action (Yoshimi and Allen 1995), wiring only.

The loop is `alignment.run_alignment`; `ros_adapters` gives it the robot (/puma/move_to,
/joint_states) and the vision (/tracker/*, /ellipse_fitter/sweep); `goal_validation` judges
goals. One goal at a time.

Bad goals are REJECTED in goal_callback, as ROS users expect from `ros2 action send_goal`
and from every action client (a goal that can never run should not be accepted), with the
reason logged at WARN, and so on /rosout, where `align_client` picks it up and prints it. A
problem found only after acceptance (e.g. the feature gone by the time it is selected) ends the
goal aborted with its outcome code and message. Every finished goal's result is also
published, latched, on /align/result (as `peg_align_interfaces/msg/AlignResult`, the same
fields), so `ros2 topic echo` and bag_record see it.
"""

from __future__ import annotations

import math
import sys
import threading
from dataclasses import replace

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from peg_align_common import contract, vision_names
from peg_align_common.node_support import LATCHED, Spec, declare, relative, run_node
from peg_align_control import names
from peg_align_control.alignment import AlignmentResult, AlignmentSettings, Feedback, run_alignment
from peg_align_control.goal_validation import goal_problems, pixel_problems, settings_from_goal
from peg_align_control.input_watch import InputWatch
from peg_align_control.protocols import AlignmentFailure, Outcome
from peg_align_control.ros_adapters import RosRobot, RosVision, node_clock, stream_descriptions
from peg_align_interfaces.action import Align
from peg_align_interfaces.msg import AlignResult, PositionRecord

# The demo cell's layout (the simulator's defaults; test_align_server_defaults checks they agree).
# A real cell sets its own (the launcher fills them from the simulator's configuration).
DEMO_HOLE_TOP_Z_M = 0.12
DEMO_WORKSPACE_MIN_M = (0.40, -0.15, 0.09)
DEMO_WORKSPACE_MAX_M = (0.70, 0.15, 0.22)

# Read once, at start-up: every one read-only, so that a `ros2 param set` is refused, not ignored.
PARAMS = tuple(replace(spec, read_only=True) for spec in (
    Spec('joint_name', contract.THETA_JOINT, 'the final-axis joint the tool turns about (its angle is '
         'move_to\'s theta6)', read_only=True),
    Spec('hole_top_z_m', DEMO_HOLE_TOP_Z_M,
         'm, base_link Z of the holes\' top openings (the work surface): where insertion depth '
         'is measured from. A fact of the cell layout, not of the camera', -1.0, 2.0),
    Spec('linear_speed_m_s', 0.02, 'm/s, peg-tip speed of probe, step and insertion moves', 0.001, 0.5),
    Spec('turn_rate_rad_s', 0.5, 'rad/s, joint-6 rate of the sweeps', 0.005, 3.0),
    Spec('probe_frames', 5, 'tracked frames averaged at each probe stop', 1, 100),
    Spec('settle_frames', 1, 'tracked frames skipped after each stop before averaging', 0, 30),
    Spec('select_radius_px', vision_names.SELECT_RADIUS_PX,
         'px, a goal pixel must be this close to a detected feature', 0.5, 100.0),
    Spec('projective_centre', AlignmentSettings.projective_centre,
         'step towards the projective axis image for large ellipses (false = the paper\'s (C, F))'),
    Spec('max_step_corrections', AlignmentSettings.max_step_corrections,
         're-probe and step again after a step that missed the axis image (0 = the paper)', 0, 10),
    Spec('step_tolerance_px', AlignmentSettings.step_tolerance_px,
         'px, a step that lands further than this from the axis image is corrected', 0.1, 50.0),
    Spec('planned_sweeps', AlignmentSettings.planned_sweeps,
         'probe at the sweep start, plan sweeps to keep the hole in view and clear of the peg, check '
         'that the axis image is in view (false = the paper\'s mid-sweep probes and fixed sweeps)'),
    Spec('kept_jacobian', AlignmentSettings.kept_jacobian,
         'with planned sweeps: probe J once and keep it up to date from every step, re-probing only '
         'when a step lands far from where it predicted (false = probe at every position)'),
    Spec('kept_step_tolerance_px', AlignmentSettings.kept_step_tolerance_px,
         'px, with the kept J: a step that lands further than this from its target is corrected', 0.05, 50.0),
    Spec('kept_max_corrections', AlignmentSettings.kept_max_corrections,
         'with the kept J: at most this many corrections of a step (each one small move; '
         'max_step_corrections 0 turns them off too)', 0, 20),
    Spec('adaptive_sweeps', AlignmentSettings.adaptive_sweeps,
         'with planned sweeps: end a sweep clearly not aligned as soon as its running fit has what '
         'the step needs (false, the default = always the goal\'s sweep angle)'),
    Spec('workspace_min_m', list(DEMO_WORKSPACE_MIN_M),
         'm, peg-tip box lower corner X, Y, Z (base_link) that probes and steps stay inside: the '
         'robot\'s workspace, a fact of the cell'),
    Spec('workspace_max_m', list(DEMO_WORKSPACE_MAX_M), 'm, peg-tip box upper corner X, Y, Z'),
    Spec('timeout_s', 10.0, 's (wall clock), bound on every service call, goal acceptance and sensor '
         'wait; a move gets twice its commanded duration plus this on the robot\'s clock (sim time '
         'under use_sim_time), and this much wall time while that clock stands still', 0.5, 600.0),
    Spec('max_input_age_s', 2.0, 's, on the robot\'s clock and on the wall clock both: while a goal runs, '
         'joint states, tool pose or tracked features that bring nothing new for this long (a stream '
         'that stopped; one that is only late still advances) end it STALE_INPUT', 0.1, 60.0),
))


CLOCK_SAMPLE_S = 0.1  # wall s between looks at the robot's clock (ClockWatch)

LOOP_PARAMS = ('projective_centre', 'max_step_corrections', 'step_tolerance_px',
               'planned_sweeps', 'kept_jacobian', 'kept_step_tolerance_px', 'kept_max_corrections',
               'adaptive_sweeps')  # -> AlignmentSettings


def workspace_box(low, high) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The workspace parameters as a box; ValueError (a bad start parameter) saying what is wrong."""
    low, high = tuple(float(x) for x in low), tuple(float(x) for x in high)
    if len(low) != 3 or len(high) != 3:
        raise ValueError(f'workspace_min_m and workspace_max_m need 3 values (X, Y, Z), got {len(low)} and '
                         f'{len(high)}')
    if not all(math.isfinite(x) for x in low + high) or any(a >= b for a, b in zip(low, high)):
        raise ValueError(f'workspace_min_m {list(low)} must be finite and below workspace_max_m {list(high)} '
                         f'on every axis')
    return low, high


class PhaseTimes:
    """Where a goal's time went, phase by phase, on the robot's clock (for the log)."""

    def __init__(self, start_s: float):
        self.start_s = start_s  # robot clock when the goal was accepted (<= 0 or nan: not heard yet)
        self._phase, self._since = 'accepting', start_s
        self._spent: dict[str, float] = {}

    def enter(self, phase: str, now_s: float):
        self._spent[self._phase] = self._spent.get(self._phase, 0.0) + now_s - self._since
        self._phase, self._since = phase, now_s

    def summary(self, now_s: float) -> str:
        self.enter(self._phase, now_s)
        return ', '.join(f'{phase} {spent:.1f} s' for phase, spent in self._spent.items() if spent > 0.05)


def position_record(row) -> PositionRecord:
    return PositionRecord(
        position=row.position, x=row.x, y=row.y, size_px2=row.size_px2, area_px2=row.area_px2,
        rms_px=row.rms_px, center_u=row.center_u, center_v=row.center_v, feature_u=row.feature_u,
        feature_v=row.feature_v, jacobian=list(row.jacobian), step_x=row.step_x, step_y=row.step_y,
        sweep_id=row.sweep_id, swept_angle=row.swept_rad)


def result_message(result: AlignmentResult, duration_s: float) -> Align.Result:
    pose = result.final_pose
    return Align.Result(
        success=result.success, outcome=int(result.outcome), message=result.message,
        final_x=pose.x if pose else math.nan, final_y=pose.y if pose else math.nan,
        final_size_px2=result.final_size_px2, positions=[position_record(r) for r in result.positions],
        probe_moves=result.probe_moves, swept_angle=result.swept_rad, duration=duration_s)


def published_result(result: Align.Result) -> AlignResult:
    """The action's result as the /align/result message: the same fields."""
    return AlignResult(**{name: getattr(result, name) for name in AlignResult.get_fields_and_field_types()})


class AlignServer(Node):
    def __init__(self):
        super().__init__('align_server')
        self.p = declare(self, PARAMS)
        self._workspace = workspace_box(self.p['workspace_min_m'], self.p['workspace_max_m'])
        group = ReentrantCallbackGroup()
        self.watch = InputWatch(self.p['max_input_age_s'], stream_descriptions(self.p['joint_name']))
        # When the robot's clock last moved, looked at on the wall clock all the time: a wait
        # that times out says whether the robot stalled, however long before it that began.
        self.clock = node_clock(self, self.p['timeout_s'])
        self.create_timer(CLOCK_SAMPLE_S, self.clock.sample, callback_group=group,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.robot = RosRobot(self, group, joint_name=self.p['joint_name'],
                              linear_speed=self.p['linear_speed_m_s'], turn_rate=self.p['turn_rate_rad_s'],
                              timeout_s=self.p['timeout_s'], watch=self.watch, clock=self.clock)
        self.vision = RosVision(self, group, probe_frames=self.p['probe_frames'],
                                settle_frames=self.p['settle_frames'], timeout_s=self.p['timeout_s'],
                                select_radius_px=self.p['select_radius_px'], watch=self.watch,
                                clock=self.clock)
        self._result_pub = self.create_publisher(AlignResult, relative(names.RESULT_TOPIC), LATCHED)
        self._busy_lock = threading.Lock()
        self._busy = False
        self._phase_times = PhaseTimes(math.nan)  # the running goal's, from its acceptance
        self._server = ActionServer(self, Align, relative(names.ALIGN_ACTION), execute_callback=self._execute,
                                    goal_callback=self._on_goal, cancel_callback=self._on_cancel,
                                    callback_group=group)
        action = self.resolve_topic_name(relative(names.ALIGN_ACTION))
        self.get_logger().info(f'{names.ALIGN_SERVER_READY} (action {action})')

    # --- goal time -----------------------------------------------------------------------------
    def _on_goal(self, goal) -> GoalResponse:
        problems = goal_problems(goal)
        if not problems:
            if not self._claim():
                problems = ['another alignment is running (one goal at a time)']
            else:
                problems = self._pixel_problems(goal)
                if problems:
                    self._release()
        if problems:
            self.get_logger().warning(f'{names.GOAL_REJECTED_LOG}: ' + '; '.join(problems))
            return GoalResponse.REJECT
        self.get_logger().info(f'goal accepted: feature at ({goal.feature_u:.1f}, {goal.feature_v:.1f}) px')
        self._phase_times = PhaseTimes(self.robot.now_s())  # <= 0: the clock not heard yet (set at the start)
        return GoalResponse.ACCEPT

    def _claim(self) -> bool:
        with self._busy_lock:
            taken, self._busy = self._busy, True
            return not taken

    def _release(self):
        with self._busy_lock:
            self._busy = False

    def _pixel_problems(self, goal) -> list[str]:
        try:
            found = self.vision.detect()
        except AlignmentFailure as failure:
            return [str(failure)]
        return pixel_problems(goal.feature_u, goal.feature_v, found.image_width, found.image_height,
                              [(c.u, c.v) for c in found.candidates], self.p['select_radius_px'])

    def _on_cancel(self, _goal_handle) -> CancelResponse:
        self.get_logger().info('cancel requested: stopping the arm')
        self.robot.stop()
        return CancelResponse.ACCEPT

    # --- the run -------------------------------------------------------------------------------
    def _execute(self, goal_handle):
        goal = goal_handle.request
        try:
            result = self._align(goal_handle, goal)
        finally:
            lags = self.watch.lags()
            self.watch.disarm()
            self._release()
        for row in result.positions:
            self.get_logger().info(f'position {row.position}: ({row.x * 1e3:.2f}, {row.y * 1e3:.2f}) mm, '
                                   f'size {row.size_px2:.3f} px^2 over {math.degrees(row.swept_rad):.0f} '
                                   f'deg, centre ({row.center_u:.2f}, {row.center_v:.2f}) px, step aimed at '
                                   f'({row.target_u:.2f}, {row.target_v:.2f}) px '
                                   f'({row.target_model or "none"}), {row.corrections} corrections, step '
                                   f'({row.step_x * 1e3:.3f}, '
                                   f'{row.step_y * 1e3:.3f}) mm')
        now = self.robot.now_s()
        message = result_message(result, now - self._phase_times.start_s)
        self.get_logger().info(f'{result.outcome.name}: {result.message} ({result.probe_moves} probe moves, '
                               f'{message.swept_angle:.2f} rad swept, {message.duration:.1f} s: '
                               f'{self._phase_times.summary(now)}; inputs late by at most: {lags or "-"})')
        # before the terminal status, which clients react to
        self._result_pub.publish(published_result(message))
        if result.outcome == Outcome.ALIGNED:
            goal_handle.succeed()
        elif result.outcome == Outcome.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return message

    def _align(self, goal_handle, goal) -> AlignmentResult:
        self.robot.begin()
        try:
            start = self.robot.pose()
        except AlignmentFailure as failure:
            return AlignmentResult(failure.outcome, str(failure), None, [], 0)
        if not self._phase_times.start_s > 0:  # accepted before this node heard the robot's clock (start-up)
            self._phase_times = PhaseTimes(self.robot.now_s())
        drop = start.z - (self.p['hole_top_z_m'] - goal.insertion_depth)
        if goal.insert and drop <= 0:
            return AlignmentResult(Outcome.INVALID_GOAL, f'the peg tip (Z {start.z:.4f} m) is already '
                                   f'below the insertion target', start, [], 0)

        def feedback(fb: Feedback):
            self._phase_times.enter(fb.phase.name.lower(), self.robot.now_s())
            goal_handle.publish_feedback(Align.Feedback(
                position=fb.position, phase=int(fb.phase), phase_name=fb.phase.name.lower(), x=fb.x, y=fb.y,
                last_size_px2=fb.last_size_px2, message=fb.message))
            if fb.message:
                self.get_logger().info(f'position {fb.position}: {fb.message}')

        settings = replace(settings_from_goal(goal, drop),
                           workspace_m=self._workspace, **{name: self.p[name] for name in LOOP_PARAMS})
        return run_alignment(self.robot, self.vision, goal.feature_u, goal.feature_v,
                             settings, on_feedback=feedback,
                             should_cancel=lambda: goal_handle.is_cancel_requested)


def main(args=None):
    sys.exit(run_node(AlignServer, args, threads=6))


if __name__ == '__main__':
    main()
