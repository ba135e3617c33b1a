"""The alignment condition: when is the image-ellipse small enough to stop?

Paper rule (STOP_RULE_PAPER): aligned when the size S = (A^2+B^2+D^2+E^2) pi/2 <= tolerance
(1 px^2 in the paper), and the robot stays where that sweep was made. S <= 1 px^2 still allows
an ellipse of radius ~0.56 px (a circle of S = pi r^2), which at ~0.8 mm/px is ~0.45 mm of
lateral error, and with noisy tracking the test can pass or fail by chance.

Noise-aware rule (STOP_RULE_NOISE_AWARE, the default):

1. Aligned when S <= tolerance (as the paper), OR when S is indistinguishable from the size a
   point feature shows through the fit's own noise: S <= S_noise + k sigma_S, where
   S_noise = E[S | point] and sigma_S come from the fit's residual and design (the fitter's
   `size_noise_px2`, `size_sigma_px2`). With noisy tracking the paper's test may never pass
   although the ellipse is already below what the camera can resolve; another position then
   cannot do better, because each position's centre estimate carries the same noise. That
   branch is capped at `noise_cap_factor` times the tolerance so that a garbage track (huge
   residual, hence huge sigma) is never called aligned, and it needs a sweep of at least
   `MIN_NOISE_ARC_SHARE` of the goal's sweep angle: a planned sweep cut short (the hole next to
   the peg's image) fits a poorly determined ellipse, and its large sigma is ignorance, not
   evidence of a point.
2. Either way the step J^-1((C, F) - p) computed from that last sweep is applied before
   stopping: the centre is the best estimate of the axis image there is, so the final error
   becomes the centre's uncertainty (plus a Jacobian error times a sub-pixel step) instead of
   the residual ellipse radius. This is what brings the error well below the tolerance radius.

Why OR, not AND, with the noise test: requiring the ellipse also to be insignificant (AND)
costs an extra position whenever S <= tolerance is met by a still-measurable ellipse, while
the applied last step already removes that ellipse to within the centre noise; and AND makes
noisy tracking converge never. Both cost positions and buy nothing the last step does not.

No ROS here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum


class StopRule(IntEnum):
    """Align.Goal.STOP_RULE_*."""

    PAPER = 0
    NOISE_AWARE = 1


K_SIGMA = 2.0  # one-sided: a point feature passes ~95% of sweeps
NOISE_CAP_FACTOR = 10.0  # the noise branch never accepts S above 10 x tolerance
MIN_NOISE_ARC_SHARE = 2.0 / 3.0  # ... nor from a sweep shorter than this share of the goal's


def radius_px(size_px2: float) -> float:
    """The radius of the circle whose paper size (eq. 3) this is: S = pi r^2."""
    return math.sqrt(max(size_px2, 0.0) / math.pi)


@dataclass(frozen=True)
class Verdict:
    aligned: bool
    apply_last_step: bool  # move by the last computed step before stopping
    reason: str


@dataclass(frozen=True)
class AlignmentCondition:
    rule: StopRule = StopRule.NOISE_AWARE
    size_tolerance_px2: float = 1.0
    k_sigma: float = K_SIGMA
    noise_cap_factor: float = NOISE_CAP_FACTOR

    def __post_init__(self):
        if not (self.size_tolerance_px2 > 0 and math.isfinite(self.size_tolerance_px2)):
            raise ValueError(f'size tolerance must be a finite number > 0 px^2 '
                             f'(got {self.size_tolerance_px2})')
        if not (self.k_sigma >= 0 and self.noise_cap_factor >= 1):
            raise ValueError('k_sigma must be >= 0 and noise_cap_factor >= 1')

    def noise_bound_px2(self, size_noise_px2: float, size_sigma_px2: float) -> float:
        """Largest S still consistent with a point feature under the fit's noise (0 if unknown)."""
        if not (math.isfinite(size_noise_px2) and math.isfinite(size_sigma_px2)):
            return 0.0
        return min(max(size_noise_px2, 0.0) + self.k_sigma * max(size_sigma_px2, 0.0),
                   self.noise_cap_factor * self.size_tolerance_px2)

    def check(self, size_px2: float, size_noise_px2: float = math.nan,
              size_sigma_px2: float = math.nan, arc_share: float = 1.0) -> Verdict:
        """`arc_share`: the sweep's turn over the goal's sweep angle."""
        tol = self.size_tolerance_px2
        if not math.isfinite(size_px2):
            return Verdict(False, False, f'size {size_px2} px^2 is not a number')
        if size_px2 <= tol:
            return Verdict(True, self.rule == StopRule.NOISE_AWARE,
                           f'size {size_px2:.3g} px^2 <= tolerance {tol:.3g} px^2')
        if self.rule == StopRule.PAPER:
            return Verdict(False, False, f'size {size_px2:.3g} px^2 > tolerance {tol:.3g} px^2')
        bound = self.noise_bound_px2(size_noise_px2, size_sigma_px2)
        if size_px2 <= bound and arc_share < MIN_NOISE_ARC_SHARE:
            return Verdict(False, False, f'size {size_px2:.3g} px^2 > tolerance {tol:.3g} px^2, from a sweep '
                                         f'of {arc_share:.0%} of the sweep angle: too short to call it noise')
        if size_px2 <= bound:
            return Verdict(True, True,
                           f'size {size_px2:.3g} px^2 is within the fit noise of a point '
                           f'({size_noise_px2:.3g} + {self.k_sigma:g} x {size_sigma_px2:.3g} px^2)')
        return Verdict(False, False, f'size {size_px2:.3g} px^2 > tolerance {tol:.3g} px^2 and > '
                                     f'noise bound {bound:.3g} px^2')
