"""Unit tests (no ROS) of how a hidden hole is followed: the scene's measured image motion, and
the image motion per tool translation (translation.py)."""

import math

import cv2
import numpy as np
import pytest

from peg_align_vision import scene_motion, synthetic, translation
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

J = np.array([[780.0, 150.0], [-120.0, 820.0]])  # px per m of tool motion along its own x, y


def test_j_is_fitted_from_pairs_and_known_only_along_the_directions_seen():
    rng = np.random.default_rng(1)
    model = translation.TranslationJacobian()
    here, far = (100.0, 100.0), (200.0, 30.0)
    assert model.predict(here, (1e-3, 0.0)) is None  # nothing seen yet
    for _ in range(20):  # motion along x only, with 0.05 px of measurement noise
        q = np.array([rng.uniform(0.5e-3, 1e-3), 0.0])
        model.add(here, q, J @ q + rng.normal(0, 0.05, 2))
    assert np.allclose(model.predict(here, (-5e-3, 0.0)), J @ (-5e-3, 0.0), atol=0.1)
    assert model.predict(here, (0.0, 5e-3)) is None  # never moved along y: not guessed
    for _ in range(20):
        q = np.array([0.0, rng.uniform(-1e-3, -0.5e-3)])
        model.add(here, q, J @ q + rng.normal(0, 0.05, 2))
    for q in ((0.0, 5e-3), (3e-3, -4e-3)):
        assert np.allclose(model.predict(here, q), J @ q, atol=0.15)
    # Elsewhere in the image J differs (a wide-angle lens): samples there do not count here.
    for _ in range(40):
        q = np.array([rng.uniform(-1e-3, 1e-3), rng.uniform(-1e-3, 1e-3)])
        model.add(far, q, -2.0 * J @ q)
    assert np.allclose(model.predict(here, (3e-3, -4e-3)), J @ (3e-3, -4e-3), atol=0.15)
    assert np.allclose(model.predict(far, (3e-3, -4e-3)), -2.0 * J @ (3e-3, -4e-3), atol=0.15)
    model.add(here, (np.nan, 0.0), (1.0, 1.0))  # ignored, as is a pair with no motion
    model.add(here, (0.0, 0.0), (3.0, 3.0))
    assert model.samples == 80 and np.array_equal(model.predict(here, (0.0, 0.0)), (0.0, 0.0))


def test_a_hole_hidden_behind_an_unmasked_peg_moves_with_the_tool():
    # The self-mask missed the peg (a bar that stays put, on a surface with no texture: the
    # scene's own motion cannot be measured there, and whatever is measured is pulled to zero by
    # the bar). Two probes while the hole is seen give J. Then the arm goes out 50 px, the hole
    # slides behind the bar, the arm rests and backs off 14 px: the hole comes out where the
    # tool's motion says, 12 px short of its last-seen place.
    rng = np.random.default_rng(2)
    flat = texture(rng, amplitude=0.0)
    target = (60.0, 120.0)
    offsets = [(0.0, 0.0)]
    for axis in ((1.0, 0.0), (0.0, 1.0)):  # probes: 4 px out and back along each axis
        offsets += [np.multiply(axis, k) for k in (1, 2, 3, 4, 3, 2, 1, 0)]
    offsets += [(float(k), 0.0) for k in range(1, 51)] + [(50.0, 0.0)] * 10
    offsets += [(50.0 - k, 0.0) for k in range(1, 15)] + [(36.0, 0.0)] * 5
    track = WindowTracker()
    # The tool points down, turned 0.7 rad about its axis; it moves by J^-1 offset along its own axes.
    R, quaternion = tool_down(0.7)
    start = np.array([0.5, -0.1, 0.2])
    tool = [(*(start + R[:, :2] @ np.linalg.solve(J, o)), *quaternion) for o in offsets]
    frames = [scene(flat, o, [target], rng) for o in offsets]
    assert track.start(frames[0], *target, t=0.0, theta=0.3, tool=tool[0]).state is TrackState.TRACKING
    states = []
    for k in range(1, len(offsets)):
        moving = offsets[k] != offsets[k - 1]
        result = track.update(frames[k], t=k / 30, theta=0.3, moving=moving, tool=tool[k])
        states.append(result.state)
        truth = np.add(target, offsets[k])
        assert result.state is not TrackState.LOST, (k, result.reason)
        tolerance = 0.3 if result.state is TrackState.TRACKING else 1.0
        assert math.hypot(result.u - truth[0], result.v - truth[1]) < tolerance, (k, result)
    assert TrackState.OCCLUDED in states and states[-1] is TrackState.TRACKING
    assert BAR[0] - 2 < target[0] + 50 < BAR[1] + 2  # it was behind the bar at the far end


def tool_down(theta):
    """The tool pointing down (half a turn about x) and turned theta about its axis: R, (x, y, z, w)."""
    c, s = math.cos(theta), math.sin(theta)
    return (np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]]),
            (math.cos(theta / 2), math.sin(theta / 2), 0.0, 0.0))


def test_the_tools_translation_is_taken_along_its_own_axes_at_the_first_pose():
    p0, p1 = np.array([0.52, -0.13, 0.2]), np.array([0.53, -0.11, 0.2])
    for theta in (0.0, 0.7, -2.5):
        R0, q0 = tool_down(theta)
        _, q1 = tool_down(theta + 0.05)  # the tool also yawed on the way (the base joint turned)
        for scale in (1.0, -3.0):  # any scale and sign of the quaternion: the same rotation
            moved = translation.displacement((*p0, *np.multiply(q0, scale)), (*p1, *q1))
            assert moved == pytest.approx((R0.T @ (p1 - p0))[:2], abs=1e-12)
    with pytest.raises(ValueError, match='zero quaternion'):
        translation.displacement((*p0, 0.0, 0.0, 0.0, 0.0), (*p1, *q1))


def test_tool_poses_are_interpolated_with_the_quaternions_sign_kept():
    poses = translation.ToolPoseBuffer()
    _, q = tool_down(0.3)
    poses.add(1.0, (0.5, 0.0, 0.2), q)
    poses.add(1.1, (0.6, 0.1, 0.2), np.negative(q))  # the same orientation, the other sign
    pose = poses.at(1.05)
    assert pose[:3] == pytest.approx((0.55, 0.05, 0.2)) and np.linalg.norm(pose[3:]) == pytest.approx(1.0)
    assert abs(np.dot(pose[3:], q)) == pytest.approx(1.0)
    assert poses.at(0.9) is None and poses.at(1.2) is None
    with pytest.raises(ValueError, match='non-finite tool pose'):
        poses.add(1.2, (np.nan, 0.0, 0.0), q)
