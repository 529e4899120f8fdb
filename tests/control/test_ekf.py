"""The leg's EKF in the loop: told the truth it stays there, and it learns a weaker, heavier
person; the margins' back-off has the right sign and the size a brute-force sensitivity gives."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hneuro.control.ekf import NZ, PARAMETERS, THETA, log_ratios, parameter_map
from hneuro.io.errors import ConfigError
from hneuro.io.names import FES_MUSCLES
from hneuro.io.scenario import load_scenario, override
from hneuro.model.layout import MU, A, Q
from hneuro.sim.closedloop import ClosedLoop, SwingStart

# the idealized loop (no noise, no delay), with the filter and without a disturbance
PAPER = load_scenario("paper")
EKF = {"estimator.kind": "ekf", "disturbance.enabled": False}
PERSON = {"mismatch.mass_scale": 1.15, "mismatch.muscles.pf.tau_max_scale": 0.7,
          "mismatch.muscles.df.tau_max_scale": 0.7}


@pytest.fixture(scope="module")
def loop(example_subject) -> ClosedLoop:
    return ClosedLoop(example_subject, override(PAPER, EKF))


def test_the_parameter_map_scales_what_it_names(example_system):
    W = parameter_map(example_system.numbers)
    names = example_system.numbers.names
    assert W.shape == (len(names), len(PARAMETERS))
    col = {p: i for i, p in enumerate(PARAMETERS)}
    assert names[int(np.argmax(W[:, col["tau_max_pf"]]))] == "muscles.pf.tau_max_Nm"
    massy = {names[i] for i in np.flatnonzero(W[:, col["mass"]])}
    assert "urdf.link.shank.mass" in massy and "urdf.link.foot.izz" in massy
    assert not any(".com_" in n or "origin" in n for n in massy)  # lengths stay the file's
    assert np.all(W.sum(axis=1) <= 1.0)


def test_told_the_truth_without_noise_it_equals_the_truth(loop):
    loop.configure(override(PAPER, {**EKF, "estimator.fes_delay_s": 0.0}))
    r = loop.run(progress=False)
    c = r.columns
    mu_err = max(np.max(np.abs(c[f"mu_hat_{m}"] - c[f"mu_{m}"])) for m in FES_MUSCLES)
    # the plant's finer integration and the lag's first step (its floor τ_d = 1 µs) differ
    assert mu_err < 5e-6
    th = r.summary["parameters_estimated"]
    assert all(abs(np.log(v)) < 2e-3 for v in th.values()), th  # no drift
    assert all(v == 1.0 for v in r.summary["estimate_coverage"].values())
    assert r.summary["estimator"] == "ekf"
    assert np.all(np.isfinite(c["mu_std_pf"])) and np.all(np.isfinite(c["theta_std_mass"]))


def test_it_learns_a_weaker_heavier_person_over_a_few_swings(loop):
    """One swing teaches it part of the person; the filter carried into the next swings (as a
    walking session carries it) teaches it the rest."""
    loop.configure(override(PAPER, {**EKF, **PERSON}))
    start, first = None, None
    for _ in range(4):
        r = loop.run(progress=False, start=start)
        first = first or r.summary["parameters_estimated"]
        s, (a_hat, mu_hat) = r.end_state, r.end_estimate
        start = SwingStart(a=s[A], mu=s[MU], a_hat=a_hat, mu_hat=mu_hat, filter=r.end_filter)
    truth = dict(zip(PARAMETERS, np.exp(log_ratios(loop.system.numbers,
                                                   loop.plant_system.numbers)), strict=True))
    est = r.summary["parameters_estimated"]
    for p in ("tau_max_pf", "tau_max_df", "mass"):
        assert abs(est[p] / truth[p] - 1.0) < 0.10, (p, est[p], truth[p])  # calibration's bound
    # it started at the file's (1); later swings got closer than the first
    assert abs(est["tau_max_pf"] - 0.7) < abs(first["tau_max_pf"] - 0.7)
    cov = r.summary["estimate_coverage"]
    assert min(cov.values()) >= 0.9, cov


def test_the_open_loop_estimate_carries_no_margins(loop):
    """κ is the EKF's: with the open-loop estimate (no covariance) it sets nothing."""
    loop.configure(override(PAPER, {"controller.margin_kappa": 3.0}))
    from hneuro.control.problem import LAYOUT
    r = loop.run(progress=False)
    assert r.summary["estimator"] == "open-loop" and r.summary["margin_kappa"] == 0.0
    assert np.all(loop.controller.P_all[:, LAYOUT.slices["radius"]] == loop.controller._radius)


