"""When an adaptive sweep may end (adaptive_sweep.SweepJudge), on hand-made running fits."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from peg_align_control.adaptive_sweep import CONVERGENCE_ARC_RAD, SweepJudge
from peg_align_control.alignment_condition import AlignmentCondition
from peg_align_control.protocols import Sweep

MIN_ARC = math.radians(30)
STEP = math.radians(5)


def running(size, centre_sigma, size_sigma=0.01, centre=(100.0, 100.0), theta=(), u=(), v=()):
    fit = SimpleNamespace(size_px2=size, size_sigma_px2=size_sigma, size_noise_px2=0.0,
                          center_sigma_px=centre_sigma, c=centre[0], f=centre[1])
    return Sweep(1, fit, tuple(theta), tuple(u), tuple(v))


def judge():
    return SweepJudge(AlignmentCondition(), MIN_ARC)


def first_end(judge, fits):
    """The arc (deg) of the first running fit that ends the sweep, and why; fits: arc -> fit."""
    arc = judge.min_arc_rad - CONVERGENCE_ARC_RAD
    while arc <= math.radians(90) + 1e-9:
        if judge.wants_fit(arc):
            why = judge.enough(fits(arc), arc)
            if why:
                return round(math.degrees(arc)), why
        arc += STEP
    return None, ''


def test_a_steady_estimate_ends_the_sweep_at_the_arc_that_locates_the_axis_image():
    assert first_end(judge(), lambda arc: running(20.0, 0.01))[0] == 30
    assert judge().enough(running(20.0, 0.01), math.radians(29)) == ''  # never before it


def test_a_sweep_that_may_be_the_last_runs_the_whole_sweep_angle():
    # the last step aims at its centre: the final accuracy is that sweep's
    assert first_end(judge(), lambda arc: running(0.01, 0.001)) == (None, '')
    assert first_end(judge(), lambda arc: running(1.2, 0.001, size_sigma=0.2)) == (None, '')


def test_a_centre_that_still_drifts_does_not_end_the_sweep_whatever_its_sigma():
    # the simulator's short arcs: a sigma of 0.05 px, a centre 1 px off that comes in slowly
    def drifting(arc):
        return running(20.0, 0.05, centre=(100.0 + 0.02 * (90 - math.degrees(arc)), 100.0))
    arc, why = first_end(judge(), drifting)
    assert arc == 90 or arc is None


def test_a_small_ellipse_that_is_clearly_not_aligned_ends_when_its_centre_reaches_the_step():
    assert first_end(judge(), lambda arc: running(20.0, 0.5)) == (None, '')
    arc, why = first_end(judge(), lambda arc: running(20.0, 0.2))
    assert arc == 30 and 'for the next step' in why


def circle_samples(arc_rad, radius=120.0, perspective=0.15):
    """A large image-ellipse as a pinhole camera sees it (a homography of the circle)."""
    theta = np.arange(0.0, arc_rad + 1e-9, math.radians(1.0))
    w = 1 + perspective * np.cos(theta)
    return theta, (radius * np.cos(theta) + 128) / w, (radius * np.sin(theta) + 121) / w


def test_a_large_ellipse_ends_when_its_projective_axis_image_has_converged():
    def large(arc):
        theta, u, v = circle_samples(arc)
        return running(2e4, 2.0, size_sigma=5.0, theta=theta, u=u, v=v)
    arc, why = first_end(judge(), large)
    assert arc == 30 and 'projective axis image moved' in why  # noise-free: every estimate agrees


@pytest.mark.parametrize('size_sigma', [0.0, 1e3])
def test_non_finite_fits_never_end_a_sweep(size_sigma):
    assert first_end(judge(), lambda arc: running(math.nan, 0.001, size_sigma)) == (None, '')


def test_a_sweep_shown_to_be_the_last_asks_for_no_more_running_fits():
    sweeps = judge()
    assert sweeps.wants_fit(MIN_ARC) and sweeps.enough(running(0.01, 0.001), MIN_ARC) == ''
    assert not sweeps.wants_fit(MIN_ARC + STEP)  # it runs the whole angle: a fit would only cost time
