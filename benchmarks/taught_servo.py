"""Baseline B: a taught, uncalibrated image servo (a benchmark tool, not the product).

No ROS here. Taught once by showing: with the peg placed over the hole, the hole's image
position is recorded. Later the robot servos the hole's image back to that position: an image
Jacobian J (pixels per metre of tool X, Y) from two probe moves, then steps dx = J^-1 (target -
now), with J updated after every step by Broyden's rank-one rule from what the step did. No
turn of joint 6 and no calibration, but the teaching must be redone whenever the camera moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ServoSettings:
    probe_step_m: float = 0.005   # as the product's probes
    tolerance_px: float = 0.1     # done when the hole is this close to its taught image position
    max_steps: int = 15
    max_step_m: float = 0.04      # a step is cut to this length (J is only local)
    min_step_m: float = 1e-5      # a step this short would move nothing: stop there


class BroydenServo:
    """The servo's state: the taught image position and the current Jacobian."""

    def __init__(self, target_px, settings: ServoSettings = ServoSettings()):
        self.target = np.asarray(target_px, dtype=float)
        self.settings = settings
        self.J: np.ndarray | None = None

    def probe_jacobian(self, at_px, after_x_px, after_y_px, steps_m=None) -> np.ndarray:
        """J from the image positions before and after a probe along X and along Y (each from
        the same start), of `steps_m` (signed: a probe at the workspace edge goes the other way;
        default probe_step_m both)."""
        hx, hy = steps_m if steps_m is not None else (self.settings.probe_step_m,) * 2
        at = np.asarray(at_px, dtype=float)
        self.J = np.column_stack([(np.asarray(after_x_px) - at) / hx, (np.asarray(after_y_px) - at) / hy])
        return self.J

    def error_px(self, now_px) -> float:
        return float(np.hypot(*(self.target - np.asarray(now_px, dtype=float))))

    def step(self, now_px) -> np.ndarray | None:
        """The next tool translation (m, X and Y), or None when the hole is at its taught place
        (or the step would be too short to move the robot)."""
        if self.J is None:
            raise RuntimeError('probe first: no image Jacobian yet')
        if self.error_px(now_px) <= self.settings.tolerance_px:
            return None
        if abs(np.linalg.det(self.J)) < 1e-9 * max(np.abs(self.J).max(), 1.0) ** 2:
            raise np.linalg.LinAlgError('the image Jacobian is singular')
        dx = np.linalg.solve(self.J, self.target - np.asarray(now_px, dtype=float))
        length = math.hypot(*dx)
        if length < self.settings.min_step_m:
            return None
        if length > self.settings.max_step_m:
            dx *= self.settings.max_step_m / length
        return dx

    def broyden_update(self, moved_m, image_moved_px) -> None:
        """J += (du - J dx) dx^T / (dx^T dx): the least change of J that explains the step."""
        dx = np.asarray(moved_m, dtype=float)
        du = np.asarray(image_moved_px, dtype=float)
        denom = float(dx @ dx)
        if denom > 0:
            self.J = self.J + np.outer(du - self.J @ dx, dx) / denom
