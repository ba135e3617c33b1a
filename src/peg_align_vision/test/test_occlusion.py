"""Unit tests (no ROS) of the edge-robust measurement, the self-mask, occlusion and re-acquisition."""

import math

import cv2
import numpy as np
import pytest

from peg_align_vision import image_ellipse, synthetic, tracker
from peg_align_vision.self_mask import SelfMask, SelfMaskConfig
from peg_align_vision.sweep import JointAngleBuffer, SweepCollector
from peg_align_vision.tracker import TrackerConfig, TrackState, WindowTracker

R = 1.3


def with_step(image, edge_u, level, dark_side_right=True):
    """A vertical step edge at column boundary edge_u (antialiased) to `level` beyond it."""
    cols = np.arange(image.shape[1]) + 0.5 - edge_u
    cover = np.clip(cols if dark_side_right else -cols, 0, 1)[None, :]
    out = image.astype(float)
    out = np.where(cover > 0, out + cover * (level - out), out)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


@pytest.mark.parametrize('surface, other', [(150, 80), (110, 40), (90, 160), (110, 205)])
def test_a_hole_next_to_a_step_edge_is_measured_without_bias(surface, other):
    rng = np.random.default_rng(5)
    errors = []
    for _ in range(60):
        u, v = 100 + rng.uniform(), 100 + rng.uniform()
        image = synthetic.render_holes([(u, v, R)], background=surface, noise_sigma=1.0, rng=rng)
        image = with_step(image, u + rng.uniform(3.0, 4.0), other)
        m = tracker.measure(image, u + rng.uniform(-1, 1), v + rng.uniform(-1, 1), TrackerConfig(),
                            radius_px=R)
        errors.append(m.u - u)
    assert abs(np.mean(errors)) < 0.02 and np.max(np.abs(errors)) < 0.12


def test_a_hole_near_a_dark_corner_is_still_measured():
    # A dark quadrant 3 px beyond the hole in u and v: one window-border median is the quadrant's
    # level for a third of the border, and a single background level (the border's median) would
    # lose the hole here.
    rng = np.random.default_rng(6)
    for _ in range(30):
        u, v = 100 + rng.uniform(), 100 + rng.uniform()
        image = synthetic.render_holes([(u, v, R)], background=110, noise_sigma=1.0, rng=rng).astype(float)
        image[int(v + 3.5):, int(u + 3.5):] = 40
        m = tracker.measure(image.astype(np.uint8), u, v, TrackerConfig(), radius_px=R)
        assert math.hypot(m.u - u, m.v - v) < 0.12


