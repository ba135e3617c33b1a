"""What both alignment methods share (docs/design.md sections 1.7, 1.8): the settings, the positions
table (the paper's Table I), the result, and the moves and measurements of one position.

A method (`paper_loop.PaperLoop`, `product_loop.ProductLoop`) subclasses `Procedure` and gives
it `_align`, the loop over positions. `Procedure.run` selects the feature, runs that loop,
inserts once aligned, and turns every `AlignmentFailure` into the result's outcome. No ROS here.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from peg_align_control.alignment_condition import AlignmentCondition, StopRule
from peg_align_control.axis_image import AxisImage
from peg_align_control.image_jacobian import ImageJacobian, JacobianSingularError
from peg_align_control.protocols import (
    AlignmentFailure,
    AxisNotVisible,
    Canceled,
    FeatureOccluded,
    InvalidGoal,
    Method,
    Outcome,
    OutsideWorkspace,
    Phase,
    Pose,
    Robot,
    RobotRefused,
    Sweep,
    Vision,
)

NO_LIMITS = (-math.inf, math.inf)  # the final joint's range when the driver publishes none


@dataclass(frozen=True)
class AlignmentSettings:
    """The goal's choices (Align.Goal) in SI units, and the cell's workspace."""

    method: Method | int = Method.PRODUCT  # (an unknown number fails `problems`, as below)
    sweep_angle_rad: float = math.pi / 2
    probe_step_m: float = 0.005
    size_tolerance_px2: float = 1.0
    max_positions: int = 8
    stop_rule: StopRule | int = StopRule.NOISE_AWARE
    insert: bool = True
    insertion_drop_m: float = 0.0  # m, straight down from the alignment height when inserting
    view_margin_px: float = 10.0  # the hole stays this far inside the image during planned sweeps
    mask_margin_px: float = 6.0  # ... and this far from the peg's self-mask
    axis_margin_px: float = 8.0  # the axis image must be this far inside: the tracker's half window
    # Peg-tip box (min XYZ, max XYZ) in m that probes and steps stay inside; None = only the
    # robot's own refusals tell.
    workspace_m: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

    def problems(self, joint_limits_rad: tuple[float, float] = NO_LIMITS) -> list[str]:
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
        elif self.sweep_angle_rad > joint_limits_rad[1] - joint_limits_rad[0]:
            out.append(f'sweep_angle {math.degrees(self.sweep_angle_rad):.0f} deg exceeds the range of the '
                       f'final joint ({math.degrees(joint_limits_rad[1] - joint_limits_rad[0]):.0f} deg)')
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
        if self.method not in tuple(Method):
            out.append(f'method must be one of {[int(m) for m in Method]} (got {self.method})')
        return out


@dataclass(frozen=True)
class Feedback:
    position: int  # 1-based; 0 before the first position
    phase: Phase
    x: float  # m
    y: float  # m
    last_size_px2: float  # NaN before the first fit
    message: str = ''  # what the loop just decided (a probe reversed, a sweep cut short, ...)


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
    swept_rad: float = 0.0  # joint-6 turn covered by this position's sweep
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
    def swept_rad(self) -> float:
        """Total joint-6 turn over all sweeps (rad)."""
        return float(sum(row.swept_rad for row in self.positions))

    @property
    def success(self) -> bool:
        return self.outcome == Outcome.ALIGNED

    @property
    def final_size_px2(self) -> float:
        return self.positions[-1].size_px2 if self.positions else math.nan


@dataclass(frozen=True)
class Measurement:
    """The feature p (px) where the probes were made, and the image Jacobian they gave; `jacobian`
    is None when they gave none (`singular` says why, and `require` raises it)."""

    p: np.ndarray
    jacobian: ImageJacobian | None
    singular: str = ''

    def require(self) -> ImageJacobian:
        """J, or JacobianSingularError: a step needs one."""
        if self.jacobian is None:
            raise JacobianSingularError(self.singular)
        return self.jacobian


@dataclass(frozen=True)
class Step:
    """A translation of the peg tip from `base` by `motion` (m, X and Y), shortened to end inside
    the workspace when `clipped`."""

    base: Pose
    motion: np.ndarray
    clipped: bool = False


def first_sweep_direction(theta6: float, sweep: float, limits: tuple[float, float]) -> int:
    """+1 or -1: turn towards the middle of the joint range, so that both ends stay inside it."""
    low, high = limits
    middle = (low + high) / 2 if math.isfinite(low + high) else 0.0
    for direction in ((1, -1) if theta6 <= middle else (-1, 1)):
        if low <= theta6 + direction * sweep <= high:
            return direction
    raise InvalidGoal(f'a sweep of {math.degrees(sweep):.0f} deg from joint 6 at '
                      f'{math.degrees(theta6):.0f} deg leaves its range '
                      f'[{math.degrees(low):.0f}, {math.degrees(high):.0f}] deg either way')


class InsertionFailed(AlignmentFailure, outcome=Outcome.INSERTION_FAILED):
    """The insertion move was refused."""


class Procedure:
    """One goal's run: the moves and measurements both methods make, through the cancel check."""

    # Probe step signs tried in turn, in units of the probe step (times -1 when + would leave the
    # workspace): the paper's probes go + or, where the robot refuses, -.
    PROBE_TRIES: tuple[float, ...] = (1.0, -1.0)

    def __init__(self, robot: Robot, vision: Vision, settings: AlignmentSettings,
                 on_feedback: Callable[[Feedback], None] | None,
                 should_cancel: Callable[[], bool] | None) -> None:
        self.robot, self.vision, self.settings = robot, vision, settings
        self._on_feedback = on_feedback or (lambda _fb: None)
        self._should_cancel = should_cancel or (lambda: False)
        self.positions: list[PositionRow] = []
        self.probe_moves = 0
        self.pose: Pose | None = None
        self.position = 0
        self.condition = AlignmentCondition(StopRule.NOISE_AWARE)
        self.joint_limits_rad = NO_LIMITS

    # --- small helpers: every robot/vision call goes through the cancel check -----------------
    def _check_cancel(self) -> None:
        if self._should_cancel():
            raise Canceled('canceled by request')

    def _phase(self, phase: Phase, message: str = '') -> None:
        self._check_cancel()
        last = self.positions[-1].size_px2 if self.positions else math.nan
        pose = self.pose
        self._on_feedback(Feedback(self.position, phase, pose.x if pose else math.nan,
                                   pose.y if pose else math.nan, last, message))

    def _note(self, phase: Phase, message: str) -> None:
        """A decision the operator should hear of (a probe reversed, a sweep side cut short)."""
        self._phase(phase, message)

    def _move(self, x: float, y: float, z: float, theta6: float) -> Pose:
        self._check_cancel()
        self.pose = self.robot.move_to(float(x), float(y), float(z), float(theta6))
        return self.pose

    def _here(self) -> Pose:
        """The arm's pose as last reported (run() reads it before anything else)."""
        if self.pose is None:
            raise AlignmentFailure('the robot pose is not known yet')
        return self.pose

    def _feature(self) -> np.ndarray:
        self._check_cancel()
        return np.asarray(self.vision.feature(), dtype=float)

    # --- the goal ------------------------------------------------------------------------------
    def run(self, feature_u: float, feature_v: float) -> AlignmentResult:
        try:
            limits = self.robot.joint_limits()
            self.joint_limits_rad = NO_LIMITS if limits is None else (float(limits[0]), float(limits[1]))
            problems = self.settings.problems(self.joint_limits_rad)
            if problems:
                raise InvalidGoal('; '.join(problems))
            self.condition = AlignmentCondition(StopRule(self.settings.stop_rule),
                                                self.settings.size_tolerance_px2)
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
        """The method's loop over positions: (ALIGNED or NOT_CONVERGED, what it found)."""
        raise NotImplementedError

    def _insert(self) -> str:
        pose = self._here()
        try:
            self._move(pose.x, pose.y, pose.z - self.settings.insertion_drop_m, pose.theta6)
        except RobotRefused as refused:
            raise InsertionFailed(f'insertion move refused: {refused}') from refused
        return f'; inserted {self.settings.insertion_drop_m * 1e3:.1f} mm straight down'

    # --- one position's parts --------------------------------------------------------------------
    def _finish_sweep(self, row: PositionRow) -> Sweep:
        self._phase(Phase.FITTING)
        row.sweep = sweep = self.vision.stop_sweep()
        fit = sweep.fit
        row.size_px2, row.area_px2, row.rms_px = fit.size_px2, fit.area_px2, fit.rms_px
        row.center_u, row.center_v = fit.c, fit.f
        return sweep

    def _probe_at(self, row: PositionRow, base: Pose) -> Measurement:
        """Probe at `base`, recorded in the row."""
        self._phase(Phase.PROBING)
        measured = self._probe(base)
        row.feature_u, row.feature_v = float(measured.p[0]), float(measured.p[1])
        if measured.jacobian is not None:
            row.jacobian = measured.jacobian.row_major()
        return measured

    def _before_probes(self) -> None:
        """Called as the probes begin (a method that learns J from its moves forgets the last one)."""

    def _probe(self, base: Pose) -> Measurement:
        """Probe dX and dY from `base` and back.

        Each probe goes the + way unless that would leave the workspace (as known, or as the
        robot answers); then the - way, and on through PROBE_TRIES where a probe hides the
        feature (behind the peg's tip, next to which the aligned hole sits)."""
        d = self.settings.probe_step_m
        self._before_probes()
        at_base = [self._feature()]
        probed, signed = [], []
        for axis in (0, 1):
            name = 'XY'[axis]
            first = -1.0 if self._outside_workspace(base, axis, d) else 1.0
            if first < 0:
                self._note(Phase.PROBING, f'probe -{name}: +{name} would leave the workspace')
            tries = [first * share for share in self.PROBE_TRIES]
            for k, step in enumerate(tries):
                offset = np.zeros(2)
                offset[axis] = step * d
                try:
                    self._move(base.x + offset[0], base.y + offset[1], base.z, base.theta6)
                    self.probe_moves += 1
                    probed.append(self._feature())
                    break
                except OutsideWorkspace as refused:
                    if k + 1 == len(tries) or abs(tries[k + 1]) != abs(step):
                        raise  # both ways refused
                    why = f'the robot refused {"-+"[step > 0]}{name} ({refused})'
                except FeatureOccluded as hidden:
                    if k + 1 == len(tries):
                        raise
                    why = f'the feature was hidden there ({hidden})'
                    self._move(base.x, base.y, base.z, base.theta6)
                nxt = tries[k + 1]
                self._note(Phase.PROBING, f'probe {"-+"[nxt > 0]}{name} of {abs(nxt) * d * 1e3:.2g} mm '
                                          f'instead: {why}')
            signed.append(step * d)
            self._move(base.x, base.y, base.z, base.theta6)
            try:
                at_base.append(self._feature())  # also lets frames from the probe pose drain away
            except FeatureOccluded as hidden:
                # Beside the peg's image (whose mask the probe may just have taught the tracker)
                # the hole can show hidden back at the base: the base as measured before stands.
                self._note(Phase.PROBING, f'the feature is hidden back at the probes\' base ({hidden}): '
                                          f'J is measured against the base as seen before')
                at_base.append(at_base[-1])
        p = np.mean(at_base, axis=0)
        # Each probe against the base measurement just before it: slow drift cancels.
        du1, du2 = probed[0] - at_base[0], probed[1] - at_base[1]
        try:
            return Measurement(p, ImageJacobian.from_probes(du1, du2, signed[0], signed[1]))
        except JacobianSingularError as singular:
            return Measurement(p, None, str(singular))

    def _outside_workspace(self, base: Pose, axis: int, d: float) -> bool:
        box = self.settings.workspace_m
        return box is not None and (base.x, base.y)[axis] + d > box[1][axis]

    def _inside_workspace(self, base: Pose, motion: np.ndarray) -> Step:
        """The step, shortened along its own direction to end inside the workspace."""
        box = self.settings.workspace_m
        if box is None:
            return Step(base, motion)
        scale = 1.0
        for axis in (0, 1):
            here, lo, hi = (base.x, base.y)[axis], box[0][axis], box[1][axis]
            end = here + motion[axis]
            if end > hi and motion[axis] > 0:
                scale = min(scale, max(hi - here, 0.0) / motion[axis])
            elif end < lo and motion[axis] < 0:
                scale = min(scale, max(here - lo, 0.0) / -motion[axis])
        if scale >= 1.0:
            return Step(base, motion)
        clipped = motion * scale
        self._note(Phase.STEPPING, f'step ({motion[0] * 1e3:.1f}, {motion[1] * 1e3:.1f}) mm would leave the '
                                   f'workspace: clipped to ({clipped[0] * 1e3:.1f}, '
                                   f'{clipped[1] * 1e3:.1f}) mm; going on from there')
        return Step(base, clipped, clipped=True)

    def _take(self, step: Step, theta6: float | None = None) -> Pose:
        """Make the translation, joint 6 at `theta6` (None: where it is now)."""
        return self._move(step.base.x + step.motion[0], step.base.y + step.motion[1], step.base.z,
                          self._here().theta6 if theta6 is None else theta6)

    def _check_axis_in_view(self, axis: AxisImage) -> None:
        """The point under the peg must be where the tracker can follow the hole to."""
        width, height = self.vision.image_size()
        margin = self.settings.axis_margin_px
        inside = min(axis.u, width - 1 - axis.u, axis.v, height - 1 - axis.v)
        if not (math.isfinite(inside) and inside >= margin):
            where = 'outside' if not inside >= 0 else f'{inside:.0f} px from the border of'
            raise AxisNotVisible(
                f'the axis image (the point under the peg, from the first sweep) is at ({axis.u:.0f}, '
                f'{axis.v:.0f}) px, {where} the {width}x{height} image (at least {margin:g} px inside is '
                f'needed): the camera mount cannot see where the peg will go; re-mount or tilt the camera '
                f'so that the point under the peg is in view')

    @staticmethod
    def _aligned_message(position: int, reason: str, motion: np.ndarray, closed: str = '') -> str:
        return (f'aligned at position {position}: {reason}; last step ({motion[0] * 1e3:.3f}, '
                f'{motion[1] * 1e3:.3f}) mm applied{closed}')
