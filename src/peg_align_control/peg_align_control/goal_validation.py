"""Checks of an Align goal before it is accepted, in words an operator can act on. No ROS here.

`goal` is anything with Align.Goal's fields (the message itself, or a namespace in tests).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from peg_align_control.alignment import AlignmentSettings
from peg_align_control.alignment_condition import StopRule
from peg_align_control.protocols import Method

if TYPE_CHECKING:
    from collections.abc import Sequence

METHOD_SERVER_DEFAULT = 255  # Align.Goal.METHOD_SERVER_DEFAULT: the server's `method` parameter
FLOAT_FIELDS = ('feature_u', 'feature_v', 'sweep_angle', 'probe_step', 'size_tolerance_px2',
                'insertion_depth')


def goal_method(goal: Any, server_default: Method = Method.PRODUCT) -> Method | int:
    """The method the goal runs: its own, or the server's default (an unknown number as it is)."""
    if goal.method == METHOD_SERVER_DEFAULT:
        return server_default
    return Method(goal.method) if goal.method in tuple(Method) else goal.method


def settings_from_goal(goal: Any, insertion_drop_m: float = math.nan,
                       server_method: Method = Method.PRODUCT) -> AlignmentSettings:
    """The loop's settings for a goal; `insertion_drop_m` is how far down the insertion moves,
    `server_method` the method of a goal that leaves it to the server."""
    return AlignmentSettings(
        method=goal_method(goal, server_method),
        sweep_angle_rad=goal.sweep_angle, probe_step_m=goal.probe_step,
        size_tolerance_px2=goal.size_tolerance_px2, max_positions=goal.max_positions,
        stop_rule=StopRule(goal.stop_rule) if goal.stop_rule in tuple(StopRule) else int(goal.stop_rule),
        insert=goal.insert, insertion_drop_m=insertion_drop_m)


def goal_problems(goal: Any) -> list[str]:
    """What is wrong with the goal's numbers (empty when nothing is)."""
    out = [f'{name} is not a number ({getattr(goal, name)})' for name in FLOAT_FIELDS
           if not math.isfinite(getattr(goal, name))]
    out += [f'{name} is negative ({getattr(goal, name):g})' for name in FLOAT_FIELDS
            if getattr(goal, name) < 0]
    if out:
        return out
    if goal.insert and goal.insertion_depth <= 0:
        out.append(f'insertion_depth must be > 0 m when inserting (got {goal.insertion_depth:g})')
    if goal.method not in (*tuple(Method), METHOD_SERVER_DEFAULT):
        out.append(f'method must be METHOD_PRODUCT (0), METHOD_PAPER (1) or METHOD_SERVER_DEFAULT '
                   f'({METHOD_SERVER_DEFAULT}), got {goal.method}')
    # insertion is checked above with the goal's own depth; the drop is the server's business
    settings = replace(settings_from_goal(goal, insertion_drop_m=1.0), method=Method.PRODUCT)
    return out + settings.problems()


def pixel_problems(u: float, v: float, width: int, height: int, candidates: Sequence[tuple[float, float]],
                   radius_px: float) -> list[str]:
    """Is (u, v) inside the image and within radius_px of a candidate (u, v) feature?"""
    if not (-0.5 <= u <= width - 0.5 and -0.5 <= v <= height - 0.5):
        return [f'pixel ({u:g}, {v:g}) is outside the {width}x{height} image']
    if not candidates:
        return ['no candidate features in the current image']
    distance, (cu, cv) = min((math.hypot(cu - u, cv - v), (cu, cv)) for cu, cv in candidates)
    if distance > radius_px:
        return [f'no feature within {radius_px:g} px of ({u:g}, {v:g}): the nearest candidate is '
                f'{distance:.1f} px away at ({cu:.1f}, {cv:.1f})']
    return []