def peg_frames(n=30, seed=1, noise=1.0, turn=0.02):
    """A grey tapered peg entering from the left border (fixed in the image) over a moving
    textured scene: holes and a block edge that turn about an image point (`turn` rad a frame)."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:synthetic.IMAGE_HEIGHT, 0:synthetic.IMAGE_WIDTH]
    peg = (cols < 90) & (np.abs(rows - 120) < 2 + 8 * (90 - cols) / 90)
    holes = [(40.0, 30.0), (180.0, 60.0), (150.0, 190.0), (60.0, 200.0)]
    frames = []
    for k in range(n):
        a = turn * k
        c, s = math.cos(a), math.sin(a)
        moved = [(128 + c * (u - 128) - s * (v - 121), 121 + s * (u - 128) + c * (v - 121), R)
                 for u, v in holes]
        image = synthetic.render_holes(moved, background=200.0, noise_sigma=noise, rng=rng).astype(float)
        block = (c * (cols - 128) + s * (rows - 121)) > 60  # a darker block face beyond a moving edge
        image[block] -= 90
        image[peg] = 110 + rng.normal(0, noise, peg.sum())
        frames.append(np.clip(image, 0, 255).astype(np.uint8))
    return frames, peg


def test_self_mask_covers_the_peg_and_not_the_still_background():
    frames, peg = peg_frames()
    mask = SelfMask()
    for image in frames[:5]:
        mask.update(image)
    assert not mask.ready and mask.mask is None and mask.clearance_at(100, 100) == math.inf
    for image in frames[5:]:
        mask.update(image)
    assert mask.ready
    learned = mask.mask.astype(bool)
    assert (learned & peg).sum() >= 0.95 * peg.sum()
    # The white background is as unchanging as the peg; only a thin margin around it is masked.
    near_peg = cv2.dilate(peg.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=5).astype(bool)
    assert not (learned & ~near_peg).any()
    assert mask.clearance_at(120, 120) == pytest.approx(120 - 90, abs=4)
    version = mask.version
    mask.update(frames[-1])  # no scene motion: no evidence, no change
    assert mask.version == version
    mask.reset()
    assert mask.mask is None


def probe_frames(shifts, seed=2):
    """A peg over a scene that translates (a probe move): holes, a block edge that runs across
    the whole image along u (a scene edge reaching the border, like the peg's) and one along v."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:synthetic.IMAGE_HEIGHT, 0:synthetic.IMAGE_WIDTH]
    peg = (cols < 90) & (np.abs(rows - 100) < 2 + 8 * (90 - cols) / 90)
    holes = [(40.0, 30.0), (180.0, 60.0), (150.0, 200.0), (60.0, 210.0), (200.0, 120.0)]
    frames = []
    for du, dv in shifts:
        image = synthetic.render_holes([(u + du, v + dv, R) for u, v in holes], background=200.0,
                                       noise_sigma=1.0, rng=rng).astype(float)
        image -= 90 * np.clip(rows + 0.5 - (160.0 + dv), 0, 1)  # the block's face below the edge
        image -= 40 * np.clip(cols + 0.5 - (215.0 + du), 0, 1)  # and a side face: a vertical edge
        image[peg] = 110 + rng.normal(0, 1.0, peg.sum())
        frames.append(np.clip(image, 0, 255).astype(np.uint8))
    return frames, peg, rows, cols


def test_self_mask_needs_the_scene_to_move_across_an_edge():
    # +u and back (the block's edge slides along itself), then +v and back (it is crossed).
    out_and_back = [k * 0.5 for k in range(13)] + [6.0 - k * 0.5 for k in range(1, 13)]
    shifts = [(d, 0.0) for d in [0.0] + out_and_back] + [(0.0, d) for d in out_and_back]
    frames, peg, rows, cols = probe_frames(shifts)
    mask = SelfMask()
    along_only = 1 + len(out_and_back)
    for image in frames[:along_only]:
        mask.update(image)
    assert mask.ready
    edge_band = (np.abs(rows - 160) <= 2) | (np.abs(cols - 215) <= 2)
    assert not (mask.mask.astype(bool) & edge_band).any(), 'an edge the scene slid along is not the peg'
    for image in frames[along_only:]:
        mask.update(image)
    learned = mask.mask.astype(bool)
    assert not (learned & edge_band).any()
    assert (learned & peg).sum() >= 0.95 * peg.sum()


@pytest.mark.parametrize('noise', [6.0, 8.0])
def test_a_noisy_still_scene_is_no_motion_and_a_noisy_moving_one_still_gives_the_peg(noise):
    still, _ = peg_frames(n=40, noise=noise, turn=0.0)
    mask = SelfMask()
    for image in still:
        mask.update(image)
    assert mask.motion_frames == 0 and not mask.ready and mask.scene_moving is False
    assert mask.noise == pytest.approx(noise, rel=0.25)
    learned = {}
    for level in (1.0, noise):  # the same motion in a clean camera and in this one
        frames, peg = peg_frames(n=40, noise=level)
        mask = SelfMask()
        for image in frames:
            mask.update(image)
        assert mask.ready and mask.scene_moving
        learned[level] = mask.mask.astype(bool)
    assert (learned[noise] & peg).sum() >= 0.95 * peg.sum()
    assert (learned[noise] & ~peg).sum() <= 1.1 * (learned[1.0] & ~peg).sum()  # the hull's margin, no more


def test_self_mask_ignores_a_still_scene():
    frames, _ = peg_frames()
    mask = SelfMask(SelfMaskConfig(min_motion_frames=3))
    for _ in range(10):
        mask.update(frames[0])
    assert not mask.ready


def test_detect_never_lists_a_dark_spot_on_the_peg_edge():
    frames, peg = peg_frames()
    mask = SelfMask()
    for image in frames:
        mask.update(image)
    spot = (70.0, 120.0 - (2 + 8 * 20 / 90) - 2.0)  # a hole-like spot 2 px outside the silhouette
    # Much darker than the peg, as a hole is: alone, it is a candidate beside the peg's image.
    facet = synthetic.render_holes([(*spot, R)], background=0.0, hole_level=170.0)
    image = cv2.subtract(frames[-1], facet)

    def listed(found):
        return [m for m in found if math.hypot(m.u - spot[0], m.v - spot[1]) < 3]
    assert listed(tracker.detect(image)), 'the test needs a spot that is a candidate without the mask'
    assert not listed(tracker.detect(image, mask=mask.mask))


def bar_sweep(bar_width=6.0):
    """A hole on an image-ellipse (pinhole camera, known theta) behind a fixed dark bar."""
    camera = synthetic.PinholeSweep()
    thetas = np.linspace(0.0, math.pi / 2, 91)
    u, v = camera.feature(thetas)
    mid = len(thetas) // 2
    bar_u = u[mid]
    mask = np.zeros((synthetic.IMAGE_HEIGHT, synthetic.IMAGE_WIDTH), np.uint8)
    mask[:, int(bar_u - bar_width / 2):int(bar_u + bar_width / 2) + 1] = 1
    frames = []
    rng = np.random.default_rng(7)
    for uk, vk in zip(u, v):
        image = synthetic.render_holes([(uk, vk, R)], noise_sigma=1.0, rng=rng)
        image[mask > 0] = 100  # the peg, brighter than the hole, darker than the plate
        frames.append(image)
    return thetas, u, v, frames, mask


@pytest.mark.parametrize('with_theta', [True, False])
def test_occluded_behind_the_peg_then_tracking_again(with_theta):
    thetas, u, v, frames, mask = bar_sweep()
    track = WindowTracker()
    assert track.start(frames[0], u[0], v[0], t=0.0, theta=thetas[0], mask=mask).state is TrackState.TRACKING
    states = []
    for k in range(1, len(thetas)):
        result = track.update(frames[k], t=k / 30, theta=thetas[k] if with_theta else None, mask=mask)
        states.append(result.state)
        error = math.hypot(result.u - u[k], result.v - v[k])
        if result.state is TrackState.TRACKING:
            assert error < 0.15
        else:
            assert result.state is TrackState.OCCLUDED, result.reason
            assert error < (1.0 if with_theta else 4.0), (k, error)  # the prediction
    assert TrackState.OCCLUDED in states and states[-1] is TrackState.TRACKING
    hidden = [k for k, s in enumerate(states) if s is TrackState.OCCLUDED]
    assert hidden == list(range(hidden[0], hidden[-1] + 1)), 'one gap, resumed by itself'


def test_a_partly_hidden_hole_is_occluded_even_without_a_mask():
    # Before the self-mask is learned (or where it misses the peg), the hole sliding under the
    # peg's edge loses darkness first: those frames are OCCLUDED, not samples pulled off the hole.
    thetas, u, v, frames, _mask = bar_sweep()
    track = WindowTracker()
    track.start(frames[0], u[0], v[0], t=0.0, theta=thetas[0])
    states, worst = [], 0.0
    for k in range(1, len(thetas)):
        result = track.update(frames[k], t=k / 30, theta=thetas[k])
        states.append(result.state)
        if result.state is TrackState.TRACKING:
            worst = max(worst, math.hypot(result.u - u[k], result.v - v[k]))
    assert worst < 0.15
    assert TrackState.OCCLUDED in states and states[-1] is TrackState.TRACKING


def test_the_image_ellipse_predicts_a_long_occlusion():
    thetas, u, v, frames, mask = bar_sweep(bar_width=16.0)
    track = WindowTracker()
    track.start(frames[0], u[0], v[0], t=0.0, theta=thetas[0], mask=mask)
    worst = 0.0
    for k in range(1, len(thetas)):
        result = track.update(frames[k], t=k / 30, theta=thetas[k], mask=mask)
        if result.state is TrackState.OCCLUDED:
            worst = max(worst, math.hypot(result.u - u[k], result.v - v[k]))
    assert 0.0 < worst < 1.0 and track.state is TrackState.TRACKING  # 60 frames hidden, 17 seen


def test_a_neighbour_at_the_prediction_is_not_taken_after_an_occlusion():
    track = WindowTracker(TrackerConfig(max_occluded_s=0.5))
    track.start(synthetic.render_holes([(60.0, 70.0, R)]), 60.0, 70.0, t=0.0)
    neighbour = synthetic.render_holes([(66.5, 70.0, R)])  # 6.5 px away: inside the window
    states = [track.update(neighbour, t=k / 30).state for k in range(1, 30)]
    assert TrackState.TRACKING not in states and states[-1] is TrackState.LOST


def test_the_fitter_drops_occluded_samples_under_their_own_reason():
    joints = JointAngleBuffer()
    collector = SweepCollector(joints)
    collector.start(0.0)
    thetas = np.linspace(0.0, math.pi / 2, 40)
    u, v = synthetic.PinholeSweep().feature(thetas)
    for k, theta in enumerate(thetas):
        joints.add(k * 0.1, theta)
        hidden = 15 <= k < 25
        collector.add_feature(k * 0.1, u[k] + (50.0 if hidden else 0.0), v[k], tracking=not hidden,
                              occluded=hidden)
    sweep = collector.stop(0, 10.0)
    assert sweep.dropped == {'occluded': 10} and len(sweep.theta) == 30
    visible = [k for k in range(40) if not 15 <= k < 25]  # the predicted (here: wrong) ones did not get in
    truth = image_ellipse.fit(thetas[visible], u[visible], v[visible])
    assert sweep.fit().center == pytest.approx(truth.center)


def test_a_hole_fading_clear_of_the_peg_is_still_tracked_but_a_faint_mark_is_not_taken():
    # Across a long step a hole's image shrinks (distance, lens): with the peg's mask known and
    # nowhere near, that is not a partly hidden hole. Without a mask it would be.
    mask = np.zeros((synthetic.IMAGE_HEIGHT, synthetic.IMAGE_WIDTH), np.uint8)
    mask[:, :20] = 1  # the peg, far from the hole

    def tracked(given):
        track = WindowTracker()
        track.start(synthetic.render_holes([(100.0, 100.0, 1.6)]), 100.0, 100.0, t=0.0, mask=given)
        for k in range(1, 6):
            track.update(synthetic.render_holes([(100.0 + 0.2 * k, 100.0, 1.6)]), t=k / 30, mask=given)
        return track
    smaller = synthetic.render_holes([(101.2, 100.0, 1.3)])  # 66% of the area
    assert tracked(None).update(smaller, t=6 / 30).state is TrackState.OCCLUDED
    assert tracked(mask).update(smaller, t=6 / 30, mask=mask).state is TrackState.TRACKING
    faint = synthetic.render_holes([(101.2, 100.0, 1.6)], hole_level=115.0)  # a mark, 27% as dark
    assert tracked(mask).update(faint, t=6 / 30, mask=mask).state is TrackState.OCCLUDED


@pytest.mark.parametrize('seed', [3, 4])
def test_a_faint_blurred_hole_at_rest_in_noise_is_not_taken_for_partly_hidden(seed):
    # A faint hole (50 grey levels below the table), blurred by 1 px and 3 grey levels of read
    # noise: its measured radius moves across 2 px from frame to frame. Nothing covers it, so
    # (almost) every frame is TRACKING: the darkness of a still hole varies only by its noise.
    rng = np.random.default_rng(seed)
    u, v = 100.3, 80.6
    sharp = synthetic.render_holes([(u, v, 2.0)], hole_level=100.0).astype(float)
    clean = cv2.GaussianBlur(sharp, (0, 0), 1.0)
    frames = [np.clip(np.round(clean + rng.normal(0.0, 3.0, clean.shape)), 0, 255).astype(np.uint8)
              for _ in range(90)]
    track = WindowTracker()
    assert track.start(frames[0], u, v, t=0.0, theta=0.0).state is TrackState.TRACKING
    states = [track.update(frame, t=k / 30, theta=0.0).state for k, frame in enumerate(frames[1:], 1)]
    assert TrackState.LOST not in states
    hidden = states.count(TrackState.OCCLUDED)
    assert hidden <= 3, f'{hidden} of {len(states)} frames'
