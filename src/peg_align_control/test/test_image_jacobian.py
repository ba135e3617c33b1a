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
