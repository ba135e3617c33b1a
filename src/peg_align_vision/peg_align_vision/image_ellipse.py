"""The image-ellipse (Yoshimi and Allen 1995): a feature's image path while joint 6 turns.

Sampling (theta_i, u_i, v_i) over part of a turn and solving, by linear least squares,

    u(theta) = A cos(theta) + B sin(theta) + C
    v(theta) = D cos(theta) + E sin(theta) + F

gives the ellipse; its centre (C, F) approximates the image of the rotation axis. Its size

    S = (A^2 + B^2 + D^2 + E^2) * pi / 2          (paper eq. 3, called "area" there)

is pi*(a^2 + b^2)/2 for semi-axes a, b: zero only when the curve is a point, hence the
alignment stop signal. The enclosed area is pi*|A*E - B*D| (Green's theorem); both are given,
under honest names.

No ROS here: plain numpy, unit-tested on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

MIN_SAMPLES = 5
MIN_SPAN_RAD = math.radians(10.0)


class FitRefused(ValueError):
    """The samples cannot give a meaningful image-ellipse; `str(err)` says why."""


@dataclass(frozen=True)
class ImageEllipseFit:
    """One fitted image-ellipse; pixels and radians throughout."""

    a: float
    b: float
    c: float  # centre u
    d: float
    e: float
    f: float  # centre v
    size_px2: float  # paper eq. 3: (a^2 + b^2 + d^2 + e^2) * pi / 2
    area_px2: float  # enclosed area pi * |a e - b d|
    rms_px: float  # rms residual per image coordinate (an estimate of the tracking noise)
    center_sigma_px: float  # 1-sigma radial centre error, sqrt(var c + var f)
    center_sigma_u_px: float
    center_sigma_v_px: float
    size_sigma_px2: float  # 1-sigma of size_px2 (Gaussian noise, exact for the quadratic form)
    size_noise_px2: float  # expected size_px2 from noise alone (what a perfectly aligned feature shows)
    n_samples: int
    theta_start: float  # rad, unwrapped angle of the first sample
    theta_span: float  # rad, signed: last - first (unwrapped)

    @property
    def center(self) -> tuple[float, float]:
        return (self.c, self.f)

    def predict(self, theta: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Image position (u, v) on the fitted ellipse at joint angle(s) theta (rad)."""
        t = np.asarray(theta, dtype=float)
        cos, sin = np.cos(t), np.sin(t)
        return self.a * cos + self.b * sin + self.c, self.d * cos + self.e * sin + self.f


def unwrap(theta: ArrayLike) -> np.ndarray:
    """Joint angles in sample order, made continuous across +-pi (steps > pi taken as wraps)."""
    return np.unwrap(np.asarray(theta, dtype=float))


def fit(theta: ArrayLike, u: ArrayLike, v: ArrayLike) -> ImageEllipseFit:
    """Fit the image-ellipse to samples in time order: theta (rad), u, v (px), equal lengths.

    Raises FitRefused (a ValueError) with the reason for: unequal lengths, non-finite values,
    fewer than MIN_SAMPLES samples, or a theta span under 10 degrees.
    """
    theta = np.asarray(theta, dtype=float).ravel()
    u = np.asarray(u, dtype=float).ravel()
    v = np.asarray(v, dtype=float).ravel()
    if not (len(theta) == len(u) == len(v)):
        raise FitRefused(f'theta, u, v must have equal lengths (got {len(theta)}, {len(u)}, {len(v)})')
    n = len(theta)
    if n < MIN_SAMPLES:
        raise FitRefused(f'{n} samples: at least {MIN_SAMPLES} are needed for an image-ellipse')
    if not (np.isfinite(theta).all() and np.isfinite(u).all() and np.isfinite(v).all()):
        raise FitRefused('non-finite theta, u or v in the samples: drop them before fitting')
    theta = unwrap(theta)
    span = float(theta.max() - theta.min())
    if span < MIN_SPAN_RAD:
        raise FitRefused(f'theta spans {math.degrees(span):.2f} deg: at least '
                         f'{math.degrees(MIN_SPAN_RAD):.0f} deg of joint-6 rotation are needed')

    design = np.column_stack((np.cos(theta), np.sin(theta), np.ones(n)))
    coef, _, rank, _ = np.linalg.lstsq(design, np.column_stack((u, v)), rcond=None)
    if rank < 3:  # cannot happen for a span >= 10 deg, but say so rather than return nonsense
        raise FitRefused('the samples do not determine the ellipse (rank-deficient design)')
    (a, d), (b, e), (c, f) = coef
    residual = np.column_stack((u, v)) - design @ coef
    rms = float(np.sqrt(np.mean(residual ** 2)))

    # Noise variance per coordinate from both residual columns (3 parameters each).
    dof = 2 * (n - 3)
    sigma2 = float(np.sum(residual ** 2) / dof) if dof > 0 else 0.0
    cov = sigma2 * np.linalg.inv(design.T @ design)  # the same for the u and the v column
    var_c = float(cov[2, 2])
    cov_ab = cov[:2, :2]
    size = (a * a + b * b + d * d + e * e) * math.pi / 2
    # x = (a, b) ~ N(mu, Sigma): var(x.x) = 4 mu' Sigma mu + 2 tr(Sigma^2), E(x.x) = mu.mu + tr(Sigma);
    # summed over the u and v rows. The second term keeps the size's sigma honest near zero.
    var_size = (math.pi / 2) ** 2 * sum(
        4.0 * float(m @ cov_ab @ m) + 2.0 * float(np.trace(cov_ab @ cov_ab))
        for m in (np.array([a, b]), np.array([d, e])))
    size_noise = math.pi / 2 * 2.0 * float(np.trace(cov_ab))

    return ImageEllipseFit(
        a=float(a), b=float(b), c=float(c), d=float(d), e=float(e), f=float(f),
        size_px2=float(size), area_px2=float(math.pi * abs(a * e - b * d)), rms_px=rms,
        center_sigma_px=math.sqrt(2.0 * var_c), center_sigma_u_px=math.sqrt(var_c),
        center_sigma_v_px=math.sqrt(var_c), size_sigma_px2=math.sqrt(var_size),
        size_noise_px2=size_noise, n_samples=n, theta_start=float(theta[0]),
        theta_span=float(theta[-1] - theta[0]))
