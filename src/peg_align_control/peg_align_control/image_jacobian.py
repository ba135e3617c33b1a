"""The image Jacobian of the uncalibrated method (Yoshimi and Allen 1995; docs/design.md section 1).

At fixed Z and a frozen joint-6 angle the robot makes two probe moves, +dX then +dY (back to
the base point after each), and the tracked feature moves by dU1 and dU2 pixels:

    J = [dU1/dX  dU2/dY]          (2x2, px/m: robot XY translation -> image displacement)

The ellipse centre (C, F) approximates the image of the table point under the rotation axis,
which stays put in the image while the robot translates at constant Z. With p the feature's
image position where J was measured, the translation that brings the feature under the axis is

    [dX, dY] = J^-1 ((C, F) - p)

The paper measures J afresh at every position; `KeptJacobian` (below) probes it once per goal
and keeps it up to date. No ROS here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from peg_align_control.protocols import AlignmentFailure, Outcome

if TYPE_CHECKING:
    from collections.abc import Iterable

    from numpy.typing import ArrayLike

# A probe move that shifts the feature by less than this along its weakest image direction
# cannot tell the two robot axes apart against tracking noise of a few tenths of a pixel.
MIN_PROBE_MOTION_PX = 1.0
# The two probe motions' image directions must not be nearly parallel. A camera tilted by
# 25 degrees foreshortens one axis by cos(25) (condition ~1.1); 20 leaves room for
# perspective and an oblique view while refusing a nearly degenerate pair.
MAX_CONDITION = 20.0


class JacobianSingularError(AlignmentFailure, outcome=Outcome.JACOBIAN_SINGULAR):
    """The probe moves do not determine J; the message says what was seen and what to do."""


@dataclass(frozen=True)
class ImageJacobian:
    """J (px/m), row-major [[du/dX, du/dY], [dv/dX, dv/dY]]."""

    matrix: np.ndarray

    @classmethod
    def from_probes(cls, du1_px: ArrayLike, du2_px: ArrayLike, dx_m: float, dy_m: float, *,
                    min_motion_px: float = MIN_PROBE_MOTION_PX,
                    max_condition: float = MAX_CONDITION) -> ImageJacobian:
        """J from the feature's image displacements dU1 (after dX) and dU2 (after dY), signed steps.

        Raises JacobianSingularError when the displacements are not finite, too small, or
        too nearly parallel to invert reliably.
        """
        du1 = np.asarray(du1_px, dtype=float).reshape(2)
        du2 = np.asarray(du2_px, dtype=float).reshape(2)
        if not (np.isfinite(du1).all() and np.isfinite(du2).all()):
            raise JacobianSingularError('a probe displacement is not finite: the feature was not measured')
        if not (dx_m != 0 and dy_m != 0):  # signed: a probe reversed at the workspace edge is -dX
            raise ValueError(f'probe steps must be non-zero (got dX={dx_m}, dY={dy_m} m)')
        motion = np.column_stack((du1, du2))  # px, for the probe steps actually made
        weakest_px = float(np.linalg.svd(motion, compute_uv=False)[-1])
        if weakest_px < min_motion_px:
            raise JacobianSingularError(
                f'image Jacobian singular: probe moves of {dx_m * 1e3:.1f} mm (X) and '
                f'{dy_m * 1e3:.1f} mm (Y) moved the feature by dU1=({du1[0]:.2f}, {du1[1]:.2f}) px and '
                f'dU2=({du2[0]:.2f}, {du2[1]:.2f}) px, only {weakest_px:.2f} px along the weakest image '
                f'direction (need {min_motion_px:.2f}): the tracked feature is not following the robot, '
                'or the probe step is too small for this camera')
        matrix = motion / np.array([dx_m, dy_m])
        condition = float(np.linalg.cond(matrix))
        if condition > max_condition:
            raise JacobianSingularError(
                f'image Jacobian ill-conditioned (condition number {condition:.1f} > {max_condition:.0f}): '
                f'the +X and +Y probe moves shifted the feature along nearly the same image direction '
                f'(dU1=({du1[0]:.2f}, {du1[1]:.2f}) px, dU2=({du2[0]:.2f}, {du2[1]:.2f}) px)')
        return cls(matrix)

    @property
    def condition(self) -> float:
        return float(np.linalg.cond(self.matrix))

    def row_major(self) -> tuple[float, float, float, float]:
        """(du/dX, du/dY, dv/dX, dv/dY) in px/m, as PositionRecord.jacobian."""
        a, b, c, d = (float(x) for x in self.matrix.reshape(4))
        return a, b, c, d

    def step_to(self, axis_image_px: ArrayLike, feature_px: ArrayLike) -> np.ndarray:
        """[dX, dY] (m) = J^-1 ((C, F) - p): the translation bringing the feature under the axis."""
        axis = np.asarray(axis_image_px, dtype=float).reshape(2)
        return np.linalg.solve(self.matrix, axis - np.asarray(feature_px, dtype=float).reshape(2))


# --- one J for the whole goal (docs/design.md section 6.8) -------------------------------------------
#
# With the tool pointing down, joint 6 turns the camera's view of the table about the rotation
# axis: if the image of the table is p = c + M R(s theta6) r (r: the hole from the axis, in the
# base frame; s = +1 or -1, which way theta6 turns the view; M: the camera's fixed view of the
# table near the axis), then
#
#     J(theta6) = -M R(s theta6)            so   J(theta2) = J(theta1) R(s (theta2 - theta1))
#     [[A, B], [D, E]] = M [[rx, -s ry], [ry, s rx]]   so   s = sign(det[[A, B], [D, E]] det J)
#
# and J, once probed, can be carried to any angle of joint 6 once a sweep has shown s. Every
# translation the robot makes then shows J along its own direction: Broyden's rank-one rule
# corrects J by the part of the feature's displacement it did not predict.

# A translation whose predicted image motion is below this teaches J nothing against tracking
# noise of a few tenths of a pixel (and a sub-pixel last step is no test of J either).
MIN_LEARNING_MOTION_PX = 1.0
SAME_ANGLE_RAD = 1e-4  # a driver's reported joint angle wobbles by less than this at rest
# An ellipse this far from a circle traced either way (|det| / ((A^2+B^2+D^2+E^2)/2), 1 for a
# circle) still tells which way it turns.
MIN_TURN_DETERMINANT_SHARE = 0.05


def rotation(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def turn_sense(ellipse_abde: Iterable[float], jacobian: ImageJacobian) -> int:
    """+1 or -1: which way theta6 turns the camera's view (s above), from a sweep's image-ellipse
    coefficients (A, B, D, E) and J probed at the sweep's start; 0 when the ellipse is too thin
    to tell (the caller judges whether it is large enough against the tracking noise)."""
    a, b, d, e = (float(x) for x in ellipse_abde)
    scale = (a * a + b * b + d * d + e * e) / 2
    det = a * e - b * d
    if not (math.isfinite(det) and scale > 0 and abs(det) >= MIN_TURN_DETERMINANT_SHARE * scale):
        return 0
    return 1 if det * np.linalg.det(jacobian.matrix) > 0 else -1


@dataclass
class KeptJacobian:
    """J for the whole goal: probed once, carried to other angles of joint 6 by the turn of the
    camera's view, and corrected by every translation the robot makes (Broyden's rule)."""

    jacobian: ImageJacobian
    theta6: float  # rad, where `jacobian` holds
    sense: int = 0  # s above; 0 until a sweep has shown it (J then holds only at theta6)

    def at(self, theta6: float) -> ImageJacobian | None:
        """J at this angle of joint 6, or None when it cannot be carried there (s not known)."""
        turn = theta6 - self.theta6
        if abs(turn) < SAME_ANGLE_RAD:
            return self.jacobian
        if self.sense == 0:
            return None
        return ImageJacobian(self.jacobian.matrix @ rotation(self.sense * turn))

    def learn(self, theta6: float, step_m: ArrayLike, moved_px: ArrayLike,
              min_motion_px: float = MIN_LEARNING_MOTION_PX) -> float | None:
        """Correct J by a translation `step_m` (m, base frame) at `theta6` that moved the feature
        by `moved_px`. Returns how far (px) the feature landed from where J predicted, or None
        when nothing was learned (J not known at this angle, or a predicted motion under
        `min_motion_px`, which the tracking noise would swamp)."""
        here = self.at(theta6)
        step = np.asarray(step_m, dtype=float).reshape(2)
        moved = np.asarray(moved_px, dtype=float).reshape(2)
        if here is None or not np.isfinite(moved).all():
            return None
        predicted = here.matrix @ step
        if np.hypot(*predicted) < min_motion_px:
            return None
        miss = moved - predicted
        updated = here.matrix + np.outer(miss, step) / float(step @ step)
        if np.linalg.cond(updated) <= MAX_CONDITION:  # never learn a J that cannot be inverted
            self.jacobian, self.theta6 = ImageJacobian(updated), theta6
        return float(np.hypot(*miss))

    def reprobed(self, jacobian: ImageJacobian, theta6: float) -> KeptJacobian:
        """The kept J after a fresh probe at `theta6`. The sense stays if carrying the old J
        there by it matches the probe better than the other way does (and within half of J);
        otherwise it is not known any more."""
        sense = 0
        if self.sense != 0 and abs(theta6 - self.theta6) >= SAME_ANGLE_RAD:
            errors = {s: np.linalg.norm(self.jacobian.matrix @ rotation(s * (theta6 - self.theta6))
                                        - jacobian.matrix) for s in (1, -1)}
            best = min(errors, key=lambda s: errors[s])
            if errors[best] < 0.5 * np.linalg.norm(jacobian.matrix) and errors[best] < errors[-best]:
                sense = best
        elif self.sense != 0:
            sense = self.sense
        return KeptJacobian(jacobian, theta6, sense)
