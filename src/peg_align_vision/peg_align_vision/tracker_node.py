"""tracker_node: the moving-window tracker on the camera stream (wiring only; see tracker.py).

Subscribes the camera image (sensor-data QoS; any encoding grey_image.py takes), serves /tracker/select and
/tracker/detect, and once a feature is selected publishes a FeaturePoint on /tracker/feature
for every processed frame, stamped with the frame's stamp, TRACKING, OCCLUDED or LOST, with
mask_clearance_px from the peg's self-mask (self_mask.py) learned from the same stream; the mask
itself goes out on /tracker/self_mask (mono8, 255 on the peg; latched) whenever it changes, at
most every MASK_PERIOD_S of image time, and empty (0x0) when it is forgotten. Joint 6's
angle from /joint_states, when it comes, lets the tracker predict an occluded hole on its
image-ellipse; the tool pose (/puma/tool_pose), when it comes, moves a hole hidden during a
translation with the tool (translation.py). /tracker/detect measures the whole frame on a
thread of its own (seconds on a noisy frame), so the track's frames are not held up behind it.
"""

from __future__ import annotations

import math
import sys
import threading
from dataclasses import fields

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.task import Future
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header

from peg_align_common import contract, grey_image
from peg_align_common import vision_names as names
from peg_align_common.grey_image import BadImage
from peg_align_common.node_support import (
    LATCHED,
    Described,
    Spec,
    ThrottledWarnings,
    TimeBaseCheck,
    config_specs,
    declare,
    private,
    relative,
    run_node,
)
from peg_align_interfaces.msg import FeaturePoint
from peg_align_interfaces.srv import DetectFeatures, SelectFeature
from peg_align_vision import self_mask, tracker, translation
from peg_align_vision.frozen_camera import FrozenCameraCheck
from peg_align_vision.sweep import JointAngleBuffer, OutsideSpan

JOINT_STATES_DEPTH = 200  # as the fitter: reliable and deep
TOOL_POSE_DEPTH = 50

THROTTLE_S = 5.0
MASK_PERIOD_S = 0.5  # s of image time between self-mask messages while the mask is learned
MASK_PREFIX = 'mask_'  # the self-mask's parameters: SelfMaskConfig's fields with this prefix

# Named as TrackerConfig's and SelfMaskConfig's fields (the self-mask's with a mask_ prefix), with
# their defaults: the dataclasses are the one source of both.
TRACKER_PARAMS = config_specs(tracker.TrackerConfig, {
    'window_px': Described('side of the square tracking window (odd), px', 7, 101, step=2),
    'max_jump_px': Described('LOST when the feature lands further than this from the prediction, px',
                             0.1, 50.0),
    'min_quality': Described('LOST below this quality; detection drops weaker candidates', 0.0, 1.0),
    'min_contrast': Described('a feature is at least this much darker than its surround, grey levels',
                              1.0, 255.0),
    'reference_contrast': Described('contrast at which the contrast score reaches 1, grey levels',
                                    1.0, 255.0),
    'max_radius_px': Described('larger dark regions are not point features, px', 0.5, 50.0),
    'rim_px': Described('pixels added around the half-contrast region for the centroid', 0, 3),
    'predict_motion': Described('centre the next window at last position + last motion'),
    'max_occluded_s': Described('OCCLUDED for longer than this (stamp time) is LOST, s', 0.0, 600.0),
    'min_darkness_ratio': Described(
        'a hole showing less of its total darkness than this share is partly hidden (OCCLUDED)', 0.0, 0.99),
})
MASK_PARAMS = config_specs(self_mask.SelfMaskConfig, {
    'stable_grey': Described("self-mask: a peg pixel's smoothed grey level varies by at most this",
                             0.5, 255.0, read_only=True),
    'edge_grey': Described("self-mask: the peg's silhouette keeps at least this 3x3 gradient, grey levels",
                           1.0, 255.0, read_only=True),
    'motion_grey': Described('self-mask: a pixel changed by more than this counts as scene motion',
                             0.5, 255.0, read_only=True),
    'motion_fraction': Described('self-mask: share of moved pixels that makes a motion frame',
                                 1e-5, 0.5, read_only=True),
    'min_motion_frames': Described('self-mask: used only after this many frames with scene motion',
                                   1, 10000, read_only=True),
    'min_edge_px': Described('self-mask: smaller stable-edge pieces are ignored, px', 1, 100000,
                             read_only=True),
    'margin_px': Described('self-mask: grown by this beyond the silhouette, px', 0, 10, read_only=True),
    'cross_motion_px': Described(
        'self-mask: a stable edge counts once the scene has moved across it this far in all, px',
        0.0, 100.0, read_only=True),
}, prefix=MASK_PREFIX)
NODE_PARAMS = (
    Spec('select_radius_px', names.SELECT_RADIUS_PX,
         'select: default max distance to the nearest candidate, px', 0.5, 1000.0),
    Spec('joint_name', contract.THETA_JOINT,
         "the final-axis joint whose angle predicts an occluded hole's path",
         read_only=True),
)


