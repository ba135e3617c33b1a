"""Unit tests of peg_align_vision.image_ellipse.fit (no ROS).

The test bed is a circle on a surface projected through a tilted pinhole camera turning about
the joint-6 axis (synthetic.PinholeSweep), sampled uniformly over a quarter turn, N = 100
samples, Gaussian noise sigma = 0.2 px per image coordinate.

Bounds used below, and where they come from:

- Noise. The fit is linear least squares with design X = [cos, sin, 1], the same for u and v,
  so the centre's error per coordinate is Gaussian with sigma_c = sigma * sqrt([(X'X)^-1]_33).
  For a uniform quarter turn [(X'X)^-1]_33 -> 105.5 / N (the continuous integrals), so
  sigma_c = 0.2 * sqrt(105.5 / 100) = 0.21 px: on a quarter turn the centre is about as
  uncertain as one sample. The radial error squared over sigma_c^2 is chi^2 with 2 degrees of
  freedom; P(> 6.2^2) = exp(-19) per trial, so |error| <= 6.2 sigma_c cannot fail by chance.
  Size: for (a, b) ~ N(mu, Sigma), Sigma = sigma^2 * [(X'X)^-1]_{1:2,1:2},
  var(a^2 + b^2) = 4 mu' Sigma mu + 2 tr(Sigma^2); S = pi/2 * (row u + row v), bound 6 sigma_S.
- Perspective (model error, no noise). u = f x / z with z = z0 (1 + eps(theta)), eps a first
  harmonic of amplitude eps_max = R sin(tilt) / z0. To first order the error is
  -(u - u_axis) * eps: a constant plus a second harmonic, each of amplitude r * eps_max / 2
  (r = the ellipse radius in px). Least squares over a quarter turn passes a second harmonic
  into the centre with gain at most L = 2.51 (computed for the arc below), so the centre of the
  noise-free fit lies within r * eps_max * (1 + L) / sqrt(2) of the image of the axis point.
"""

import math

import numpy as np
import pytest

from peg_align_vision import image_ellipse, synthetic
from peg_align_vision.image_ellipse import FitRefused, fit

N = 100
SIGMA = 0.2


def quarter_turn_design(n=N, start=0.0):
    theta = start + np.linspace(0.0, math.pi / 2, n)
    return theta, np.column_stack((np.cos(theta), np.sin(theta), np.ones(n)))


def test_second_harmonic_gain_on_a_quarter_turn():
    """The L of the module docstring (and the 105.5 continuous factor), recomputed."""
    theta, design = quarter_turn_design(2001)
    gain = max(abs(np.linalg.lstsq(design, np.cos(2 * theta + p), rcond=None)[0][2])
               for p in np.linspace(0, math.pi, 181))
    assert 2.4 < gain < 2.52
    assert np.linalg.inv(design.T @ design / len(theta))[2, 2] == pytest.approx(105.5, rel=0.01)


def test_exact_circle_and_ellipse_give_eq3_size_and_area():
    theta = np.linspace(0.3, 2.0, 30)
    circle = fit(theta, 40 + 10 * np.cos(theta), 60 + 10 * np.sin(theta))
    assert circle.center == pytest.approx((40, 60), abs=1e-9)
    assert circle.size_px2 == pytest.approx(math.pi * 100)
    assert circle.area_px2 == pytest.approx(math.pi * 100)
    assert circle.rms_px == pytest.approx(0.0, abs=1e-9)
    # Semi-axes 12 and 3, rotated: S = pi (a^2 + b^2) / 2 > area = pi a b.
    rot = np.array([[math.cos(0.4), -math.sin(0.4)], [math.sin(0.4), math.cos(0.4)]])
    u, v = rot @ np.vstack((12 * np.cos(theta), 3 * np.sin(theta)))
    ellipse = fit(theta, u + 5, v - 7)
    assert ellipse.size_px2 == pytest.approx(math.pi * (144 + 9) / 2)
    assert ellipse.area_px2 == pytest.approx(math.pi * 36)
    assert ellipse.center == pytest.approx((5, -7))
    assert ellipse.theta_span == pytest.approx(1.7) and ellipse.theta_start == pytest.approx(0.3)
    pu, pv = ellipse.predict(theta)
    assert np.allclose(pu, u + 5) and np.allclose(pv, v - 7)


