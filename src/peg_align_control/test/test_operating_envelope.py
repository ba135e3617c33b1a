"""The operating envelope (docs/design.md section 6.5) on the synthetic cell: starts the paper's
loop cannot take.

Each start is one an operator could pick (the hole clickable, at least 12 px inside the image),
and each test also runs the paper's loop there to show what the envelope adds.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from synthetic_cell import (
    TIP_TO_FLANGE_M,
    CameraMount,
    SyntheticCell,
    default_cell,
    start_theta_with_hole_in_view,
)
from test_alignment import align

from peg_align_control.alignment import AlignmentSettings, first_sweep_direction
from peg_align_control.protocols import Method, Outcome, Pose
from peg_align_control.sweep_plan import Look, SweepLimits, next_chunk

PLANNED = AlignmentSettings(insert=False)
PAPER = AlignmentSettings(insert=False, method=Method.PAPER)


def cell_at(seed, direction_rad, theta0_deg, mount=None, distance_m=0.1):
    rng = np.random.default_rng(seed)
    mount = mount or CameraMount.random(rng)
    cell = default_cell(0.05, seed, mount, start_offset_m=distance_m, direction_rad=direction_rad)
    cell.state = Pose(cell.state.x, cell.state.y, cell.state.z, math.radians(theta0_deg))
    return cell


def border_cell():
    """+theta6 (the default first direction here) carries the hole over the image border."""
    return cell_at(7, 2.347, -30.0)


def test_sweep_turns_the_other_way_before_the_hole_reaches_the_border():
    paper = align(border_cell(), PAPER)
    assert paper.outcome == Outcome.FEATURE_LOST
    cell, seen = border_cell(), []
    result = align(cell, PLANNED, on_feedback=seen.append)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert cell.lateral_error_m() < 0.2e-3
    assert any('image border' in fb.message for fb in seen if fb.position == 1)
    first = result.positions[0]
    assert first.swept_rad == pytest.approx(math.pi / 2)  # the rest was made on the other side
    assert min(first.sweep.theta) < cell_at(7, 2.347, -30.0).state.theta6 < max(first.sweep.theta)


def peg_cell():
    """A thick peg image across the hole's path, half-way through the default first sweep (which
    stays in the image)."""
    cell = default_cell(0.05, 0, CameraMount.random(np.random.default_rng(0)), direction_rad=2.0)
    s = cell.state
    way = first_sweep_direction(s.theta6, math.pi / 2, (-cell.theta6_limit, cell.theta6_limit))
    mid = cell.project(Pose(s.x, s.y, s.z, s.theta6 + way * math.pi / 4))
    ahead = cell.project(Pose(s.x, s.y, s.z, s.theta6 + way * (math.pi / 4 + 0.05)))
    across = np.array([-(ahead - mid)[1], (ahead - mid)[0]])
    across *= 25.0 / np.hypot(*across)
    cell.peg_image = (tuple(mid - across), tuple(mid + across), 4.0)
    return cell


def test_sweep_stays_clear_of_the_pegs_image():
    paper = align(peg_cell(), PAPER)
    assert paper.outcome == Outcome.FEATURE_LOST  # the mid-sweep probe finds the hole hidden
    cell, seen = peg_cell(), []
    result = align(cell, PLANNED, on_feedback=seen.append)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert cell.lateral_error_m() < 0.2e-3
    assert any("peg's image" in fb.message for fb in seen if fb.position == 1)


def beside_peg_cell():
    """The hole starts 4 px from the peg's image (closer than the sweep's 6 px margin, but an
    operator may click it), and the default first direction takes it behind the peg."""
    cell = default_cell(0.05, 0, CameraMount.random(np.random.default_rng(0)), direction_rad=2.0)
    s = cell.state
    way = first_sweep_direction(s.theta6, math.pi / 2, (-cell.theta6_limit, cell.theta6_limit))
    here = cell.project(s)
    ahead = cell.project(Pose(s.x, s.y, s.z, s.theta6 + way * 0.05))
    toward = (ahead - here) / np.hypot(*(ahead - here))
    centre, along = here + (4.0 + 3.0) * toward, np.array([-toward[1], toward[0]]) * 25.0
    cell.peg_image = (tuple(centre - along), tuple(centre + along), 3.0)
    return cell


def test_a_hole_that_starts_beside_the_peg_is_swept_away_from_it():
    cell, seen = beside_peg_cell(), []
    assert 3.0 < cell.peg_clearance_px(cell.project(cell.state)) < LIMITS.mask_margin_px
    result = align(cell, PLANNED, on_feedback=seen.append)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert cell.lateral_error_m() < 0.2e-3
    assert result.positions[0].swept_rad > math.radians(60)  # on the side away from the peg


def edge_cell():
    """The start 2 mm inside the workspace's +X edge; the hole well inside."""
    cell = cell_at(1, 0.3, 0.0)
    cell.state = Pose(cell.state.x, cell.state.y, cell.state.z, start_theta_with_hole_in_view(cell))
    cell.workspace = ((0.2, cell.state.x + 0.002), (-0.3, 0.3))
    return cell


