import numpy as np
import pytest

from peg_align_control.image_jacobian import ImageJacobian, JacobianSingularError
from peg_align_control.protocols import Outcome

TRUE_J = np.array([[-1100.0, 300.0], [250.0, 1200.0]])  # px/m: a rotated, slightly sheared view


def probes(matrix, d=0.005):
    return matrix[:, 0] * d, matrix[:, 1] * d


def test_recovers_the_linear_map_from_two_probes():
    jac = ImageJacobian.from_probes(*probes(TRUE_J), 0.005, 0.005)
    np.testing.assert_allclose(jac.matrix, TRUE_J)
    assert jac.row_major() == (-1100.0, 300.0, 250.0, 1200.0)


def test_unequal_probe_steps_are_divided_out():
    du1, du2 = TRUE_J[:, 0] * 0.004, TRUE_J[:, 1] * 0.007
    np.testing.assert_allclose(ImageJacobian.from_probes(du1, du2, 0.004, 0.007).matrix, TRUE_J)


def test_step_brings_the_feature_onto_the_axis_image():
    jac = ImageJacobian(TRUE_J)
    feature, axis_image = np.array([40.0, 200.0]), np.array([130.5, 118.25])
    step = jac.step_to(axis_image, feature)
    np.testing.assert_allclose(feature + TRUE_J @ step, axis_image)


@pytest.mark.parametrize('du1, du2, words', [
    ((0.0, 0.0), (0.0, 0.0), 'not following the robot'),
    ((5.5, 1.0), (0.2, 0.3), 'weakest image direction'),
    ((60.0, 0.0), (50.0, 3.0), "ill-conditioned"),
    ((float('nan'), 1.0), (0.0, 6.0), 'not finite'),
])
def test_degenerate_probes_raise_a_clear_error(du1, du2, words):
    with pytest.raises(JacobianSingularError, match=words) as raised:
        ImageJacobian.from_probes(du1, du2, 0.005, 0.005)
    assert raised.value.outcome == Outcome.JACOBIAN_SINGULAR


# --- the kept J (docs/design.md section 6.8) ---------------------------------------------------------

from peg_align_control.image_jacobian import KeptJacobian, rotation, turn_sense  # noqa: E402

M = np.array([[900.0, 150.0], [-120.0, 1000.0]])  # the camera's view of the table near the axis


def view(theta, sense):
    """J(theta) and the image-ellipse coefficients (A, B, D, E) of a hole 40 mm from the axis."""
    r = np.array([0.03, -0.0265])
    ellipse = M @ np.array([[r[0], -sense * r[1]], [r[1], sense * r[0]]])
    return ImageJacobian(-M @ rotation(sense * theta)), ellipse.reshape(4)


@pytest.mark.parametrize('sense', [1, -1])
def test_the_turn_sense_comes_from_one_ellipse_and_one_probed_jacobian(sense):
    jac, ellipse = view(0.4, sense)
    assert turn_sense(ellipse, jac) == sense
    assert turn_sense((1.0, 0.0, 0.0, 0.0), jac) == 0  # a line: which way it turns is not shown


@pytest.mark.parametrize('sense', [1, -1])
def test_the_kept_jacobian_is_carried_to_any_angle_of_joint_6(sense):
    jac, ellipse = view(0.4, sense)
    kept = KeptJacobian(jac, 0.4)
    assert kept.at(0.4) is jac and kept.at(1.0) is None  # the sense is not known yet
    kept.sense = turn_sense(ellipse, jac)
    for theta in (-2.0, 0.0, 1.3):
        np.testing.assert_allclose(kept.at(theta).matrix, view(theta, sense)[0].matrix, atol=1e-9)


def test_a_step_teaches_the_jacobian_along_its_own_direction():
    wrong = ImageJacobian(TRUE_J * np.array([[1.3, 1.0], [1.3, 1.0]]))  # the X column 30% off
    kept = KeptJacobian(wrong, 0.0)
    step = np.array([0.004, 0.0])
    miss = kept.learn(0.0, step, TRUE_J @ step)
    assert miss == pytest.approx(0.3 * np.hypot(*(TRUE_J @ step)))
    np.testing.assert_allclose(kept.jacobian.matrix, TRUE_J)  # Broyden: exact along the step


def test_too_small_a_motion_or_another_angle_teaches_nothing():
    kept = KeptJacobian(ImageJacobian(TRUE_J), 0.0)
    assert kept.learn(0.0, [1e-4, 0.0], [0.5, 0.0]) is None  # predicted 0.11 px: noise
    assert kept.learn(0.5, [0.004, 0.0], [1.0, 2.0]) is None  # no sense: J unknown there
    np.testing.assert_array_equal(kept.jacobian.matrix, TRUE_J)


def test_a_step_that_would_make_the_jacobian_singular_is_not_learned():
    kept = KeptJacobian(ImageJacobian(TRUE_J), 0.0)
    step = np.array([0.0, 0.004])
    along_x = TRUE_J[:, 0] / np.hypot(*TRUE_J[:, 0]) * np.hypot(*(TRUE_J @ step))
    miss = kept.learn(0.0, step, along_x)  # the Y probe moving the feature as X does
    assert miss > 1.0
    np.testing.assert_array_equal(kept.jacobian.matrix, TRUE_J)
