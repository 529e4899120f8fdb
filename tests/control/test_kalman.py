"""The EKF on systems with a known answer: a double integrator with an unknown gain, and the
fatigue ODE under a constant activation with an unknown fatigue time."""

from __future__ import annotations

import casadi as cs
import numpy as np

from hneuro.control.kalman import ExtendedKalmanFilter
from hneuro.model.fatigue import fatigue_closed_form, fatigue_rate

DT = 0.02


def _double_integrator() -> cs.Function:
    """z = [position, velocity, gain]: the exact step of p̈ = g u with u held."""
    z, u = cs.SX.sym("z", 3), cs.SX.sym("u")
    p, v, g = z[0], z[1], z[2]
    nxt = cs.vertcat(p + v * DT + 0.5 * g * u * DT**2, v + g * u * DT, g)
    return cs.Function("di", [z, u], [nxt, cs.jacobian(nxt, z)])


def test_double_integrator_learns_its_gain_and_covers_it():
    step = _double_integrator()
    H = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    kf = ExtendedKalmanFilter(step, H)
    kf.reset([0.0, 0.0, 1.0], np.diag([1e-6, 1e-6, 1.0]))  # prior gain 1 ± 1
    rng = np.random.default_rng(0)
    truth, g_true = np.zeros(2), 2.5
    R = np.diag([1e-3**2, 1e-2**2])
    for k in range(200):
        u = np.sin(0.3 * k)
        p, v = truth
        truth = np.array([p + v * DT + 0.5 * g_true * u * DT**2, v + g_true * u * DT])
        kf.predict(np.diag([0.0, 0.0, 0.0]), u)
        kf.update(truth + rng.normal(0.0, [1e-3, 1e-2]), R)
    g_hat, g_std = kf.z[2], kf.std[2]
    assert abs(g_hat - g_true) < 0.02 * g_true
    assert abs(g_hat - g_true) <= 2.0 * g_std + 1e-9
    assert g_std < 0.05  # it learnt: the prior's σ was 1


def _fatigue_step(a: float, T_r: float, mu_min: float, n_sub: int = 4) -> cs.Function:
    """z = [μ, ln T_f]: RK4 of (2) under a constant activation a over one step."""
    z = cs.SX.sym("z", 2)
    T_f = cs.exp(z[1])
    mu, h = z[0], DT / n_sub
    for _ in range(n_sub):
        k1 = fatigue_rate(mu, a, T_f, T_r, mu_min)
        k2 = fatigue_rate(mu + 0.5 * h * k1, a, T_f, T_r, mu_min)
        k3 = fatigue_rate(mu + 0.5 * h * k2, a, T_f, T_r, mu_min)
        k4 = fatigue_rate(mu + h * k3, a, T_f, T_r, mu_min)
        mu = mu + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    nxt = cs.vertcat(mu, z[1])
    return cs.Function("fatigue", [z], [nxt, cs.jacobian(nxt, z)])


def test_fatigue_prediction_is_the_closed_form_and_the_time_constant_is_learnt():
    a, T_r, mu_min, T_f_true = 0.6, 100.0, 0.2, 20.0
    step = _fatigue_step(a, T_r, mu_min)
    told = ExtendedKalmanFilter(step, np.array([[1.0, 0.0]]))
    told.reset([1.0, np.log(T_f_true)], np.zeros((2, 2)))
    for _ in range(500):
        told.predict(np.zeros((2, 2)))
    exact = fatigue_closed_form(1.0, a, 500 * DT, T_f_true, T_r, mu_min)
    assert abs(told.z[0] - exact) < 1e-10  # RK4 of a slow linear ODE: the closed form
    assert np.all(told.P == 0.0)  # told the truth with no noise, it stays certain

    kf = ExtendedKalmanFilter(step, np.array([[1.0, 0.0]]))
    kf.reset([1.0, np.log(60.0)], np.diag([0.0, 1.0]))  # T_f prior 60 s, σ of its log 1
    rng = np.random.default_rng(1)
    for k in range(1, 501):
        # a little process noise on μ: without any, the early steps' linearization (far from
        # the truth) leaves the filter sure of a slightly wrong T_f
        kf.predict(np.diag([1e-5**2, 0.0]))
        mu = fatigue_closed_form(1.0, a, k * DT, T_f_true, T_r, mu_min)
        kf.update([mu + rng.normal(0.0, 1e-4)], np.array([[1e-4**2]]))
    T_f_hat = np.exp(kf.z[1])
    assert abs(T_f_hat / T_f_true - 1.0) < 0.03
    assert abs(kf.z[1] - np.log(T_f_true)) <= 2.0 * kf.std[1]


def test_a_frozen_state_keeps_its_mean_and_variance():
    """Schmidt–Kalman: the measurement corrects the position, not the considered gain."""
    kf = ExtendedKalmanFilter(_double_integrator(), np.array([[1.0, 0.0, 0.0]]))
    P0 = np.array([[0.04, 0.0, 0.01], [0.0, 0.01, 0.0], [0.01, 0.0, 0.25]])
    kf.reset([0.0, 0.0, 1.0], P0)
    kf.update([0.3], np.array([[1e-4]]), frozen=np.array([False, False, True]))
    assert kf.z[2] == 1.0 and kf.P[2, 2] == 0.25
    assert kf.z[0] > 0.25  # the position moved towards its measurement
    assert np.all(np.linalg.eigvalsh(kf.P) >= -1e-15)
    kf.update([0.3], np.array([[1e-4]]))  # not frozen: the correlated gain moves too
    assert kf.z[2] != 1.0 and kf.P[2, 2] < 0.25


def test_a_non_finite_measurement_is_ignored():
    kf = ExtendedKalmanFilter(_double_integrator(), np.array([[1.0, 0.0, 0.0]]))
    kf.reset([0.0, 0.0, 1.0], np.eye(3))
    kf.update([np.nan], np.array([[1e-4]]))
    assert np.array_equal(kf.z, [0.0, 0.0, 1.0]) and np.array_equal(kf.P, np.eye(3))
