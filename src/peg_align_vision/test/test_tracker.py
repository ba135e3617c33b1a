"""Unit tests of the moving-window tracker and the whole-frame detector (no ROS).

Frames are analytic antialiased renders (synthetic.render_holes: exact area coverage at 16x16
samples per pixel, rounded to 8 bits), dark holes (level 20) on grey (150), radius 1.0-2.0 px
as the 2 mm holes appear in the 256x242 wrist camera.
"""

import math
import re

import numpy as np
import pytest

from peg_align_vision import synthetic, tracker
from peg_align_vision.tracker import TrackerConfig, TrackState, WindowTracker

R = 1.3


def frame(*holes, noise=0.0, rng=None, **kwargs):
    return synthetic.render_holes([(u, v, kwargs.pop('radius', R)) for u, v in holes], noise_sigma=noise,
                                  rng=rng, **kwargs)


def test_subpixel_accuracy_on_rendered_holes():
    rng = np.random.default_rng(1)
    errors = []
    for _ in range(200):
        u, v, radius = rng.uniform(10, 245), rng.uniform(10, 231), rng.uniform(1.0, 2.0)
        image = synthetic.render_holes([(u, v, radius)], noise_sigma=1.0, rng=rng)
        m = tracker.measure(image, u + rng.uniform(-2, 2), v + rng.uniform(-2, 2), TrackerConfig())
        errors.append(math.hypot(m.u - u, m.v - v))
        assert m.quality > 0.7 and m.radius_px == pytest.approx(radius, rel=0.2)
    assert np.median(errors) < 0.05
    assert np.max(errors) < 0.15


def test_follows_a_moving_hole_and_ignores_a_neighbour_nearby():
    rng = np.random.default_rng(2)
    track = WindowTracker()
    centre = np.array([128.0, 121.0])
    path = [centre + 40 * np.array([math.cos(a), math.sin(a)]) for a in np.linspace(0, 1.5, 120)]
    assert track.start(frame(path[0], noise=1.0, rng=rng), *(path[0] + 1.0)).state is TrackState.TRACKING
    errors = []
    for p in path[1:]:
        neighbour = p + (5.0, 2.0)  # 5.4 px away: inside the 15 px window all the time
        result = track.update(frame(p, neighbour, noise=1.0, rng=rng))
        assert result.state is TrackState.TRACKING, result.reason
        errors.append(math.hypot(result.u - p[0], result.v - p[1]))
    assert np.median(errors) < 0.05 and max(errors) < 0.2


def _fast_arc(n=90, step_px=3.0):
    """A hole moving 3 px per frame at 30 Hz on a 170 px arc, as in the first sweep."""
    centre, radius = np.array([60.0, 200.0]), 170.0
    angles = -0.2 - np.arange(n) * step_px / radius
    return [centre + radius * np.array([math.cos(a), math.sin(a)]) for a in angles], 1.0 / 30.0


@pytest.mark.parametrize('timed', [True, False])
def test_dropped_frames_are_bridged_when_frames_carry_their_times(timed):
    # Every third frame reaches the tracker, as when an overloaded subscriber drops frames: the
    # hole moves 9 px between them, past the 7 px half-window. Per-frame prediction (3 px per
    # frame seen earlier) misses it; prediction from velocity and frame time does not.
    path, dt = _fast_arc()
    track = WindowTracker()
    seen = [(k * dt, p) for k, p in enumerate(path) if k < 3 or k % 3 == 0]
    t0, p0 = seen[0]
    assert track.start(frame(p0), *p0, t=t0 if timed else None).state is TrackState.TRACKING
    states = [track.update(frame(p), t if timed else None).state for t, p in seen[1:]]
    if timed:
        assert all(s is TrackState.TRACKING for s in states)
        assert math.hypot(track.last.u - path[-3][0], track.last.v - path[-3][1]) < 0.2
    else:  # the window misses: hidden for now (OCCLUDED), never a wrong position reported as tracked
        assert TrackState.OCCLUDED in states