@pytest.mark.parametrize('seed', range(8))
def test_perspective_model_error_within_derived_bound(seed):
    rng = np.random.default_rng(seed)
    radius_m, angle = rng.uniform(0.003, 0.03), rng.uniform(-math.pi, math.pi)
    camera = synthetic.PinholeSweep(tilt_rad=math.radians(rng.uniform(2, 20)),
                                    roll_rad=rng.uniform(-math.pi, math.pi),
                                    mount_offset_m=tuple(rng.uniform(-0.04, 0.04, 2)),
                                    feature_xy_m=(radius_m * math.cos(angle), radius_m * math.sin(angle)))
    clean = fit(*camera.arc(start_rad=rng.uniform(-math.pi, math.pi)))
    r = math.sqrt(clean.size_px2 / math.pi)
    bound = r * camera.relative_depth_variation() * (1 + 2.51) / math.sqrt(2)
    axis_u, axis_v = camera.axis_image()
    assert math.hypot(clean.c - axis_u, clean.f - axis_v) <= bound + 1e-3


def test_noisy_quarter_turn_centre_and_size_within_derived_bounds():
    camera = synthetic.PinholeSweep()
    theta, design = quarter_turn_design()
    clean = fit(*camera.arc())
    inverse = np.linalg.inv(design.T @ design)
    sigma_c = SIGMA * math.sqrt(inverse[2, 2])
    assert sigma_c == pytest.approx(0.21, abs=0.01)
    cov_ab = SIGMA ** 2 * inverse[:2, :2]
    rows = (np.array([clean.a, clean.b]), np.array([clean.d, clean.e]))
    sigma_s = math.pi / 2 * math.sqrt(sum(4 * m @ cov_ab @ m + 2 * np.trace(cov_ab @ cov_ab) for m in rows))
    rng = np.random.default_rng(11)
    centre_err2, size_err, reported = [], [], []
    for _ in range(400):
        noisy = fit(*camera.arc(noise_px=SIGMA, rng=rng))
        err = math.hypot(noisy.c - clean.c, noisy.f - clean.f)
        assert err <= 6.2 * sigma_c
        assert abs(noisy.size_px2 - clean.size_px2) <= 6 * sigma_s
        centre_err2.append(err ** 2)
        size_err.append(noisy.size_px2 - clean.size_px2)
        reported.append((noisy.center_sigma_u_px, noisy.size_sigma_px2, noisy.rms_px))
    # The spread matches the derivation (means of 400 chi^2-like draws: +-20% is > 4 of their sigmas)...
    assert np.mean(centre_err2) / (2 * sigma_c ** 2) == pytest.approx(1.0, abs=0.2)
    assert np.std(size_err) / sigma_s == pytest.approx(1.0, abs=0.2)
    # ...and the fit's own uncertainties, estimated from its residual, agree with it.
    med_sigma_c, med_sigma_s, med_rms = np.median(reported, axis=0)
    assert med_sigma_c == pytest.approx(sigma_c, rel=0.1)
    assert med_sigma_s == pytest.approx(sigma_s, rel=0.15)
    assert med_rms == pytest.approx(SIGMA, rel=0.1)


def test_feature_on_the_axis_size_is_the_noise_floor():
    """A perfectly aligned feature: S comes from noise alone; size_noise_px2 predicts it."""
    rng = np.random.default_rng(5)
    theta = np.linspace(0.0, math.pi / 2, N)
    fits = [fit(theta, 100 + rng.normal(0, SIGMA, N), 80 + rng.normal(0, SIGMA, N)) for _ in range(400)]
    mean_size = np.mean([f.size_px2 for f in fits])
    assert mean_size == pytest.approx(np.median([f.size_noise_px2 for f in fits]), rel=0.15)


def test_unwraps_theta_across_pi():
    theta = 2.8 + np.linspace(0.0, math.pi / 2, 40)
    u, v = 50 + 8 * np.cos(theta), 70 - 5 * np.sin(theta)
    wrapped = (theta + math.pi) % (2 * math.pi) - math.pi
    assert wrapped.min() < 0 < wrapped.max()
    result = fit(wrapped, u, v)
    assert result.center == pytest.approx((50, 70))
    assert result.theta_span == pytest.approx(math.pi / 2)
    assert result.theta_start == pytest.approx(2.8)
    assert image_ellipse.unwrap(wrapped) == pytest.approx(theta)


@pytest.mark.parametrize(('theta', 'why'), [
    (np.linspace(0, 1, 4), 'at least 5'),
    (np.linspace(0, math.radians(9.5), 50), 'at least 10 deg'),
    (np.r_[np.linspace(0, 1, 9), np.nan], 'non-finite'),
])
def test_refusals_say_why(theta, why):
    with pytest.raises(FitRefused, match=why):
        fit(theta, np.cos(theta), np.sin(theta))
    assert issubclass(FitRefused, ValueError)


def test_unequal_lengths_refused():
    with pytest.raises(FitRefused, match='equal lengths'):
        fit(np.linspace(0, 1, 10), np.zeros(10), np.zeros(9))
