"""ellipse_fitter_node: joins tracked features with theta6 and fits image-ellipses per sweep.

Wiring only: sweep.py pairs features with joint angles and keeps the sweep's intervals,
image_ellipse.py fits. /ellipse_fitter/sweep (SweepControl) starts, pauses, resumes and stops
sweeps; STOP publishes the final ImageEllipse on /ellipse_fitter/ellipse and returns it.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from typing import TYPE_CHECKING

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState

from peg_align_common import contract, node_support
from peg_align_common import vision_names as names
from peg_align_common.node_support import Described, Spec, config_specs, private, relative
from peg_align_interfaces.msg import FeaturePoint, ImageEllipse
from peg_align_interfaces.srv import SweepControl
from peg_align_vision import image_ellipse
from peg_align_vision.sweep import FitterConfig, JointAngleBuffer, Sweep, SweepCollector, SweepError

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time as TimeMsg

JOINT_STATES_DEPTH = 200  # > 3 s of joint states at 60 Hz
THROTTLE_S = 5.0

PARAMS = (
    Spec('joint_name', contract.THETA_JOINT, 'the final-axis joint whose angle the ellipse is fitted against',
         read_only=True),
    *config_specs(FitterConfig, {
        'joint_buffer_s': Described('joint-state history kept for pairing, s (stamp clock)', 1.0, 3600.0,
                                    read_only=True),
        'max_joint_gap_s': Described('no interpolation between joint states further apart than this, s',
                                     0.001, 10.0),
        'running_fit_period_s': Described('wall-clock period of running fits (final=false); 0 = none',
                                          0.0, 60.0, read_only=True),
        'stop_wait_s': Described('STOP and FIT wait up to this long (wall clock) for frames still in '
                                 'flight, s', 0.0, 10.0),
    }),
)


def stamp_to_s(stamp: TimeMsg) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def ellipse_message(sweep: Sweep, final: bool, frame_id: str) -> ImageEllipse:
    """The sweep's fit as an ImageEllipse (valid=false with the reason when there is none)."""
    msg = ImageEllipse(sweep_id=sweep.sweep_id, final=final, n_dropped=sweep.n_dropped)
    msg.header.frame_id = frame_id
    theta, u, v = sweep.arrays()
    msg.sample_theta, msg.sample_u, msg.sample_v = theta.tolist(), u.tolist(), v.tolist()
    msg.n_samples = len(theta)
    if sweep.stamps:
        msg.header.stamp = Time(seconds=max(sweep.stamps)).to_msg()
    try:
        fit = image_ellipse.fit(theta, u, v)
    except image_ellipse.FitRefused as err:
        msg.valid, msg.message = False, f'no fit: {err}' + _dropped_note(sweep)
        return msg
    msg.valid = True
    msg.a, msg.b, msg.c, msg.d, msg.e, msg.f = fit.a, fit.b, fit.c, fit.d, fit.e, fit.f
    msg.center_u, msg.center_v = fit.c, fit.f
    msg.size_px2, msg.area_px2, msg.rms_px = fit.size_px2, fit.area_px2, fit.rms_px
    msg.center_sigma_px, msg.size_sigma_px2 = fit.center_sigma_px, fit.size_sigma_px2
    msg.size_noise_px2 = fit.size_noise_px2
    msg.theta_start, msg.theta_span = fit.theta_start, fit.theta_span
    return msg


def _dropped_note(sweep) -> str:
    if not sweep.dropped:
        return ''
    return ' (dropped: ' + ', '.join(f'{n} {why}' for why, n in sweep.dropped.items()) + ')'


