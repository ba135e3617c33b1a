"""A camera frame in any common sensor_msgs/Image encoding, as the 8-bit grey image the tracker
measures (ROS-free: the raw fields in, a numpy array out).

The tracker works on brightness alone, so colour is converted with OpenCV's luma weights
(0.299 R + 0.587 G + 0.114 B) and YUV 4:2:2 keeps its Y plane. 16-bit grey is scaled from its
full range (0-65535) to 0-255; a camera that fills only the low 10 or 12 bits should be set to
shift its data up or to publish mono8. Encodings are named as sensor_msgs/image_encodings.hpp
names them: 'yuv422' is UYVY there, 'yuv422_yuy2' (also 'yuyv') is YUYV.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    import array

    from sensor_msgs.msg import Image

# encoding -> (channels, bytes per channel, cv2 conversion to grey or None)
ENCODINGS = {
    'mono8': (1, 1, None),
    '8UC1': (1, 1, None),
    'mono16': (1, 2, None),
    'rgb8': (3, 1, cv2.COLOR_RGB2GRAY),
    'bgr8': (3, 1, cv2.COLOR_BGR2GRAY),
    'rgba8': (4, 1, cv2.COLOR_RGBA2GRAY),
    'bgra8': (4, 1, cv2.COLOR_BGRA2GRAY),
    'yuv422': (2, 1, cv2.COLOR_YUV2GRAY_UYVY),
    'yuv422_yuy2': (2, 1, cv2.COLOR_YUV2GRAY_YUY2),
    'yuyv': (2, 1, cv2.COLOR_YUV2GRAY_YUY2),
}


class BadImage(ValueError):
    """An image the tracker cannot use; str() says why."""


def to_grey(encoding: str, height: int, width: int, step: int,
            data: bytes | bytearray | memoryview | array.array | np.ndarray,
            is_bigendian: bool = False) -> np.ndarray:
    """The frame as a (height, width) uint8 array (a view of `data` for mono8); BadImage otherwise."""
    if encoding not in ENCODINGS:
        raise BadImage(f"image encoding '{encoding}' is not supported: the tracker takes "
                       f"{', '.join(ENCODINGS)}; configure the camera for one of them")
    channels, depth, conversion = ENCODINGS[encoding]
    if channels == 2 and width % 2:
        raise BadImage(f'malformed {encoding} image: width {width} is odd (4:2:2 pairs pixels)')
    row_bytes = width * channels * depth
    if height == 0 or width == 0 or step < row_bytes or len(data) < step * height:
        raise BadImage(f'malformed {encoding} image: {width}x{height}, step {step}, {len(data)} bytes '
                       f'(a row needs {row_bytes} bytes)')
    rows = np.frombuffer(data, np.uint8, count=step * height).reshape(height, step)[:, :row_bytes]
    if depth == 2:
        grey16 = rows.view('>u2' if is_bigendian else '<u2').reshape(height, width)
        return (grey16 >> 8).astype(np.uint8)  # full range: 65535 -> 255
    if conversion is None:
        return rows
    pixels = np.ascontiguousarray(rows).reshape(height, width, channels)
    return cv2.cvtColor(pixels, conversion)


def from_message(msg: Image) -> np.ndarray:
    """to_grey() of a sensor_msgs/Image (any object with its fields: no ROS import here)."""
    return to_grey(msg.encoding, msg.height, msg.width, msg.step, msg.data, bool(msg.is_bigendian))