def test_the_back_off_is_the_brute_force_sensitivity_of_the_toe(loop):
    """zoRO's Φ recursion against finite differences of the plan in each parameter: the toe's
    σ along the barrier normal and σ of μ_df at the plan's end."""
    # no lag: the filter's rollout then runs along the OCP's own plan
    loop.configure(override(PAPER, {**EKF, "controller.margin_kappa": 2.0,
                                         "estimator.fes_delay_s": 0.0}))
    ctl, ekf = loop.controller, loop.ekf
    loop._begin(None)
    s0 = loop.initial_state()
    d = ctl.step(0, s0)
    X, U, P = d.solution.X, d.solution.U, ctl.parameters(0)
    ekf.filter.P = np.zeros((NZ, NZ))
    ekf.filter.P[THETA, THETA] = np.diag(ekf.prior_std**2)
    Q_saved, ekf.Q = ekf.Q, np.zeros((NZ, NZ))
    try:
        radius, floor = loop.margins.of_plan(X, U, P, 2.0, loop.obstacle)
    finally:
        ekf.Q = Q_saved
    assert np.all(radius >= 0.0) and np.all(floor >= 0.0)
    assert radius[-1] > radius[0]  # what the parameters leave unknown grows along the plan

    # brute force: the plan's inputs rolled out with each parameter moved by δ
    step = ekf.step
    leg = loop.system.leg

    z0 = ekf.plan_states(X, U)[0]

    def rollout(theta_log):
        z = z0.copy()
        z[THETA] = theta_log
        for j in range(len(U)):
            z = np.asarray(step(z, U[j], ekf.row(P[j]))[0]).ravel()
        return z

    base = rollout(np.zeros(len(PARAMETERS)))
    toe = leg.fk(base[Q])
    n = toe - loop.obstacle.center_array
    n /= np.linalg.norm(n)
    var_toe = var_mu = 0.0
    for i, sd in enumerate(ekf.prior_std):
        e = np.zeros(len(PARAMETERS))
        e[i] = 1e-5
        moved = rollout(e)
        var_toe += (n @ (leg.fk(moved[Q]) - toe) / 1e-5 * sd) ** 2
        var_mu += ((moved[MU][3] - base[MU][3]) / 1e-5 * sd) ** 2
    # the last interval's row takes the larger of its two nodes: node N for both
    assert radius[-1] == pytest.approx(2.0 * np.sqrt(var_toe), rel=0.02)
    assert floor[-1, 1] == pytest.approx(2.0 * np.sqrt(var_mu), rel=0.02)


def test_the_margins_reach_the_ocp_rows_and_leave_with_the_swing(loop):
    loop.configure(override(PAPER, {**EKF, "controller.margin_kappa": 2.0}))
    from hneuro.control.problem import LAYOUT
    ctl = loop.controller
    r = loop.run(progress=False)
    assert not r.summary["collided"]
    base = ctl._radius
    radius = LAYOUT.slices["radius"]
    loop._begin(None)  # a new swing clears them
    assert np.all(ctl.P_all[:, radius] == base)
    d = ctl.step(0, loop.initial_state())
    loop._adapt(0, d, d.solution.X)
    rows = ctl.P_all[1:1 + ctl.N, radius].ravel()
    assert np.all(rows >= base) and rows.max() > base
    mu0 = loop.scenario.fatigue.mu0["df"]
    assert np.all(ctl.P_all[1:1 + ctl.N, LAYOUT.slices["mu0_df"]] >= mu0)


def test_an_identifications_standard_errors_set_the_prior(tmp_path, example_system):
    """What calibration identified enters with its own uncertainty; the rest keeps the
    scenario's σ."""
    import json

    from hneuro.control.ekf import prior_std
    from hneuro.io.scenario import EstimatorSpec

    rows = [{"key": "muscles.pf.tau_max_Nm", "estimate": 40.0, "std_error": 2.0,
             "identifiable": True},
            {"key": "muscles.df.tau_max_Nm", "estimate": 30.0, "std_error": 3.0,
             "identifiable": False},  # not excited: the prior stays
            {"key": "segments.thigh.mass_kg", "estimate": 8.0, "std_error": 0.4,
             "identifiable": True},
            {"key": "segments.shank.mass_kg", "estimate": 4.0, "std_error": 0.4,
             "identifiable": True}]
    path = tmp_path / "identification.json"
    path.write_text(json.dumps({"format": 1, "estimates": rows}))
    spec = EstimatorSpec()
    std = dict(zip(PARAMETERS, prior_std(replace(spec, identification=str(path)),
                                         example_system.numbers), strict=True))
    plain = dict(zip(PARAMETERS, prior_std(spec, example_system.numbers), strict=True))
    assert std["tau_max_pf"] == pytest.approx(0.05)
    assert std["tau_max_df"] == plain["tau_max_df"] == spec.tau_max_log_std
    assert std["mass"] == pytest.approx(np.mean([0.05, 0.1]))
    assert std["T_f_pf"] == plain["T_f_pf"]
    path.write_text("{}")
    with pytest.raises(ConfigError) as err:
        prior_std(replace(spec, identification=str(path)), example_system.numbers)
    assert err.value.key == "estimates"


def test_the_transition_jacobian_is_the_derivative_of_the_step(loop):
    """Φ (built by reverse mode) against central differences of z_next, at the filter's
    start on the loop's first step, through the Function the filter calls."""
    ekf = loop.ekf
    loop._begin(None)
    z = ekf.filter.z.copy()
    u = np.clip(loop.controller.reference_guess(0, z[:16])[1][0, :6], ekf.system.u_min,
                ekf.system.u_max)
    p = ekf.row(loop.controller.parameters(0)[0])
    z_next, Phi = (np.asarray(v) for v in ekf.step(z, u, p))
    h = 1e-6
    fd = np.empty((NZ, NZ))
    for j in range(NZ):
        e = np.zeros(NZ)
        e[j] = h
        fd[:, j] = (np.asarray(ekf.step(z + e, u, p)[0]).ravel()
                    - np.asarray(ekf.step(z - e, u, p)[0]).ravel()) / (2 * h)
    scale = np.maximum(np.abs(Phi), 1.0)
    assert np.all(np.abs(Phi - fd) <= 1e-5 * scale), np.max(np.abs(Phi - fd) / scale)
    assert np.all(np.isfinite(z_next))
