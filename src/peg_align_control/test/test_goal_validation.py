import math
from types import SimpleNamespace

import pytest

from peg_align_control.goal_validation import goal_problems, pixel_problems, settings_from_goal
from peg_align_control.protocols import Method

DEFAULTS = dict(feature_u=120.0, feature_v=100.0, sweep_angle=math.pi / 2, probe_step=0.005,
                size_tolerance_px2=1.0, max_positions=8, insert=True, insertion_depth=0.006, stop_rule=1,
                method=255)


def goal(**changes):
    return SimpleNamespace(**{**DEFAULTS, **changes})


def test_the_default_goal_is_fine():
    assert goal_problems(goal()) == []
    settings = settings_from_goal(goal(), insertion_drop_m=0.03)
    assert settings.sweep_angle_rad == math.pi / 2 and settings.insertion_drop_m == 0.03


@pytest.mark.parametrize('changes, words', [
    (dict(feature_u=math.nan), 'feature_u is not a number'),
    (dict(probe_step=-0.005), 'probe_step is negative'),
    (dict(sweep_angle=0.0), 'sweep_angle must be in (0, 2 pi]'),
    (dict(sweep_angle=2 * math.pi + 0.01), 'sweep_angle must be in (0, 2 pi]'),
    (dict(size_tolerance_px2=0.0), 'size_tolerance_px2 must be > 0'),
    (dict(max_positions=0), 'max_positions must be >= 1'),
    (dict(insertion_depth=0.0), 'insertion_depth must be > 0'),
    (dict(stop_rule=7), 'stop_rule must be one of'),
    (dict(method=2), 'method must be METHOD_PRODUCT (0), METHOD_PAPER (1) or METHOD_SERVER_DEFAULT (255)'),
])
def test_bad_goals_are_named(changes, words):
    problems = goal_problems(goal(**changes))
    assert any(words in p for p in problems), problems


def test_a_goal_runs_its_own_method_or_else_the_servers():
    assert settings_from_goal(goal(method=1)).method == Method.PAPER
    assert settings_from_goal(goal(method=0), server_method=Method.PAPER).method == Method.PRODUCT
    assert settings_from_goal(goal(), server_method=Method.PAPER).method == Method.PAPER
    assert settings_from_goal(goal()).method == Method.PRODUCT


def test_no_insertion_needs_no_depth():
    assert goal_problems(goal(insert=False, insertion_depth=0.0)) == []


def test_pixel_must_be_in_the_image_and_near_a_feature():
    candidates = [(60.0, 50.0), (130.2, 101.0)]
    assert pixel_problems(128.0, 100.0, 256, 242, candidates, 10.0) == []
    assert 'outside the 256x242 image' in pixel_problems(300.0, 10.0, 256, 242, candidates, 10.0)[0]
    assert 'outside' in pixel_problems(-3.0, 10.0, 256, 242, candidates, 10.0)[0]
    far = pixel_problems(200.0, 200.0, 256, 242, candidates, 10.0)[0]
    assert 'no feature within 10 px' in far and '(130.2, 101.0)' in far
    assert 'no candidate' in pixel_problems(10.0, 10.0, 256, 242, [], 10.0)[0]
