"""The alignment loop against a synthetic pinhole camera on a rotating wrist (no ROS)."""

import math

import numpy as np
import pytest
from synthetic_cell import CameraMount, default_cell

from peg_align_control.alignment import AlignmentSettings, first_sweep_direction, run_alignment
from peg_align_control.alignment_condition import StopRule
from peg_align_control.goal_validation import METHOD_SERVER_DEFAULT
from peg_align_control.protocols import InvalidGoal, Method, Outcome, Phase, outcome_name

NO_INSERT = AlignmentSettings(insert=False)


def random_cell(seed, noise_px):
    rng = np.random.default_rng(seed)
    return default_cell(noise_px, seed, CameraMount.random(rng), direction_rad=rng.uniform(-math.pi, math.pi))


def align(cell, settings=NO_INSERT, **kwargs):
    u, v = cell.project(cell.state)
    return run_alignment(cell, cell, u + 1.5, v - 1.0, settings, **kwargs)  # operator's click, off by a bit


@pytest.mark.parametrize('seed', range(8))
def test_converges_from_100_mm_to_under_0_2_mm(seed):
    cell = random_cell(seed, noise_px=0.05)
    assert cell.lateral_error_m() == pytest.approx(0.1)
    result = align(cell)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert len(result.positions) <= 6
    assert cell.lateral_error_m() < 0.2e-3
    # the sizes fall as in the paper's Table I, the last below the tolerance
    sizes = [row.size_px2 for row in result.positions]
    assert sizes[0] > 1e3 and sizes[-1] <= 1.0
    assert result.final_pose == cell.state
    assert result.probe_moves == 2  # probed once: the kept J served every later position and step


def test_noisier_tracking_still_converges_within_the_centre_noise():
    # 0.2 px noise, ~90 samples on a quarter turn: centre sigma ~1.46 x 0.2 / sqrt(2) px per
    # axis, ~0.2 mm at this scale (1.16 mm/px); the median over seeds stays below 0.35 mm.
    errors, positions = [], []
    for seed in range(12):
        cell = random_cell(100 + seed, noise_px=0.2)
        result = align(cell)
        assert result.outcome == Outcome.ALIGNED, result.message
        errors.append(cell.lateral_error_m())
        positions.append(len(result.positions))
    assert np.median(errors) < 0.35e-3 and max(errors) < 0.9e-3
    assert max(positions) <= 6


def test_noise_aware_rule_beats_the_paper_rule_by_applying_the_last_step():
    paper, aware = [], []
    for seed in range(10):
        for rule, errors in ((StopRule.PAPER, paper), (StopRule.NOISE_AWARE, aware)):
            cell = random_cell(seed, noise_px=0.05)
            result = align(cell, AlignmentSettings(insert=False, stop_rule=rule))
            assert result.outcome == Outcome.ALIGNED
            last = result.positions[-1]
            if rule == StopRule.PAPER:  # stays where the last sweep was made
                assert (last.step_x, last.step_y) == (0.0, 0.0)
                assert (cell.state.x, cell.state.y) == (last.x, last.y)
            else:
                assert math.hypot(last.step_x, last.step_y) > 0
            errors.append(cell.lateral_error_m())
    assert max(aware) < 0.2e-3 < max(paper)
    assert np.median(aware) < np.median(paper)


@pytest.mark.parametrize('method', list(Method), ids=lambda m: m.name.lower())
def test_sweeps_alternate_and_joint_6_stays_in_its_range(method):
    planned = method == Method.PRODUCT
    cell = random_cell(3, noise_px=0.05)
    result = align(cell, AlignmentSettings(insert=False, size_tolerance_px2=1e-6, max_positions=6,
                                           method=method))
    assert result.outcome == Outcome.NOT_CONVERGED  # an unreachable tolerance: every position used
    thetas = sorted({round(m.theta6, 9) for m in cell.moves})
    if not planned:
        assert len(thetas) == 3  # start, mid, end: back and forth between the same two ends
    # planned: in chunks, but between the same two ends
    assert thetas[-1] - thetas[0] == pytest.approx(math.pi / 2)
    assert all(abs(t) <= math.radians(266) for t in thetas)
    assert all(row.swept_rad == pytest.approx(math.pi / 2) for row in result.positions)


def test_first_sweep_turns_away_from_a_joint_limit():
    limits = (-math.radians(266), math.radians(266))
    assert first_sweep_direction(math.radians(250), math.pi / 2, limits) == -1
    assert first_sweep_direction(math.radians(-250), math.pi / 2, limits) == 1
    assert first_sweep_direction(math.radians(-200), 2 * math.pi, limits) == 1
    with pytest.raises(InvalidGoal, match='leaves its range'):
        first_sweep_direction(0.0, 2 * math.pi, limits)


