"""Steps aimed clear of the peg's image: where a move should put the hole so that it lands in view.

The step's target, the axis image, lies where the peg's axis meets the table: in the image, just
beyond the peg's tip, or under the tip on mounts that look along the peg. A move lands off its
aim by some share of the image motion it was aimed to make (J, measured at the start, is off by
10-30% over a first step of 100 mm: perspective). Aimed at the axis image itself, a landing that
falls short or long by a few pixels puts the hole behind the peg's tip: the loop then backs off
and the tracker, hidden for seconds, may take a fainter spot for the hole or lose it.

The rule: every move that is not the last is aimed at the point nearest its target that lies at
least `min_clearance_px` plus `error_share` of the move's image length clear of the peg's
self-mask (the tracker's, learned from the images), and inside the image. Its landing is then in
view whatever its error, and each later correction is shorter, so its aim lies nearer the target;
the corrections approach the target from the clear side and end on it. A target closer to the
peg than `min_clearance_px` (the axis image under the tip) is approached to the nearest point
that clear of it: the sweep there is made in view, and only the last step, which the alignment
needs, puts the hole where the peg's image may hide it. Without a mask (not learned yet) the aim
is the target.

The alternative, to aim at the target and back off a landing that is hidden, costs one to four
moves on most first steps and, when the back-off does not show the hole again, the goal. To aim
further off costs a longer correction, which the kept J makes in one small move.

No ROS here: numpy on the mask image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


@dataclass(frozen=True)
class ClearAim:
    """How clear of the peg's image a move's landing must be."""

    min_clearance_px: float = 2.0  # the sweep planner's least clearance (sweep_plan.SweepLimits)
    error_share: float = 0.25  # a move lands within this share of its image motion of its aim
    border_margin_px: float = 10.0  # the aim stays this far inside the image
    max_shift_px: float = 80.0  # an aim further than this from the target: none found (aim at it)


class PegImage:
    """The peg's self-mask as the tracker learned it: where the peg hides the table."""

    def __init__(self, mask: np.ndarray) -> None:
        mask = np.asarray(mask) > 0
        self.height, self.width = mask.shape
        self._mask = mask
        # The silhouette's outline (mask pixels with a 4-neighbour off the mask, or on the image
        # border): distances to it are the clearance of the points off the mask.
        padded = np.pad(mask, 1, constant_values=False)
        inner = (padded[1:-1, :-2] & padded[1:-1, 2:] & padded[:-2, 1:-1] & padded[2:, 1:-1])
        rows, cols = np.nonzero(mask & ~inner)
        self._outline = np.column_stack([cols, rows]).astype(float)

    @property
    def empty(self) -> bool:
        return len(self._outline) == 0

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """px from each (u, v) point to the peg's image: <= 0 on it, inf without a mask."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        if self.empty:
            return np.full(len(points), math.inf)
        out = np.empty(len(points))
        for start in range(0, len(points), 2048):  # bounded memory: 2048 x outline distances
            chunk = points[start:start + 2048]
            gaps = np.hypot(chunk[:, None, 0] - self._outline[None, :, 0],
                            chunk[:, None, 1] - self._outline[None, :, 1])
            out[start:start + 2048] = gaps.min(axis=1)
        cols = np.clip(np.rint(points[:, 0]).astype(int), 0, self.width - 1)
        rows = np.clip(np.rint(points[:, 1]).astype(int), 0, self.height - 1)
        out[self._mask[rows, cols]] = 0.0
        return out

    def nearest_clear(self, target: ArrayLike, need_px: float, border_px: float,
                      max_shift_px: float) -> np.ndarray | None:
        """The point nearest `target` at least `need_px` clear of the peg's image and `border_px`
        inside the image (the target itself when it is), or None within `max_shift_px`."""
        target = np.asarray(target, dtype=float)
        if self._usable(target[None, :], need_px, border_px)[0]:
            return target
        for radius in np.arange(0.5, max_shift_px + 0.25, 0.5):
            angles = np.linspace(0.0, 2 * math.pi, max(16, int(2 * math.pi * radius)), endpoint=False)
            ring = target + radius * np.column_stack([np.cos(angles), np.sin(angles)])
            ok = self._usable(ring, need_px, border_px)
            if ok.any():
                return ring[ok][np.argmax(self.clearance(ring[ok]))]
        return None

    def _usable(self, points: np.ndarray, need_px: float, border_px: float) -> np.ndarray:
        inside = ((points[:, 0] >= border_px) & (points[:, 0] <= self.width - 1 - border_px)
                  & (points[:, 1] >= border_px) & (points[:, 1] <= self.height - 1 - border_px))
        ok = inside.copy()
        ok[inside] = self.clearance(points[inside]) >= need_px
        return ok


def reachable_target(peg: PegImage | None, target: ArrayLike, rule: ClearAim) -> np.ndarray:
    """Where the moves before the last should bring the hole: the target, or, when it lies within
    `min_clearance_px` of the peg's image, the nearest point that clear of it."""
    target = np.asarray(target, dtype=float)
    if peg is None or peg.empty:
        return target
    clear = peg.nearest_clear(target, rule.min_clearance_px, 0.0, rule.max_shift_px)
    return target if clear is None else clear


def aim(peg: PegImage | None, target: ArrayLike, start: ArrayLike, rule: ClearAim) -> np.ndarray:
    """Where to aim a move of the hole from `start` to `target` so that it lands clear of the
    peg's image (module docstring); the target itself without a mask, or when none is found."""
    target = np.asarray(target, dtype=float)
    if peg is None or peg.empty:
        return target
    need = rule.min_clearance_px + rule.error_share * float(np.hypot(*(target - np.asarray(start, float))))
    clear = peg.nearest_clear(target, need, rule.border_margin_px, rule.max_shift_px)
    return target if clear is None else clear
