"""Steps aimed clear of the peg's image (clear_aim.py), on the synthetic cell and on masks."""

import math

import numpy as np
import pytest
from synthetic_cell import default_cell
from test_alignment import align

from peg_align_control.alignment import AlignmentSettings, first_sweep_direction
from peg_align_control.clear_aim import ClearAim, PegImage, aim, reachable_target
from peg_align_control.protocols import Outcome, Pose

RULE = ClearAim()


def bar_mask(u0=100, u1=140, v0=100, v1=110, shape=(242, 256)):
    mask = np.zeros(shape, np.uint8)
    mask[v0:v1, u0:u1] = 1
    return mask


def test_clearance_is_the_distance_to_the_pegs_image():
    peg = PegImage(bar_mask())
    assert peg.clearance([[150.0, 105.0]])[0] == pytest.approx(11.0)  # 11 px right of the last column
    assert peg.clearance([[120.0, 105.0]])[0] == 0.0  # on it
    assert PegImage(np.zeros((242, 256))).clearance([[10.0, 10.0]])[0] == math.inf


def test_a_long_move_is_aimed_further_from_the_peg_than_a_short_one():
    peg = PegImage(bar_mask())
    target = np.array([142.0, 105.0])  # 3 px beyond the bar's end: clear, but only just
    far = aim(peg, target, target + (100.0, 0.0), RULE)  # 100 px away: 2 + 25 px clear
    near = aim(peg, target, target + (4.0, 0.0), RULE)  # 4 px: 3 px clear, and the target is
    assert peg.clearance(far[None])[0] >= 27.0 - 0.5
    assert np.hypot(*(far - target)) < 30.0  # the nearest such point, not any
    assert near == pytest.approx(target)
    assert aim(None, target, target + (100.0, 0.0), RULE) == pytest.approx(target)  # no mask: the target


def test_a_target_on_the_pegs_image_is_approached_to_the_nearest_clear_point():
    peg = PegImage(bar_mask())
    under = np.array([138.0, 105.0])
    reach = reachable_target(peg, under, RULE)
    assert peg.clearance(reach[None])[0] == pytest.approx(RULE.min_clearance_px, abs=0.5)
    assert np.hypot(*(reach - under)) < 8.0
    assert reachable_target(peg, np.array([200.0, 50.0]), RULE) == pytest.approx([200.0, 50.0])


def tip_cell(mask_learned=True):
    """The peg's image ends 3 px beyond the axis image, along the way the first step carries the
    hole; the step overshoots by 15% (J measured 100 mm away is off by that much, perspective)."""
    plain = default_cell(0.05, 0)
    s = plain.state
    axis = plain.mount.project(s.x, s.y, s.z, s.theta6, np.array([s.x, s.y, 0.0]))
    align(plain)
    start = next(before for before, after in zip(plain.moves, plain.moves[1:])
                 if math.hypot(after.x - before.x, after.y - before.y) >= 0.02)  # where the step began
    here = plain.project(start)
    toward = (axis - here) / np.hypot(*(axis - here))
    cell = default_cell(0.05, 0)
    tip = axis + 6.0 * toward  # the peg's image: 3 px wide each side, from 3 px beyond the axis image
    cell.peg_image = (tuple(tip), tuple(tip + 60.0 * toward), 3.0)
    cell.overshoot = (1.15, 0.02)
    cell.mask_learned = mask_learned
    return cell


def test_the_first_step_lands_clear_of_the_pegs_image():
    settings = AlignmentSettings(insert=False)
    for learned in (False, True):  # without the mask, the landing is behind the peg's tip
        cell, seen = tip_cell(learned), []
        assert cell.peg_clearance_px(cell.project(cell.state)) > 30.0
        result = align(cell, settings, on_feedback=seen.append)
        hidden = [fb.message for fb in seen if 'hidden' in fb.message or 'back to where' in fb.message]
        if not learned:
            assert hidden, 'the overshoot did not hide the hole: the test proves nothing'
            continue
        assert result.outcome == Outcome.ALIGNED, result.message
        assert cell.lateral_error_m() < 0.2e-3
        assert not hidden, hidden
        assert result.probe_moves == 2
        # every move left the hole in view, clear of the peg's image
        for move in cell.moves:
            uv = cell.project(move)
            assert uv is not None and cell.peg_clearance_px(uv) > 0.0


def test_a_hole_that_starts_beside_the_pegs_image_is_stepped_clear_before_it_is_swept():
    """The hole starts 3 px beside the peg's shaft, where the tracker reports it hidden at every
    look (in noise its darkness there flickers under the partly-hidden rule) though it measures
    it at rest: no sweep side can turn. The goal first steps it clear of the shaft."""
    cell = default_cell(0.05, 0)
    u, v = cell.project(cell.state)
    cell.peg_image = ((u - 80.0, v + 6.0), (u + 8.0, v + 6.0), 3.0)  # its edge 3 px below the hole
    cell.flicker_within_px = 6.0
    assert_aligns_saying(cell, "clear of the peg's image")


def test_a_hole_hidden_back_where_the_sweep_saw_it_clear_and_not_selectable_there_is_followed_on():
    """The tracker's self-mask misses a rim of the peg's image: the first sweep carries the hole
    behind it, and back at the start angle the tracker still holds the hole hidden. Detection
    lists no hole that close to the peg, so selecting it there again fails: the goal goes on
    with the track (found again at rest), and aligns."""
    cell = default_cell(0.05, 0)
    s = cell.state
    u, v = cell.project(s)
    first = first_sweep_direction(s.theta6, math.pi / 2, (-cell.theta6_limit, cell.theta6_limit))
    towards_top = cell.project(Pose(s.x, s.y, s.z, s.theta6 + first * math.radians(5)))[1] < v
    edge = v - 6.0 - 10.0 if towards_top else v + 6.0 + 10.0  # the shaft's axis, its edge 6 px away
    cell.peg_image = ((u - 60.0, edge), (u + 60.0, edge), 10.0)
    cell.mask_short_px = 8.0
    cell.sticky_occlusion = cell.release_hidden_at_rest = True
    cell.unselectable_within_px = 10.0
    assert_aligns_saying(cell, 'could not be selected again there')


def assert_aligns_saying(cell, words):
    """The goal aligns within 0.2 mm, and a feedback message says `words`."""
    seen = []
    result = align(cell, AlignmentSettings(insert=False), on_feedback=seen.append)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert cell.lateral_error_m() < 0.2e-3
    assert any(words in fb.message for fb in seen), [fb.message for fb in seen]
