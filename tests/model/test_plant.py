"""The true plant: energy conservation, fatigue and activation against closed forms."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import hneuro
from hneuro.io.subject import Passive
from hneuro.model.activation import activation_step
from hneuro.model.fatigue import fatigue_closed_form
from hneuro.model.layout import MU, A, pack_state


@pytest.fixture(scope="module")
def passive_free_system(example_subject):
    return hneuro.Neuroprosthesis(replace(example_subject, passive=Passive(enabled=False)))


def test_free_swing_conserves_energy(passive_free_system):
    plant = hneuro.Plant(passive_free_system)
    s0 = pack_state([0.6, 0.9, 0.3], [0.0, 0.0, 0.0], np.zeros(6), np.ones(4))
    plant.reset(s0)
    leg = passive_free_system.leg
    e0 = leg.energy(s0[:3], s0[3:6])
    energies, kinetic = [], []
    for _ in range(100):  # 2 s
        step = plant.step(np.zeros(6), 0.02)
        for s in step.samples[1:]:
            energies.append(leg.energy(s[:3], s[3:6]))
            kinetic.append(energies[-1] - leg.energy(s[:3], np.zeros(3)))
    drift = np.max(np.abs(np.array(energies) - e0))
    assert max(kinetic) > 1.0  # it really swung (J)
    assert drift / abs(e0) < 1e-6
    assert drift / max(kinetic) < 1e-6


def test_fatigue_matches_closed_form_under_constant_activation(example_system):
    plant = hneuro.Plant(example_system)
    u = np.array([0.0, 0.3, 0.1, 0.0, 0.5, 0.8])
    mu0 = np.array([0.9, 0.8, 0.7, 0.7])
    plant.reset(pack_state([0.1, 0.3, 0.0], np.zeros(3), u, mu0))  # a = u: ȧ = 0
    for _ in range(50):
        step = plant.step(u, 0.02)
    f = example_system.fatigue
    expected = fatigue_closed_form(mu0, u[[1, 2, 4, 5]], 1.0, f.T_f, f.T_r, f.mu_min)
    np.testing.assert_allclose(step.state[MU], expected, atol=1e-10, rtol=0)
    assert np.all(expected[2:] < mu0[2:])  # high activation does fatigue


def test_activation_step_response(example_system):
    plant = hneuro.Plant(example_system)
    plant.reset(pack_state([0.1, 0.3, 0.0], np.zeros(3), np.zeros(6), np.ones(4)))
    u = np.array([0.5, 0.6, 0.2, -0.4, 0.9, 0.3])
    step = plant.step(u, 0.05)
    exact = activation_step(np.zeros(6), u, example_system.T_act, 0.05)
    np.testing.assert_allclose(step.state[A], exact, atol=1e-7, rtol=0)


def test_activations_and_fatigue_stay_in_physical_ranges(example_system):
    # strong activation disturbance pushes ȧ outside: the plant keeps a, μ physical
    dist = hneuro.Disturbance(activation_amplitude=5.0)
    plant = hneuro.Plant(example_system, dist)
    plant.reset(pack_state([0.1, 0.3, 0.0], np.zeros(3), np.zeros(6), np.full(4, 0.21)))
    lo, hi = example_system.u_min, example_system.u_max
    for _ in range(20):
        step = plant.step(np.ones(6), 0.02)
        assert np.all(step.samples[:, A] >= lo) and np.all(step.samples[:, A] <= hi)
        assert np.all(step.samples[:, MU] >= example_system.fatigue.mu_min)
        assert np.all(step.samples[:, MU] <= 1.0)


def test_disturbance_changes_trajectory_and_is_seeded(example_system):
    s0 = pack_state([0.1, 0.3, 0.0], np.zeros(3), np.zeros(6), np.ones(4))
    finals = []
    for dist in (hneuro.Disturbance(enabled=False), hneuro.Disturbance(random_phase=True, seed=3),
                 hneuro.Disturbance(random_phase=True, seed=3)):
        plant = hneuro.Plant(example_system, dist)
        plant.reset(s0)
        for _ in range(10):
            step = plant.step(np.zeros(6), 0.02)
        finals.append(step.state)
    assert np.linalg.norm(finals[1] - finals[0]) > 1e-4
    np.testing.assert_array_equal(finals[1], finals[2])


def test_plant_rejects_nan_and_saturates(example_system):
    plant = hneuro.Plant(example_system)
    plant.reset(pack_state(np.zeros(3), np.zeros(3), np.zeros(6), np.ones(4)))
    with pytest.raises(ValueError):
        plant.step([np.nan, 0, 0, 0, 0, 0], 0.02)
    step = plant.step([2.0, -1.0, 0, 0, 0, 0], 0.02)
    assert step.saturated
    assert np.all(step.state[A] <= 1.0) and step.state[A][1] >= 0.0


def test_muscle_torque_shape(example_system):
    b = example_system.b(np.array([0.0, 1.0, 0.0]), np.zeros(3))
    assert b.shape == (3, 6)
    assert b[0, 0] == example_system.subject.exoskeleton.hip_motor_Nm
    assert b[1, 1] > 0 and b[1, 2] < 0 and b[2, 4] > 0 and b[2, 5] < 0
    # concentric contraction is weaker, eccentric stronger than isometric
    iso = example_system.b(np.array([0.0, 1.0, 0.0]), np.zeros(3))[1, 1]
    conc = example_system.b(np.array([0.0, 1.0, 0.0]), np.array([0, 2.0, 0]))[1, 1]
    ecc = example_system.b(np.array([0.0, 1.0, 0.0]), np.array([0, -2.0, 0]))[1, 1]
    assert conc < iso < ecc


def test_passive_knee_moment_matches_riener(example_system):
    F = example_system.passive([0.0, np.deg2rad(60.0), 0.0], np.zeros(3))
    assert abs(-F[1] - (-4.45)) < 0.05  # Riener & Edrich: M_K(60°) ≈ -4.5 N·m


def test_fes_delay_zero_is_no_delay_and_a_delay_shifts_the_muscles_only(example_system):
    s0 = pack_state([-0.17, 0.7, 0.35], [0.0, 0.0, 0.0], [0.1, 0.1, 0.1, 0.1, 0.1, 0.1],
                    [1.0, 1.0, 0.7, 0.7])
    u = np.array([0.5, 0.8, 0.0, 0.5, 0.6, 0.9])

    def activations(delay):
        plant = hneuro.Plant(example_system, fes_delay_s=delay)
        plant.reset(s0)
        return np.array([plant.step(u, 0.01).state[A] for _ in range(6)])

    plain = hneuro.Plant(example_system)
    plain.reset(s0)
    np.testing.assert_array_equal(activations(0.0),
                                  np.array([plain.step(u, 0.01).state[A] for _ in range(6)]))
    late = activations(0.03)
    # before the delay has passed the muscles hold their initial activation; the motors do not wait
    np.testing.assert_allclose(late[:3][:, [1, 2, 4, 5]], 0.1, atol=1e-12)
    assert np.all(late[0][[0, 3]] > 0.1 + 0.1)
    # after it, a muscle follows the command as the undelayed one did 30 ms earlier
    np.testing.assert_allclose(late[5][[1, 4, 5]], activations(0.0)[2][[1, 4, 5]], rtol=1e-9)