def stamp_s(header: Header) -> float:
    """A header's stamp in seconds: the frame time the tracker's motion prediction uses."""
    return header.stamp.sec + header.stamp.nanosec * 1e-9


class TrackerNode(Node):
    def __init__(self):
        super().__init__('tracker')
        values = declare(self, TRACKER_PARAMS + MASK_PARAMS + NODE_PARAMS)
        self._tracker = tracker.WindowTracker(self._config(values))
        self._mask = self_mask.SelfMask(self_mask.SelfMaskConfig(
            **{f.name: values[MASK_PREFIX + f.name] for f in fields(self_mask.SelfMaskConfig)}))
        self._select_radius_px = values['select_radius_px']
        self._joint = values['joint_name']
        self._joints = JointAngleBuffer()
        self._tool = translation.ToolPoseBuffer()
        self._frozen = FrozenCameraCheck()
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._frame: np.ndarray | None = None
        self._header = None
        # The whole-frame detection, if any: its answer, frame shape and header, and its thread.
        self._detecting: tuple[Future, tuple, object, threading.Thread] | None = None
        self._stopping = threading.Event()
        self._size: tuple[int, int] | None = None  # (width, height) of the first frame
        self._warnings = ThrottledWarnings(self.get_logger(), THROTTLE_S)
        self._time_base = TimeBaseCheck(self)
        self._publisher = self.create_publisher(FeaturePoint, private(names.FEATURE_TOPIC), 50)
        self._mask_publisher = self.create_publisher(Image, private(names.SELF_MASK_TOPIC), LATCHED)
        self._mask_sent: tuple[int, float] = (-1, -math.inf)  # (mask version, image stamp s) last sent
        # The robot's state first: the executor serves ready subscriptions in creation order, so a
        # frame is handled after the joint state and tool pose of its stamp when both are waiting.
        self.create_subscription(JointState, relative(contract.JOINT_STATES_TOPIC), self._on_joints,
                                 JOINT_STATES_DEPTH)
        self.create_subscription(PoseStamped, relative(contract.TOOL_POSE_TOPIC), self._on_tool_pose,
                                 TOOL_POSE_DEPTH)
        self.create_subscription(Image, relative(contract.IMAGE_TOPIC),
                                 self._on_image, qos_profile_sensor_data)
        self.create_service(SelectFeature, private(names.SELECT_SERVICE), self._on_select)
        # Its own group: while a detection awaits its worker, the default group (frames, select)
        # must not count as busy; reentrant, so a request that comes meanwhile can share it.
        self.create_service(DetectFeatures, private(names.DETECT_SERVICE), self._on_detect,
                            callback_group=ReentrantCallbackGroup())
        image_topic = self.resolve_topic_name(relative(contract.IMAGE_TOPIC))
        self.get_logger().info(f'{names.TRACKER_READY} (image {image_topic}, '
                               f'window {self._tracker.config.window_px} px)')

    @staticmethod
    def _config(values) -> tracker.TrackerConfig:
        return tracker.TrackerConfig(**{f.name: values[f.name] for f in fields(tracker.TrackerConfig)})

    def _updated(self, parameters) -> tracker.TrackerConfig:
        values = {f.name: getattr(self._tracker.config, f.name) for f in fields(tracker.TrackerConfig)}
        values.update({p.name: p.value for p in parameters if p.name in values})
        return self._config(values)

    def _check_parameters(self, parameters) -> SetParametersResult:
        """Refuse a set the tracker's configuration does not take, saying why; nothing is applied here."""
        try:
            self._updated(parameters).validate()
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        self._tracker.reconfigure(self._updated(parameters))
        for p in parameters:
            if p.name == 'select_radius_px':
                self._select_radius_px = p.value

    def _on_joints(self, msg: JointState) -> None:
        try:
            self._joints.add(stamp_s(msg.header), msg.position[list(msg.name).index(self._joint)])
        except (ValueError, IndexError):
            pass  # not this joint, or not finite: the tracker predicts without theta then

    def _on_tool_pose(self, msg: PoseStamped) -> None:
        try:
            o, p = msg.pose.orientation, msg.pose.position
            self._tool.add(stamp_s(msg.header), (p.x, p.y, p.z), (o.x, o.y, o.z, o.w))
        except ValueError:
            pass  # not finite: the tracker predicts without the tool then

    def _tool_at(self, header) -> tuple[float, ...] | None:
        """The tool pose (x, y, z, qx, qy, qz, qw) at the frame's stamp, or None."""
        return self._tool.at(stamp_s(header))

    def _theta_at(self, header) -> float | None:
        """theta6 at the frame's stamp; None without joint states (a bag without them)."""
        try:
            return self._joints.at(stamp_s(header))
        except OutsideSpan:
            return None

    def _on_image(self, msg: Image) -> None:
        self._time_base.check(msg.header.stamp, contract.IMAGE_TOPIC)
        try:
            frame = grey_image.from_message(msg)
            if self._size is None:
                self._size = (msg.width, msg.height)
            elif self._size != (msg.width, msg.height):
                raise BadImage(f'image size changed to {msg.width}x{msg.height} from '
                               f'{self._size[0]}x{self._size[1]}: frame skipped (restart the tracker '
                               f'for a new camera mode)')
        except BadImage as err:
            self._warnings.warn(str(err))
            return
        theta, tool = self._theta_at(msg.header), self._tool_at(msg.header)
        frozen = self._frozen.update(frame, theta, None if tool is None else tool[:3])
        if frozen is not None:  # an old image: neither the track nor the self-mask learns from it
            self._warnings.warn(f'camera frozen: {frozen}', key='frozen camera')
            if self._tracker.state is not tracker.TrackState.IDLE:
                stale = self._feature(self._tracker.last, msg.header)
                stale.state, stale.message = FeaturePoint.STATE_STALE, f'camera frozen: {frozen}'
                self._publisher.publish(stale)
            return
        self._frame, self._header = frame, msg.header
        self._mask.update(frame)
        self._publish_mask(msg.header)
        if self._tracker.state is tracker.TrackState.IDLE:
            return
        before = self._tracker.state
        result = self._tracker.update(frame, stamp_s(msg.header), theta, self._mask.mask,
                                      self._mask.scene_moving, tool)
        if result.state is not before and result.state is not tracker.TrackState.TRACKING:
            self.get_logger().warning(f'track {result.state.value}: {result.reason}')
        elif result.state is not before:
            self.get_logger().info(f'track resumed at ({result.u:.2f}, {result.v:.2f})')
        self._publisher.publish(self._feature(result, msg.header))

    def _publish_mask(self, header) -> None:
        """The self-mask for viewers (the console, bags), when it changed and not too often."""
        version = self._mask.version if self._mask.mask is not None else -1
        sent_version, sent_s = self._mask_sent
        now = stamp_s(header)
        recent = sent_s <= now < sent_s + MASK_PERIOD_S  # (a clock that went back: not recent)
        if version == sent_version or (version >= 0 and sent_version >= 0 and recent):
            return
        self._mask_sent = (version, now)
        mask = self._mask.mask
        out = Image(header=header, encoding='mono8')
        if mask is not None:
            out.height, out.width = mask.shape
            out.step = out.width
            out.data = (mask * 255).astype(np.uint8).tobytes()
        self._mask_publisher.publish(out)

    _STATES = {tracker.TrackState.TRACKING: FeaturePoint.STATE_TRACKING,
               tracker.TrackState.OCCLUDED: FeaturePoint.STATE_OCCLUDED,
               tracker.TrackState.LOST: FeaturePoint.STATE_LOST,
               tracker.TrackState.IDLE: FeaturePoint.STATE_IDLE}

    def _feature(self, result: tracker.TrackResult | tracker.Measurement, header) -> FeaturePoint:
        """A track result, or a detection candidate (a Measurement), with its mask clearance."""
        if isinstance(result, tracker.Measurement):
            state, reason = FeaturePoint.STATE_CANDIDATE, ''
        else:
            state, reason = self._STATES[result.state], result.reason
        return FeaturePoint(header=header, u=float(result.u), v=float(result.v),
                            quality=float(result.quality), radius_px=float(result.radius_px), state=state,
                            message=reason, mask_clearance_px=self._mask.clearance_at(result.u, result.v))

    def _candidates(self, near=None):
        return tracker.detect(self._frame, self._tracker.config, self._mask.mask, near=near)

    async def _on_detect(self, request, response):
        if self._frame is None:
            response.success, response.message = False, names.NO_IMAGE_YET
            return response
        # What the detection reads is taken here, on the executor's thread; none of it is changed
        # in place (each frame and each self-mask is a new array), so the worker may read it.
        # A whole-frame detection takes seconds on a noisy frame (thousands of seeds): on a thread
        # of its own, so frames and a goal's select are not held up behind it. Requests that come
        # while one runs (a client's resend, the server's check of the client's goal) share it.
        if self._detecting is None or self._detecting[0].done():
            frame, header, mask, config = self._frame, self._header, self._mask.mask, self._tracker.config
            done = Future(executor=self.executor)
            done.add_done_callback(lambda _: None)  # its scheduling wakes the executor to resume this
            thread = threading.Thread(target=_settle, name='detect', args=(
                done, tracker.detect, frame, config, mask, None, self._stopping.is_set))
            self._detecting = (done, frame.shape, header, thread)
            thread.start()
        done, shape, header, _ = self._detecting
        found = await done
        response.success, response.message = True, f'{len(found)} candidates'
        response.image_height, response.image_width = shape
        response.candidates = [self._feature(m, header) for m in found]
        return response

    def destroy_node(self) -> None:
        # A detection still running is stopped and waited for: the interpreter must not finalize
        # under a thread that is inside OpenCV (the process would abort).
        self._stopping.set()
        if self._detecting is not None:
            self._detecting[3].join(timeout=5.0)
        super().destroy_node()

    def _on_select(self, request, response):
        response.success = False
        if self._frame is None:
            response.message = names.NO_IMAGE_YET
            return response
        height, width = self._frame.shape
        u, v = request.u, request.v
        inside = -0.5 <= u <= width - 0.5 and -0.5 <= v <= height - 0.5  # False for NaN too
        if not inside:
            response.message = f'pixel ({u}, {v}) is outside the {width}x{height} image'
            return response
        if not (math.isfinite(request.max_distance_px) and request.max_distance_px >= 0.0):
            response.message = f'max_distance_px={request.max_distance_px}: must be >= 0 (0 = default)'
            return response
        radius = request.max_distance_px or self._select_radius_px
        best, distance = tracker.nearest(self._candidates(near=(u, v, radius)), u, v)
        if best is None or distance > radius:  # the whole frame, to say where the nearest one is
            best, distance = tracker.nearest(self._candidates(), u, v)
            where = 'no candidates in the image' if best is None else \
                f'the nearest candidate is {distance:.1f} px away at ({best.u:.1f}, {best.v:.1f})'
            response.message = f'no feature within {radius:g} px of ({u:.1f}, {v:.1f}): {where}'
            return response
        self._mask.reset()  # one per goal: the camera may have been moved since the last one
        result = self._tracker.start(self._frame, best.u, best.v, stamp_s(self._header),
                                     self._theta_at(self._header), tool=self._tool_at(self._header))
        response.feature = self._feature(result, self._header)
        if result.state is not tracker.TrackState.TRACKING:
            response.message = f'cannot track the candidate at ({best.u:.1f}, {best.v:.1f}): {result.reason}'
            return response
        response.success = True
        response.message = (f'tracking the feature at ({result.u:.2f}, {result.v:.2f}), '
                            f'quality {result.quality:.2f}')
        self.get_logger().info(response.message)
        return response


def _settle(future: Future, work, *args) -> None:
    """future's result (or exception) is work(*args)."""
    try:
        future.set_result(work(*args))
    except tracker.DetectionStopped:
        pass  # the node is going: nothing awaits the answer
    except Exception as err:  # noqa: BLE001 (the awaiting callback raises it, as if it ran there)
        future.set_exception(err)


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(TrackerNode, args))


if __name__ == '__main__':
    main()
