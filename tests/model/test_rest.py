"""The rest between two swings: a and μ in closed form against a tight numerical integration."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hneuro.model.activation import activation_step
from hneuro.model.fatigue import fatigue_closed_form, fatigue_rate
from hneuro.model.rest import rest_activation, rest_fatigue

MU0 = np.array([0.9, 0.8, 0.7, 0.69])
A0 = np.array([0.3, 0.1, 0.6, 0.9])
T_ACT = np.array([0.1, 0.1, 0.05, 0.2])
T_F, T_R = np.array([40.0, 50.0, 67.0, 56.0]), np.array([77.0, 100.0, 125.0, 111.0])
MU_MIN = np.full(4, 0.2)


@pytest.mark.parametrize("u", [np.zeros(4), np.array([0.0, 0.3, 0.2, 1.0])],
                         ids=["no stance FES", "stance FES"])
@pytest.mark.parametrize("t", [0.6, 5.0, 120.0])
def test_rest_equals_the_integrated_odes(u, t):
    def rhs(s, y):
        a = u + (A0 - u) * np.exp(-s / T_ACT)
        return fatigue_rate(y, a, T_F, T_R, MU_MIN)

    ref = solve_ivp(rhs, (0.0, t), MU0, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
    got = rest_fatigue(MU0, A0, u, t, T_ACT, T_F, T_R, MU_MIN)
    np.testing.assert_allclose(got, ref, atol=1e-12, rtol=0)
    assert np.all(got != MU0)  # a rest of this length moves every μ
    np.testing.assert_array_equal(rest_activation(A0, u, t, T_ACT),
                                  activation_step(A0, u, T_ACT, t))


def test_rest_under_a_constant_activation_is_the_closed_form_of_2():
    a = np.array([0.0, 0.2, 0.5, 1.0])
    got = rest_fatigue(MU0, a, a, 30.0, T_ACT, T_F, T_R, MU_MIN)
    np.testing.assert_allclose(got, fatigue_closed_form(MU0, a, 30.0, T_F, T_R, MU_MIN),
                               atol=1e-14, rtol=0)


def test_a_zero_rest_changes_nothing():
    np.testing.assert_array_equal(rest_fatigue(MU0, A0, np.zeros(4), 0.0, T_ACT, T_F, T_R,
                                               MU_MIN), MU0)
