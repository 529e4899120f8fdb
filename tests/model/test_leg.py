"""The casadi twin against Pinocchio, for template subjects and a foreign URDF."""

from __future__ import annotations

import numpy as np
import pytest

import hneuro
from hneuro.io.bundled import HUMAN_LEFT_LEG, example_robot_data_urdf


def _human_leg() -> hneuro.Leg:
    return hneuro.Leg.from_urdf(example_robot_data_urdf(), **HUMAN_LEFT_LEG)


@pytest.fixture(scope="module", params=["example", "small", "human"])
def leg(request, example_subject, small_subject) -> hneuro.Leg:
    if request.param == "human":
        return _human_leg()
    subject = example_subject if request.param == "example" else small_subject
    return hneuro.Leg.from_subject(subject)


def test_model_has_exactly_three_sagittal_joints(leg):
    assert leg.model.nq == 3 and leg.model.nv == 3
    assert tuple(leg.model.names[1:]) == leg.joint_names


def test_casadi_twin_matches_pinocchio(leg):
    fns = leg.casadi()
    rng = np.random.default_rng(7)
    for _ in range(25):
        q = rng.uniform([-0.5, 0.0, -0.4], [1.5, 2.0, 0.6])
        v = rng.uniform(-6.0, 6.0, 3)
        np.testing.assert_allclose(fns["M"](q).full(), leg.M(q), atol=1e-9, rtol=0)
        np.testing.assert_allclose(fns["h"](q, v).full().ravel(), leg.h(q, v), atol=1e-9, rtol=0)
        np.testing.assert_allclose(fns["fk"](q).full().ravel(), leg.fk(q), atol=1e-9, rtol=0)
        np.testing.assert_allclose(fns["J"](q).full(), leg.J(q), atol=1e-9, rtol=0)
        np.testing.assert_allclose(fns["Jdot_v"](q, v).full().ravel(), leg.Jdot_v(q, v),
                                   atol=1e-9, rtol=0)


def test_jacobian_is_derivative_of_fk(leg):
    q = np.array([0.3, 0.8, 0.1])
    eps = 1e-6
    num = np.column_stack([(leg.fk(q + eps * e) - leg.fk(q - eps * e)) / (2 * eps)
                           for e in np.eye(3)])
    np.testing.assert_allclose(num, leg.J(q), atol=1e-8)


def test_mass_matrix_symmetric_positive(leg):
    M = leg.M([0.2, 1.0, -0.1])
    np.testing.assert_array_equal(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_template_sign_conventions(example_subject):
    leg = hneuro.Leg.from_subject(example_subject)
    z0 = leg.fk(np.zeros(3))
    assert leg.fk([0.3, 0, 0])[0] > z0[0]  # hip flexion brings the toe forward
    assert leg.fk([0, 0.5, 0])[0] < z0[0]  # knee flexion brings it back
    assert leg.fk([0, 0, 0.3])[1] < z0[1]  # plantar flexion lowers the toe
    np.testing.assert_allclose(leg.model.gravity.linear, [0, 0, -9.81])


def test_human_leg_is_y_up():
    leg = _human_leg()
    np.testing.assert_allclose(leg.model.gravity.linear, [0, -9.81, 0])
    assert leg.fk(np.zeros(3))[1] < -0.8  # the toe hangs below the hip along +y up


def test_joint_signs_bring_a_foreign_leg_into_the_convention():
    plain = hneuro.Leg.from_urdf(example_robot_data_urdf(),
                                 **{**HUMAN_LEFT_LEG, "joint_signs": (1.0, 1.0, 1.0)})
    leg = _human_leg()  # ankle flipped: plantar flexion positive, as hneuro assumes
    q = np.array([0.3, 0.5, 0.2])
    np.testing.assert_allclose(leg.fk(q), plain.fk(q * np.array([1.0, 1.0, -1.0])), atol=1e-12)
    z0 = leg.fk(np.zeros(3))
    assert leg.fk([0.3, 0, 0])[0] > z0[0]  # hip flexion: toe forward
    assert leg.fk([0, 0.5, 0])[0] < z0[0]  # knee flexion: toe back
    assert leg.fk([0, 0, 0.3])[1] < z0[1]  # plantar flexion: toe down
