"""The controller's open-loop estimate of activations and fatigue, against (3) and (2)."""

from __future__ import annotations

import numpy as np
import pytest

from hneuro.control.estimator import ActivationFatigueEstimator
from hneuro.model.activation import activation_step
from hneuro.model.fatigue import fatigue_closed_form
from hneuro.model.layout import FES_INDEX


@pytest.fixture(scope="module")
def estimator(example_system):
    return ActivationFatigueEstimator(example_system, n_sub=4)


def test_a_held_activation_gives_the_closed_form_of_2(estimator, example_system):
    u = np.array([0.2, 0.6, 0.1, -0.3, 0.35, 0.8])
    mu0 = np.array([1.0, 0.9, 0.75, 0.7])
    estimator.reset(u, mu0)  # a = u from the start: a stays constant
    for _ in range(50):  # 1 s of 20 ms steps
        estimator.advance(u, 0.02)
    fat = example_system.fatigue
    expected = fatigue_closed_form(mu0, u[FES_INDEX], 1.0, fat.T_f, fat.T_r, fat.mu_min)
    np.testing.assert_allclose(estimator.mu, expected, rtol=1e-12, atol=0)
    np.testing.assert_allclose(estimator.a, u, rtol=0, atol=1e-15)


def test_a_held_input_gives_the_closed_form_of_3(estimator, example_system):
    a0 = np.array([0.0, 0.1, 0.9, 0.5, 0.0, 0.3])
    u = np.array([0.8, 0.7, 0.0, -0.5, 1.0, 0.3])
    estimator.reset(a0, np.ones(4))
    for _ in range(7):
        estimator.advance(u, 0.02)
    np.testing.assert_allclose(estimator.a, activation_step(a0, u, example_system.T_act, 0.14),
                               rtol=1e-12, atol=1e-15)
    # μ falls where the muscle works: the stimulated ones tire, none recovers above 1
    assert np.all(estimator.mu <= 1.0) and estimator.mu[2] < 1.0


def test_the_estimate_keeps_inputs_within_bounds(estimator):
    estimator.reset(np.zeros(6), np.full(4, 0.7))
    estimator.advance(np.full(6, 5.0), 0.02)  # an out-of-range command saturates as in a plant
    assert np.all(estimator.a <= 1.0)
