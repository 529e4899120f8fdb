"""The joint-acceleration bias observer: on a toy model it learns a constant model error at the
rate its time constant sets; in the closed loop it is nothing when the plant is the model and it
takes away a steady model error's tracking error when it is not."""

from __future__ import annotations

import casadi as cs
import numpy as np
import pytest

from hneuro.control.controller import MpcController, place_obstacle
from hneuro.control.observer import BIAS_LIMIT_RAD_S2, AccelerationBiasObserver
from hneuro.control.problem import LAYOUT
from hneuro.control.reference import Reference
from hneuro.io.mismatch import Mismatch
from hneuro.io.scenario import load_scenario, override
from hneuro.model.layout import NA, NQ, NS, V
from hneuro.sim.closedloop import ClosedLoop

DT = 0.02
BIAS = LAYOUT.slices["accel_bias"]


def _toy_integrator() -> cs.Function:
    """q̈ = u[:NQ] + d (the parameter's bias): one interval of DT, exact for a held input."""
    x, u, p = cs.SX.sym("x", NS), cs.SX.sym("u", NA), cs.SX.sym("p", LAYOUT.size)
    acc = u[:NQ] + p[BIAS]
    x_end = cs.vertcat(x[:NQ] + DT * x[V] + 0.5 * DT**2 * acc, x[V] + DT * acc, x[2 * NQ:])
    return cs.Function("rk4", [x, u, p], [x_end, x_end.T], ["x", "u", "p"], ["x_end", "X_sub"])


def _true_step(x, u, d_true):
    acc = u[:NQ] + d_true
    out = x.copy()
    out[:NQ] += DT * x[V] + 0.5 * DT**2 * acc
    out[V] += DT * acc
    return out


@pytest.mark.parametrize("tau", [DT, 0.05, 0.2])
def test_a_constant_model_error_is_learnt_at_the_observer_rate(tau):
    d_true = np.array([3.0, -7.0, 0.5])
    obs = AccelerationBiasObserver(_toy_integrator(), BIAS, DT, tau)
    x, u, p = np.zeros(NS), np.r_[1.0, 0.0, -1.0, np.zeros(NA - NQ)], np.zeros(LAYOUT.size)
    errors = []
    for _ in range(40):
        x_next = _true_step(x, u, d_true)
        errors.append(np.abs(obs.update(x, u, p, x_next) - d_true).max())
        x = x_next
    gain = min(1.0, DT / tau)
    # the innovation is the whole remaining error, so it shrinks by (1 − Δt/τ) per step
    np.testing.assert_allclose(errors, np.abs(d_true).max() * (1 - gain) ** np.arange(1, 41),
                               atol=1e-9)
    assert obs.d_inf == pytest.approx(np.abs(obs.d).max())


def test_the_estimate_is_bounded_off_is_nothing_and_nan_teaches_nothing():
    F = _toy_integrator()
    x, u, p = np.zeros(NS), np.zeros(NA), np.zeros(LAYOUT.size)
    obs = AccelerationBiasObserver(F, BIAS, DT, DT)
    wild = _true_step(x, u, np.array([1e4, -1e4, 0.0]))
    np.testing.assert_array_equal(obs.update(x, u, p, wild), [BIAS_LIMIT_RAD_S2,
                                                              -BIAS_LIMIT_RAD_S2, 0.0])
    before = obs.d.copy()
    bad = wild.copy()
    bad[V.start] = np.nan
    np.testing.assert_array_equal(obs.update(x, u, p, bad), before)
    obs.reset()
    assert not obs.d.any() and obs.d_inf == 0.0
    off = AccelerationBiasObserver(F, BIAS, DT, 0.0)
    assert not off.update(x, u, p, wild).any()
    off.set_time_constant(0.1)
    assert off.update(x, u, p, wild).any()


# ---------------------------------------------------------------- in the closed loop
SC = override(load_scenario("paper"), {"controller.horizon": 5, "controller.solver": "rti",
                           "disturbance.enabled": False})
OBSERVER_S = 0.05


def _loop(subject, mismatch: Mismatch | None = None) -> ClosedLoop:
    mismatch = mismatch or Mismatch()
    person = override(SC, {f"mismatch.{k}": v for k, v in mismatch.flat().items()})
    return ClosedLoop(subject, person, compiled=False)


