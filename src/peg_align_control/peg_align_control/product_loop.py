"""The product's alignment loop (Align.Goal.METHOD_PRODUCT, docs/design.md sections 1.7 and 6):
the paper's sweeps, probes, steps and stop, with these departures from it.

- The operating envelope. The probes are made at the sweep's start angle, where the feature is
  known to be in view; the sweep is planned chunk by chunk to keep the hole inside the image
  and clear of the peg's image (sweep_plan.py), turning the other way from the start when one
  side is blocked. The first sweep's axis image must lie inside the image, or the goal ends
  AXIS_NOT_VISIBLE: the camera cannot see where the peg will go. A sweep the image border cuts
  to less than a third of the sweep angle judges nothing: the step then only brings the hole
  further inside the image, and the next position sweeps again (the first long enough sweep is
  the one judged).
- The projective axis image. For a large ellipse the step aims at the projective estimate of
  the axis image instead of (C, F) (axis_image.py), which removes the perspective bias of the
  first, ~100 mm steps; where a step lands shows its error directly (the axis image does not
  move with theta6 or with translations), and small corrections close the loop on it.
- The kept Jacobian. J is probed once and kept for the goal (image_jacobian.KeptJacobian):
  carried to other angles of joint 6 by the turn the first sweep shows, and corrected by
  Broyden's rule from every step and correction the robot makes. A move that lands further from
  where J predicted than `REPROBE_SHARE` of its predicted motion (plus the tracking noise) has J
  probed afresh where it landed; so does a position whose angle J cannot be carried to (the
  sense not yet shown). Positions after the first then start their sweep without probes.
- Beside the peg's image. Moves before the last are aimed to land clear of the peg's image
  (clear_aim.py); a step that ends with the hole hidden backs off along itself, and one whose
  hole is lost all the same is retraced and taken again with a fresh J.

No ROS here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from peg_align_control import protocols
from peg_align_control.alignment_condition import radius_px
from peg_align_control.axis_image import AxisImage, axis_image
from peg_align_control.clear_aim import ClearAim, PegImage, aim, reachable_target
from peg_align_control.image_jacobian import (
    MIN_LEARNING_MOTION_PX,
    SAME_ANGLE_RAD,
    ImageJacobian,
    KeptJacobian,
    turn_sense,
)
from peg_align_control.procedure import (
    AlignmentSettings,
    Feedback,
    Measurement,
    PositionRow,
    Procedure,
    Step,
    first_sweep_direction,
)
from peg_align_control.protocols import (
    FeatureLost,
    FeatureOccluded,
    FitFailed,
    JointLimit,
    Outcome,
    Phase,
    Pose,
    RobotRefused,
    Sweep,
)
from peg_align_control.sweep_plan import Look, SweepLimits, in_view, next_chunk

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
# A step is corrected while it lands further than this from its target: with the kept J (each
# correction one small move) at most MAX_KEPT_CORRECTIONS times; without one (re-probing at each)
# MAX_PROBED_CORRECTIONS times, to STEP_TOLERANCE_PX, the tolerance of a recentring step too.
KEPT_STEP_TOLERANCE_PX = 0.3
MAX_KEPT_CORRECTIONS = 5
STEP_TOLERANCE_PX = 3.0
MAX_PROBED_CORRECTIONS = 2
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
class Seen:
    """Where the feature was seen (px) with the arm at `pose`."""

    pose: Pose
    px: np.ndarray


@dataclass(frozen=True)
class Nearest:
    """Where a step's feature came nearest its target: `miss_px` from it, with the arm at `pose`,
    known to within `slack_px` (0 when measured there)."""

    miss_px: float
    pose: Pose
    slack_px: float = 0.0


class ProductLoop(Procedure):
    PROBE_TRIES = (1.0, -1.0, 0.5, -0.5, 0.25, -0.25)  # then half and a quarter: 1 px of motion is enough

    def __init__(self, robot: protocols.Robot, vision: protocols.Vision, settings: AlignmentSettings,
                 on_feedback: Callable[[Feedback], None] | None,
                 should_cancel: Callable[[], bool] | None) -> None:
        super().__init__(robot, vision, settings, on_feedback, should_cancel)
        self.kept: KeptJacobian | None = None
        self._reprobe = False  # the kept J failed its check: probe at the next chance
        self._last_move: Seen | None = None  # the feature before a step, for J to learn from
        self._undone = ''  # what the last step's corrections undid, if anything
        self._noise_px = 0.0  # the last fit's rms: the tracking noise, once a sweep has shown it
        self._aim_rule = ClearAim(border_margin_px=settings.view_margin_px)

    def _align(self) -> tuple[Outcome, str]:
        s = self.settings
        direction = first_sweep_direction(self._here().theta6, s.sweep_angle_rad, self.joint_limits_rad)
        axis_checked, recentres, last = False, 0, 'no position was fitted'
        for self.position in range(1, s.max_positions + 1):
            base = self._here()
            row = PositionRow(self.position, base.x, base.y)
            self.positions.append(row)
            measured = self._jacobian_here(row, base)
            try:
                direction, sweep = self._planned_sweep(row, base, direction)
            except FitFailed as refused:
                # The border or the peg's image cut the sweep to a few degrees, too few for any
                # fit: step the hole further inside, or clear of the peg's image.
                recentre = None if axis_checked else self._recentre_after_no_fit(row, measured.p, recentres)
                if recentre is None or measured.jacobian is None:
                    raise
                self._recentre(row, base, measured, recentre, f'{refused}')
                recentres += 1
                last = f'position {self.position} stepped the hole inside the image'
                continue
            fit = sweep.fit
            if math.isfinite(fit.rms_px):
                self._noise_px = float(fit.rms_px)
            self._learn_turn_sense(row, sweep, measured.jacobian)
            target = axis_image(sweep)
            if not axis_checked:
                recentre = self._recentre_target(row, measured.p, recentres)
                if recentre is not None and measured.jacobian is not None:
                    # Judged neither for the mount nor for alignment: the arc is too short.
                    self._recentre(row, base, measured, recentre, 'the hole near the image border')
                    recentres += 1
                    last = f'position {self.position} stepped the hole inside the image'
                    continue
                self._check_axis_in_view(target)
                axis_checked = True
            verdict = self.condition.check(fit.size_px2, fit.size_noise_px2, fit.size_sigma_px2,
                                           row.swept_rad / s.sweep_angle_rad)
            last = verdict.reason
            if verdict.aligned and not verdict.apply_last_step:
                return Outcome.ALIGNED, f'aligned at position {self.position}: {verdict.reason}'
            measured.require()
            motion = self._step(row, base, measured, target, last_step=verdict.aligned)
            if verdict.aligned:
                closed = f', then {row.corrections} correction(s) onto its target' if row.corrections else ''
                closed += f'; {self._undone}' if self._undone else ''
                return Outcome.ALIGNED, self._aligned_message(self.position, verdict.reason, motion, closed)
            direction = -direction
        return Outcome.NOT_CONVERGED, f'not aligned within {s.max_positions} positions: last {last}'

    # --- a step and its corrections -------------------------------------------------------------
    def _step(self, row: PositionRow, base: Pose, measured: Measurement, target: AxisImage,
              last_step: bool = False, recentre: bool = False) -> np.ndarray:
        """Step the feature from p to the target (shortened to stay in the workspace); unless it
        is the last step, back off if the hole ends hidden, then close the loop on the target.
        Where the hole is lost all the same, take the step once more (`_retrace`)."""
        row.target_u, row.target_v, row.target_model = target.u, target.v, target.model
        goal = np.array([target.u, target.v])
        if not last_step:  # only the last step may put the hole where the peg's image hides it
            goal = self._reachable(goal)
        jacobian, p = measured.require(), measured.p
        step = self._inside_workspace(base, jacobian.step_to(self._aimed(goal, p, not last_step), p))
        self._phase(Phase.STEPPING)
        start = None  # where the step begins, measured just now (with a kept J)
        if self.kept is not None:
            self._last_move = start = self._before_move()  # the step teaches J where it lands
        began = self._step_start(row, base, p, goal)
        self._undone = ''
        self._take(step)
        # a recentred hole need only be further inside: the looser tolerance
        tolerance_px = STEP_TOLERANCE_PX if recentre else None
        if not last_step:
            try:
                self._land(row, step, goal, tolerance_px, began)
            except (FeatureLost, FeatureOccluded) as hidden:
                if start is None:
                    raise
                step = self._retrace(start, goal, hidden)
                self._land(row, step, goal, tolerance_px, began)
        elif not step.clipped and self.kept is not None:
            # The last step too: the hole should now image at the axis image, known to the last
            # sweep's accuracy; J's error over the step (~10% of it) would add to that. With the
            # kept J only (no probe at the aligned pose). Where the aligned hole sits against the
            # peg's tip it may show hidden, or a correction be refused: the step stands then.
            try:
                self._correct_step(row, goal, self._last_step_tolerance_px(row), probe=False, began=began,
                                   clear=False)
            except (FeatureLost, RobotRefused) as failed:
                self._note(Phase.STEPPING, f'the last step is not corrected: {failed}')
        pose = self._here()
        row.step_x, row.step_y = pose.x - base.x, pose.y - base.y
        return step.motion

    def _step_start(self, row: PositionRow, base: Pose, p: np.ndarray, goal: np.ndarray) -> Nearest | None:
        """Where a step begins, for its corrections to come back to if they only make it worse:
        as measured just now at this angle (with a kept J), or else p, measured at the sweep's
        other end, which the sweep moves by up to the ellipse's diameter (None when no fit
        tells it)."""
        if self._last_move is not None:
            seen = self._last_move
            return Nearest(float(np.hypot(*(goal - seen.px))), seen.pose)
        if not math.isfinite(row.size_px2):
            return None
        return Nearest(float(np.hypot(*(goal - p))), Pose(base.x, base.y, base.z, self._here().theta6),
                       2 * radius_px(row.size_px2))

    def _last_step_tolerance_px(self, row: PositionRow) -> float:
        """How near the axis image the last step must put the feature: the last sweep's need
        on the table (through J), or the tracking noise when that is larger."""
        here = self._kept_here()
        gain = float(np.linalg.svd(here.matrix, compute_uv=False)[-1]) if here is not None else 0.0
        noise = row.rms_px if math.isfinite(row.rms_px) else 0.0
        return max(LAST_STEP_TOLERANCE_M * gain, noise)

    def _recentre(self, row: PositionRow, base: Pose, measured: Measurement, target: AxisImage,
                  why: str) -> None:
        where = "clear of the peg's image" if target.model == CLEAR_OF_PEG else 'further inside the image'
        self._note(Phase.STEPPING, f'the sweep turned only {math.degrees(row.swept_rad):.0f} deg ({why}): '
                                   f'stepping the hole to ({target.u:.0f}, {target.v:.0f}) px, {where}, '
                                   f'to sweep again there')
        self._step(row, base, measured, target, recentre=True)

    def _land(self, row: PositionRow, step: Step, goal: np.ndarray, tolerance_px: float | None,
              began: Nearest | None) -> None:
        """After a step: back off while the hole is hidden, then (unless the workspace clipped the
        step) close the loop on the goal."""
        self._back_off_until_seen(step)
        if not step.clipped:
            self._correct_step(row, goal, tolerance_px, began=began)

    def _retrace(self, start: Seen, goal: np.ndarray, hidden: Exception) -> Step:
        """The hole was lost after a step: behind the peg's image where a step far off J's
        prediction ended, and still hidden when backed off. The tracker no longer knows where it
        is, but this loop does: go back to where the step began, where the hole was seen at
        `start`'s pixel, select it there again, probe J afresh (the one that mispredicted the
        step is not to be trusted), and step again."""
        pose, seen = start.pose, start.px
        self._note(Phase.STEPPING, f'{hidden}: back to where the step began, the hole selected again at '
                                   f'({seen[0]:.1f}, {seen[1]:.1f}) px, and J probed afresh there')
        self._move(pose.x, pose.y, pose.z, pose.theta6)
        self.vision.peek()  # a frame from after the move: the select must not see the arm on its way
        try:
            self.vision.select(float(seen[0]), float(seen[1]))
        except FeatureLost as missing:
            raise FeatureLost(f'{hidden}; back where the step began: {missing}') from missing
        jacobian, p = self._probe_afresh(pose)
        step = self._inside_workspace(pose, jacobian.step_to(self._aimed(goal, p), p))
        self._phase(Phase.STEPPING)
        self._last_move = Seen(pose, p)
        self._take(step, pose.theta6)
        return step

    def _back_off_until_seen(self, step: Step) -> None:
        """A step aims the hole at the axis image, which lies just beyond the peg's tip in the
        image; a step that lands off by some pixels can put the hole behind the tip. Then back
        along the step (the way the hole came, which was in view) until it is seen again, so the
        closed-loop correction can start from there."""
        base, motion = step.base, step.motion
        for back in BACK_OFF_FRACTIONS:
            try:
                self._feature()
                return
            except FeatureOccluded as hidden:
                self._note(Phase.STEPPING, f'the hole is hidden where the step ended ({hidden}): '
                                           f'backing off {back * 100:.0f}% of the step')
            self._move(base.x + (1 - back) * motion[0], base.y + (1 - back) * motion[1], base.z,
                       self._here().theta6)

    def _correct_step(self, row: PositionRow, target: np.ndarray, tolerance_px: float | None = None,
                      probe: bool = True, began: Nearest | None = None, clear: bool = True) -> None:
        """Close the loop on a step at the frozen end angle: the axis image does not move with
        theta6 or with translations, so where the feature lands after the step shows the step's
        error directly. Over a ~100 mm first step the perspective makes J, measured at the
        start, wrong by tens of percent; a fresh J where the feature landed and a second step
        remove most of that, with no extra sweep. With a kept J a correction is one small move:
        the budget and the tolerance are the kept ones, or `tolerance_px`. A correction that
        hides the hole is backed off as a step is. `probe` False: no probe (the kept J or
        nothing).

        A move that leaves the feature further from the target than it has been (`began`: see
        `_step_start`) shows J wrong here, whatever made it so (a sense learned from a bad probe,
        a hole half hidden by the peg): it is undone, back to where the feature came nearest, and
        J is probed afresh there, or (`probe` False) the step stands there. `clear`: each
        correction is aimed to land clear of the peg's image (`_aimed`).
        """
        budget = MAX_KEPT_CORRECTIONS if self.kept is not None else MAX_PROBED_CORRECTIONS
        if tolerance_px is None:
            tolerance_px = KEPT_STEP_TOLERANCE_PX if self.kept else STEP_TOLERANCE_PX
        slack = max(tolerance_px, REPROBE_NOISE_FACTOR * self._noise_px, MIN_WORSE_PX)
        nearest = began
        last: Step | None = None  # the last correction
        for _ in range(budget):
            try:
                landed = self._measure()
            except FeatureOccluded:
                if last is None:
                    raise
                self._back_off_until_seen(last)
                landed = self._measure()
            miss = float(np.hypot(*(target - landed)))
            if miss <= tolerance_px:
                return
            if nearest is not None and miss > nearest.miss_px + slack + nearest.slack_px:
                back = nearest.pose
                self._undone = (f'a move that left the feature {miss:.1f} px from its target, further '
                                f'than before ({nearest.miss_px:.1f} px), was undone')
                self._note(Phase.STEPPING, f'{self._undone}: J is wrong here')
                self._reprobe, self._last_move = True, None
                if last is not None:
                    row.corrections -= 1  # the correction undone
                self._move(back.x, back.y, back.z, self._here().theta6)
                if not probe:
                    return
                nearest, last = None, None
                continue
            here = self._here()
            if nearest is None or miss < nearest.miss_px:
                nearest = Nearest(miss, here)
            jacobian, p = self._kept_here(), landed
            if jacobian is None and not probe:
                return
            if jacobian is None:
                jacobian, p = self._probe_afresh(here)
            aimed = self._aimed(target, p, clear)
            last = self._inside_workspace(here, jacobian.step_to(aimed, p))
            self._phase(Phase.STEPPING)
            if self.kept is not None:
                self._last_move = Seen(here, p)
            self._take(last)
            row.corrections += 1
            if last.clipped:
                return

    # --- the kept Jacobian ------------------------------------------------------------------------
    def _keep(self, jacobian: ImageJacobian, theta6: float) -> None:
        """Keep a freshly probed J (with the turn sense already learned, if the probe bears it out)."""
        self.kept = (self.kept.reprobed(jacobian, theta6) if self.kept is not None
                     else KeptJacobian(jacobian, theta6))
        self._reprobe = False

    def _learn_turn_sense(self, row: PositionRow, sweep: Sweep, jacobian: ImageJacobian | None) -> None:
        """The mount's turn sense from this position's sweep, once, if it can show it: long
        enough to locate the axis image, and large against the tracking noise."""
        if self.kept is None or self.kept.sense != 0 or jacobian is None:
            return
        fit = sweep.fit
        radius = radius_px(fit.size_px2)
        if (row.swept_rad >= LOCATING_ARC_SHARE * self.settings.sweep_angle_rad
                and radius >= max(SENSE_MIN_RADIUS_PX, SENSE_NOISE_FACTOR * self._noise_px)):
            self.kept.sense = turn_sense((fit.a, fit.b, fit.d, fit.e), jacobian)

    def _probe_afresh(self, base: Pose) -> tuple[ImageJacobian, np.ndarray]:
        """J and p probed at base, and kept; JacobianSingularError ends the goal."""
        self._phase(Phase.PROBING)
        measured = self._probe(base)
        jacobian = measured.require()
        self._keep(jacobian, base.theta6)
        return jacobian, measured.p

    def _kept_here(self) -> ImageJacobian | None:
        """The kept J at the arm's angle of joint 6, or None: probe (none kept, or it failed)."""
        if self.kept is None or self._reprobe:
            return None
        return self.kept.at(self._here().theta6)

    def _before_probes(self) -> None:
        self._last_move = None  # the probes measure J afresh

    def _before_move(self) -> Seen | None:
        """The feature before a translation, for J to learn from; None when the feature is hidden
        just now (nothing learned, the goal goes on)."""
        try:
            return Seen(self._here(), self._measure())
        except FeatureOccluded:
            return None

    def _measure(self) -> np.ndarray:
        """The feature here; with a kept J, also what the last translation teaches it."""
        p = self._feature()
        last, self._last_move = self._last_move, None
        if self.kept is None or last is None:
            return p
        before, p0 = last.pose, last.px
        pose = self._here()
        if abs(before.theta6 - pose.theta6) > SAME_ANGLE_RAD or abs(before.z - pose.z) > SAME_Z_M:
            return p  # joint 6 turned (or Z changed) since: the motion is not a translation's
        step = np.array([pose.x - before.x, pose.y - before.y])
        here = self.kept.at(pose.theta6)
        predicted = float(np.hypot(*(here.matrix @ step))) if here is not None else 0.0
        miss = self.kept.learn(pose.theta6, step, p - p0,
                               max(MIN_LEARNING_MOTION_PX, LEARNING_NOISE_FACTOR * self._noise_px))
        if miss is not None and miss > REPROBE_SHARE * predicted + REPROBE_NOISE_FACTOR * self._noise_px:
            self._reprobe = True
            self._note(Phase.STEPPING, f'the feature landed {miss:.1f} px from where J predicted '
                                       f'(of {predicted:.1f} px): probing J afresh')
        return p

    def _jacobian_here(self, row: PositionRow, base: Pose) -> Measurement:
        """J and p at the start of a planned sweep: the kept J if there is one that holds here,
        else probed (and kept)."""
        if self._kept_here() is not None:
            p = self._measure()  # also learns from the last correction
            jacobian = self._kept_here()
            if jacobian is not None:
                row.feature_u, row.feature_v = float(p[0]), float(p[1])
                row.jacobian = jacobian.row_major()
                return Measurement(p, jacobian)
        measured = self._probe_at(row, base)
        if measured.jacobian is not None:
            self._keep(measured.jacobian, base.theta6)
        return measured

    # --- the planned sweep ------------------------------------------------------------------------
    def _planned_sweep(self, row: PositionRow, base: Pose, direction: int) -> tuple[int, Sweep]:
        """A sweep of up to the sweep angle from the base pose's theta6, planned chunk by chunk
        (sweep_plan.py): first in `direction`, then, if that side was cut short, on the other side
        of the start angle. Returns the direction of the last side turned, and the sweep."""
        s = self.settings
        width, height = self.vision.image_size()
        limits = SweepLimits(width, height, border_margin_px=s.view_margin_px,
                             mask_margin_px=s.mask_margin_px)
        low, high = self.joint_limits_rad
        self._phase(Phase.SWEEPING)
        row.sweep_id = self.vision.start_sweep()
        start = self._look()
        turned, last_direction = 0.0, direction
        for side in (direction, -direction):
            if turned >= s.sweep_angle_rad - math.radians(0.1):
                break
            if side != direction and turned > 0:  # back to the start angle, not collecting the same arc twice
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
                try:
                    self._move(base.x, base.y, base.z, theta)
                except JointLimit as refused:  # a limit the driver knows and did not publish
                    reason = f'the robot refused the turn ({refused})'
                    self.pose = self.robot.pose()
                    break
                arc += chunk.turn_rad
                looks.append(self._look())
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
        row.swept_rad = turned
        return last_direction, self._finish_sweep(row)

    def _see_again(self, look: Look) -> None:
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
        return Look(self._here().theta6, view.u, view.v, view.mask_clearance_px, view.state == 'occluded')

    # --- where a short sweep's hole is stepped to -------------------------------------------------
    def _recentre_target(self, row: PositionRow, p: np.ndarray, recentres: int) -> AxisImage | None:
        """Where to step a hole whose sweep the border cut short (the point nearest it that is
        RECENTRE_MARGIN_SHARE of the image inside every border), or None: the sweep was long
        enough, the hole is not near the border, or MAX_RECENTRES were made already."""
        if recentres >= MAX_RECENTRES or row.swept_rad >= LOCATING_ARC_SHARE * self.settings.sweep_angle_rad:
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

    # --- aiming clear of the peg's image ----------------------------------------------------------
    def _peg_image(self) -> PegImage | None:
        """The peg's image as the tracker's self-mask shows it now, or None. A move aimed clear of
        the peg lands off its target by design; the corrections close in on it."""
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


__all__ = ['Feedback', 'ProductLoop']
