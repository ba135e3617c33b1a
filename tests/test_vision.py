"""System tests of the vision nodes: tracker_node and ellipse_fitter_node as real processes.

The test process plays the robot: it publishes /clock, /joint_states and synthetic camera
frames of a pinhole camera turning with joint 6 above a plate with holes (peg_align_vision's
synthetic module), then selects a hole, runs a sweep through the fitter's service and checks
the ellipse it publishes against the fit of the true projections.
"""

import math
import os
import signal

import numpy as np
import pytest
from helpers.driver_msgs import image_msg, joint_state_msg, time_msg
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState

from harness import call_service, get_parameters, spin_until
from peg_align_common import contract
from peg_align_common import vision_names as names
from peg_align_interfaces.msg import FeaturePoint, ImageEllipse
from peg_align_interfaces.srv import DetectFeatures, SelectFeature, SweepControl
from peg_align_vision import image_ellipse, synthetic

HOLE_RADIUS_PX = 1.3
T0_S = 100.0
FRAME_DT_S = 0.05
CLOCK_TOPIC = '/clock'  # ROS's own name (the simulator owns the clock)


class FakeRobot:
    """Publishes clock, joint 6 and rendered frames; sim time advances one frame at a time."""

    def __init__(self, node, camera: synthetic.PinholeSweep):
        self.node, self.camera = node, camera
        self.t = T0_S
        self.clock = node.create_publisher(Clock, CLOCK_TOPIC, 10)
        self.joints = node.create_publisher(JointState, contract.JOINT_STATES_TOPIC, 10)
        self.images = node.create_publisher(Image, contract.IMAGE_TOPIC, qos_profile_sensor_data)
        self.rng = np.random.default_rng(4)
        self.shift_px = (0.0, 0.0)  # an extra image shift, as a probe translation would make
        self.noise_sigma = 1.0  # grey levels
        self.specks: np.ndarray | None = None  # grey levels a still layer of dark specks takes off
        self.features = {}  # the tracker's, by frame stamp: frame(..., tracked=True) waits for its own
        node.create_subscription(FeaturePoint, names.FEATURE_TOPIC, lambda m: self.features.setdefault(
            (m.header.stamp.sec, m.header.stamp.nanosec), m), 100)

    def truth(self, theta):
        u, v = self.camera.feature(theta)
        return float(u[0]) + self.shift_px[0], float(v[0]) + self.shift_px[1]

    def frame(self, theta, encoding='mono8', width=synthetic.IMAGE_WIDTH, spin_s=0.02, joint_theta=None,
              tracked=False):
        """Publish one frame; with `tracked`, wait until the tracker has answered it and return its
        FeaturePoint (lockstep: a loaded machine would otherwise drop frames at the tracker, and
        the track's dropped-frame rules are unit-tested, not what this test is about)."""
        self.t += FRAME_DT_S
        stamp = self._stamp()
        self.clock.publish(Clock(clock=stamp))
        reported = float(theta) if joint_theta is None else joint_theta
        self.joints.publish(joint_state_msg(stamp, ['joint_1', contract.THETA_JOINT], [0.3, reported]))
        u, v = self.truth(theta)
        # A neighbouring hole 9 px away: selection and tracking must stay on the chosen one.
        pixels = synthetic.render_holes([(u, v, HOLE_RADIUS_PX), (u + 9.0, v + 2.0, HOLE_RADIUS_PX)],
                                        width=width, noise_sigma=self.noise_sigma, rng=self.rng)
        if self.specks is not None:
            pixels = np.clip(pixels.astype(float) - self.specks, 0, 255).astype(np.uint8)
        self.images.publish(image_msg(pixels, stamp, 'camera', encoding))
        if tracked:
            key = (stamp.sec, stamp.nanosec)
            assert spin_until(self.node, lambda: key in self.features, timeout=10.0, step=0.002), \
                f'no feature for the frame at {self.t:.3f} s'
            return self.features[key]
        else:
            spin_until(self.node, lambda: False, timeout=spin_s, step=0.005)

    def tick_clock(self):
        self.clock.publish(Clock(clock=self._stamp()))

    def _stamp(self):
        return time_msg(self.t)


@pytest.fixture
def vision(launch):
    tracker = launch('peg_align_vision', 'tracker_node', {'use_sim_time': True})
    fitter = launch('peg_align_vision', 'ellipse_fitter_node', {'use_sim_time': True})
    tracker.wait_for_output(names.TRACKER_READY)
    fitter.wait_for_output(names.ELLIPSE_FITTER_READY)
    return tracker, fitter