def test_a_driver_that_publishes_no_limits_bounds_the_sweeps_by_its_refusals():
    # Joint 6 may turn only 20 deg up from the start, and the driver does not say so: the first
    # sweep turns that way (nothing known says otherwise), is refused there, and turns the rest
    # on the other side of the start angle.
    cell, seen = random_cell(3, noise_px=0.05), []
    start = cell.state.theta6
    cell.theta6_range, cell.publishes_limits = (start - math.radians(300), start + math.radians(20)), False
    result = align(cell, AlignmentSettings(insert=False), on_feedback=seen.append)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert cell.lateral_error_m() < 0.2e-3
    assert any('the robot refused the turn' in fb.message for fb in seen if fb.position == 1)
    first = result.positions[0].sweep.theta  # both sides of the start angle, none past the limit
    assert min(first) < start - math.radians(5) and max(first) > start + math.radians(5)
    assert all(m.theta6 <= start + math.radians(20) for m in cell.moves)


def test_a_sweep_wider_than_the_joints_published_range_is_an_invalid_goal():
    cell = random_cell(3, noise_px=0.05)
    cell.theta6_range = (-math.radians(40), math.radians(40))
    result = align(cell, AlignmentSettings(insert=False, sweep_angle_rad=math.radians(90)))
    assert result.outcome == Outcome.INVALID_GOAL and cell.moves == []
    assert 'sweep_angle 90 deg exceeds the range of the final joint (80 deg)' in result.message


def test_position_budget_spent_is_not_converged():
    cell = random_cell(1, noise_px=0.05)
    result = align(cell, AlignmentSettings(insert=False, max_positions=1))
    assert result.outcome == Outcome.NOT_CONVERGED
    assert 'within 1 positions' in result.message and len(result.positions) == 1


def test_robot_that_does_not_translate_gives_a_singular_jacobian():
    cell = random_cell(2, noise_px=0.05)
    cell.ignore_translation = True
    result = align(cell)
    assert result.outcome == Outcome.JACOBIAN_SINGULAR
    assert 'not following the robot' in result.message
    assert len(result.positions) == 1 and math.isnan(result.positions[0].jacobian[0])


def test_feature_lost_mid_alignment():
    cell = random_cell(4, noise_px=0.05)

    def occlude_at_position_2(fb):
        if fb.position == 2 and fb.phase == Phase.SWEEPING:
            cell.occluded = True

    result = align(cell, on_feedback=occlude_at_position_2)
    assert result.outcome == Outcome.FEATURE_LOST and 'lost' in result.message
    assert len(result.positions) == 2


def test_no_feature_near_the_operators_pixel():
    cell = random_cell(4, noise_px=0.05)
    result = run_alignment(cell, cell, 5.0, 5.0, NO_INSERT)
    assert result.outcome == Outcome.FEATURE_LOST and 'no feature within' in result.message
    assert cell.moves == []


def test_cancel_ends_the_goal_at_once():
    cell = random_cell(5, noise_px=0.05)
    phases, moves_at_request = [], []

    def record(fb):
        phases.append((fb.position, fb.phase))
        if (fb.position, fb.phase) == (2, Phase.SWEEPING):
            moves_at_request.append(len(cell.moves))

    result = align(cell, on_feedback=record, should_cancel=lambda: bool(moves_at_request))
    assert result.outcome == Outcome.CANCELED and result.message == 'canceled by request'
    assert phases[-1] == (2, Phase.SWEEPING)
    assert len(cell.moves) == moves_at_request[0]  # nothing moved after the request


@pytest.mark.parametrize('loop', ['paper', 'kept'])
def test_feedback_reports_every_phase_in_order(loop):
    cell = random_cell(6, noise_px=0.05)
    seen = []
    settings = AlignmentSettings(insert=True, insertion_drop_m=0.02,
                                 method=Method.PAPER if loop == 'paper' else Method.PRODUCT)
    result = align(cell, settings, on_feedback=seen.append)
    assert result.outcome == Outcome.ALIGNED
    per_position = {'paper': [Phase.SWEEPING, Phase.PROBING, Phase.SWEEPING, Phase.FITTING, Phase.STEPPING],
                    'kept': [Phase.SWEEPING, Phase.FITTING, Phase.STEPPING]}[loop]
    # A step correction is one more probe and step; with the kept J, only a step.
    correction = [Phase.STEPPING] if loop == 'kept' else [Phase.PROBING, Phase.STEPPING]
    expected = [Phase.SELECTING] + ([Phase.PROBING] if loop == 'kept' else [])
    for row in result.positions:
        expected += per_position + correction * row.corrections
    assert [fb.phase for fb in seen if not fb.message] == expected + [Phase.INSERTING]
    assert math.isnan(seen[0].last_size_px2) and seen[-1].last_size_px2 == result.final_size_px2


