"""When a sweep has seen enough: the running image-ellipse against what its step will need.

A sweep serves two ends. Its centre is the target of the step that follows, and its size is
the alignment condition's evidence. Neither needs the paper's fixed quarter turn, but what each
needs differs:

- An ellipse that is clearly not aligned (its size, less K sigma, above the tolerance and the
  noise bound) feeds a step whose landing the next sweep judges. That step should land within
  `REACH_SHARE` of the tolerance's radius, so that the next sweep is the last.
- Every other sweep runs the goal's sweep angle, as the paper's does: above all the last one,
  whose centre the last step aims at and which so sets the final accuracy. On the simulator a
  last sweep ended at 62 or 77 degrees, when its centre had seemed to settle, left the peg
  0.19 and 0.07-0.1 mm off where full quarter turns leave a median 0.04 mm.

The fit's own sigma is necessary, not sufficient. On the simulator the centre of a short arc
is off by several of its sigmas: the tracker's small errors are not white but follow the
hole's place in the image (next to the peg's tip, where the aligned hole sits), and a large
ellipse's projective axis image (axis_image.py) carries perspective that a short arc cannot pin
down. So the step's target is also judged by its own convergence: the estimates over the last
`CONVERGENCE_ARC_RAD` of sweep must all agree with the newest to the same need.

No sweep ends before `min_arc_rad`, which the loop sets to the arc that locates the axis image
(alignment.LOCATING_ARC_SHARE of the goal's sweep angle), so the mount is judged on the same
evidence as with full sweeps. No ROS here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from peg_align_control.alignment_condition import AlignmentCondition
from peg_align_control.axis_image import AxisImage, axis_image

if TYPE_CHECKING:
    from peg_align_control.protocols import Sweep

REACH_SHARE = 0.5  # of the tolerance's radius (0.56 px for 1 px^2): where a step should land
CONVERGENCE_ARC_RAD = math.radians(20.0)


def radius_px(size_px2: float) -> float:
    """The radius of the circle whose paper size (eq. 3) this is: S = pi r^2."""
    return math.sqrt(max(size_px2, 0.0) / math.pi)


@dataclass
class SweepJudge:
    """Judges one sweep's running fits, in the order they come (`enough` after each chunk)."""

    condition: AlignmentCondition
    min_arc_rad: float
    _targets: list[tuple[float, AxisImage]] = field(default_factory=list)
    _last: bool = False  # a fit showed this sweep will pass the alignment condition: no more fits

    def wants_fit(self, arc_rad: float) -> bool:
        """Whether a running fit at this arc can matter: estimates start a convergence arc
        before the shortest sweep allowed, and a fit needs 10 deg."""
        first = max(self.min_arc_rad - CONVERGENCE_ARC_RAD, math.radians(10.0))
        return not self._last and arc_rad >= first - 1e-9

    def reach_px(self) -> float:
        return REACH_SHARE * radius_px(self.condition.size_tolerance_px2)

    def enough(self, sweep: Sweep, arc_rad: float) -> str:
        """Why the sweep so far (`protocols.Sweep`, its running fit) suffices; '' while not."""
        fit = sweep.fit
        size, sigma_size, sigma_centre = fit.size_px2, fit.size_sigma_px2, fit.center_sigma_px
        if not all(math.isfinite(x) for x in (size, sigma_size, sigma_centre)):
            return ''
        target = axis_image(sweep)
        self._targets.append((arc_rad, target))
        if arc_rad < self.min_arc_rad:
            return ''
        bound = max(self.condition.size_tolerance_px2,
                    self.condition.noise_bound_px2(fit.size_noise_px2, sigma_size))
        k = self.condition.k_sigma
        self._last = size + k * sigma_size <= self.condition.size_tolerance_px2
        if size - k * sigma_size <= bound:
            return ''  # it may be the last sweep: the whole angle
        need = self.reach_px()
        if target.model != 'projective' and sigma_centre > need:
            return ''
        moved = self._moved_px(arc_rad, target)
        if moved is None or moved > need:
            return ''
        return (f'size {size:.3g} px^2, clearly not aligned; the {target.model} axis image moved {moved:.2g} '
                f'px over the last {math.degrees(CONVERGENCE_ARC_RAD):.0f} deg (<= {need:.2g} px, enough for '
                f'the next step)')

    def _moved_px(self, arc_rad: float, target: AxisImage) -> float | None:
        """How far the estimates over the last CONVERGENCE_ARC_RAD lie from the newest (None
        while the sweep has not run that far beyond its first estimate)."""
        if arc_rad - self._targets[0][0] < CONVERGENCE_ARC_RAD - 1e-9:
            return None
        recent = [t for a, t in self._targets if arc_rad - a <= CONVERGENCE_ARC_RAD + 1e-9]
        return max(math.hypot(t.u - target.u, t.v - target.v) for t in recent)
