"""Unit tests (no ROS) of the scene's measured image motion, and of a hidden hole carried by it."""

import math

import cv2
import numpy as np

from peg_align_vision import scene_motion, synthetic
from peg_align_vision.tracker import TrackState, WindowTracker

R = 1.3
BAR = (104, 117)  # columns of a static vertical bar: the peg's image


def texture(rng, size=(400, 400), grain_px=2.0, amplitude=12.0) -> np.ndarray:
    """A surface with fine grain: smoothed noise around grey 150."""
    noise = cv2.GaussianBlur(rng.normal(0.0, 1.0, size).astype(np.float32), (0, 0), grain_px)
    return 150.0 + amplitude * noise / noise.std()


def scene(surface, offset, holes, rng, bar=True) -> np.ndarray:
    """The textured surface with its holes, shifted by `offset` (px), behind a bar that stays put."""
    height, width = synthetic.IMAGE_HEIGHT, synthetic.IMAGE_WIDTH
    shift = np.float32([[1, 0, offset[0] - 50], [0, 1, offset[1] - 50]])  # the canvas is larger
    image = cv2.warpAffine(surface.astype(np.float32), shift, (width, height), flags=cv2.INTER_LINEAR)
    cover = 1.0 - synthetic.render_holes([(u + offset[0], v + offset[1], R) for u, v in holes],
                                         background=255.0, hole_level=0.0) / 255.0
    image = image * (1.0 - cover) + 20.0 * cover + rng.normal(0.0, 1.0, image.shape)
    if bar:
        image[:, BAR[0]:BAR[1]] = 100.0
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def bar_mask() -> np.ndarray:
    mask = np.zeros((synthetic.IMAGE_HEIGHT, synthetic.IMAGE_WIDTH), np.uint8)
    mask[:, BAR[0]:BAR[1]] = 1
    return mask


def test_the_scene_shift_is_measured_around_a_point_behind_the_mask():
    rng = np.random.default_rng(3)
    surface, mask = texture(rng), bar_mask()
    errors = []
    for _ in range(20):
        start, step = rng.uniform(-5, 5, 2), rng.uniform(-3, 3, 2)
        before, after = scene(surface, start, [], rng), scene(surface, start + step, [], rng)
        shift = scene_motion.shift_near(before, after, 110.0, 120.0, mask)  # a point on the bar
        assert shift is not None
        errors.append(math.hypot(*(shift - step)))
    assert np.median(errors) < 0.3 and max(errors) < 0.8  # without the mask: 0.45 and 1.4


def test_no_shift_is_claimed_where_nothing_but_noise_is_seen():
    rng = np.random.default_rng(4)
    flat = np.full((400, 400), 150.0)
    before, after = scene(flat, (0, 0), [], rng), scene(flat, (2, 1), [], rng)
    assert scene_motion.shift_near(before, after, 110.0, 120.0, bar_mask()) is None
    assert scene_motion.shift_near(before, after, 3.0, 120.0) is None  # the patch clipped to a sliver


def test_a_hidden_hole_is_carried_by_the_scene_not_swapped_for_the_neighbour_at_its_last_place():
    # The arm translates: the target slides behind the peg's image; the motion stops with a
    # neighbour (9 px behind it) come to rest where the target was last seen; then the arm backs
    # off the way it came. Extrapolating the target's own motion cannot tell where it is behind
    # the peg, and its last-seen place holds the neighbour; the scene's motion can.
    rng = np.random.default_rng(5)
    surface, mask = texture(rng), bar_mask()
    target, neighbour = (100.0, 120.0), (91.0, 120.0)
    offsets = ([(k, 0.0) for k in range(11)] + [(10.0, 0.0)] * 10  # out 10 px, 10 frames at rest,
               + [(10.0 - k, 0.0) for k in range(1, 16)])  # back 15 px
    track = WindowTracker()
    frames = [scene(surface, o, [target, neighbour], rng) for o in offsets]
    assert track.start(frames[0], *target, t=0.0, theta=0.3, mask=mask).state is TrackState.TRACKING
    states = []
    for k in range(1, len(offsets)):
        moving = offsets[k] != offsets[k - 1]
        result = track.update(frames[k], t=k / 30, theta=0.3, mask=mask, moving=moving)
        states.append(result.state)
        truth = np.add(target, offsets[k])
        if result.state is TrackState.TRACKING:
            assert math.hypot(result.u - truth[0], result.v - truth[1]) < 0.3, (k, result)
        else:
            assert result.state is TrackState.OCCLUDED, (k, result.reason)
            assert math.hypot(result.u - truth[0], result.v - truth[1]) < 1.5, (k, result)  # followed
    assert TrackState.OCCLUDED in states and states[-1] is TrackState.TRACKING