def test_insertion_moves_straight_down_from_the_aligned_pose():
    cell = random_cell(7, noise_px=0.05)
    result = align(cell, AlignmentSettings(insert=True, insertion_drop_m=0.02))
    assert result.outcome == Outcome.ALIGNED and 'inserted' in result.message
    aligned, down = cell.moves[-2], cell.moves[-1]
    assert (down.x, down.y, down.theta6) == (aligned.x, aligned.y, aligned.theta6)
    assert down.z == pytest.approx(aligned.z - 0.02)


def test_insertion_refused_is_insertion_failed():
    cell = random_cell(7, noise_px=0.05)
    original = cell.move_to

    def refuse_going_down(x, y, z, theta6):
        if z < cell.state.z - 1e-9:
            from peg_align_control.protocols import RobotRefused
            raise RobotRefused('below the workspace floor')
        return original(x, y, z, theta6)

    cell.move_to = refuse_going_down
    result = align(cell, AlignmentSettings(insert=True, insertion_drop_m=0.02))
    assert result.outcome == Outcome.INSERTION_FAILED and 'workspace floor' in result.message


def test_step_out_of_the_workspace_is_robot_refused():
    # The loop is not told the workspace: the robot's refusal of the first step ends the goal.
    cell = random_cell(0, noise_px=0.05)
    limit = cell.state.x + 0.01  # the robot may not go further +X...
    assert cell.hole[0] > limit + 0.05  # ...and the hole is beyond that: the first step must leave it
    cell.workspace = ((0.2, limit), (-0.3, 0.3))
    result = align(cell)
    assert result.outcome == Outcome.ROBOT_REFUSED and 'outside the workspace' in result.message
    assert len(result.positions) == 1 and result.positions[0].size_px2 > 1e3  # refused after one sweep
    assert all(move.x <= limit for move in cell.moves)
    assert result.final_pose == cell.state


def test_too_short_sweep_is_fit_failed():
    cell = random_cell(0, noise_px=0.05)
    result = align(cell, AlignmentSettings(insert=False, sweep_angle_rad=math.radians(6)))
    assert result.outcome == Outcome.FIT_FAILED and '10 deg' in result.message


@pytest.mark.parametrize('bad, words', [
    (dict(sweep_angle_rad=0.0), 'sweep_angle'), (dict(sweep_angle_rad=7.0), 'sweep_angle'),
    (dict(probe_step_m=-0.001), 'probe_step'), (dict(size_tolerance_px2=0.0), 'size_tolerance'),
    (dict(probe_step_m=math.nan), 'not a finite'), (dict(max_positions=0), 'max_positions'),
    (dict(insert=True, insertion_drop_m=0.0), 'insertion'),
])
def test_bad_settings_are_an_invalid_goal_before_anything_moves(bad, words):
    cell = random_cell(0, noise_px=0.05)
    result = align(cell, AlignmentSettings(**{'insert': False, **bad}))
    assert result.outcome == Outcome.INVALID_GOAL and words in result.message
    assert cell.moves == []


def test_codes_are_the_interface_codes():
    action = pytest.importorskip('peg_align_interfaces.action')
    for outcome in Outcome:
        assert getattr(action.Align.Result, 'OUTCOME_' + outcome.name) == outcome
    for phase in Phase:
        assert getattr(action.Align.Feedback, 'PHASE_' + phase.name) == phase
    for rule in StopRule:
        assert getattr(action.Align.Goal, 'STOP_RULE_' + rule.name) == rule
    for method in Method:
        assert getattr(action.Align.Goal, 'METHOD_' + method.name) == method
    assert action.Align.Goal.METHOD_SERVER_DEFAULT == METHOD_SERVER_DEFAULT == action.Align.Goal().method


def test_an_outcome_is_named_and_an_unknown_one_kept_as_its_number():
    assert outcome_name(Outcome.FEATURE_LOST) == outcome_name(2) == 'FEATURE_LOST'
    assert outcome_name(200) == '200'
