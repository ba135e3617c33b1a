"""The image Jacobian of the uncalibrated method (Yoshimi and Allen 1995; DESIGN section 1).

At fixed Z and a frozen joint-6 angle the robot makes two probe moves, +dX then +dY (back to
the base point after each), and the tracked feature moves by dU1 and dU2 pixels:

    J = [dU1/dX  dU2/dY]          (2x2, px/m: robot XY translation -> image displacement)

The ellipse centre (C, F) approximates the image of the table point under the rotation axis,
which stays put in the image while the robot translates at constant Z. With p the feature's
image position where J was measured, the translation that brings the feature under the axis is

    [dX, dY] = J^-1 ((C, F) - p)

J is measured afresh at every position (the paper's choice). No ROS here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from peg_align_control.protocols import AlignmentFailure, Outcome

# A probe move that shifts the feature by less than this along its weakest image direction
# cannot tell the two robot axes apart against tracking noise of a few tenths of a pixel.
MIN_PROBE_MOTION_PX = 1.0
# The two probe motions' image directions must not be nearly parallel. A camera tilted by
# 25 degrees foreshortens one axis by cos(25) (condition ~1.1); 20 leaves room for
# perspective and an oblique view while refusing a nearly degenerate pair.
MAX_CONDITION = 20.0


class JacobianSingularError(AlignmentFailure):
    """The probe moves do not determine J; the message says what was seen and what to do."""

    outcome = Outcome.JACOBIAN_SINGULAR


@dataclass(frozen=True)
class ImageJacobian:
    """J (px/m), row-major [[du/dX, du/dY], [dv/dX, dv/dY]]."""

    matrix: np.ndarray

    @classmethod
    def from_probes(cls, du1_px, du2_px, dx_m: float, dy_m: float, *,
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
        return tuple(float(x) for x in self.matrix.reshape(4))

    def step_to(self, axis_image_px, feature_px) -> np.ndarray:
        """[dX, dY] (m) = J^-1 ((C, F) - p): the translation bringing the feature under the axis."""
        axis = np.asarray(axis_image_px, dtype=float).reshape(2)
        return np.linalg.solve(self.matrix, axis - np.asarray(feature_px, dtype=float).reshape(2))
