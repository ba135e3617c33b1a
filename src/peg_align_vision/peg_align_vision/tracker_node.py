"""tracker_node: the moving-window tracker on the camera stream (wiring only; see tracker.py).

Subscribes the mono8 camera image (sensor-data QoS), serves /tracker/select and
/tracker/detect, and once a feature is selected publishes a FeaturePoint on /tracker/feature
for every processed frame, stamped with the frame's stamp, TRACKING or LOST.
"""

from __future__ import annotations

import math
import sys
from dataclasses import fields

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

from peg_align_interfaces.msg import FeaturePoint
from peg_align_interfaces.srv import DetectFeatures, SelectFeature
from peg_align_vision import names, tracker
from peg_align_vision.node_support import Spec, ThrottledWarnings, declare, run_node

MONO8_ENCODINGS = ('mono8', '8UC1')
THROTTLE_S = 5.0

TRACKER_PARAMS = (
    Spec('window_px', 15, 'side of the square tracking window (odd), px', 7, 101, step=2),
    Spec('max_jump_px', 5.0, 'LOST when the feature lands further than this from the prediction, px',
         0.1, 50.0),
    Spec('min_quality', 0.3, 'LOST below this quality; detection drops weaker candidates', 0.0, 1.0),
    Spec('min_contrast', 12.0, 'a feature is at least this much darker than its surround, grey levels',
         1.0, 255.0),
    Spec('reference_contrast', 40.0, 'contrast at which the contrast score reaches 1, grey levels',
         1.0, 255.0),
    Spec('max_radius_px', 6.0, 'larger dark regions are not point features, px', 0.5, 50.0),
    Spec('rim_px', 1, 'pixels added around the half-contrast region for the centroid', 0, 3),
    Spec('predict_motion', True, 'centre the next window at last position + last motion'),
)
NODE_PARAMS = (
    Spec('select_radius_px', 10.0, 'select: default max distance to the nearest candidate, px',
         0.5, 1000.0),
)


class BadImage(ValueError):
    """An image the tracker cannot use; str() says why."""


def image_to_array(msg: Image) -> np.ndarray:
    """A mono8 sensor_msgs/Image as a (height, width) uint8 view; BadImage otherwise."""
    if msg.encoding not in MONO8_ENCODINGS:
        raise BadImage(f"image encoding '{msg.encoding}' is not supported: the tracker needs mono8 "
                       f'(8-bit grey); configure the camera for mono8')
    if msg.height == 0 or msg.width == 0 or msg.step < msg.width or len(msg.data) < msg.step * msg.height:
        raise BadImage(f'malformed image: {msg.width}x{msg.height}, step {msg.step}, '
                       f'{len(msg.data)} bytes')
    rows = np.frombuffer(msg.data, np.uint8, count=msg.step * msg.height).reshape(msg.height, msg.step)
    return rows[:, :msg.width]


def stamp_s(header) -> float:
    """A header's stamp in seconds: the frame time the tracker's motion prediction uses."""
    return header.stamp.sec + header.stamp.nanosec * 1e-9