def test_probe_at_the_workspace_edge_goes_the_other_way():
    for known in (True, False):  # the box in the settings, or only the robot's refusal
        cell, seen = edge_cell(), []
        box = ((0.2, -0.3, 0.0), (cell.workspace[0][1], 0.3, 1.0)) if known else None
        result = align(cell, AlignmentSettings(insert=False, workspace_m=box), on_feedback=seen.append)
        assert result.outcome == Outcome.ALIGNED, result.message
        assert cell.lateral_error_m() < 0.2e-3
        notes = [fb.message for fb in seen if 'workspace' in fb.message]
        assert notes and 'probe -X' in notes[0]
        assert all(math.isfinite(j) for j in result.positions[0].jacobian)


def test_probes_that_hide_the_hole_both_ways_are_made_shorter():
    cell = edge_cell()
    cell.workspace = ((0.2, 0.8), (-0.3, 0.3))
    s = cell.state
    here = cell.project(s)
    plus = cell.project(Pose(s.x + 0.005, s.y, s.z, s.theta6))
    minus = cell.project(Pose(s.x - 0.005, s.y, s.z, s.theta6))
    # two thin occluders just beyond the 5 mm probes' landing points, across the probe's motion
    parts = []
    for end in (plus, minus):
        along = (end - here) / np.hypot(*(end - here))
        centre = here + 0.8 * (end - here)
        across = np.array([-along[1], along[0]]) * 10.0
        parts.append((tuple(centre - across), tuple(centre + across), 1.5))
    cell.peg_image = parts
    seen = []
    result = align(cell, PLANNED, on_feedback=seen.append)
    notes = [fb.message for fb in seen if 'hidden' in fb.message]
    assert any('of 2.5 mm' in m for m in notes), notes
    assert math.isfinite(result.positions[0].jacobian[0])


def first_step(cell: SyntheticCell) -> tuple[Pose, Pose]:
    """(start, end) of the first move of 20 mm or more the product loop makes from this cell."""
    align(cell, PLANNED)
    poses = [cell.moves[0]] + cell.moves
    for before, after in zip(poses, poses[1:]):
        if math.hypot(after.x - before.x, after.y - before.y) >= 0.02:
            return before, after
    raise AssertionError('no step of 20 mm')


def test_a_step_that_loses_the_hole_behind_the_peg_is_taken_again_from_where_it_began():
    # The first step goes 60% too far (as a J gone wrong sends it) and ends with the hole behind
    # the peg's image; so does every back-off, the peg's image lying over the last half of the
    # way the hole came (but clear of where it is headed).
    def cell():
        c = cell_at(0, 2.0, 0.0)
        c.state = Pose(c.state.x, c.state.y, c.state.z, start_theta_with_hole_in_view(c))
        return c

    start, end = first_step(cell())

    def at(k):
        return cell().project(Pose(start.x + k * (end.x - start.x), start.y + k * (end.y - start.y), start.z,
                                   start.theta6))
    target = at(1.0)
    parts = [(tuple(at(0.45)), tuple(at(0.88)), 2.5), (tuple(at(1.55)), tuple(at(1.65)), 4.0)]

    def occluded_cell():
        c = cell()
        c.peg_image, c.overshoot = parts, (1.6, 0.02)
        c.mask_learned = False  # a peg the self-mask missed: no step can be aimed clear of it
        return c

    c = occluded_cell()
    assert c.peg_clearance_px(target) > 5.0 and c.peg_clearance_px(at(0.0)) > 20.0
    assert all(c.peg_clearance_px(at(k)) < 0 for k in (1.6, 0.9, 0.8, 0.65, 0.5))  # landing, back-offs
    seen = []
    result = align(c, PLANNED, on_feedback=seen.append)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert c.lateral_error_m() < 0.2e-3
    notes = [fb.message for fb in seen if 'back to where the step began' in fb.message]
    assert len(notes) == 1 and 'probed afresh' in notes[0], notes
    assert result.probe_moves == 4  # the first two, and two where the step began again


