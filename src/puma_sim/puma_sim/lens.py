"""The wrist camera's lens: Brown-Conrady distortion and vignetting.

No ROS here. Distortion follows OpenCV's model (so `cv2.calibrateCamera` recovers these very
coefficients): in normalised pinhole coordinates x = (u - cx) / f, y = (v - cy) / f, with
r^2 = x^2 + y^2,

    x_d = x (1 + k1 r^2 + k2 r^4) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4) + p1 (r^2 + 2 y^2) + 2 p2 x y

and the distorted pixel is u_d = f x_d + cx, v_d = f y_d + cy (f, cx, cy from camera.Intrinsics:
`camera_fov_rad` sets the focal length, which the distorted image shares; with barrel
distortion, k1 < 0, the image then sees more than that field of view).

A distorted frame is the pinhole rendering resampled: each output pixel takes the pinhole
image at the point the lens bends it from (`LensWarp`, computed once per camera). That point
can lie outside the pinhole image (barrel distortion pulls the periphery in), so the pinhole
frame is rendered on a canvas that covers all of them (`LensWarp.canvas`, a window of the
pinhole image with possibly negative origin; camera.projection_matrix renders any window).

The resampling is bilinear with precomputed indices and weights rather than cv2.remap:
cv2.remap rounds every sample position to 1/32 px (its fixed-point tables), which would move a
2 px hole's centroid by up to 0.016 px against the truth; the exact gather costs about 1 ms a
frame. Resampling pixel averages aliases a small blob's centroid where the lens compresses the
image (up to ~0.08 px at the realistic preset's periphery), so the pixels a supersampled hole
window covers are redone from its samples (`LensWarp.refine`: the mean of ss x ss points over
each output pixel's footprint), which keeps the windows' accuracy through the lens.

A lens whose radial profile turns back before the image corner (e.g. k1 = -0.2 with k2 = 0 at
an 84 deg field of view) would image one scene ray at two places and leave the corners with
none: `imaging_problem` refuses it and says what k2 would do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import ArrayLike

    from puma_sim.camera import Intrinsics

CANVAS_MARGIN_PX = 2        # pinhole pixels around the farthest sample (bilinear support + rounding)
MAX_CANVAS_AREA_RATIO = 4.0  # a lens needing a bigger pinhole canvas is refused (rendering cost)
_NEWTON_ITERATIONS = 30
_CONVERGED = 1e-10           # normalised units (~1e-8 px)


@dataclass(frozen=True)
class Distortion:
    """Brown-Conrady coefficients (OpenCV order k1, k2, p1, p2); all zero = a pinhole."""

    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0

    @property
    def is_zero(self) -> bool:
        return self.k1 == 0.0 and self.k2 == 0.0 and self.p1 == 0.0 and self.p2 == 0.0

    def apply(self, x: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Normalised pinhole (x, y) -> normalised distorted (x_d, y_d)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + self.k2 * r2)
        return (x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
                y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y)

    def fold_radius(self) -> float:
        """Normalised pinhole radius where r (1 + k1 r^2 + k2 r^4) stops growing (inf: never).

        Past it the radial model turns back: rays further out would land nearer the centre.
        """
        # d/dr [r + k1 r^3 + k2 r^5] = 1 + 3 k1 s + 5 k2 s^2 with s = r^2: its smallest root s > 0.
        a, b = 5.0 * self.k2, 3.0 * self.k1
        if a == 0.0:
            return math.sqrt(-1.0 / b) if b < 0.0 else math.inf
        disc = b * b - 4.0 * a
        if disc < 0.0:
            return math.inf
        roots = [(-b - math.sqrt(disc)) / (2.0 * a), (-b + math.sqrt(disc)) / (2.0 * a)]
        positive = [s for s in roots if s > 0.0]
        return math.sqrt(min(positive)) if positive else math.inf

    def invert(self, x_d: ArrayLike, y_d: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Normalised distorted -> pinhole (x, y) on the lens's inner branch; NaN where there is none.

        Newton's method on the 2 x 2 system from (x_d, y_d) itself; each step is kept inside the
        fold radius, so it cannot jump to the outer branch.
        """
        xd, yd = np.asarray(x_d, dtype=float), np.asarray(y_d, dtype=float)
        x, y = xd.copy(), yd.copy()
        k1, k2, p1, p2 = self.k1, self.k2, self.p1, self.p2
        limit = self.fold_radius()
        for _ in range(_NEWTON_ITERATIONS):
            fx, fy = self.apply(x, y)
            ex, ey = fx - xd, fy - yd
            if np.all(np.hypot(ex, ey) < _CONVERGED):  # (a NaN is not converged)
                break
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + k2 * r2)
            d_radial = 2.0 * (k1 + 2.0 * k2 * r2)  # d radial / d x = d_radial * x
            j11 = radial + d_radial * x * x + 2.0 * p1 * y + 6.0 * p2 * x
            j12 = j21 = d_radial * x * y + 2.0 * p1 * x + 2.0 * p2 * y  # (the Jacobian is symmetric)
            j22 = radial + d_radial * y * y + 6.0 * p1 * y + 2.0 * p2 * x
            det = j11 * j22 - j12 * j21
            with np.errstate(divide='ignore', invalid='ignore'):
                x_new = x - (j22 * ex - j12 * ey) / det
                y_new = y - (j11 * ey - j21 * ex) / det
            if math.isfinite(limit):
                r_new = np.hypot(x_new, y_new)
                cap = 0.999 * limit
                with np.errstate(divide='ignore', invalid='ignore'):
                    scale = np.where(r_new > cap, cap / r_new, 1.0)
                x_new, y_new = x_new * scale, y_new * scale
            x, y = x_new, y_new
        fx, fy = self.apply(x, y)
        bad = ~(np.hypot(fx - xd, fy - yd) < _CONVERGED) | (np.hypot(x, y) >= limit)
        return np.where(bad, np.nan, x), np.where(bad, np.nan, y)