def _stop_in_a_gap(neighbour=None):
    """3 px per frame along u, frames 7-9 dropped, the hole stopped at frame 7 (u = 81)."""
    positions = [60.0 + 3 * min(k, 7) for k in range(12)]
    track = WindowTracker()
    extra = [(neighbour, 100.0)] if neighbour else []
    track.start(frame((positions[0], 100.0), *extra), positions[0], 100.0, t=0.0)
    results = [track.update(frame((positions[k], 100.0), *extra), t=k / 30.0)
               for k in range(1, 12) if not 7 <= k <= 9]
    return results, positions


def test_a_stop_during_dropped_frames_keeps_the_track():
    results, positions = _stop_in_a_gap()
    assert all(r.state is TrackState.TRACKING for r in results), [r.reason for r in results]
    assert results[-1].u == pytest.approx(positions[-1], abs=0.2)


def test_a_stop_during_dropped_frames_never_hops_to_a_neighbour():
    # The extrapolated window (u = 90) holds a neighbour, the stopped hole is at 81: two
    # features along the predicted path is LOST, never the neighbour.
    results, _ = _stop_in_a_gap(neighbour=90.0)
    assert all(r.u < 85.0 for r in results if r.state is TrackState.TRACKING)
    assert results[-1].state is TrackState.LOST and 'two features' in results[-1].reason


def test_stamps_that_do_not_increase_fall_back_to_frame_by_frame():
    path, _ = _fast_arc(n=30)
    track = WindowTracker()
    track.start(frame(path[0]), *path[0], t=0.0)
    assert all(track.update(frame(p), t=0.0).state is TrackState.TRACKING for p in path[1:])


def test_lost_when_the_hole_disappears_with_a_neighbour_in_the_window():
    track = WindowTracker()
    assert track.start(frame((100.0, 100.0), (105.5, 101.0)), 100, 100).state is TrackState.TRACKING
    result = track.update(frame((105.5, 101.0)))  # only the neighbour is left
    assert result.state is TrackState.LOST and 'jumped' in result.reason
    assert track.update(frame((100.0, 100.0), (105.5, 101.0))).state is TrackState.LOST  # stays lost


def test_occluded_when_the_hole_disappears_then_lost_after_max_occluded_s():
    track = WindowTracker(TrackerConfig(max_occluded_s=1.0))
    track.start(frame((60.0, 70.0)), 60, 70, t=0.0)
    result = track.update(frame(), t=0.1)
    assert result.state is TrackState.OCCLUDED and 'no dark feature' in result.reason
    assert (result.u, result.v) == pytest.approx((60.0, 70.0), abs=0.1)  # the prediction
    states = [track.update(frame(), t=0.1 * k).state for k in range(2, 14)]
    assert states[:8] == [TrackState.OCCLUDED] * 8 and states[-1] is TrackState.LOST
    assert 'occluded for 1.1 s' in track.last.reason


def test_lost_on_a_jump_beyond_the_bound():
    track = WindowTracker(TrackerConfig(max_jump_px=3.0))
    track.start(frame((60.0, 70.0)), 60, 70)
    assert track.update(frame((62.0, 70.0))).state is TrackState.TRACKING
    result = track.update(frame((62.0 + 2.0 + 3.5, 70.0)))  # 3.5 px beyond the motion prediction
    assert result.state is TrackState.LOST and 'jumped 3.5' in result.reason


