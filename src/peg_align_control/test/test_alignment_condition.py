import math

import pytest

from peg_align_control.alignment_condition import AlignmentCondition, StopRule


def test_paper_rule_is_size_below_tolerance_and_no_last_step():
    paper = AlignmentCondition(StopRule.PAPER, 1.0)
    assert paper.check(0.78).aligned and not paper.check(0.78).apply_last_step
    assert not paper.check(1.2, size_noise_px2=1.0, size_sigma_px2=1.0).aligned  # noise ignored


def test_noise_aware_rule_applies_the_last_step():
    rule = AlignmentCondition(StopRule.NOISE_AWARE, 1.0)
    verdict = rule.check(0.78, 0.01, 0.01)
    assert verdict.aligned and verdict.apply_last_step
    assert 'tolerance' in verdict.reason


def test_noise_aware_rule_accepts_a_size_within_the_fit_noise_of_a_point():
    rule = AlignmentCondition(StopRule.NOISE_AWARE, 1.0)
    assert rule.check(3.0, size_noise_px2=2.0, size_sigma_px2=1.0).aligned  # 3 <= 2 + 2 x 1
    assert not rule.check(4.5, size_noise_px2=2.0, size_sigma_px2=1.0).aligned  # a real ellipse
    assert not rule.check(3.0).aligned  # unknown noise: the paper's test alone


def test_noise_branch_is_capped_so_a_garbage_fit_is_not_aligned():
    rule = AlignmentCondition(StopRule.NOISE_AWARE, 1.0)
    assert rule.noise_bound_px2(500.0, 300.0) == 10.0
    assert not rule.check(400.0, size_noise_px2=500.0, size_sigma_px2=300.0).aligned


def test_noise_branch_needs_most_of_a_sweep():
    rule = AlignmentCondition(StopRule.NOISE_AWARE, 1.0)
    assert rule.check(6.0, 0.94, 3.48, arc_share=1.0).aligned
    short = rule.check(6.0, 0.94, 3.48, arc_share=19 / 90)  # a planned sweep cut to 19 deg
    assert not short.aligned and 'too short' in short.reason
    assert rule.check(0.8, 0.94, 3.48, arc_share=0.1).aligned  # below the tolerance: the paper's test


def test_nan_size_is_never_aligned():
    assert not AlignmentCondition().check(math.nan).aligned


@pytest.mark.parametrize('tol', [0.0, -1.0, math.nan, math.inf])
def test_tolerance_must_be_positive(tol):
    with pytest.raises(ValueError, match='> 0'):
        AlignmentCondition(StopRule.PAPER, tol)