def _remap_pixels(intr: Intrinsics, distortion: Distortion, u: ArrayLike, v: ArrayLike,
                  remap: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Pixel positions through `remap`, a map of normalised coordinates x = (u - cx) / f,
    y = (v - cy) / f; as they are (float arrays) through a lens without distortion."""
    u, v = np.asarray(u, dtype=float), np.asarray(v, dtype=float)
    if distortion.is_zero:
        return u, v
    f, (cu, cv) = intr.focal_px, intr.center
    x, y = remap((u - cu) / f, (v - cv) / f)
    return f * x + cu, f * y + cv


def distort_pixels(intr: Intrinsics, distortion: Distortion, u: ArrayLike,
                   v: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole pixel positions -> where the lens images them (NaN past the lens's fold radius)."""
    def bend(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xd, yd = distortion.apply(x, y)
        outside = np.hypot(x, y) >= distortion.fold_radius()
        return np.where(outside, np.nan, xd), np.where(outside, np.nan, yd)

    return _remap_pixels(intr, distortion, u, v, bend)


def undistort_pixels(intr: Intrinsics, distortion: Distortion, u: ArrayLike,
                     v: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Distorted pixel positions -> the pinhole positions the lens images there."""
    return _remap_pixels(intr, distortion, u, v, distortion.invert)


def _border(intr: Intrinsics, per_side: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Points along the image's outer edge (pixel footprints, -0.5 .. W - 0.5)."""
    W, H = intr.width, intr.height
    s = np.linspace(0.0, 1.0, per_side)
    us = np.concatenate([s * W, np.full_like(s, W), (1 - s) * W, np.zeros_like(s)]) - 0.5
    vs = np.concatenate([np.zeros_like(s), s * H, np.full_like(s, H), (1 - s) * H]) - 0.5
    return us, vs


def _pinhole_extent(intr: Intrinsics, d: Distortion, per_side: int = 64) -> tuple[float, float] | None:
    """Width and height (px) of the pinhole field the image's border comes from (None: it folds)."""
    pu, pv = undistort_pixels(intr, d, *_border(intr, per_side))
    if not (np.all(np.isfinite(pu)) and np.all(np.isfinite(pv))):
        return None
    return float(np.max(pu) - np.min(pu)) + 1.0, float(np.max(pv) - np.min(pv)) + 1.0


def _affordable(intr: Intrinsics, extent: tuple[float, float] | None) -> bool:
    return extent is not None and extent[0] * extent[1] <= MAX_CANVAS_AREA_RATIO * intr.width * intr.height


def imaging_problem(intr: Intrinsics, distortion: Distortion) -> str | None:
    """Why this lens cannot form the whole image from one pinhole canvas (None when it can)."""
    if distortion.is_zero:
        return None
    d = distortion
    extent = _pinhole_extent(intr, d)
    if _affordable(intr, extent):
        return None
    k2 = _least_k2(intr, d)
    hint = f'; distortion_k2 >= {k2:.3f} would do' if k2 is not None else ''
    if extent is None:
        f, (cu, cv) = intr.focal_px, intr.center
        corner = math.hypot(cu + 0.5, cv + 0.5) / f
        fold = d.fold_radius()
        peak = fold * (1.0 + d.k1 * fold ** 2 + d.k2 * fold ** 4)
        return (f'distortion_k1 = {d.k1:g}, distortion_k2 = {d.k2:g} turn back before the image corner: '
                f'the distorted radius peaks at {peak:.3f} (normalised, {math.degrees(math.atan(fold)):.0f} '
                f'deg off axis) but the corner is at {corner:.3f} (f = {intr.focal_px:.1f} px){hint}, or '
                f'use a smaller |k1| or a narrower camera_fov_rad')
    return (f'distortion_k1 = {d.k1:g}, distortion_k2 = {d.k2:g} image a pinhole field of '
            f'{extent[0]:.0f} x {extent[1]:.0f} px, more than {MAX_CANVAS_AREA_RATIO:g} x the image: '
            f'too costly to render{hint}, or use a smaller |k1|')


def _least_k2(intr: Intrinsics, d: Distortion) -> float | None:
    """The smallest k2 (rounded up to 0.001, at most 1) with which this lens is usable."""
    def ok(k2: float) -> bool:
        return _affordable(intr, _pinhole_extent(intr, Distortion(d.k1, k2, d.p1, d.p2), 16))
    lo, hi = d.k2, 1.0
    if not ok(hi):
        return None
    while hi - lo > 5e-4:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return math.ceil(hi * 1000.0) / 1000.0


def _bilinear(a: np.ndarray, b: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices (4 x N) and weights (4 x N) of the bilinear neighbours of the points (a, b)
    (column, row) of an image `width` wide."""
    i0, j0 = np.floor(a).astype(np.int64), np.floor(b).astype(np.int64)
    fa, fb = a - i0, b - j0
    index = np.stack([j0 * width + i0, j0 * width + i0 + 1, (j0 + 1) * width + i0, (j0 + 1) * width + i0 + 1])
    weight = np.stack([(1 - fa) * (1 - fb), fa * (1 - fb), (1 - fa) * fb, fa * fb]).astype(np.float32)
    return index, weight


def _gather(image: np.ndarray, index: np.ndarray, weight: np.ndarray) -> np.ndarray:
    flat = image.reshape(-1)
    out = weight[0] * flat[index[0]]
    for k in range(1, 4):
        out += weight[k] * flat[index[k]]
    return out


@dataclass(frozen=True, eq=False)
class LensWarp:
    """Pinhole canvas -> distorted image: `canvas` is the window (col0, row0, width, height) of the
    pinhole image to render; `apply` resamples it bilinearly into the H x W distorted frame, and
    `refine` redoes the pixels a supersampled window covers from its samples."""

    intr: Intrinsics
    distortion: Distortion
    canvas: tuple[int, int, int, int]
    shape: tuple[int, int]
    index: np.ndarray     # 4 x (H W) flat canvas indices of each output pixel's bilinear neighbours
    weight: np.ndarray    # 4 x (H W) their weights (float32)
    source: np.ndarray    # 2 x H x W pinhole (u, v) each output pixel's centre comes from
    jacobian: np.ndarray  # 2 x 2 x H x W d(pinhole u, v) / d(output u, v)
    reach_px: float       # largest half-extent of an output pixel's footprint on the pinhole image
    spread: float         # largest output px per pinhole px (the lens's strongest magnification)

    def apply(self, pinhole: np.ndarray) -> np.ndarray:
        return _gather(pinhole, self.index, self.weight).reshape(self.shape)

    def refine(self, image: np.ndarray, samples: np.ndarray, window: tuple[int, int, int, int],
               ss: int) -> None:
        """Overwrite, in `image` (the applied frame), the pixels whose footprint lies inside
        `window` (a pinhole window rendered at ss x ss `samples` per pixel): each becomes the mean of
        ss x ss points spread over its footprint, so the window keeps its supersampling through the
        lens (resampling its pixel averages would alias a hole's centroid by up to ~0.08 px)."""
        c0, r0, w, h = window
        # Only the output pixels near the window's image (its centre through the lens).
        cu, cv = distort_pixels(self.intr, self.distortion, c0 + (w - 1) / 2, r0 + (h - 1) / 2)
        half = (max(w, h) / 2 + 1) * self.spread + 2
        H, W = self.shape
        i0, i1 = max(int(cu - half), 0), min(int(cu + half) + 1, W)
        j0, j1 = max(int(cv - half), 0), min(int(cv + half) + 1, H)
        if i1 <= i0 or j1 <= j0:
            return
        su, sv = self.source[0, j0:j1, i0:i1], self.source[1, j0:j1, i0:i1]
        m = self.reach_px + 1.0 / ss
        inside = ((su >= c0 - 0.5 + m) & (su <= c0 + w - 0.5 - m)
                  & (sv >= r0 - 0.5 + m) & (sv <= r0 + h - 0.5 - m))
        rows, cols = np.nonzero(inside)
        if len(rows) == 0:
            return
        ou, ov = _footprint_offsets(ss)
        J = self.jacobian[:, :, j0 + rows, i0 + cols]
        pu = su[rows, cols][:, None] + J[0, 0][:, None] * ou + J[0, 1][:, None] * ov
        pv = sv[rows, cols][:, None] + J[1, 0][:, None] * ou + J[1, 1][:, None] * ov
        # Sample k of pixel c0 + i sits at c0 + i - 0.5 + (k + 0.5) / ss (camera.render_grey).
        index, weight = _bilinear(((pu - c0 + 0.5) * ss - 0.5).ravel(), ((pv - r0 + 0.5) * ss - 0.5).ravel(),
                                  w * ss)
        image[j0 + rows, i0 + cols] = _gather(samples, index, weight).reshape(len(rows), -1).mean(axis=1)


@lru_cache(maxsize=8)
def lens_warp(intr: Intrinsics, distortion: Distortion) -> LensWarp:
    """The resampling of a pinhole frame into this lens's image (cached per camera)."""
    problem = imaging_problem(intr, distortion)
    if problem:
        raise ValueError(problem)
    W, H = intr.width, intr.height
    vd, ud = np.mgrid[0:H, 0:W].astype(float)
    pu, pv = undistort_pixels(intr, distortion, ud.ravel(), vd.ravel())
    if not (np.all(np.isfinite(pu)) and np.all(np.isfinite(pv))):
        raise ValueError(f'{distortion} cannot be inverted over the whole image')
    c0 = int(math.floor(pu.min())) - CANVAS_MARGIN_PX
    r0 = int(math.floor(pv.min())) - CANVAS_MARGIN_PX
    w = int(math.ceil(pu.max())) + CANVAS_MARGIN_PX + 1 - c0
    h = int(math.ceil(pv.max())) + CANVAS_MARGIN_PX + 1 - r0
    index, weight = _bilinear(pu - c0, pv - r0, w)
    source = np.stack([pu.reshape(H, W), pv.reshape(H, W)])
    jacobian = np.stack([np.stack(np.gradient(source[k], axis=(1, 0))) for k in range(2)])
    reach = float(np.max(0.5 * (np.abs(jacobian[:, 0]) + np.abs(jacobian[:, 1]))))
    det = jacobian[0, 0] * jacobian[1, 1] - jacobian[0, 1] * jacobian[1, 0]
    spread = float(np.max(np.hypot(np.hypot(jacobian[0, 0], jacobian[0, 1]),
                                   np.hypot(jacobian[1, 0], jacobian[1, 1])) / np.abs(det)))  # >= ||J^-1||
    for array in (index, weight, source, jacobian):
        array.setflags(write=False)  # shared by every frame (cached)
    return LensWarp(intr, distortion, (c0, r0, w, h), (H, W), index, weight, source, jacobian, reach, spread)


@lru_cache(maxsize=4)
def _footprint_offsets(ss: int) -> tuple[np.ndarray, np.ndarray]:
    """(1 x ss^2) u and v offsets of ss x ss points spread evenly over a pixel, about its centre."""
    offsets = (np.arange(ss) + 0.5) / ss - 0.5
    ou, ov = np.meshgrid(offsets, offsets)
    return ou.reshape(1, -1), ov.reshape(1, -1)


@lru_cache(maxsize=8)
def vignetting_gain(width: int, height: int, corner_loss: float) -> np.ndarray:
    """H x W brightness factor: a cos^4-shaped falloff, 1 at the centre, 1 - corner_loss at the corners.

    gain = 1 / (1 + a rho^2)^2, rho = distance from the centre / distance of the corner pixels:
    the natural cos^4 law of a pinhole at an equivalent focal length, scaled by `corner_loss`.
    """
    cu, cv = (width - 1) / 2.0, (height - 1) / 2.0
    v, u = np.mgrid[0:height, 0:width].astype(float)
    rho2 = ((u - cu) ** 2 + (v - cv) ** 2) / (cu ** 2 + cv ** 2)
    a = 1.0 / math.sqrt(1.0 - corner_loss) - 1.0
    gain = (1.0 / (1.0 + a * rho2) ** 2).astype(np.float32)
    gain.setflags(write=False)  # shared by every frame (cached)
    return gain
