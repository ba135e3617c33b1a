"""The axis image (axis_image.py) on a synthetic pinhole camera turning with joint 6 (no ROS).

The camera (synthetic.PinholeSweep) is tilted 10 deg and 50 mm off the axis, 0.3 m above the
surface; the hole is ~100 mm from the axis, as on the paper's first sweep. Its true axis image is
the projection of the surface point under the axis.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from peg_align_control.axis_image import PROJECTIVE_MIN_SIZE_PX2, axis_image, projective_centre
from peg_align_control.protocols import Sweep
from peg_align_vision import synthetic
from peg_align_vision.image_ellipse import fit

CAMERA = synthetic.PinholeSweep(focal_px=260.0, depth_m=0.3, tilt_rad=math.radians(10.0), roll_rad=0.7,
                                mount_offset_m=(0.05, 0.0), feature_xy_m=(0.07, -0.07))
QUARTER_TURN = dict(start_rad=0.3, span_rad=math.pi / 2, n=60)


def centre_error(centre, camera=CAMERA):
    return math.hypot(centre[0] - camera.axis_image()[0], centre[1] - camera.axis_image()[1])


def sweep_of(theta, u, v, ellipse=None):
    return Sweep(1, ellipse or fit(theta, u, v), tuple(theta), tuple(u), tuple(v))


def test_projective_centre_is_the_axis_image_where_the_ellipse_centre_is_not():
    theta, u, v = CAMERA.arc(**QUARTER_TURN)
    ellipse = fit(theta, u, v)
    assert ellipse.size_px2 > 1e4  # a first-sweep ellipse
    assert centre_error(projective_centre(theta, u, v)) < 1e-6  # exact on a pinhole
    assert centre_error((ellipse.c, ellipse.f)) > 5.0  # the paper's (C, F): the perspective bias


def test_with_tracking_noise_the_projective_centre_beats_the_ellipse_centre_on_every_sweep():
    # 0.1 px per coordinate: the projective centre spreads by about a pixel (two more parameters
    # than the affine model), the ellipse centre keeps its ~8 px bias.
    rng = np.random.default_rng(3)
    projective, affine = [], []
    for _ in range(20):
        theta, u, v = CAMERA.arc(**QUARTER_TURN, noise_px=0.1, rng=rng)
        projective.append(centre_error(projective_centre(theta, u, v)))
        ellipse = fit(theta, u, v)
        affine.append(centre_error((ellipse.c, ellipse.f)))
    assert np.median(projective) < 1.0 and max(projective) < 3.0
    assert min(affine) > 7.0


def test_a_large_ellipse_steps_to_the_projective_centre():
    target = axis_image(sweep_of(*CAMERA.arc(**QUARTER_TURN)))
    assert target.model == 'projective'
    assert centre_error((target.u, target.v)) < 1e-6


@pytest.mark.parametrize('samples', [
    lambda theta, u, v: (theta, np.full_like(u, u[0]), np.full_like(v, v[0])),  # the image never moved
    lambda theta, u, v: tuple(np.repeat(x[[0, 30, 59]], 20) for x in (theta, u, v)),  # three angles only
], ids=['no-motion', 'three-angles'])
def test_samples_that_do_not_determine_a_homography_are_refused(samples):
    theta, u, v = samples(*CAMERA.arc(**QUARTER_TURN))
    with pytest.raises(ValueError, match='the samples do not determine a homography'):
        projective_centre(theta, u, v)


def test_a_small_ellipse_uses_the_ellipse_centre():
    # The hole 5 mm from the axis: the ellipse is below PROJECTIVE_MIN_SIZE_PX2, where the two
    # extra parameters are not determined and the affine bias is negligible.
    near = synthetic.PinholeSweep(focal_px=260.0, depth_m=0.3, tilt_rad=math.radians(10.0), roll_rad=0.7,
                                  mount_offset_m=(0.05, 0.0), feature_xy_m=(0.003, -0.002))
    theta, u, v = near.arc(**QUARTER_TURN)
    ellipse = fit(theta, u, v)
    assert ellipse.size_px2 < PROJECTIVE_MIN_SIZE_PX2
    target = axis_image(sweep_of(theta, u, v, ellipse))
    assert (target.model, target.u, target.v) == ('affine', ellipse.c, ellipse.f)


def test_fewer_than_8_samples_use_the_ellipse_centre():
    theta, u, v = CAMERA.arc(start_rad=0.3, span_rad=math.pi / 2, n=7)
    ellipse = fit(theta, u, v)
    assert ellipse.size_px2 > PROJECTIVE_MIN_SIZE_PX2
    target = axis_image(sweep_of(theta, u, v, ellipse))
    assert (target.model, target.u, target.v) == ('affine', ellipse.c, ellipse.f)


def test_undetermined_samples_fall_back_to_the_ellipse_centre():
    theta, u, v = CAMERA.arc(**QUARTER_TURN)
    ellipse = fit(theta, u, v)
    picked = [0, 30, 59]  # three angles only, each seen 20 times: no homography
    theta, u, v = (np.repeat(x[picked], 20) for x in (theta, u, v))
    target = axis_image(sweep_of(theta, u, v, ellipse))
    assert (target.model, target.u, target.v) == ('affine', ellipse.c, ellipse.f)


def test_a_projective_centre_further_than_the_radius_from_the_ellipse_centre_is_not_trusted():
    theta, u, v = CAMERA.arc(**QUARTER_TURN)
    ellipse = fit(theta, u, v)
    radius = math.sqrt(2 * ellipse.size_px2 / math.pi)
    # The same samples (their projective centre is the true axis image) against an ellipse
    # centre a radius and a half away: a fit that disagrees this much is a bad one.
    far = SimpleNamespace(c=CAMERA.axis_image()[0] + 1.5 * radius, f=CAMERA.axis_image()[1],
                          size_px2=ellipse.size_px2)
    target = axis_image(sweep_of(theta, u, v, far))
    assert (target.model, target.u, target.v) == ('affine', far.c, far.f)
    # ... and 0.9 radius away it is still trusted
    near = SimpleNamespace(c=CAMERA.axis_image()[0] + 0.9 * radius, f=CAMERA.axis_image()[1],
                           size_px2=ellipse.size_px2)
    assert axis_image(sweep_of(theta, u, v, near)).model == 'projective'