def _swing(loop: ClosedLoop, tau: float, on_step=None):
    """A swing without disturbance, the observer's time constant ``tau`` [s] (0: off)."""
    loop.configure(override(loop.scenario, {"controller.observer_time_constant_s": tau}))
    return loop.run(progress=False, on_step=on_step)


def _tracking_rms(result) -> float:
    """RMS toe tracking error ‖z − z_d‖ over the control steps [m]."""
    err = np.hypot(result["x_toe"] - result["x_d"], result["z_toe"] - result["z_d"])
    return float(np.sqrt(np.mean(err**2)))


def test_the_observer_is_nothing_when_the_plant_is_the_model(example_subject):
    loop = _loop(example_subject)
    off = _swing(loop, 0.0)
    on = _swing(loop, OBSERVER_S)
    assert on.summary["observer_time_constant_s"] == OBSERVER_S
    assert off.summary["accel_bias_inf_rad_s2"] == 0.0
    # the model's RK4 against the plant's finer steps: a small fraction of a rad/s²
    assert on.summary["accel_bias_inf_rad_s2"] < 0.05
    np.testing.assert_allclose(on.samples_toe, off.samples_toe, rtol=0, atol=1e-4)


def test_the_observer_takes_away_a_steady_model_errors_tracking_error(example_subject):
    """A heavier, stiffer leg with weaker muscles: the offset the model cannot see."""
    weak = Mismatch(mass_scale=1.2, passive_scale=1.5, tau_max_scale=0.7)
    loop = _loop(example_subject, weak)
    off = _swing(loop, 0.0)
    on = _swing(loop, OBSERVER_S)
    assert on.summary["accel_bias_inf_rad_s2"] > 1.0  # it saw the error
    # measured: the landing error 26 → 9 mm (the target reached), RMS tracking 17 → 11 mm
    assert on.summary["final_error_m"] < 0.5 * off.summary["final_error_m"]
    assert on.summary["reached_target"] and not off.summary["reached_target"]
    assert _tracking_rms(on) < 0.8 * _tracking_rms(off)
    assert on.summary["u_within_bounds"]


def test_the_bias_enters_the_next_preparation_not_the_measured_steps_feedback(example_subject):
    """RTI prepares step k's QP while the plant moves; the bias learnt from step k's
    measurement enters the plans from step k + 1 on, so no step prepares again after its
    measurement. (Set before step k, it made every step redo its preparation in the feedback.)"""
    loop = _loop(example_subject, Mismatch(mass_scale=1.2, passive_scale=1.5, tau_max_scale=0.7))
    steps = []
    result = _swing(loop, OBSERVER_S, on_step=lambda k, s, d, toe: steps.append(
                          (d.fallback, d.solution.stats.extra["prepared_in_advance"])))
    assert result.summary["accel_bias_inf_rad_s2"] > 1.0  # the bias changed every plan
    assert steps[0][1]  # the first plan was prepared before toe-off (ClosedLoop.begin_controller)
    after_a_solved_step = [ahead for (failed, _), (_, ahead)
                           in zip(steps[:-1], steps[1:], strict=True) if not failed]
    assert len(after_a_solved_step) > 20 and all(after_a_solved_step)


def test_the_bias_is_held_over_the_plan(example_system):
    """Offset-free MPC's model: the bias set from step 3 on is in every stage of step 3's plan,
    unfaded, and in none of step 2's first stage (fading it along the plan was tried and
    removed)."""
    ref = Reference(example_system, SC.swing, mu_d=SC.fatigue.mu_d6())
    ctl = MpcController(example_system, SC, ref, place_obstacle(SC, ref), solver="rti",
                        compiled=False)
    d = np.array([10.0, -20.0, 200.0])
    ctl.set_accel_bias(3, d)
    held = np.tile(d, (SC.controller.horizon, 1))
    np.testing.assert_array_equal(ctl.parameters(3)[:, BIAS], held)
    assert not ctl.parameters(2)[0, BIAS].any()  # before step 3: none
    assert ctl.parameters(2)[1:, BIAS].all()  # step 2's plan sees it from its second stage
    np.testing.assert_array_equal(ctl.P_all[3:, BIAS], np.tile(d, (len(ctl.P_all) - 3, 1)))