class TrackerNode(Node):
    def __init__(self):
        super().__init__('tracker')
        values = declare(self, TRACKER_PARAMS + NODE_PARAMS)
        self._tracker = tracker.WindowTracker(self._config(values))
        self._select_radius_px = values['select_radius_px']
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._frame: np.ndarray | None = None
        self._header = None
        self._size: tuple[int, int] | None = None  # (width, height) of the first frame
        self._warnings = ThrottledWarnings(self.get_logger(), THROTTLE_S)
        self._publisher = self.create_publisher(FeaturePoint, names.FEATURE_TOPIC, 50)
        self.create_subscription(Image, names.IMAGE_TOPIC, self._on_image, qos_profile_sensor_data)
        self.create_service(SelectFeature, names.SELECT_SERVICE, self._on_select)
        self.create_service(DetectFeatures, names.DETECT_SERVICE, self._on_detect)
        self.get_logger().info(f'{names.TRACKER_READY} (image {self.resolve_topic_name(names.IMAGE_TOPIC)}, '
                               f'window {self._tracker.config.window_px} px)')

    @staticmethod
    def _config(values) -> tracker.TrackerConfig:
        return tracker.TrackerConfig(**{f.name: values[f.name] for f in fields(tracker.TrackerConfig)})

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        values = {f.name: getattr(self._tracker.config, f.name) for f in fields(tracker.TrackerConfig)}
        values.update({p.name: p.value for p in parameters if p.name in values})
        try:
            config = self._config(values)
            config.validate()
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._tracker.reconfigure(config)
        for p in parameters:
            if p.name == 'select_radius_px':
                self._select_radius_px = p.value
        return SetParametersResult(successful=True)

    def _on_image(self, msg: Image) -> None:
        try:
            frame = image_to_array(msg)
            if self._size is None:
                self._size = (msg.width, msg.height)
            elif self._size != (msg.width, msg.height):
                raise BadImage(f'image size changed to {msg.width}x{msg.height} from '
                               f'{self._size[0]}x{self._size[1]}: frame skipped (restart the tracker '
                               f'for a new camera mode)')
        except BadImage as err:
            self._warnings.warn(str(err))
            return
        self._frame, self._header = frame, msg.header
        if self._tracker.state is tracker.TrackState.IDLE:
            return
        was_tracking = self._tracker.state is tracker.TrackState.TRACKING
        result = self._tracker.update(frame, stamp_s(msg.header))
        if was_tracking and result.state is tracker.TrackState.LOST:
            self.get_logger().warning(f'track lost: {result.reason}')
        self._publisher.publish(self._feature(result, msg.header))

    @staticmethod
    def _feature(result: tracker.TrackResult, header) -> FeaturePoint:
        state = {tracker.TrackState.TRACKING: FeaturePoint.STATE_TRACKING,
                 tracker.TrackState.LOST: FeaturePoint.STATE_LOST,
                 tracker.TrackState.IDLE: FeaturePoint.STATE_IDLE}[result.state]
        return FeaturePoint(header=header, u=float(result.u), v=float(result.v),
                            quality=float(result.quality), radius_px=float(result.radius_px), state=state,
                            message=result.reason)

    @staticmethod
    def _candidate(m: tracker.Measurement, header) -> FeaturePoint:
        return FeaturePoint(header=header, u=m.u, v=m.v, quality=m.quality, radius_px=m.radius_px,
                            state=FeaturePoint.STATE_CANDIDATE)

    def _on_detect(self, request, response):
        if self._frame is None:
            response.success, response.message = False, 'no camera image received yet'
            return response
        found = tracker.detect(self._frame, self._tracker.config)
        response.success, response.message = True, f'{len(found)} candidates'
        response.image_height, response.image_width = self._frame.shape
        response.candidates = [self._candidate(m, self._header) for m in found]
        return response

    def _on_select(self, request, response):
        response.success = False
        if self._frame is None:
            response.message = 'no camera image received yet'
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
        best, distance = tracker.nearest(tracker.detect(self._frame, self._tracker.config), u, v)
        if best is None or distance > radius:
            where = 'no candidates in the image' if best is None else \
                f'the nearest candidate is {distance:.1f} px away at ({best.u:.1f}, {best.v:.1f})'
            response.message = f'no feature within {radius:g} px of ({u:.1f}, {v:.1f}): {where}'
            return response
        result = self._tracker.start(self._frame, best.u, best.v, stamp_s(self._header))
        response.feature = self._feature(result, self._header)
        if result.state is not tracker.TrackState.TRACKING:
            response.message = f'cannot track the candidate at ({best.u:.1f}, {best.v:.1f}): {result.reason}'
            return response
        response.success = True
        response.message = (f'tracking the feature at ({result.u:.2f}, {result.v:.2f}), '
                            f'quality {result.quality:.2f}')
        self.get_logger().info(response.message)
        return response


def main(args=None):
    sys.exit(run_node(TrackerNode, args))


if __name__ == '__main__':
    main()
