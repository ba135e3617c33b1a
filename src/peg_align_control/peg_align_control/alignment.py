"""The alignment loop of Yoshimi and Allen 1995 (DESIGN section 1), as a plain procedure.

Per position, at the base point (X, Y) and fixed Z:

    sweep joint 6 by half the sweep angle (the fitter collecting (theta6, u, v) samples)
    freeze, pause the collection, measure p, probe +dX and back, probe +dY and back
    resume, finish the sweep, fit the image-ellipse
    test the alignment condition; if not aligned, step by J^-1((C, F) - p) and go on

One departure from the paper, on by default (`projective_centre`): for a large ellipse the
step aims at the projective estimate of the axis image instead of (C, F) (axis_image.py),
which removes the perspective bias of the first, ~100 mm steps.

Successive sweeps alternate direction so joint 6 swings between two angles and stays within
its limits. Once aligned, optionally insert by moving straight down.

`run_alignment` drives the `Robot` and `Vision` protocols and returns an `AlignmentResult`
with the positions table (the paper's Table I) and an outcome code; it never raises for a
failure of the robot, the vision or the maths, it reports it. No ROS here.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from peg_align_control.alignment_condition import AlignmentCondition, StopRule
from peg_align_control.axis_image import AxisImage, axis_image
from peg_align_control.image_jacobian import ImageJacobian, JacobianSingularError
from peg_align_control.protocols import (
    AlignmentFailure,
    Canceled,
    FeatureLost,
    InvalidGoal,
    Outcome,
    Phase,
    Pose,
    Robot,
    RobotRefused,
    Sweep,
    Vision,
)

THETA6_LIMIT_RAD = math.radians(266.0)  # Puma 560 joint 6 (DESIGN section 4)


@dataclass(frozen=True)
class AlignmentSettings:
    """The goal's overrides (Align.Goal) in SI units, plus the loop's own knobs."""

    sweep_angle_rad: float = math.pi / 2
    probe_step_m: float = 0.005
    size_tolerance_px2: float = 1.0
    max_positions: int = 8
    stop_rule: StopRule = StopRule.NOISE_AWARE
    insert: bool = True
    insertion_drop_m: float = 0.0  # m, straight down from the alignment height when inserting
    theta6_limits_rad: tuple[float, float] = (-THETA6_LIMIT_RAD, THETA6_LIMIT_RAD)
    # Step towards the projective axis image for large ellipses (axis_image.py); False = the
    # paper's affine centre (C, F) always.
    projective_centre: bool = True
    # After a step, re-probe where the feature landed and step again while it is more than
    # step_tolerance_px from the axis image, at most max_step_corrections times (0 = the paper).
    max_step_corrections: int = 2
    step_tolerance_px: float = 3.0

    def problems(self) -> list[str]:
        """What is wrong with these settings, in words; empty when they are usable."""
        out = []
        numbers = {'sweep_angle': self.sweep_angle_rad, 'probe_step': self.probe_step_m,
                   'size_tolerance_px2': self.size_tolerance_px2, 'insertion_drop': self.insertion_drop_m}
        out += [f'{name} is not a finite number ({value})' for name, value in numbers.items()
                if not math.isfinite(value)]
        if out:
            return out
        if not 0 < self.sweep_angle_rad <= 2 * math.pi:
            out.append(f'sweep_angle must be in (0, 2 pi] rad (got {self.sweep_angle_rad:g})')
        elif self.sweep_angle_rad > self.theta6_limits_rad[1] - self.theta6_limits_rad[0]:
            out.append('sweep_angle exceeds the range of joint 6')
        if self.probe_step_m <= 0:
            out.append(f'probe_step must be > 0 m (got {self.probe_step_m:g})')
        if self.size_tolerance_px2 <= 0:
            out.append(f'size_tolerance_px2 must be > 0 (got {self.size_tolerance_px2:g})')
        if self.max_positions < 1:
            out.append(f'max_positions must be >= 1 (got {self.max_positions})')
        if self.insert and self.insertion_drop_m <= 0:
            out.append(f'insertion depth must be > 0 m (got {self.insertion_drop_m:g})')
        if self.stop_rule not in tuple(StopRule):
            out.append(f'stop_rule must be one of {[int(r) for r in StopRule]} (got {self.stop_rule})')
        return out


@dataclass(frozen=True)
class Feedback:
    position: int  # 1-based; 0 before the first position
    phase: Phase
    x: float  # m
    y: float  # m
    last_size_px2: float  # NaN before the first fit


@dataclass
class PositionRow:
    """One row of the paper's Table I (mirrors PositionRecord.msg)."""

    position: int
    x: float  # m, base point of this position's sweep
    y: float
    size_px2: float = math.nan
    area_px2: float = math.nan
    rms_px: float = math.nan
    center_u: float = math.nan
    center_v: float = math.nan
    feature_u: float = math.nan  # p, where J was measured
    feature_v: float = math.nan
    jacobian: tuple[float, float, float, float] = (math.nan,) * 4
    target_u: float = math.nan  # px, axis image the step aimed at (= centre unless projective)
    target_v: float = math.nan
    target_model: str = ''
    corrections: int = 0  # extra probe-and-step rounds after this position's step
    step_x: float = 0.0  # m, translation made after this position (0 when none)
    step_y: float = 0.0
    sweep_id: int = 0
    sweep: Sweep | None = field(default=None, repr=False)  # the samples, for figures