def test_select_sweep_and_fit(vision, ros_node):
    tracker, fitter = vision
    camera = synthetic.PinholeSweep()
    robot = FakeRobot(ros_node, camera)
    features, ellipses = [], []
    ros_node.create_subscription(FeaturePoint, names.FEATURE_TOPIC, features.append, 100)
    ros_node.create_subscription(ImageEllipse, names.ELLIPSE_TOPIC, ellipses.append, 10)
    select = ros_node.create_client(SelectFeature, names.SELECT_SERVICE)
    detect = ros_node.create_client(DetectFeatures, names.DETECT_SERVICE)
    sweep = ros_node.create_client(SweepControl, names.SWEEP_SERVICE)
    assert select.wait_for_service(timeout_sec=10.0)
    for _ in range(10):  # until the tracker has a frame (discovery takes a moment)
        robot.frame(0.0, spin_s=0.1)

    listed = call_service(ros_node, detect, DetectFeatures.Request())
    assert listed.success and (listed.image_width, listed.image_height) == (256, 242)
    assert len(listed.candidates) == 2, listed.message
    refused = call_service(ros_node, select, SelectFeature.Request(u=-3.0, v=50.0))
    assert not refused.success and 'outside' in refused.message
    u0, v0 = robot.truth(0.0)
    far = call_service(ros_node, select, SelectFeature.Request(u=u0 - 40.0, v=v0, max_distance_px=5.0))
    assert not far.success and 'no feature within 5' in far.message
    chosen = call_service(ros_node, select, SelectFeature.Request(u=u0 + 1.5, v=v0 - 1.0))
    assert chosen.success, chosen.message
    assert math.hypot(chosen.feature.u - u0, chosen.feature.v - v0) < 0.2

    # A PAUSE with no sweep open is refused and harmless, so it may be resent until answered;
    # once it is, the fitter's answers reach this client, and the commands below, which must not
    # run twice (a second START opens another sweep), are sent once each.
    assert not call_service(ros_node, sweep, SweepControl.Request(command=SweepControl.Request.PAUSE,
                                                                  sweep_id=12345)).success

    def command(name, sweep_id=0):
        request = SweepControl.Request(command=getattr(SweepControl.Request, name), sweep_id=sweep_id)
        return call_service(ros_node, sweep, request, resend=False)

    started = command('START')
    assert started.success and started.sweep_id > 0
    thetas = np.linspace(0.0, math.pi / 2, 61)
    for theta in thetas[:31]:
        robot.frame(theta, tracked=True)
    # Mid-sweep probe: collection paused while the image shifts (a translation); excluded.
    assert command('PAUSE', started.sweep_id).success
    for shift in (1.0, 2.0, 3.0, 2.0, 1.0, 0.0):
        robot.shift_px = (shift, 0.0)
        robot.frame(thetas[30], tracked=True)
    assert command('RESUME', started.sweep_id).success
    for theta in thetas[31:]:
        robot.frame(theta, tracked=True)
    robot.tick_clock()
    spin_until(ros_node, lambda: False, timeout=0.2)
    stopped = command('STOP', started.sweep_id)
    assert stopped.success, stopped.message
    ellipse = stopped.ellipse
    assert ellipse.valid and ellipse.final, ellipse.message
    assert spin_until(ros_node, lambda: any(e.final for e in ellipses), timeout=5.0)
    running = [e for e in ellipses if not e.final]
    assert running and all(e.valid and e.sweep_id == started.sweep_id for e in running)
    assert all(f.state == FeaturePoint.STATE_TRACKING for f in features), \
        [f.message for f in features if f.message][:3]

    # Against the fit of the true projections of the same angles: the tracker's error is a few
    # hundredths of a pixel (1 grey level noise), the fit's centre sigma about 0.05 px.
    truth = image_ellipse.fit(thetas, *camera.feature(thetas))
    assert ellipse.n_samples >= 55, (ellipse.n_samples, ellipse.n_dropped, ellipse.message)
    assert math.hypot(ellipse.center_u - truth.c, ellipse.center_v - truth.f) < 0.15
    assert abs(ellipse.size_px2 - truth.size_px2) < 0.02 * truth.size_px2
    assert ellipse.rms_px < 0.1  # the paused probe frames (up to 3 px off) did not get in
    assert abs(ellipse.theta_span - math.pi / 2) < 0.06
    assert len(ellipse.sample_theta) == ellipse.n_samples

    too_few = command('START')
    robot.frame(thetas[-1])
    robot.frame(thetas[-1])
    robot.tick_clock()
    empty = command('STOP', too_few.sweep_id)
    assert empty.success and not empty.ellipse.valid
    assert 'at least 5' in empty.ellipse.message

    assert tracker.stop() == 0 and fitter.stop() == 0, 'the nodes should exit 0 on SIGINT'


