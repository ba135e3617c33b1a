"""Where the rotation axis meets the work surface, in the image: the target of each step.

The paper takes the image-ellipse centre (C, F) of the affine model u = A cos + B sin + C.
A pinhole camera does not see the hole's circle affinely: the circle (centre O on the axis,
radius R, parameter theta) maps to the image by a plane homography,

    u = (h11 cos + h12 sin + h13) / (h31 cos + h32 sin + 1)
    v = (h21 cos + h22 sin + h23) / (h31 cos + h32 sin + 1)

and O itself (cos = sin = 0) images at exactly (h13, h23). The affine centre is off by a
perspective bias that grows with the ellipse: on the simulator's camera, 5 to 34 px for the
first ~100 mm ellipse, where (h13, h23) is within 1.6 px (median 0.5 px) with 0.1 px tracking
noise (benchmarks/bench_axis_image.py). Multiplying out gives a
linear least-squares problem in the eight h (the DLT), solved here on centred, scaled data.

For a small ellipse the two extra parameters are not determined (the samples hardly move),
while the affine centre's bias vanishes (~0.002 px at 33 px^2): below `PROJECTIVE_MIN_SIZE_PX2`
the affine centre is used, as in the paper; so the final, accuracy-setting sweeps are exactly
the paper's estimator. No ROS here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from peg_align_control.protocols import Sweep

PROJECTIVE_MIN_SIZE_PX2 = 100.0  # radius ~5.6 px


@dataclass(frozen=True)
class AxisImage:
    u: float
    v: float
    # 'projective' or 'affine' (or 'recentre', 'clear of peg': not an axis image, a point to step a hole to)
    model: str


def projective_centre(theta: ArrayLike, u: ArrayLike, v: ArrayLike) -> tuple[float, float]:
    """(h13, h23) of the homography fit; raises ValueError when the data do not determine it."""
    theta, u, v = (np.asarray(x, dtype=float).ravel() for x in (theta, u, v))
    u0, v0 = u.mean(), v.mean()
    scale = max(np.sqrt(np.mean((u - u0) ** 2 + (v - v0) ** 2)), 1e-9)
    x, y = (u - u0) / scale, (v - v0) / scale
    c, s = np.cos(theta), np.sin(theta)
    one, zero = np.ones_like(c), np.zeros_like(c)
    design = np.vstack([np.column_stack([c, s, one, zero, zero, zero, -x * c, -x * s]),
                        np.column_stack([zero, zero, zero, c, s, one, -y * c, -y * s])])
    h, _, rank, sv = np.linalg.lstsq(design, np.concatenate([x, y]), rcond=None)
    if rank < 8 or sv[-1] < 1e-9 * sv[0]:
        raise ValueError('the samples do not determine a homography')
    return float(h[2] * scale + u0), float(h[5] * scale + v0)


def axis_image(sweep: Sweep) -> AxisImage:
    """The step's target for one sweep (`protocols.Sweep`)."""
    fit = sweep.fit
    affine = AxisImage(float(fit.c), float(fit.f), 'affine')
    if fit.size_px2 < PROJECTIVE_MIN_SIZE_PX2 or len(sweep.theta) < 8:
        return affine
    try:
        cu, cv = projective_centre(sweep.theta, sweep.u, sweep.v)
    except ValueError:
        return affine
    # A projective centre further from the affine one than the ellipse is large is a bad fit.
    radius = np.sqrt(2 * fit.size_px2 / np.pi)
    if not (np.isfinite(cu) and np.isfinite(cv)) or np.hypot(cu - fit.c, cv - fit.f) > radius:
        return affine
    return AxisImage(cu, cv, 'projective')
