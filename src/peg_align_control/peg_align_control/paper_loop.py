"""The paper's loop (Yoshimi and Allen 1995, docs/design.md section 1.8), the comparison method
(Align.Goal.METHOD_PAPER). Per position, at the base point (X, Y) and fixed Z:

    sweep joint 6 by half the sweep angle (the fitter collecting (theta6, u, v) samples)
    freeze, pause the collection, measure p, probe +dX and back, probe +dY and back
    resume, finish the sweep, fit the image-ellipse
    test the alignment condition; if not aligned, step by J^-1((C, F) - p) and go on

Successive sweeps alternate direction so joint 6 swings between two angles. Two guards the
paper does not name, which the product's loop shares: the first sweep's axis image must lie
inside the image (else AXIS_NOT_VISIBLE: the peg would go where the camera cannot see), and a
probe or step that would leave the workspace is reversed or clipped. With the goal's
STOP_RULE_PAPER the stop is the paper's too. No ROS here.
"""

from __future__ import annotations

import numpy as np

from peg_align_control.axis_image import AxisImage, axis_image
from peg_align_control.procedure import Measurement, PositionRow, Procedure, first_sweep_direction
from peg_align_control.protocols import Outcome, Phase, Pose, Sweep


class PaperLoop(Procedure):
    def _align(self) -> tuple[Outcome, str]:
        s = self.settings
        theta_a = self._here().theta6
        direction = first_sweep_direction(theta_a, s.sweep_angle_rad, self.joint_limits_rad)
        last = 'no position was fitted'
        for self.position in range(1, s.max_positions + 1):
            base = self._here()
            row = PositionRow(self.position, base.x, base.y)
            self.positions.append(row)
            theta_b = theta_a + direction * s.sweep_angle_rad
            sweep, measured = self._sweep_and_probe(row, base, theta_a, theta_b)
            fit = sweep.fit
            if self.position == 1:
                self._check_axis_in_view(axis_image(sweep))
            verdict = self.condition.check(fit.size_px2, fit.size_noise_px2, fit.size_sigma_px2,
                                           row.swept_rad / s.sweep_angle_rad)
            last = verdict.reason
            if verdict.aligned and not verdict.apply_last_step:
                return Outcome.ALIGNED, f'aligned at position {self.position}: {verdict.reason}'
            motion = self._step(row, base, measured, AxisImage(fit.c, fit.f, 'affine'))
            if verdict.aligned:
                return Outcome.ALIGNED, self._aligned_message(self.position, verdict.reason, motion)
            theta_a, direction = theta_b, -direction
        return Outcome.NOT_CONVERGED, f'not aligned within {s.max_positions} positions: last {last}'

    def _sweep_and_probe(self, row: PositionRow, base: Pose, theta_a: float,
                         theta_b: float) -> tuple[Sweep, Measurement]:
        """One sweep from theta_a to theta_b, frozen mid-way for the probes. A singular J is
        raised only when a step needs it, so a position already aligned never fails on it."""
        theta_mid = (theta_a + theta_b) / 2
        self._phase(Phase.SWEEPING)
        row.sweep_id = self.vision.start_sweep()
        self._move(base.x, base.y, base.z, theta_mid)
        self.vision.pause_sweep()
        measured = self._probe_at(row, Pose(base.x, base.y, base.z, theta_mid))
        self.vision.resume_sweep()
        self._phase(Phase.SWEEPING)
        self._move(base.x, base.y, base.z, theta_b)
        sweep = self._finish_sweep(row)
        row.swept_rad = abs(theta_b - theta_a)
        return sweep, measured

    def _step(self, row: PositionRow, base: Pose, measured: Measurement, target: AxisImage) -> np.ndarray:
        """One open-loop step by J^-1(target - p), shortened to stay in the workspace."""
        row.target_u, row.target_v, row.target_model = target.u, target.v, target.model
        jacobian = measured.require()
        step = self._inside_workspace(base, jacobian.step_to((target.u, target.v), measured.p))
        self._phase(Phase.STEPPING)
        self._take(step)
        pose = self._here()
        row.step_x, row.step_y = pose.x - base.x, pose.y - base.y
        return step.motion