def test_lost_when_the_hole_leaves_the_image():
    track = WindowTracker()
    u = 245.0
    track.start(frame((u, 100.0)), u, 100)
    states = []
    while u < 258:
        u += 0.7
        result = track.update(frame((u, 100.0)))
        states.append(result.state)
        if result.state is TrackState.TRACKING:
            assert abs(result.u - u) < 0.1, 'a clipped hole must not be reported as tracked'
    # At the border it is hidden for now; LOST once the prediction is half a window outside.
    assert TrackState.OCCLUDED in states
    while track.state is TrackState.OCCLUDED and u < 300:
        u += 0.7
        track.update(frame())
    assert track.state is TrackState.LOST and 'left the 256x242 image' in track.last.reason
    assert track.last.u > 255 + 7


def test_occluded_when_quality_drops_and_tracking_again_when_it_recovers():
    track = WindowTracker(TrackerConfig(min_quality=0.5))
    track.start(frame((80.0, 90.0)), 80, 90)
    faint = frame((80.0, 90.0), hole_level=135.0)  # 15 grey levels of contrast: quality <= 0.375
    result = track.update(faint)
    assert result.state is TrackState.OCCLUDED and 'quality' in result.reason
    assert track.update(frame((80.5, 90.0))).state is TrackState.TRACKING


def test_a_scratch_is_not_a_point_feature():
    scratch = frame(*[(60.0 + 0.5 * k, 60.0) for k in range(14)], radius=0.6)
    m = tracker.measure(scratch, 63, 60, TrackerConfig())
    assert m.roundness < 0.4 and m.quality < TrackerConfig().min_quality
    assert not tracker.detect(scratch)


def test_a_bright_rim_around_a_one_pixel_dot_does_not_break_the_shape():
    # Signed darkness makes the rim count negative; with these levels the signed second moments
    # are exactly -0.25 px^2, which once divided the roundness by zero (a tracker_node crash).
    image = np.full((60, 60), 100, np.uint8)
    image[29:32, 29:32] = 102
    image[30, 30] = 36
    m = tracker.measure(image, 30.0, 30.0, TrackerConfig())
    assert (m.u, m.v) == pytest.approx((30.0, 30.0), abs=1e-6)
    assert m.roundness == pytest.approx(1.0) and 0.0 < m.quality <= 1.0
    rng = np.random.default_rng(3)
    for _ in range(300):  # dim dots in noise: measured or refused with a reason, nothing else
        noisy = np.clip(rng.normal(100, 6, (30, 30)), 0, 255).astype(np.uint8)
        noisy[15, 15] = rng.integers(40, 90)
        try:
            m = tracker.measure(noisy, 15.0, 15.0, TrackerConfig())
        except tracker.MeasureFailed:
            continue
        assert 0.0 < m.roundness <= 1.0 and math.isfinite(m.quality)


def test_start_refuses_nothing_there():
    track = WindowTracker()
    result = track.start(frame((80.0, 90.0)), 30, 30)
    assert result.state is TrackState.LOST and track.update(frame((30.0, 30.0))).state is TrackState.LOST


def test_detect_lists_the_holes_best_first_and_nothing_in_noise():
    rng = np.random.default_rng(3)
    holes = [(40.3, 50.2), (200.7, 30.1), (128.0, 200.5), (60.1, 180.4)]
    image = frame(*holes, noise=1.5, rng=rng)
    found = tracker.detect(image)
    assert len(found) == len(holes)
    assert [m.quality for m in found] == sorted((m.quality for m in found), reverse=True)
    for u, v in holes:
        best, distance = tracker.nearest(found, u + 2, v - 2)
        assert math.hypot(best.u - u, best.v - v) < 0.1
    assert tracker.detect(frame(noise=2.0, rng=rng)) == []
    assert tracker.nearest([], 1, 1) == (None, math.inf)


@pytest.mark.parametrize('bad, words', [
    (dict(window_px=14), 'window_px=14: must be odd'), (dict(max_jump_px=0.0), 'max_jump_px=0.0: must be in'),
    (dict(min_quality=1.5), 'min_quality=1.5: must be in'), (dict(max_radius_px=9.0), 'max_radius_px=9.0'),
    (dict(min_contrast=50.0), 'min_contrast must be > 0 and <= reference_contrast')])