@pytest.mark.parametrize('known', [True, False], ids=['box-in-settings', 'robot-refusal'])
def test_paper_loop_reverses_probes_at_the_workspace_edge_too(known):
    # The workspace rule is the robot's, not the method's: the paper's loop keeps it. Its X probe
    # goes -X by the whole probe step (never +X past the edge, never shortened), and J is measured.
    cell = edge_cell()
    start, edge = cell.state, cell.workspace[0][1]
    box = ((0.2, -0.3, 0.0), (edge, 0.3, 1.0)) if known else None
    seen = []
    result = align(cell, replace(PAPER, workspace_m=box), on_feedback=seen.append)
    assert result.outcome == Outcome.ALIGNED, result.message
    notes = [fb.message for fb in seen if 'workspace' in fb.message]
    assert notes and 'probe -X' in notes[0], notes
    step = PAPER.probe_step_m
    probed_x = [m.x for m in cell.moves[:5] if m.x != start.x]  # the probes, before any step
    assert probed_x == pytest.approx([start.x - step]), cell.moves[:5]
    assert all(m.x <= edge + 1e-12 for m in cell.moves)
    first = result.positions[0]
    assert all(math.isfinite(j) for j in first.jacobian) and first.jacobian[0] != 0.0


def test_step_beyond_the_workspace_is_clipped_and_the_loop_goes_on():
    cell = cell_at(0, 2.0, 0.0)
    cell.state = Pose(cell.state.x, cell.state.y, cell.state.z, start_theta_with_hole_in_view(cell))
    assert cell.hole[0] > cell.state.x + 0.02
    x_max = cell.state.x + 0.5 * (cell.hole[0] - cell.state.x)  # half-way to the hole
    box = ((0.2, -0.3, 0.0), (x_max, 0.3, 1.0))
    seen = []
    result = align(cell, AlignmentSettings(insert=False, workspace_m=box, max_positions=3),
                   on_feedback=seen.append)
    assert any('clipped' in fb.message for fb in seen)
    assert all(m.x <= x_max + 1e-9 for m in cell.moves)
    assert result.outcome == Outcome.NOT_CONVERGED  # the hole is outside the box: never reached
    assert len(result.positions) == 3


def axis_cell():
    """A mount tilted away from the peg with a narrow lens: the hole is in view, the point under
    the peg never is."""
    mount = CameraMount(offset_m=0.06, tilt_rad=math.radians(-20), focal_px=121 / math.tan(math.radians(20)))
    hole, start = (0.5, 0.0), (0.56, 0.0)
    z = 0.30 - TIP_TO_FLANGE_M - mount.height_m
    return SyntheticCell(hole, Pose(*start, z, math.radians(-180)), mount, 0.05, 0)


def test_axis_image_outside_the_image_ends_after_the_first_sweep():
    cell = axis_cell()
    result = align(cell, PLANNED)
    assert result.outcome == Outcome.AXIS_NOT_VISIBLE, result.message
    assert 'camera mount' in result.message and len(result.positions) == 1


@pytest.mark.parametrize('seed, direction, theta0_deg, distance_m, first_sweep', [
    (39, 0.785, 30.0, 0.15, 'fitted'),  # judged from the corner: AXIS_NOT_VISIBLE from a fit over 10 deg
    (4, 3.142, -15.0, 0.12, 'refused'),  # judged from the corner: FIT_FAILED, 4 deg of theta
])
def test_a_hole_in_a_corner_is_stepped_inside_before_the_mount_is_judged(seed, direction, theta0_deg,
                                                                         distance_m, first_sweep):
    # Both ways the first sweep reaches the border within 10 deg: a fit over so short an arc puts
    # the axis image outside the image, though the mount does see it, or is refused.
    cell, seen = cell_at(seed, direction, theta0_deg, distance_m=distance_m), []
    s = cell.state
    axis = cell.mount.project(s.x, s.y, s.z, s.theta6, np.array([s.x, s.y, 0.0]))
    assert axis is not None and min(axis[0], 255 - axis[0], axis[1], 241 - axis[1]) > 20
    result = align(cell, PLANNED, on_feedback=seen.append)
    assert result.positions[0].swept_rad < math.radians(15)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert cell.lateral_error_m() < 0.2e-3
    assert any('turned only' in fb.message for fb in seen if fb.position == 1)
    assert (result.positions[0].sweep is None) == (first_sweep == 'refused')


LIMITS = SweepLimits(256, 242)


def test_next_chunk_stops_short_of_the_border():
    looks = [Look(0.0, 100.0, 100.0), Look(0.1, 110.0, 100.0)]  # 100 px/rad, far from the border
    assert next_chunk(looks, math.pi / 2, LIMITS).turn_rad == pytest.approx(0.2)  # 20 px: the aimed chunk
    # moving +u at 100 px/rad from u = 230: the border margin (10 px) is 15 px away
    looks = [Look(0.0, 220.0, 100.0), Look(0.1, 230.0, 100.0)]
    assert next_chunk(looks, math.pi / 2, LIMITS).turn_rad == pytest.approx(0.15)
    looks = [Look(0.0, 225.0, 100.0), Look(0.1, 240.0, 100.0)]  # 150 px/rad, 5 px of room
    chunk = next_chunk(looks, math.pi / 2, LIMITS)
    assert chunk.turn_rad == pytest.approx(5 / 150)
    looks = [Look(0.0, 230.0, 100.0), Look(0.1, 245.0, 100.0)]  # 0.3 px of room
    assert next_chunk(looks, math.pi / 2, LIMITS).turn_rad == 0.0
    assert 'image border' in next_chunk(looks, math.pi / 2, LIMITS).reason


