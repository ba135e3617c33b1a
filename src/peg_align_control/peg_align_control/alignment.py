"""The alignment loop of Yoshimi and Allen 1995 (docs/design.md section 1), as a plain procedure.

Per position, at the base point (X, Y) and fixed Z, the paper's loop (`planned_sweeps` off):

    sweep joint 6 by half the sweep angle (the fitter collecting (theta6, u, v) samples)
    freeze, pause the collection, measure p, probe +dX and back, probe +dY and back
    resume, finish the sweep, fit the image-ellipse
    test the alignment condition; if not aligned, step by J^-1((C, F) - p) and go on

Departures from the paper, on by default:
- `projective_centre`: for a large ellipse the step aims at the projective estimate of the
  axis image instead of (C, F) (axis_image.py), which removes the perspective bias of the
  first, ~100 mm steps; `max_step_corrections` closes the loop on a step that missed (with a
  kept J, `kept_max_corrections` small moves to `kept_step_tolerance_px`, the last step too).
- `planned_sweeps`: the operating envelope. The probes are made at the sweep's start angle,
  where the feature is known to be in view; the sweep is planned chunk by chunk to keep the
  hole inside the image and clear of the peg's image (sweep_plan.py), turning the other way
  from the start when one side is blocked. The first sweep's axis image must lie inside the
  image, or the goal ends AXIS_NOT_VISIBLE: the camera cannot see where the peg will go. A
  sweep the image border cuts to less than a third of the sweep angle judges nothing: the
  step then only brings the hole further inside the image, and the next position sweeps
  again (the first long enough sweep is the one judged).
- `kept_jacobian`: J is probed once and kept for the goal (image_jacobian.KeptJacobian): carried
  to other angles of joint 6 by the turn the first sweep shows, and corrected by Broyden's rule
  from every step and correction the robot makes. A move that lands further from where J
  predicted than `REPROBE_SHARE` of its predicted motion (plus the tracking noise) has J probed
  afresh where it landed; so does a position whose angle J cannot be carried to (the sense not
  yet shown). Positions after the first then start their sweep without probes.
- `adaptive_sweeps` (off by default): a sweep whose ellipse is clearly not aligned ends as soon as its step's
  target has converged (adaptive_sweep.py); every other sweep, the last above all, runs the
  goal's sweep angle.
- Always: a probe whose target lies outside the robot's workspace (known from the settings, or
  from the robot's refusal) is made in the opposite direction, and a step that would leave the
  workspace is clipped to it; the feedback says so.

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

from peg_align_control import adaptive_sweep
from peg_align_control.alignment_condition import AlignmentCondition, StopRule
from peg_align_control.axis_image import AxisImage, axis_image
from peg_align_control.clear_aim import ClearAim, PegImage, aim, reachable_target
from peg_align_control.image_jacobian import (
    MIN_LEARNING_MOTION_PX,
    SAME_ANGLE_RAD,
    ImageJacobian,
    JacobianSingularError,
    KeptJacobian,
    turn_sense,
)
from peg_align_control.protocols import (
    AlignmentFailure,
    AxisNotVisible,
    Canceled,
    FeatureLost,
    FeatureOccluded,
    FitFailed,
    InvalidGoal,
    Outcome,
    OutsideWorkspace,
    Phase,
    Pose,
    Robot,
    RobotRefused,
    Sweep,
    Vision,
)
from peg_align_control.sweep_plan import Look, SweepLimits, in_view, next_chunk

THETA6_LIMIT_RAD = math.radians(266.0)  # Puma 560 joint 6 (docs/design.md section 4)
BACK_OFF_FRACTIONS = (0.1, 0.2, 0.35, 0.5)  # of a step that ended with the hole hidden
# A sweep shorter than this share of the goal's sweep angle does not locate the axis image (a
# fit over a few degrees of a large ellipse can put its centre anywhere): no verdict on the
# mount from it, and when the border cut it short, the next step only brings the hole further
# inside the image, this share of the image's smaller side from every border.
LOCATING_ARC_SHARE = 1 / 3
RECENTRE_MARGIN_SHARE = 0.25
MAX_RECENTRES = 2  # then the sweep is judged as it is (the workspace may keep the hole at the border)
RECENTRE_PEG_CLEARANCE_PX = 20.0  # a hole the peg's image kept from sweeping is stepped this clear of it
CLEAR_OF_PEG = 'clear of peg'  # the target model of that step (not an axis image)
# A step or correction that lands further than this share of its predicted image motion from
# where the kept J predicted shows J wrong (a knocked camera, a far start's perspective): probe.
REPROBE_SHARE = 0.5
# ... beyond this many times the tracking noise (the last fit's rms), which J cannot predict;
# and J learns only from a motion of this many times that noise or more.
REPROBE_NOISE_FACTOR = 3.0
LEARNING_NOISE_FACTOR = 10.0
# The turn sense is learned from a sweep that locates the axis image, whose ellipse is this many
# times the tracking noise (and this many px) in radius: a noise-sized ellipse turns at random.
SENSE_NOISE_FACTOR = 20.0
SENSE_MIN_RADIUS_PX = 5.0
SAME_Z_M = 1e-5
LAST_STEP_TOLERANCE_M = 0.02e-3  # with a kept J the last step is corrected to this, on the table
# A move that leaves the feature at least this much (px) further from its target than it has been
# is undone: the last step's tolerance can be hundredths of a pixel, under the measurement noise.
MIN_WORSE_PX = 0.5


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
    # ... and with a kept J, where a correction costs one small move and no probes, while it is
    # more than this from it (the next sweep is then the last, see adaptive_sweep.REACH_SHARE).
    kept_step_tolerance_px: float = 0.3
    kept_max_corrections: int = 5  # ... at most this many times (each one small move; 0 = none)
    # Probes at the sweep's start, sweeps planned to stay in view, the axis image checked
    # (module docstring); False = the paper's mid-sweep probes and fixed quarter turns.
    planned_sweeps: bool = True
    # With planned sweeps: J probed once and kept up to date, and sweeps that end when their
    # step has what it needs (module docstring); False = probes at every position / the full
    # sweep angle.
    kept_jacobian: bool = True
    adaptive_sweeps: bool = False  # off by default: see the README of peg_align_control
    view_margin_px: float = 10.0  # the hole stays this far inside the image during planned sweeps
    mask_margin_px: float = 6.0  # ... and this far from the peg's self-mask
    axis_margin_px: float = 8.0  # the axis image must be this far inside: the tracker's half window
    # Peg-tip box (min XYZ, max XYZ) in m that probes and steps stay inside; None = only the
    # robot's own refusals tell.
    workspace_m: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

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
                 on_feedback: Callable[[Feedback], None] | None,
                 should_cancel: Callable[[], bool] | None) -> None:
        self.robot, self.vision, self.settings = robot, vision, settings
        self._on_feedback = on_feedback or (lambda _fb: None)
        self._should_cancel = should_cancel or (lambda: False)
        self.positions: list[PositionRow] = []
        self.probe_moves = 0
        self.pose: Pose | None = None
        self.position = 0
        self.kept: KeptJacobian | None = None  # with settings.kept_jacobian
        self._reprobe = False  # the kept J failed its check: probe at the next chance
        self._last_move: tuple[Pose, np.ndarray] | None = None  # pose and feature before a step
        self._undone = ''  # what the last step's corrections undid, if anything
        self._noise_px = 0.0  # the last fit's rms: the tracking noise, once a sweep has shown it
        self._running_fits = True  # the fitter answers FIT (adaptive sweeps)
        self._aim_rule = ClearAim(border_margin_px=settings.view_margin_px)

    # --- small helpers: every robot/vision call goes through the cancel check -----------------
    def _check_cancel(self):
        if self._should_cancel():
            raise Canceled('canceled by request')

    def _phase(self, phase: Phase, message: str = ''):
        self._check_cancel()
        last = self.positions[-1].size_px2 if self.positions else math.nan
        pose = self.pose
        self._on_feedback(Feedback(self.position, phase, pose.x if pose else math.nan,
                                   pose.y if pose else math.nan, last, message))

    def _note(self, phase: Phase, message: str):
        """A decision the operator should hear of (a probe reversed, a sweep side cut short)."""
        self._phase(phase, message)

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
        axis_checked, recentres, last = False, 0, 'no position was fitted'
        for self.position in range(1, s.max_positions + 1):
            base = self.pose
            row = PositionRow(self.position, base.x, base.y)
            self.positions.append(row)
            if s.planned_sweeps:
                jacobian, p = self._jacobian_here(row, base)
                try:
                    direction = self._planned_sweep(row, base, direction)
                except FitFailed as refused:
                    # The border or the peg's image cut the sweep to a few degrees, too few for
                    # any fit: step the hole further inside, or clear of the peg's image.
                    recentre = None if axis_checked else self._recentre_after_no_fit(row, p, recentres)
                    if recentre is None or isinstance(jacobian, JacobianSingularError):
                        raise
                    self._recentre(row, base, jacobian, p, recentre, f'{refused}')
                    recentres += 1
                    last = f'position {self.position} stepped the hole inside the image'
                    continue
            else:
                theta_b = theta_a + direction * s.sweep_angle_rad
                jacobian, p = self._sweep_and_probe(row, base, theta_a, theta_b)
            theta_b = self.pose.theta6
            fit = row.sweep.fit
            if math.isfinite(fit.rms_px):
                self._noise_px = float(fit.rms_px)
            self._learn_turn_sense(row, jacobian)
            projective = axis_image(row.sweep)
            target = projective if s.projective_centre else AxisImage(fit.c, fit.f, 'affine')
            if not axis_checked:
                recentre = self._recentre_target(row, p, recentres)
                if recentre is not None and not isinstance(jacobian, JacobianSingularError):
                    # Judged neither for the mount nor for alignment: the arc is too short.
                    self._recentre(row, base, jacobian, p, recentre, 'the hole near the image border')
                    recentres += 1
                    last = f'position {self.position} stepped the hole inside the image'
                    continue
                self._check_axis_in_view(projective)
                axis_checked = True
            verdict = self.condition.check(fit.size_px2, fit.size_noise_px2, fit.size_sigma_px2,
                                           row.swept_rad / s.sweep_angle_rad)
            last = verdict.reason
            if verdict.aligned and not verdict.apply_last_step:
                return Outcome.ALIGNED, f'aligned at position {self.position}: {verdict.reason}'
            if isinstance(jacobian, JacobianSingularError):
                raise jacobian
            step = self._step(row, base, jacobian, p, target, last_step=verdict.aligned)
            if verdict.aligned:
                closed = f', then {row.corrections} correction(s) onto its target' if row.corrections else ''
                closed += f'; {self._undone}' if self._undone else ''
                return Outcome.ALIGNED, (f'aligned at position {self.position}: {verdict.reason}; '
                                         f'last step ({step[0] * 1e3:.3f}, {step[1] * 1e3:.3f}) mm applied'
                                         f'{closed}')
            theta_a, direction = theta_b, -direction
        return Outcome.NOT_CONVERGED, f'not aligned within {s.max_positions} positions: last {last}'

    def _step(self, row: PositionRow, base: Pose, jacobian: ImageJacobian, p: np.ndarray, target: AxisImage,
              last_step: bool = False, recentre: bool = False) -> np.ndarray:
        """Step the feature from p to the target (shortened to stay in the workspace); unless it
        is the last step, back off if the hole ends hidden, then close the loop on the target.
        Where the hole is lost all the same, take the step once more (`_retrace`)."""
        row.target_u, row.target_v, row.target_model = target.u, target.v, target.model
        goal = np.array([target.u, target.v])
        if not last_step:  # only the last step may put the hole where the peg's image hides it
            goal = self._reachable(goal)
        step, clipped = self._inside_workspace(base, jacobian.step_to(self._aimed(goal, p, not last_step), p))
        self._phase(Phase.STEPPING)
        start = None  # (pose, px) where the step begins, measured just now (with a kept J)
        if self.kept is not None:
            self._last_move = start = self._before_move()  # the step teaches J where it lands
        began = self._step_start(row, base, p, goal)
        self._undone = ''
        self._move(base.x + step[0], base.y + step[1], base.z, self.pose.theta6)
        # a recentred hole need only be further inside: the looser tolerance
        tolerance_px = self.settings.step_tolerance_px if recentre else None
        if not last_step:
            try:
                self._land(row, base, step, clipped, goal, tolerance_px, began)
            except (FeatureLost, FeatureOccluded) as hidden:
                if start is None or not self.settings.planned_sweeps:
                    raise
                step, clipped = self._retrace(start, goal, hidden)
                self._land(row, start[0], step, clipped, goal, tolerance_px, began)
        elif not clipped and self.kept is not None:
            # The last step too: the hole should now image at the axis image, known to the last
            # sweep's accuracy; J's error over the step (~10% of it) would add to that. With the
            # kept J only (no probe at the aligned pose). Where the aligned hole sits against the
            # peg's tip it may show hidden, or a correction be refused: the step stands then.
            try:
                self._correct_step(row, goal, self._last_step_tolerance_px(row), probe=False, began=began,
                                   clear=False)
            except (FeatureLost, RobotRefused) as failed:
                self._note(Phase.STEPPING, f'the last step is not corrected: {failed}')
        row.step_x, row.step_y = self.pose.x - base.x, self.pose.y - base.y
        return step

    def _step_start(self, row: PositionRow, base: Pose, p: np.ndarray, goal: np.ndarray):
        """(px from the goal, pose, slack) where a step begins, for its corrections to come back
        to if they only make it worse: as measured just now at this angle (with a kept J), or
        else p, measured at the sweep's other end, which the sweep moves by up to the ellipse's
        diameter (None when no fit tells it)."""
        if self._last_move is not None:
            pose, here = self._last_move
            return float(np.hypot(*(goal - here))), pose, 0.0
        if not math.isfinite(row.size_px2):
            return None
        return (float(np.hypot(*(goal - p))), Pose(base.x, base.y, base.z, self.pose.theta6),
                2 * adaptive_sweep.radius_px(row.size_px2))

    def _last_step_tolerance_px(self, row: PositionRow) -> float:
        """How near the axis image the last step must put the feature: the last sweep's need
        on the table (through J), or the tracking noise when that is larger."""
        here = self._kept_here()
        gain = float(np.linalg.svd(here.matrix, compute_uv=False)[-1]) if here is not None else 0.0
        noise = row.rms_px if math.isfinite(row.rms_px) else 0.0
        return max(LAST_STEP_TOLERANCE_M * gain, noise)

    def _recentre(self, row: PositionRow, base: Pose, jacobian: ImageJacobian, p: np.ndarray,
                  target: AxisImage, why: str) -> None:
        where = "clear of the peg's image" if target.model == CLEAR_OF_PEG else 'further inside the image'
        self._note(Phase.STEPPING, f'the sweep turned only {math.degrees(row.swept_rad):.0f} deg ({why}): '
                                   f'stepping the hole to ({target.u:.0f}, {target.v:.0f}) px, {where}, '
                                   f'to sweep again there')
        self._step(row, base, jacobian, p, target, recentre=True)

    def _sweep_and_probe(self, row: PositionRow, base: Pose, theta_a: float, theta_b: float):
        """The paper's position: one sweep from theta_a to theta_b, frozen mid-way for the probes.

        Returns (J or the JacobianSingularError, p): the error is raised only when a step is
        needed, so a position already aligned under the paper's rule never fails on it.
        """
        theta_mid = (theta_a + theta_b) / 2
        self._phase(Phase.SWEEPING)
        row.sweep_id = self.vision.start_sweep()
        self._move(base.x, base.y, base.z, theta_mid)
        self.vision.pause_sweep()
        jacobian, p = self._probe_at(row, Pose(base.x, base.y, base.z, theta_mid))
        self.vision.resume_sweep()
        self._phase(Phase.SWEEPING)
        self._move(base.x, base.y, base.z, theta_b)
        self._finish_sweep(row)
        row.swept_rad = abs(theta_b - theta_a)
        return jacobian, p

    def _finish_sweep(self, row: PositionRow):
        self._phase(Phase.FITTING)
        row.sweep = self.vision.stop_sweep()
        fit = row.sweep.fit
        row.size_px2, row.area_px2, row.rms_px = fit.size_px2, fit.area_px2, fit.rms_px
        row.center_u, row.center_v = fit.c, fit.f

    # --- the kept Jacobian (settings.kept_jacobian) ------------------------------------------------
    def _keep(self, jacobian: ImageJacobian, theta6: float):
        """Keep a freshly probed J (with the turn sense already learned, if the probe bears it out)."""
        if self.settings.kept_jacobian and self.settings.planned_sweeps:
            self.kept = (self.kept.reprobed(jacobian, theta6) if self.kept is not None
                         else KeptJacobian(jacobian, theta6))
            self._reprobe = False

    def _learn_turn_sense(self, row: PositionRow, jacobian):
        """The mount's turn sense from this position's sweep, once, if it can show it: long
        enough to locate the axis image, and large against the tracking noise."""
        if self.kept is None or self.kept.sense != 0 or isinstance(jacobian, JacobianSingularError):
            return
        fit = row.sweep.fit
        radius = adaptive_sweep.radius_px(fit.size_px2)
        if (row.swept_rad >= LOCATING_ARC_SHARE * self.settings.sweep_angle_rad
                and radius >= max(SENSE_MIN_RADIUS_PX, SENSE_NOISE_FACTOR * self._noise_px)):
            self.kept.sense = turn_sense((fit.a, fit.b, fit.d, fit.e), jacobian)

    def _probe_afresh(self, base: Pose) -> tuple[ImageJacobian, np.ndarray]:
        """J and p probed at base, and kept; JacobianSingularError ends the goal."""
        self._phase(Phase.PROBING)
        jacobian, p = self._probe(base)
        if isinstance(jacobian, JacobianSingularError):
            raise jacobian
        self._keep(jacobian, base.theta6)
        return jacobian, p

    def _kept_here(self) -> ImageJacobian | None:
        """The kept J at the arm's angle of joint 6, or None: probe (none kept, or it failed)."""
        if self.kept is None or self._reprobe:
            return None
        return self.kept.at(self.pose.theta6)

    def _before_move(self) -> tuple[Pose, np.ndarray] | None:
        """(pose, feature) before a translation, for J to learn from; None when the feature is
        hidden just now (nothing learned, the goal goes on)."""
        try:
            return self.pose, self._measure()
        except FeatureOccluded:
            return None

    def _measure(self) -> np.ndarray:
        """The feature here; with a kept J, also what the last translation teaches it."""
        p = self._feature()
        last, self._last_move = self._last_move, None
        if self.kept is None or last is None:
            return p
        before, p0 = last
        if abs(before.theta6 - self.pose.theta6) > SAME_ANGLE_RAD or abs(before.z - self.pose.z) > SAME_Z_M:
            return p  # joint 6 turned (or Z changed) since: the motion is not a translation's
        step = np.array([self.pose.x - before.x, self.pose.y - before.y])
        here = self.kept.at(self.pose.theta6)
        predicted = float(np.hypot(*(here.matrix @ step))) if here is not None else 0.0
        miss = self.kept.learn(self.pose.theta6, step, p - p0,
                               max(MIN_LEARNING_MOTION_PX, LEARNING_NOISE_FACTOR * self._noise_px))
        if miss is not None and miss > REPROBE_SHARE * predicted + REPROBE_NOISE_FACTOR * self._noise_px:
            self._reprobe = True
            self._note(Phase.STEPPING, f'the feature landed {miss:.1f} px from where J predicted '
                                       f'(of {predicted:.1f} px): probing J afresh')
        return p

    def _jacobian_here(self, row: PositionRow, base: Pose):
        """J and p at the start of a planned sweep: the kept J if there is one that holds here,
        else probed (and kept)."""
        if self._kept_here() is not None:
            p = self._measure()  # also learns from the last correction
            jacobian = self._kept_here()
            if jacobian is not None:
                row.feature_u, row.feature_v = float(p[0]), float(p[1])
                row.jacobian = jacobian.row_major()
                return jacobian, p
        jacobian, p = self._probe_at(row, base)
        if not isinstance(jacobian, JacobianSingularError):
            self._keep(jacobian, base.theta6)
        return jacobian, p

    def _probe_at(self, row: PositionRow, base: Pose):
        """Probe at `base` (J or the JacobianSingularError, p), recorded in the row."""
        self._phase(Phase.PROBING)
        jacobian, p = self._probe(base)
        row.feature_u, row.feature_v = float(p[0]), float(p[1])
        if not isinstance(jacobian, JacobianSingularError):
            row.jacobian = jacobian.row_major()
        return jacobian, p

    def _planned_sweep(self, row: PositionRow, base: Pose, direction: int) -> int:
        """A sweep of up to the sweep angle from the base pose's theta6, planned chunk by chunk
        (sweep_plan.py): first in `direction`, then, if that side was cut short, on the other side
        of the start angle. With adaptive sweeps it ends as soon as the running fit has what its
        step needs (adaptive_sweep.py).
        Returns the direction of the last side turned."""
        s = self.settings
        width, height = self.vision.image_size()
        limits = SweepLimits(width, height, border_margin_px=s.view_margin_px,
                             mask_margin_px=s.mask_margin_px)
        low, high = s.theta6_limits_rad
        self._phase(Phase.SWEEPING)
        row.sweep_id = self.vision.start_sweep()
        start = self._look()
        turned, last_direction, enough = 0.0, direction, ''
        judge = adaptive_sweep.SweepJudge(self.condition, LOCATING_ARC_SHARE * s.sweep_angle_rad)
        for side in (direction, -direction):
            if turned >= s.sweep_angle_rad - math.radians(0.1):
                break
            if side != direction:
                if turned > 0:  # back to the start angle, not collecting the same arc twice
                    self.vision.pause_sweep()
                    self._move(base.x, base.y, base.z, base.theta6)
                    self.vision.resume_sweep()
            looks, arc = [start], 0.0
            while True:
                chunk = next_chunk(looks, s.sweep_angle_rad - turned - arc, limits)
                theta = base.theta6 + side * (arc + chunk.turn_rad)
                reason = chunk.reason
                if chunk.turn_rad > 0 and not low <= theta <= high:
                    reason = 'joint 6 would pass its limit'
                if chunk.turn_rad <= 0 or reason:
                    break
                self._move(base.x, base.y, base.z, theta)
                arc += chunk.turn_rad
                looks.append(self._look())
                if s.adaptive_sweeps:
                    enough = self._sweep_enough(judge, turned + arc)
                    if enough:
                        break
            clear = [look for look in looks if in_view(look, limits)] or looks[:1]
            if clear[-1] is not looks[-1]:  # back to where the hole was last clear: steps start there
                self._move(base.x, base.y, base.z, clear[-1].theta)
                arc = abs(clear[-1].theta - base.theta6)
                self._see_again(clear[-1])
            if arc > 0:
                turned, last_direction = turned + arc, side
            if reason:
                sign = '+' if side > 0 else '-'
                self._note(Phase.SWEEPING, f'sweep side {sign}theta6 stopped after '
                                           f'{math.degrees(arc):.0f} deg: {reason}')
            if enough:
                self._note(Phase.SWEEPING, f'sweep ended after {math.degrees(turned):.0f} deg: {enough}')
                break
        row.swept_rad = turned
        self._finish_sweep(row)
        return last_direction

    def _sweep_enough(self, judge: adaptive_sweep.SweepJudge, arc: float) -> str:
        """Why the sweep so far suffices for its step ('' while not). A fitter that refuses
        running fits (one older than them, or restarted) leaves the sweeps whole, and says so."""
        if not (self._running_fits and judge.wants_fit(arc)):
            return ''
        self._check_cancel()
        try:
            return judge.enough(self.vision.fit_so_far(), arc)
        except FitFailed as failed:
            if 'refused' in str(failed):
                self._running_fits = False
                self._note(Phase.SWEEPING, f'sweeps run their whole angle in this goal: {failed}')
            return ''  # (else too few samples yet)

    def _see_again(self, look: Look):
        """Back at an angle where the sweep saw the hole clear, the hole is where it was then (a
        turn of joint 6 is repeatable). A tracker that still holds it hidden (its prediction went
        on behind the peg's image, and the hole is not found there) would give it up after its
        occlusion limit: select it again where it was seen."""
        view = self.vision.peek()
        if view.state == 'tracking':
            return
        where = f'the hole is reported {view.state} back where the sweep last saw it clear'
        try:
            self.vision.select(look.u, look.v)
        except FeatureLost as failed:
            # Detection lists no hole that touches the peg's self-mask, where a hole beside the
            # peg's image can be. The tracker still holds the track: at rest, it may find the
            # hole again itself; if not, the goal goes on with the hole hidden there.
            if self.vision.peek().state != 'occluded':
                raise
            try:
                self._feature()
                found = 'the tracker found it again at rest'
            except FeatureOccluded:
                found = 'the tracker still holds it hidden'
            self._note(Phase.SWEEPING, f'{where}, and it could not be selected again there ({failed}): '
                                       f'{found}')
            return
        self._note(Phase.SWEEPING, f'{where}: selected again at ({look.u:.1f}, {look.v:.1f}) px')

    def _look(self) -> Look:
        view = self.vision.peek()
        if view.state == 'lost':
            raise FeatureLost(f'feature lost: {view.message or "the tracker reports LOST"}')
        return Look(self.pose.theta6, view.u, view.v, view.mask_clearance_px, view.state == 'occluded')

    def _recentre_target(self, row: PositionRow, p: np.ndarray, recentres: int) -> AxisImage | None:
        """Where to step a hole whose sweep the border cut short (the point nearest it that is
        RECENTRE_MARGIN_SHARE of the image inside every border), or None: the sweep was long
        enough, the hole is not near the border, or MAX_RECENTRES were made already."""
        s = self.settings
        if (not s.planned_sweeps or recentres >= MAX_RECENTRES
                or row.swept_rad >= LOCATING_ARC_SHARE * s.sweep_angle_rad):
            return None
        width, height = self.vision.image_size()
        margin = RECENTRE_MARGIN_SHARE * min(width, height)
        u = min(max(float(p[0]), margin), width - 1 - margin)
        v = min(max(float(p[1]), margin), height - 1 - margin)
        if math.hypot(u - p[0], v - p[1]) < 1.0:
            return None
        return AxisImage(u, v, 'recentre')

    def _recentre_after_no_fit(self, row: PositionRow, p: np.ndarray, recentres: int) -> AxisImage | None:
        """Where to step a hole whose sweep could not turn far enough for a fit: clear of the
        peg's image when the tracker holds the hole hidden there (a step further inside the
        image could carry it behind the peg), else further inside the image."""
        border, peg = self._recentre_target(row, p, recentres), self._clear_of_peg_target(p, recentres)
        if self.vision.peek().state == 'occluded':
            return peg or border
        return border or peg

    def _clear_of_peg_target(self, p: np.ndarray, recentres: int) -> AxisImage | None:
        """Where to step a hole that starts so close to the peg's image that no sweep side could
        turn (the tracker reports it hidden there): the nearest point RECENTRE_PEG_CLEARANCE_PX
        clear of the peg's image and inside the image, or None (no mask, none found within
        reach, or MAX_RECENTRES made already)."""
        peg = self._peg_image()
        if recentres >= MAX_RECENTRES or peg is None or peg.empty:
            return None
        clear = peg.nearest_clear(p, RECENTRE_PEG_CLEARANCE_PX, self.settings.view_margin_px,
                                  self._aim_rule.max_shift_px)
        if clear is None or math.hypot(*(clear - p)) < 1.0:
            return None
        return AxisImage(float(clear[0]), float(clear[1]), CLEAR_OF_PEG)

    def _check_axis_in_view(self, axis: AxisImage):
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

    def _probe(self, base: Pose):
        """Probe dX and dY from `base` and back: (J or the JacobianSingularError, p).

        Each probe goes the + way unless that would leave the workspace (as known, or as the
        robot answers); then the - way. With planned sweeps, a probe that hides the feature
        (behind the peg's tip, next to which the aligned hole sits) is tried the other way,
        then at half and a quarter of the step (J is linear; 1 px of motion is enough)."""
        d = self.settings.probe_step_m
        self._last_move = None  # the probes measure J afresh
        at_base = [self._feature()]
        probed, signed = [], []
        for axis in (0, 1):
            name = 'XY'[axis]
            first = -1.0 if self._outside_workspace(base, axis, d) else 1.0
            if first < 0:
                self._note(Phase.PROBING, f'probe -{name}: +{name} would leave the workspace')
            tries = [first, -first]
            if self.settings.planned_sweeps:
                tries += [first / 2, -first / 2, first / 4, -first / 4]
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
            return ImageJacobian.from_probes(du1, du2, signed[0], signed[1]), p
        except JacobianSingularError as singular:
            return singular, p

    def _outside_workspace(self, base: Pose, axis: int, d: float) -> bool:
        box = self.settings.workspace_m
        return box is not None and (base.x, base.y)[axis] + d > box[1][axis]

    def _inside_workspace(self, base: Pose, step: np.ndarray) -> tuple[np.ndarray, bool]:
        """The step, shortened along its own direction to end inside the workspace; clipped?"""
        box = self.settings.workspace_m
        if box is None:
            return step, False
        scale = 1.0
        for axis in (0, 1):
            here, lo, hi = (base.x, base.y)[axis], box[0][axis], box[1][axis]
            end = here + step[axis]
            if end > hi and step[axis] > 0:
                scale = min(scale, max(hi - here, 0.0) / step[axis])
            elif end < lo and step[axis] < 0:
                scale = min(scale, max(here - lo, 0.0) / -step[axis])
        if scale >= 1.0:
            return step, False
        clipped = step * scale
        self._note(Phase.STEPPING, f'step ({step[0] * 1e3:.1f}, {step[1] * 1e3:.1f}) mm would leave the '
                                   f'workspace: clipped to ({clipped[0] * 1e3:.1f}, '
                                   f'{clipped[1] * 1e3:.1f}) mm; going on from there')
        return clipped, True

    def _land(self, row: PositionRow, base: Pose, step: np.ndarray, clipped: bool, goal: np.ndarray,
              tolerance_px: float | None, began):
        """After a step from base: back off while the hole is hidden, then (unless the workspace
        clipped the step) close the loop on the goal."""
        if self.settings.planned_sweeps:
            self._back_off_until_seen(base, step)
        if not clipped:
            self._correct_step(row, goal, tolerance_px, began=began)

    def _retrace(self, start: tuple[Pose, np.ndarray], goal: np.ndarray,
                 hidden: Exception) -> tuple[np.ndarray, bool]:
        """The hole was lost after a step: behind the peg's image where a step far off J's
        prediction ended, and still hidden when backed off. The tracker no longer knows where it
        is, but this loop does: go back to where the step began, where the hole was seen at
        `start`'s pixel, select it there again, probe J afresh (the one that mispredicted the
        step is not to be trusted), and step again. Returns the new step and whether the
        workspace clipped it."""
        pose, seen = start
        self._note(Phase.STEPPING, f'{hidden}: back to where the step began, the hole selected again at '
                                   f'({seen[0]:.1f}, {seen[1]:.1f}) px, and J probed afresh there')
        self._move(pose.x, pose.y, pose.z, pose.theta6)
        self.vision.peek()  # a frame from after the move: the select must not see the arm on its way
        try:
            self.vision.select(float(seen[0]), float(seen[1]))
        except FeatureLost as missing:
            raise FeatureLost(f'{hidden}; back where the step began: {missing}') from missing
        jacobian, p = self._probe_afresh(pose)
        step, clipped = self._inside_workspace(pose, jacobian.step_to(self._aimed(goal, p), p))
        self._phase(Phase.STEPPING)
        self._last_move = (pose, p)
        self._move(pose.x + step[0], pose.y + step[1], pose.z, pose.theta6)
        return step, clipped

    def _back_off_until_seen(self, base: Pose, step: np.ndarray):
        """A step aims the hole at the axis image, which lies just beyond the peg's tip in the
        image; a step that lands off by some pixels can put the hole behind the tip. Then back
        along the step (the way the hole came, which was in view) until it is seen again, so the
        closed-loop correction can start from there."""
        for back in BACK_OFF_FRACTIONS:
            try:
                self._feature()
                return
            except FeatureOccluded as hidden:
                self._note(Phase.STEPPING, f'the hole is hidden where the step ended ({hidden}): '
                                           f'backing off {back * 100:.0f}% of the step')
            self._move(base.x + (1 - back) * step[0], base.y + (1 - back) * step[1], base.z, self.pose.theta6)

    def _correct_step(self, row: PositionRow, target: np.ndarray, tolerance_px: float | None = None,
                      probe: bool = True, began: tuple[float, Pose, float] | None = None, clear: bool = True):
        """Close the loop on a step at the frozen end angle: the axis image does not move with
        theta6 or with translations, so where the feature lands after the step shows the step's
        error directly. Over a ~100 mm first step the perspective makes J, measured at the
        start, wrong by tens of percent; a fresh J where the feature landed and a second step
        remove most of that, with no extra sweep. (The paper steps once and relies on the next
        position.) With a kept J a correction is one small move: the budget and the tolerance are
        the kept ones (max_step_corrections 0 turns both off), or `tolerance_px`. A correction
        that hides the hole is backed off as a step is. `probe` False: no probe (the kept J or
        nothing).

        A move that leaves the feature further from the target than it has been (`began`: see
        `_step_start`) shows J wrong here, whatever made it so (a sense
        learned from a bad probe, a hole half hidden by the peg): it is undone, back to where the
        feature came nearest, and J is probed afresh there, or (`probe` False) the step stands
        there. `clear`: each correction is aimed to land clear of the peg's image (`_aimed`).
        """
        s = self.settings
        kept = self.kept is not None and s.max_step_corrections > 0
        budget = s.kept_max_corrections if kept else s.max_step_corrections
        if tolerance_px is None:
            tolerance_px = s.kept_step_tolerance_px if self.kept else s.step_tolerance_px
        slack = max(tolerance_px, REPROBE_NOISE_FACTOR * self._noise_px, MIN_WORSE_PX)
        nearest = began  # (px from the target, pose, more slack) where the feature came nearest
        last = None  # (pose before, step) of the last correction
        for _ in range(budget):
            try:
                landed = self._measure()
            except FeatureOccluded:
                if last is None or not s.planned_sweeps:
                    raise
                self._back_off_until_seen(*last)
                landed = self._measure()
            miss = float(np.hypot(*(target - landed)))
            if miss <= tolerance_px:
                return
            if nearest is not None and miss > nearest[0] + slack + nearest[2]:
                back = nearest[1]
                self._undone = (f'a move that left the feature {miss:.1f} px from its target, further '
                                f'than before ({nearest[0]:.1f} px), was undone')
                self._note(Phase.STEPPING, f'{self._undone}: J is wrong here')
                self._reprobe, self._last_move = True, None
                if last is not None:
                    row.corrections -= 1  # the correction undone
                self._move(back.x, back.y, back.z, self.pose.theta6)
                if not probe:
                    return
                nearest, last = None, None
                continue
            if nearest is None or miss < nearest[0]:
                nearest = (miss, self.pose, 0.0)
            jacobian, p = self._kept_here(), landed
            if jacobian is None and not probe:
                return
            if jacobian is None:
                jacobian, p = self._probe_afresh(self.pose)
            aimed = self._aimed(target, p, clear)
            step, clipped = self._inside_workspace(self.pose, jacobian.step_to(aimed, p))
            self._phase(Phase.STEPPING)
            if self.kept is not None:
                self._last_move = (self.pose, p)
            last = (self.pose, step)
            self._move(self.pose.x + step[0], self.pose.y + step[1], self.pose.z, self.pose.theta6)
            row.corrections += 1
            if clipped:
                return

    def _peg_image(self) -> PegImage | None:
        """The peg's image as the tracker's self-mask shows it now, or None. Only with planned
        sweeps and step corrections: a move aimed clear of the peg lands off its target by
        design, and only the corrections close in on it (the paper's loop knows nothing of it)."""
        if not self.settings.planned_sweeps or self.settings.max_step_corrections == 0:
            return None
        mask = self.vision.self_mask()
        return None if mask is None else PegImage(mask)

    def _reachable(self, goal: np.ndarray) -> np.ndarray:
        """The goal of the moves before the last: the target, or the nearest point clear of the
        peg's image (clear_aim.reachable_target)."""
        return reachable_target(self._peg_image(), goal, self._aim_rule)

    def _aimed(self, goal: np.ndarray, p: np.ndarray, clear: bool = True) -> np.ndarray:
        """Where a move of the feature from p towards `goal` is aimed: with `clear`, where its
        landing is in view whatever its error (clear_aim.aim)."""
        return aim(self._peg_image(), goal, p, self._aim_rule) if clear else np.asarray(goal, float)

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


__all__ = ['AlignmentResult', 'AlignmentSettings', 'AxisNotVisible', 'Feedback', 'FeatureLost', 'PositionRow',
           'first_sweep_direction', 'run_alignment']