def test_a_whole_frame_detection_does_not_hold_up_the_track(vision, ros_node):
    # A surface speckled with some two thousand hole-like specks: each is a candidate the detector
    # measures, which takes a second or more here. align_server's pixel check, align_client and
    # the console ask for it; a goal's frames must go on being tracked meanwhile.
    robot = FakeRobot(ros_node, synthetic.PinholeSweep())
    u0, v0 = robot.truth(0.0)
    grid = [(u, v, 1.0) for u in np.arange(4.0, synthetic.IMAGE_WIDTH - 4, 6.0)
            for v in np.arange(4.0, synthetic.IMAGE_HEIGHT - 4, 6.0) if math.hypot(u - u0, v - v0) > 25]
    robot.specks = 150.0 - synthetic.render_holes(grid, hole_level=90.0).astype(float)
    select = ros_node.create_client(SelectFeature, names.SELECT_SERVICE)
    detect = ros_node.create_client(DetectFeatures, names.DETECT_SERVICE)
    assert select.wait_for_service(timeout_sec=10.0) and detect.wait_for_service(timeout_sec=10.0)
    for _ in range(10):
        robot.frame(0.0, spin_s=0.1)
    chosen = call_service(ros_node, select, SelectFeature.Request(u=u0, v=v0))
    assert chosen.success, chosen.message
    events = []
    listing = detect.call_async(DetectFeatures.Request())
    # A request that comes while the detection runs (a resend, a second caller) shares it.
    again = detect.call_async(DetectFeatures.Request())
    for future in (listing, again):
        future.add_done_callback(lambda _: events.append('detect answered'))
    for _ in range(5):
        robot.frame(0.0, tracked=True)
        events.append('frame tracked')
    assert events == ['frame tracked'] * 5, events
    assert spin_until(ros_node, lambda: listing.done() and again.done(), timeout=60.0)
    found, shared = listing.result(), again.result()
    assert found.success and min(math.hypot(c.u - u0, c.v - v0) for c in found.candidates) < 0.5
    assert len(found.candidates) > 1000, 'the test needs a detection with many candidates to measure'
    assert [(c.u, c.v) for c in shared.candidates] == [(c.u, c.v) for c in found.candidates]
    assert shared.candidates[0].header.stamp == found.candidates[0].header.stamp  # the same frame's
    # Stopped while a detection runs: it ends cleanly, not aborted under the detection's thread.
    detect.call_async(DetectFeatures.Request())
    robot.frame(0.0, tracked=True)  # the request is in: the tracker answered a frame since
    spin_until(ros_node, lambda: False, timeout=0.3)
    tracker, _ = vision
    assert tracker.stop() == 0, tracker.output()[-2000:]
    assert 'Traceback' not in tracker.output() and 'terminate' not in tracker.output()


def test_bad_images_are_skipped_with_a_reason(vision, ros_node):
    tracker, _ = vision
    robot = FakeRobot(ros_node, synthetic.PinholeSweep())
    features = []
    ros_node.create_subscription(FeaturePoint, names.FEATURE_TOPIC, features.append, 100)
    select = ros_node.create_client(SelectFeature, names.SELECT_SERVICE)
    assert select.wait_for_service(timeout_sec=10.0)
    for _ in range(10):
        robot.frame(0.0, spin_s=0.1)
    u0, v0 = robot.truth(0.0)
    assert call_service(ros_node, select, SelectFeature.Request(u=u0, v=v0)).success
    robot.frame(0.0, encoding='16UC1')  # generic 16 bit (a depth image), not grey
    robot.frame(0.0, encoding='bayer_rggb8')
    tracker.wait_for_output("encoding '16UC1' is not supported", timeout=5.0)
    tracker.wait_for_output("encoding 'bayer_rggb8' is not supported", timeout=5.0)
    robot.frame(0.0, width=200)
    tracker.wait_for_output('image size changed to 200x242', timeout=5.0)
    features.clear()
    robot.frame(0.0, spin_s=0.3)
    assert spin_until(ros_node, lambda: features, timeout=5.0), 'the tracker stopped after bad input'
    assert features[-1].state == FeaturePoint.STATE_TRACKING
    assert tracker.returncode is None