@dataclass
class AlignmentResult:
    outcome: Outcome
    message: str
    final_pose: Pose | None
    positions: list[PositionRow]
    probe_moves: int

    @property
    def success(self) -> bool:
        return self.outcome == Outcome.ALIGNED

    @property
    def final_size_px2(self) -> float:
        return self.positions[-1].size_px2 if self.positions else math.nan


def first_sweep_direction(theta6: float, sweep: float, limits: tuple[float, float]) -> int:
    """+1 or -1: turn towards the middle of the joint range, so that both ends stay inside it."""
    low, high = limits
    for direction in ((1, -1) if theta6 <= (low + high) / 2 else (-1, 1)):
        if low <= theta6 + direction * sweep <= high:
            return direction
    raise InvalidGoal(f'a sweep of {math.degrees(sweep):.0f} deg from joint 6 at '
                      f'{math.degrees(theta6):.0f} deg leaves its range '
                      f'[{math.degrees(low):.0f}, {math.degrees(high):.0f}] deg either way')


class _Procedure:
    def __init__(self, robot: Robot, vision: Vision, settings: AlignmentSettings,
                 on_feedback: Callable[[Feedback], None] | None, should_cancel: Callable[[], bool] | None):
        self.robot, self.vision, self.settings = robot, vision, settings
        self._on_feedback = on_feedback or (lambda _fb: None)
        self._should_cancel = should_cancel or (lambda: False)
        self.positions: list[PositionRow] = []
        self.probe_moves = 0
        self.pose: Pose | None = None
        self.position = 0

    # --- small helpers: every robot/vision call goes through the cancel check -----------------
    def _check_cancel(self):
        if self._should_cancel():
            raise Canceled('canceled by request')

    def _phase(self, phase: Phase):
        self._check_cancel()
        last = self.positions[-1].size_px2 if self.positions else math.nan
        pose = self.pose
        self._on_feedback(Feedback(self.position, phase, pose.x if pose else math.nan,
                                   pose.y if pose else math.nan, last))

    def _move(self, x, y, z, theta6) -> Pose:
        self._check_cancel()
        self.pose = self.robot.move_to(float(x), float(y), float(z), float(theta6))
        return self.pose

    def _feature(self) -> np.ndarray:
        self._check_cancel()
        return np.asarray(self.vision.feature(), dtype=float)

    # --- the paper's loop ---------------------------------------------------------------------
    def run(self, feature_u: float, feature_v: float) -> AlignmentResult:
        try:
            problems = self.settings.problems()
            if problems:
                raise InvalidGoal('; '.join(problems))
            self.condition = AlignmentCondition(self.settings.stop_rule, self.settings.size_tolerance_px2)
            self.pose = self.robot.pose()
            self._phase(Phase.SELECTING)
            self.vision.select(feature_u, feature_v)
            outcome, message = self._align()
            if outcome == Outcome.ALIGNED and self.settings.insert:
                self._phase(Phase.INSERTING)
                message += self._insert()
        except AlignmentFailure as failure:
            outcome, message = failure.outcome, str(failure)
            if self.pose is not None:  # a move may have ended part-way: ask where the arm is
                with contextlib.suppress(AlignmentFailure):
                    self.pose = self.robot.pose()
        return AlignmentResult(outcome, message, self.pose, self.positions, self.probe_moves)

    def _align(self) -> tuple[Outcome, str]:
        s = self.settings
        theta_a = self.pose.theta6
        direction = first_sweep_direction(theta_a, s.sweep_angle_rad, s.theta6_limits_rad)
        for self.position in range(1, s.max_positions + 1):
            base = self.pose
            row = PositionRow(self.position, base.x, base.y)
            self.positions.append(row)
            theta_b = theta_a + direction * s.sweep_angle_rad
            jacobian, p = self._sweep_and_probe(row, base, theta_a, theta_b)
            fit = row.sweep.fit
            verdict = self.condition.check(fit.size_px2, fit.size_noise_px2, fit.size_sigma_px2)
            if verdict.aligned and not verdict.apply_last_step:
                return Outcome.ALIGNED, f'aligned at position {self.position}: {verdict.reason}'
            if isinstance(jacobian, JacobianSingularError):
                raise jacobian
            target = axis_image(row.sweep) if s.projective_centre else AxisImage(fit.c, fit.f, 'affine')
            row.target_u, row.target_v, row.target_model = target.u, target.v, target.model
            step = jacobian.step_to((target.u, target.v), p)
            self._phase(Phase.STEPPING)
            self._move(base.x + step[0], base.y + step[1], base.z, theta_b)
            if not verdict.aligned:
                self._correct_step(row, np.array([target.u, target.v]))
            row.step_x, row.step_y = self.pose.x - base.x, self.pose.y - base.y
            if verdict.aligned:
                return Outcome.ALIGNED, (f'aligned at position {self.position}: {verdict.reason}; '
                                         f'last step ({step[0] * 1e3:.3f}, {step[1] * 1e3:.3f}) mm applied')
            theta_a, direction = theta_b, -direction
        return Outcome.NOT_CONVERGED, f'not aligned within {s.max_positions} positions: last {verdict.reason}'

    def _sweep_and_probe(self, row: PositionRow, base: Pose, theta_a: float, theta_b: float):
        """One sweep from theta_a to theta_b, frozen mid-way for the two probe moves.

        Returns (J or the JacobianSingularError, p): the error is raised only when a step is
        needed, so a position already aligned under the paper's rule never fails on it.
        """
        theta_mid = (theta_a + theta_b) / 2
        self._phase(Phase.SWEEPING)
        row.sweep_id = self.vision.start_sweep()
        self._move(base.x, base.y, base.z, theta_mid)
        self.vision.pause_sweep()
        self._phase(Phase.PROBING)
        jacobian, p = self._probe(Pose(base.x, base.y, base.z, theta_mid))
        self.vision.resume_sweep()
        self._phase(Phase.SWEEPING)
        self._move(base.x, base.y, base.z, theta_b)
        self._phase(Phase.FITTING)
        sweep = self.vision.stop_sweep()
        row.sweep = sweep
        fit = sweep.fit
        row.size_px2, row.area_px2, row.rms_px = fit.size_px2, fit.area_px2, fit.rms_px
        row.center_u, row.center_v = fit.c, fit.f
        row.feature_u, row.feature_v = float(p[0]), float(p[1])
        if not isinstance(jacobian, JacobianSingularError):
            row.jacobian = jacobian.row_major()
        return jacobian, p

    def _probe(self, base: Pose):
        """Probe +dX and +dY from `base` and back: (J or the JacobianSingularError, p)."""
        d = self.settings.probe_step_m
        at_base = [self._feature()]
        probed = []
        for dx, dy in ((d, 0.0), (0.0, d)):
            self._move(base.x + dx, base.y + dy, base.z, base.theta6)
            self.probe_moves += 1
            probed.append(self._feature())
            self._move(base.x, base.y, base.z, base.theta6)
            at_base.append(self._feature())  # also lets frames from the probe pose drain away
        p = np.mean(at_base, axis=0)
        # Each probe against the base measurement just before it: slow drift cancels.
        du1, du2 = probed[0] - at_base[0], probed[1] - at_base[1]
        try:
            return ImageJacobian.from_probes(du1, du2, d, d), p
        except JacobianSingularError as singular:
            return singular, p

    def _correct_step(self, row: PositionRow, target: np.ndarray):
        """Close the loop on a step at the frozen end angle: the axis image does not move with
        theta6 or with translations, so where the feature lands after the step shows the step's
        error directly. Over a ~100 mm first step the perspective makes J, measured at the
        start, wrong by tens of percent; a fresh J where the feature landed and a second step
        remove most of that, with no extra sweep. (The paper steps once and relies on the next
        position.)"""
        for _ in range(self.settings.max_step_corrections):
            landed = self._feature()
            if np.hypot(*(target - landed)) <= self.settings.step_tolerance_px:
                return
            self._phase(Phase.PROBING)
            jacobian, p = self._probe(self.pose)
            if isinstance(jacobian, JacobianSingularError):
                raise jacobian
            step = jacobian.step_to(target, p)
            self._phase(Phase.STEPPING)
            self._move(self.pose.x + step[0], self.pose.y + step[1], self.pose.z, self.pose.theta6)
            row.corrections += 1

    def _insert(self) -> str:
        pose = self.pose
        try:
            self._move(pose.x, pose.y, pose.z - self.settings.insertion_drop_m, pose.theta6)
        except RobotRefused as refused:
            raise _InsertionFailed(f'insertion move refused: {refused}') from refused
        return f'; inserted {self.settings.insertion_drop_m * 1e3:.1f} mm straight down'


class _InsertionFailed(AlignmentFailure):
    outcome = Outcome.INSERTION_FAILED


def run_alignment(robot: Robot, vision: Vision, feature_u: float, feature_v: float,
                  settings: AlignmentSettings | None = None,
                  on_feedback: Callable[[Feedback], None] | None = None,
                  should_cancel: Callable[[], bool] | None = None) -> AlignmentResult:
    """Align the rotation axis with the feature the operator picked at pixel (u, v).

    `on_feedback` is called at each phase; `should_cancel` is polled before every robot or
    vision call (the robot adapter should also stop a move in progress when canceled).
    """
    return _Procedure(robot, vision, settings or AlignmentSettings(), on_feedback, should_cancel).run(
        feature_u, feature_v)


__all__ = ['AlignmentResult', 'AlignmentSettings', 'Feedback', 'FeatureLost', 'PositionRow',
           'first_sweep_direction', 'run_alignment']
