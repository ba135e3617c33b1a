"""grey_image.to_grey: every common camera encoding gives the same grey image; bad ones are
refused with their name. No ROS."""

from types import SimpleNamespace

import numpy as np
import pytest

from peg_align_common import grey_image
from peg_align_common.grey_image import BadImage, to_grey

GREY = np.random.default_rng(3).integers(0, 256, (242, 256), dtype=np.uint8)  # every grey level, unordered
H, W = GREY.shape


def padded(pixels: np.ndarray, pad: int = 6):
    """Raw rows of `pixels` (H x W[x C]) with `pad` extra bytes per row, as some drivers send."""
    rows = pixels.reshape(H, -1)
    return rows.shape[1] + pad, np.hstack((rows, np.full((H, pad), 77, np.uint8))).tobytes()


def colour(rgb_order: str, alpha: bool) -> np.ndarray:
    channels = {'r': GREY, 'g': GREY, 'b': GREY, 'a': np.full_like(GREY, 255)}
    return np.dstack([channels[c] for c in rgb_order + ('a' if alpha else '')])


@pytest.mark.parametrize('encoding, pixels', [
    ('mono8', GREY), ('8UC1', GREY),
    ('rgb8', colour('rgb', False)), ('bgr8', colour('bgr', False)),
    ('rgba8', colour('rgb', True)), ('bgra8', colour('bgr', True)),
])
def test_8_bit_encodings_give_the_grey_image(encoding, pixels):
    step, data = padded(pixels)
    assert np.array_equal(to_grey(encoding, H, W, step, data), GREY)


def test_colour_is_weighted_as_luma():
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[..., 0] = 200  # pure red
    step, data = padded(rgb)
    assert int(to_grey('rgb8', H, W, step, data)[0, 0]) == round(0.299 * 200)
    assert int(to_grey('bgr8', H, W, step, data)[0, 0]) == round(0.114 * 200)


@pytest.mark.parametrize('bigendian', [False, True])
def test_mono16_full_range_to_8_bit(bigendian):
    grey16 = GREY.astype(np.uint16) * 256 + 255  # the low byte is dropped
    raw = grey16.astype('>u2' if bigendian else '<u2').view(np.uint8)
    step, data = padded(raw)
    assert np.array_equal(to_grey('mono16', H, W, step, data, bigendian), GREY)


@pytest.mark.parametrize('encoding', ['yuv422', 'yuv422_yuy2', 'yuyv'])
def test_yuv422_keeps_the_luma_plane(encoding):
    # Build 4:2:2 by hand: Y per pixel, U and V (here 128, no colour) shared by pixel pairs.
    packed = np.empty((H, W * 2), np.uint8)
    luma_first = encoding != 'yuv422'  # YUYV: Y U Y V; UYVY ('yuv422' in ROS): U Y V Y
    packed[:, 0 if luma_first else 1::2] = GREY
    packed[:, 1 if luma_first else 0::2] = 128
    step, data = padded(packed)
    assert np.array_equal(to_grey(encoding, H, W, step, data), GREY)


def test_unknown_encodings_are_refused_with_their_name():
    for encoding in ('16UC1', 'bayer_rggb8', '32FC1', ''):
        with pytest.raises(BadImage, match=f"encoding '{encoding}' is not supported"):
            to_grey(encoding, H, W, W, GREY.tobytes())


@pytest.mark.parametrize('encoding, step, size', [('rgb8', W, 3 * W * H), ('mono8', W, W * H - 1),
                                                  ('mono16', 2 * W - 1, 2 * W * H), ('yuyv', 2 * (W - 1), 0)])
def test_malformed_images_are_refused(encoding, step, size):
    width = W - 1 if encoding == 'yuyv' else W  # odd width for 4:2:2
    with pytest.raises(BadImage, match='malformed'):
        to_grey(encoding, H, width, step, bytes(size))


def test_every_listed_encoding_is_tested():
    assert set(grey_image.ENCODINGS) == {'mono8', '8UC1', 'mono16', 'rgb8', 'bgr8', 'rgba8', 'bgra8',
                                         'yuv422', 'yuv422_yuy2', 'yuyv'}


def test_a_message_is_read_by_its_fields():
    big_endian = (GREY.astype(np.uint16) << 8).astype('>u2').tobytes()
    msg = SimpleNamespace(encoding='mono16', height=H, width=W, step=2 * W, data=big_endian, is_bigendian=1)
    assert np.array_equal(grey_image.from_message(msg), GREY)