def test_config_refuses_bad_values(bad, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        WindowTracker(TrackerConfig(**bad))


def test_a_hole_crossing_into_the_vignetted_corner_stays_tracked():
    # The lens darkens the corners (vignetting 0.5 at the corner): the hole's darkness falls with
    # its surround's brightness, not because anything covers it.
    rng = np.random.default_rng(7)
    rows, cols = np.mgrid[0:synthetic.IMAGE_HEIGHT, 0:synthetic.IMAGE_WIDTH]
    r2 = ((cols - 128.0) ** 2 + (rows - 121.0) ** 2) / (128.0 ** 2 + 121.0 ** 2)
    gain = 1.0 - 0.5 * r2

    def vignetted(p):
        return np.clip(np.round(frame(p, background=220.0) * gain + rng.normal(0, 1.0, gain.shape)),
                       0, 255).astype(np.uint8)

    path = [np.array([128.0, 121.0]) + s * np.array([-110.0, -103.0]) for s in np.linspace(0, 1, 45)]
    track = WindowTracker()
    assert track.start(vignetted(path[0]), *path[0]).state is TrackState.TRACKING
    for k, p in enumerate(path[1:], start=1):
        result = track.update(vignetted(p), k / 30.0)
        assert result.state is TrackState.TRACKING, (k, result.reason)
        assert math.hypot(result.u - p[0], result.v - p[1]) < 0.3


def _follow_a_translation(seed, shown):
    """A tracker started on a hole at (60, 120), then 39 frames of the arm translating: both holes'
    images move alike, 2 px per frame; frame k shows the holes shown(k, hole) (hole: where the tracked
    one is by then) with read noise 1. The tracker and, per frame, (k, hole, result)."""
    rng = np.random.default_rng(seed)
    track = WindowTracker()
    start = np.array([60.0, 120.0])
    assert track.start(frame(start), *start, 0.0, 0.3).state is TrackState.TRACKING
    steps = []
    for k in range(1, 40):
        hole = start + (2.0 * k, 0.0)
        result = track.update(frame(*shown(k, hole), noise=1.0, rng=rng), k / 30.0, 0.3, moving=True)
        steps.append((k, hole, result))
    return track, steps


def test_a_neighbour_trailing_a_hidden_hole_through_a_translation_is_not_taken():
    # The arm translates: both holes' images move alike, 2 px per frame. The tracked hole goes
    # behind something at frame 10; its neighbour, 20 px behind on the same line, passes through
    # the place where the hole was last measured 10 frames later, while the scene still moves.
    def shown(k, hole):
        neighbour = hole - (20.0, 0.0)
        return [neighbour] if k >= 10 else [hole, neighbour]

    track, steps = _follow_a_translation(11, shown)
    for k, hole, result in steps[:9]:  # frames 1-9, in view: followed, on the hole
        assert result.state is TrackState.TRACKING, (k, result.reason)
        assert math.hypot(result.u - hole[0], result.v - hole[1]) < 0.5, (k, result)
    states = [result.state for _, _, result in steps]
    # Hidden for good from frame 10: never tracking again (it could only be the neighbour), but
    # hidden (the prediction kept) or given up, the reason said.
    assert states[9] is TrackState.OCCLUDED, states
    assert set(states[9:]) <= {TrackState.OCCLUDED, TrackState.LOST}, states
    assert track.last.reason, track.last


def test_a_hole_that_slips_behind_again_during_a_translation_is_followed():
    # The arm translates (2 px per frame); the hole shows for one frame between two hidden
    # stretches (it slides along behind the peg's edge): the motion goes on, and so does the
    # prediction, which picks the hole up where it comes out.
    def shown(k, hole):
        hidden = 10 <= k < 13 or 14 <= k < 24
        return [] if hidden else [hole]

    _, steps = _follow_a_translation(12, shown)
    for k, hole, result in steps:
        if result.state is TrackState.TRACKING:
            assert math.hypot(result.u - hole[0], result.v - hole[1]) < 0.5, (k, result)
    states = [result.state for _, _, result in steps]
    assert states[12] is TrackState.TRACKING and states[-1] is TrackState.TRACKING, states


def test_detect_near_a_pixel_measures_only_the_seeds_that_can_reach_it(monkeypatch):
    rng = np.random.default_rng(5)
    holes = [(40.3, 50.2), (200.7, 30.1), (128.0, 200.5)]
    image = frame(*holes, noise=3.5, rng=rng)
    measured = []
    real_measure = tracker.measure
    monkeypatch.setattr(tracker, 'measure', lambda image, u, v, *a, **k: measured.append((u, v))
                        or real_measure(image, u, v, *a, **k))
    everywhere = tracker.detect(image)
    seeds = len(measured)
    measured.clear()
    nearby = tracker.detect(image, near=(42.0, 48.0, 10.0))
    assert tracker.nearest(nearby, 42.0, 48.0) == tracker.nearest(everywhere, 42.0, 48.0)
    assert math.hypot(nearby[0].u - 40.3, nearby[0].v - 50.2) < 0.2
    reach = 10.0 + TrackerConfig().window_px
    assert measured and all(math.hypot(u - 42.0, v - 48.0) <= reach for u, v in measured)
    assert len(measured) < seeds, (len(measured), seeds)


def test_a_detection_asked_to_stop_ends_before_its_next_seed(monkeypatch):
    image = frame((40.3, 50.2), (200.7, 30.1), noise=3.5, rng=np.random.default_rng(5))
    measured = []
    real_measure = tracker.measure
    monkeypatch.setattr(tracker, 'measure', lambda *a, **k: measured.append(1) or real_measure(*a, **k))
    assert tracker.detect(image, stop=lambda: False) == tracker.detect(image)  # never asked: the same
    measured.clear()
    with pytest.raises(tracker.DetectionStopped, match='stopped after 3 of'):
        tracker.detect(image, stop=lambda: len(measured) >= 3)
    assert len(measured) == 3


def test_a_hole_hidden_as_the_turn_starts_is_not_carried_onto_its_neighbour():
    """Joint 6 starts turning: the first frame of the turn catches only a sliver of it (0.0003
    rad), and the hole's measurement there is 0.3 px off, as it can be beside the peg. The hole
    is then hidden for five frames while its neighbour, 17 px further out on the same ray, turns
    with it. The image motion per radian measured over that sliver would carry the prediction
    onto the neighbour; the track must wait for its own hole and take it again."""
    centre, radius, gap = np.array([128.0, 121.0]), 40.0, 17.0

    def on_ray(theta, r):
        return centre + r * np.array([math.cos(theta), math.sin(theta)])

    thetas = [0.3, 0.3003] + [0.3003 + k * 0.0167 for k in range(1, 12)]
    track = WindowTracker()
    assert track.start(frame(on_ray(thetas[0], radius), on_ray(thetas[0], radius + gap)),
                       *on_ray(thetas[0], radius), t=0.0, theta=thetas[0]).state is TrackState.TRACKING
    for k, theta in enumerate(thetas[1:], start=1):
        hole, neighbour = on_ray(theta, radius + (0.3 if k == 1 else 0.0)), on_ray(theta, radius + gap)
        hidden = 2 <= k <= 6
        result = track.update(frame(*([neighbour] if hidden else [hole, neighbour])), t=k / 30.0, theta=theta)
        truth = on_ray(theta, radius)
        assert math.hypot(result.u - neighbour[0], result.v - neighbour[1]) > 8.0, (k, result)
        if not hidden and k > 1:
            assert result.state is TrackState.TRACKING, (k, result.reason)
            assert math.hypot(result.u - truth[0], result.v - truth[1]) < 0.3, (k, result)