def test_every_common_camera_encoding_is_tracked(vision, ros_node):
    robot = FakeRobot(ros_node, synthetic.PinholeSweep())
    select = ros_node.create_client(SelectFeature, names.SELECT_SERVICE)
    assert select.wait_for_service(timeout_sec=10.0)
    for _ in range(10):
        robot.frame(0.0, spin_s=0.1)
    assert call_service(ros_node, select, SelectFeature.Request(u=robot.truth(0.0)[0],
                                                                v=robot.truth(0.0)[1])).success
    thetas = iter(np.linspace(0.0, 0.3, 40))
    for encoding in ('rgb8', 'bgr8', 'rgba8', 'bgra8', 'mono16', 'yuv422_yuy2', 'mono8'):
        for _ in range(5):
            theta = next(thetas)
            f = robot.frame(theta, encoding=encoding, tracked=True)
            assert f.state == FeaturePoint.STATE_TRACKING, (encoding, f.message)
            assert math.hypot(f.u - robot.truth(theta)[0], f.v - robot.truth(theta)[1]) < 0.2, encoding


def test_nan_theta_and_missing_joint_are_reported(vision, ros_node):
    _, fitter = vision
    robot = FakeRobot(ros_node, synthetic.PinholeSweep())
    # Published until the fitter reports it: a new publisher's first messages can go before
    # discovery has matched it to the fitter's subscription.
    nan_reported = spin_until(ros_node, lambda: robot.frame(0.0, joint_theta=math.nan, spin_s=0.1)
                              or 'non-finite joint sample' in fitter.output(), timeout=15.0)
    assert nan_reported, fitter.output()
    other = ros_node.create_publisher(JointState, contract.JOINT_STATES_TOPIC, 10)
    missing = "joint state without a position for 'joint_6'"
    assert spin_until(ros_node, lambda: other.publish(JointState(name=['joint_1'], position=[0.0]))
                      or missing in fitter.output(), timeout=15.0), fitter.output()
    assert fitter.returncode is None


def set_parameter(node, service, parameter):
    from rcl_interfaces.srv import SetParameters

    client = node.create_client(SetParameters, service)
    request = SetParameters.Request(parameters=[parameter.to_parameter_msg()])
    return call_service(node, client, request).results[0]


def test_bad_parameter_values_are_refused_with_reasons(vision, ros_node):
    from rclpy.parameter import Parameter

    tracker, fitter = vision
    service = '/tracker/set_parameters'
    watched = ('window_px', 'max_jump_px')
    before = get_parameters(ros_node, '/tracker', watched)
    even = set_parameter(ros_node, service, Parameter('window_px', Parameter.Type.INTEGER, 14))
    assert not even.successful and 'window_px is not a valid step' in even.reason, even.reason  # odd only
    too_far = set_parameter(ros_node, service, Parameter('max_jump_px', Parameter.Type.DOUBLE, 9.0))
    assert not too_far.successful and 'window_px/2' in too_far.reason
    assert get_parameters(ros_node, '/tracker', watched) == before
    fine = set_parameter(ros_node, service, Parameter('max_jump_px', Parameter.Type.DOUBLE, 3.0))
    assert fine.successful, fine.reason
    assert get_parameters(ros_node, '/tracker', watched) == [before[0], 3.0]
    fixed = set_parameter(ros_node, '/ellipse_fitter/set_parameters',
                          Parameter('joint_name', Parameter.Type.STRING, 'joint_5'))
    assert not fixed.successful and 'read-only' in fixed.reason.lower()
    assert get_parameters(ros_node, '/ellipse_fitter', ['joint_name']) == [contract.THETA_JOINT]

    # select_radius_px, live: the selection a click 6 px from the hole gets follows the accepted
    # value and ignores a refused one.
    robot = FakeRobot(ros_node, synthetic.PinholeSweep())
    select = ros_node.create_client(SelectFeature, names.SELECT_SERVICE)
    u0, v0 = robot.truth(0.0)
    click = SelectFeature.Request(u=u0 - 6.0, v=v0)  # the other hole is 15 px away
    # within the default 10 px, once the tracker has frames (a new publisher takes a moment)
    assert spin_until(ros_node, lambda: robot.frame(0.0, spin_s=0.1)
                      or call_service(ros_node, select, click).success, timeout=20.0)
    narrow = set_parameter(ros_node, service, Parameter('select_radius_px', Parameter.Type.DOUBLE, 4.0))
    assert narrow.successful, narrow.reason
    refused = set_parameter(ros_node, service, Parameter('select_radius_px', Parameter.Type.DOUBLE, 0.1))
    assert not refused.successful and 'out of range' in refused.reason, refused.reason
    assert get_parameters(ros_node, '/tracker', ['select_radius_px']) == [4.0]
    far = call_service(ros_node, select, click)
    assert not far.success and 'no feature within 4 px' in far.message, far.message
    for node in (tracker, fitter):  # SIGTERM, as a launcher sends it, also exits 0
        os.killpg(node.proc.pid, signal.SIGTERM)
        assert node.proc.wait(timeout=10) == 0
