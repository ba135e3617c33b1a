"""Align the peg's rotation axis with a hole, with no calibration (Yoshimi and Allen 1995,
docs/design.md): `run_alignment` runs one goal by the method its settings name, the paper's
(`paper_loop.py`) or the product's (`product_loop.py`), against the `Robot` and `Vision`
protocols, and returns an `AlignmentResult` with the positions table (the paper's Table I) and
an outcome code. It never raises for a failure of the robot, the vision or the maths: it
reports it. No ROS here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from peg_align_control.paper_loop import PaperLoop
from peg_align_control.procedure import (
    AlignmentResult,
    AlignmentSettings,
    Feedback,
    PositionRow,
    Procedure,
    first_sweep_direction,
)
from peg_align_control.product_loop import ProductLoop
from peg_align_control.protocols import AxisNotVisible, FeatureLost, Method

if TYPE_CHECKING:
    from collections.abc import Callable

    from peg_align_control.protocols import Robot, Vision

LOOPS: dict[int, type[Procedure]] = {Method.PRODUCT: ProductLoop, Method.PAPER: PaperLoop}


def run_alignment(robot: Robot, vision: Vision, feature_u: float, feature_v: float,
                  settings: AlignmentSettings | None = None,
                  on_feedback: Callable[[Feedback], None] | None = None,
                  should_cancel: Callable[[], bool] | None = None) -> AlignmentResult:
    """Align the rotation axis with the feature the operator picked at pixel (u, v).

    `on_feedback` is called at each phase; `should_cancel` is polled before every robot or
    vision call (the robot adapter should also stop a move in progress when canceled). A method
    the settings do not know ends the goal INVALID_GOAL, as every bad setting does.
    """
    settings = settings or AlignmentSettings()
    loop = LOOPS.get(settings.method, ProductLoop)  # an unknown method fails the settings' check
    return loop(robot, vision, settings, on_feedback, should_cancel).run(feature_u, feature_v)


__all__ = ['AlignmentResult', 'AlignmentSettings', 'AxisNotVisible', 'FeatureLost', 'Feedback', 'Method',
           'PositionRow', 'first_sweep_direction', 'run_alignment']