class EllipseFitterNode(Node):
    def __init__(self):
        super().__init__('ellipse_fitter')
        p = node_support.declare(self, PARAMS)
        self._joint = p['joint_name']
        self._stop_wait_s = p['stop_wait_s']
        self._joints = JointAngleBuffer(p['joint_buffer_s'], p['max_joint_gap_s'])
        self._collector = SweepCollector(self._joints)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._lock = threading.Lock()
        self._warnings = node_support.ThrottledWarnings(self.get_logger(), THROTTLE_S)
        self._time_base = node_support.TimeBaseCheck(self)
        self._last_feature_s = -math.inf
        self._frame_id = ''
        self._publisher = self.create_publisher(ImageEllipse, private(names.ELLIPSE_TOPIC), 10)
        streams = MutuallyExclusiveCallbackGroup()
        # Reliable and deep (as robot drivers publish it): a dropped joint state under load is a
        # gap in theta6, and features inside a gap are dropped.
        self.create_subscription(JointState, relative(contract.JOINT_STATES_TOPIC), self._on_joints,
                                 JOINT_STATES_DEPTH, callback_group=streams)
        self.create_subscription(FeaturePoint, relative(names.FEATURE_TOPIC), self._on_feature, 100,
                                 callback_group=streams)
        self.create_service(SweepControl, private(names.SWEEP_SERVICE), self._on_sweep,
                            callback_group=MutuallyExclusiveCallbackGroup())
        if p['running_fit_period_s'] > 0:
            self.create_timer(p['running_fit_period_s'], self._publish_running_fit,
                              callback_group=MutuallyExclusiveCallbackGroup(),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'{names.ELLIPSE_FITTER_READY} (joint {self._joint})')

    def _apply_parameters(self, parameters) -> None:
        """A set the descriptors' ranges accepted: nothing else to check, so applied after it."""
        for param in parameters:
            if param.name == 'max_joint_gap_s':
                self._joints.max_gap_s = param.value
            elif param.name == 'stop_wait_s':
                self._stop_wait_s = param.value

    def _on_joints(self, msg: JointState) -> None:
        self._time_base.check(msg.header.stamp, contract.JOINT_STATES_TOPIC)
        try:
            theta = msg.position[list(msg.name).index(self._joint)]
        except (ValueError, IndexError):
            self._warnings.warn(f"joint state without a position for '{self._joint}' "
                                f'(names {list(msg.name)}): ignored')
            return
        t = stamp_to_s(msg.header.stamp)
        with self._lock:
            try:
                self._joints.add(t, theta)
            except ValueError as err:
                self._warnings.warn(f'{self._joint}: {err}: ignored, features there will be dropped',
                                    key='non-finite joint')
                return
            self._collector.resolve()

    def _on_feature(self, msg: FeaturePoint) -> None:
        t = stamp_to_s(msg.header.stamp)
        with self._lock:
            self._last_feature_s = max(self._last_feature_s, t)
            self._frame_id = msg.header.frame_id
            self._collector.add_feature(t, msg.u, msg.v, tracking=msg.state == FeaturePoint.STATE_TRACKING,
                                        occluded=msg.state == FeaturePoint.STATE_OCCLUDED)

    def _publish_running_fit(self) -> None:
        with self._lock:
            sweep = self._collector.sweep
            if sweep is None or sweep.paused or len(sweep.theta) < image_ellipse.MIN_SAMPLES:
                return
            msg = ellipse_message(sweep, final=False, frame_id=self._frame_id)
        if msg.valid:
            self._publisher.publish(msg)

    def _on_sweep(self, request, response):
        now = self.get_clock().now().nanoseconds * 1e-9
        try:
            if request.command == SweepControl.Request.START:
                with self._lock:
                    sweep = self._collector.start(now)
            elif request.command == SweepControl.Request.PAUSE:
                with self._lock:
                    sweep = self._collector.pause(request.sweep_id, now)
            elif request.command == SweepControl.Request.RESUME:
                with self._lock:
                    sweep = self._collector.resume(request.sweep_id, now)
            elif request.command == SweepControl.Request.STOP:
                self._wait_for_frames_in_flight(now)
                with self._lock:
                    sweep = self._collector.stop(request.sweep_id, now)
                    response.ellipse = ellipse_message(sweep, final=True, frame_id=self._frame_id)
                self._publisher.publish(response.ellipse)
            elif request.command == SweepControl.Request.FIT:
                self._wait_for_frames_in_flight(now)
                with self._lock:
                    sweep = self._collector.open_sweep(request.sweep_id)
                    response.ellipse = ellipse_message(sweep, final=False, frame_id=self._frame_id)
            else:
                raise SweepError(f'unknown command {request.command} (START=0, PAUSE=1, RESUME=2, STOP=3, '
                                 f'FIT=4)')
        except SweepError as err:
            response.success, response.message = False, str(err)
            self.get_logger().warning(f'sweep command refused: {err}')
            return response
        response.success, response.sweep_id = True, sweep.sweep_id
        fitted = request.command in (SweepControl.Request.STOP, SweepControl.Request.FIT)
        response.message = response.ellipse.message if fitted else ''
        if request.command != SweepControl.Request.FIT:  # a running fit per sweep chunk: not worth a log line
            self.get_logger().info(self._describe(request.command, sweep, response.ellipse))
        return response

    def _wait_for_frames_in_flight(self, stop_s: float) -> None:
        """The robot has stopped, but its last frames may still be on the way: wait (bounded)."""
        deadline = time.monotonic() + self._stop_wait_s
        while time.monotonic() < deadline:
            with self._lock:
                if self._last_feature_s >= stop_s and self._joints.newest() >= stop_s:
                    return
            time.sleep(0.01)

    @staticmethod
    def _describe(command, sweep, ellipse) -> str:
        word = {0: 'started', 1: 'paused', 2: 'resumed', 3: 'stopped'}[command]
        text = f'sweep {sweep.sweep_id} {word}'
        if command == SweepControl.Request.STOP:
            text += (f': {ellipse.n_samples} samples, {ellipse.n_dropped} dropped{_dropped_note(sweep)}, '
                     + (f'centre ({ellipse.center_u:.2f}, {ellipse.center_v:.2f}) px, '
                        f'size {ellipse.size_px2:.2f} px^2, rms {ellipse.rms_px:.3f} px'
                        if ellipse.valid else ellipse.message))
        return text


def main(args: list[str] | None = None) -> None:
    sys.exit(node_support.run_node(EllipseFitterNode, args, threads=3))


if __name__ == '__main__':
    main()