def test_next_chunk_keeps_clear_of_the_mask_and_stops_when_occluded():
    looks = [Look(0.0, 100.0, 100.0, 30.0), Look(0.1, 110.0, 100.0, 20.0)]  # closing at 100 px/rad
    assert next_chunk(looks, math.pi / 2, LIMITS).turn_rad == pytest.approx((20 - 6) / 100)
    looks = [Look(0.0, 100.0, 100.0, 30.0), Look(0.1, 110.0, 100.0, 29.0)]  # closing slowly: 20 px chunk
    assert next_chunk(looks, math.pi / 2, LIMITS).turn_rad == pytest.approx(0.2)
    looks = [Look(0.0, 100.0, 100.0, 16.0), Look(0.1, 105.0, 100.0, 6.5)]
    chunk = next_chunk(looks, math.pi / 2, LIMITS)
    assert chunk.turn_rad == 0.0 and "peg's image" in chunk.reason
    occluded = [Look(0.0, 100.0, 100.0), Look(0.1, 105.0, 100.0, -1.0, occluded=True)]
    assert 'occluded' in next_chunk(occluded, math.pi / 2, LIMITS).reason
    assert next_chunk(looks[:1], math.pi / 2, LIMITS).turn_rad == LIMITS.first_chunk_rad
    # A start closer than the margin: a first chunk, then on only while the hole moves away.
    near = Look(0.0, 100.0, 100.0, 4.0)
    assert next_chunk([near], math.pi / 2, LIMITS).turn_rad == LIMITS.first_chunk_rad
    away = next_chunk([near, Look(0.035, 103.0, 100.0, 5.0)], math.pi / 2, LIMITS)
    assert away.turn_rad > 0 and not away.reason
    closer = next_chunk([near, Look(0.035, 97.0, 100.0, 2.5)], math.pi / 2, LIMITS)
    assert closer.turn_rad == 0.0 and "peg's image" in closer.reason
    # Next to the axis image the hole hardly moves: a clearance change within the pixel
    # quantum is no approach, and a hole cannot approach faster than it moves.
    still = next_chunk([Look(0.0, 100.0, 100.0, 5.0), Look(0.035, 100.2, 100.0, 4.3)], math.pi / 2, LIMITS)
    assert still.turn_rad > 0 and not still.reason
    slow = next_chunk([Look(0.0, 100.0, 100.0, 9.0), Look(0.1, 101.0, 100.0, 7.5)], math.pi / 2, LIMITS)
    assert slow.turn_rad == pytest.approx(0.15)  # approaching at 10 px/rad (its speed), not 15
    assert next_chunk([near, Look(0.035, 100.0, 100.0, 1.5)], math.pi / 2, LIMITS).turn_rad == 0.0
    assert next_chunk([Look(0.0, 100.0, 100.0)], 0.01, LIMITS).turn_rad == 0.01


def border_and_peg_cell():
    """border_cell's first side reaches the image border; the peg's image lies across the other
    side's path 5 deg from the start."""
    cell = border_cell()
    s = cell.state
    way = -first_sweep_direction(s.theta6, math.pi / 2, (-cell.theta6_limit, cell.theta6_limit))
    mid = cell.project(Pose(s.x, s.y, s.z, s.theta6 + way * math.radians(5)))
    ahead = cell.project(Pose(s.x, s.y, s.z, s.theta6 + way * (math.radians(5) + 0.05)))
    across = np.array([-(ahead - mid)[1], (ahead - mid)[0]])
    across *= 25.0 / np.hypot(*across)
    cell.peg_image = (tuple(mid - across), tuple(mid + across), 3.0)
    return cell


@pytest.mark.parametrize('make', [peg_cell, border_and_peg_cell])
def test_a_sweep_that_carries_the_hole_behind_an_unmasked_peg_turns_back_and_finds_it_again(make):
    # The self-mask missed the peg here (no warning), and the tracker, its prediction carried on
    # behind the peg's image, holds the hole hidden where it reappears until it is selected again.
    cell, seen = make(), []
    cell.mask_learned, cell.sticky_occlusion = False, True
    result = align(cell, PLANNED, on_feedback=seen.append)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert cell.lateral_error_m() < 0.2e-3
    notes = [fb.message for fb in seen if 'selected again' in fb.message]
    assert len(notes) == 1 and fb_position(seen, notes[0]) == 1, notes


def fb_position(seen, message):
    return next(fb.position for fb in seen if fb.message == message)
