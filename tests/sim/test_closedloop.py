"""Closed-loop swings, kept short (N = 10): reach, safety, bounds, files, RTI against Ipopt,
a loop configured with another scenario of its structure."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hneuro.cli import main
from hneuro.io.bundled import subject_path
from hneuro.io.runfolder import TRAJECTORY_COLUMNS, WALL_CLOCK_COLUMNS
from hneuro.io.scenario import load_scenario, override
from hneuro.sim.closedloop import ClosedLoop, structure_key
from hneuro.solvers.qp_common import QpOutcome

ROOT = Path(__file__).resolve().parents[2]
IPOPT = override(load_scenario("paper"), {"controller.horizon": 10})  # the default solver
RTI = override(IPOPT, {"controller.solver": "rti"})
ROBUST = {"controller.safety": "robust"}
CALM = {"controller.safety": "robust", "disturbance.enabled": False}
TIMING = WALL_CLOCK_COLUMNS


@pytest.fixture(scope="module")
def ipopt_loop(example_subject):
    return ClosedLoop(example_subject, IPOPT)


@pytest.fixture(scope="module")
def rti_loop(example_subject):
    return ClosedLoop(example_subject, RTI)


def _swing(loop: ClosedLoop, base, settings=None, **run_kw):
    """A swing of ``base`` with ``settings`` (dotted scenario keys) on a built loop."""
    loop.configure(override(base, settings or {}))
    return loop.run(progress=False, **run_kw)


@pytest.fixture(scope="module")
def robust_ipopt(ipopt_loop):
    return _swing(ipopt_loop, IPOPT, ROBUST)


def _assert_inputs_in_bounds(result, system):
    U = np.column_stack([result[f"u_{n}"] for n in ("hm", "kf", "ke", "km", "pf", "df")])[:-1]
    assert np.all(np.isfinite(U))
    assert np.all(U >= system.u_min - 1e-12) and np.all(U <= system.u_max + 1e-12)
    assert result.summary["u_within_bounds"]


def test_undisturbed_swing_reaches_landing_point(ipopt_loop):
    r = _swing(ipopt_loop, IPOPT, CALM)
    s = r.summary
    assert not s["disturbance"] and s["reached_target"] and s["final_error_m"] <= 0.01
    assert not s["collided"] and s["solver_failures"] <= 1
    _assert_inputs_in_bounds(r, ipopt_loop.system)


def test_robust_clears_obstacle_under_disturbance(ipopt_loop, robust_ipopt):
    s = robust_ipopt.summary
    assert s["disturbance"]
    assert not s["collided"] and s["min_clearance_m"] > 0.0
    assert s["reached_target"]
    # the desired path really crosses the disc: following it would collide
    zc, R = ipopt_loop.obstacle.center_array, ipopt_loop.obstacle.radius
    path = ipopt_loop.controller.grid.z
    assert np.min(np.linalg.norm(path - zc, axis=1)) < R
    _assert_inputs_in_bounds(robust_ipopt, ipopt_loop.system)


def test_rti_keeps_ipopt_outcome_and_path(rti_loop, robust_ipopt):
    r = _swing(rti_loop, RTI, ROBUST)
    s = r.summary
    assert (s["solver"], s["safety"]) == ("rti", "robust")
    assert not s["collided"] and s["reached_target"] and s["solver_failures"] == 0
    n = min(len(r["x_toe"]), len(robust_ipopt["x_toe"]))
    gap = np.hypot(r["x_toe"][:n] - robust_ipopt["x_toe"][:n],
                   r["z_toe"][:n] - robust_ipopt["z_toe"][:n])
    assert gap.max() < 5e-3  # the bound: within 5 mm of the Ipopt swing
    mu0 = s["mu0"]
    assert s["min_mu"]["pf"] >= mu0["pf"] and s["min_mu"]["df"] >= mu0["df"]
    assert {"feedback_time_s", "preparation_time_s"} <= set(s)
    _assert_inputs_in_bounds(r, rti_loop.system)


def test_rti_qp_backends_fly_the_same_swing(example_subject, rti_loop):
    """``[controller] rti_qp`` picks RTI's QP solver; HPIPM (the default) and the condensed
    ProxQP QP solve the same QPs, so their disturbed swings agree (measured: 0.002-0.05 mm)."""
    assert rti_loop.controller.solver.backend == "hpipm"
    condensed = ClosedLoop(example_subject, override(RTI, {"controller.rti_qp": "condensed"}),
                           system=rti_loop.system)
    assert condensed.controller.solver.backend == "condensed"
    # the scenario's form: a reused loop keeps the scenario it was last configured with
    a, b = _swing(rti_loop, RTI), condensed.run(progress=False)
    assert a.summary["safety"] == b.summary["safety"] == RTI.controller.safety
    assert a.summary["solver_failures"] == b.summary["solver_failures"] == 0
    n = min(len(a["x_toe"]), len(b["x_toe"]))
    gap = np.hypot(a["x_toe"][:n] - b["x_toe"][:n], a["z_toe"][:n] - b["z_toe"][:n])
    assert gap.max() < 2e-4


def test_rti_qp_choices_are_the_solvers_backends():
    from hneuro.io.settings import SCENARIO as SCHEMA
    from hneuro.solvers.rti import BACKENDS, DEFAULT_BACKEND

    assert set(SCHEMA["controller.rti_qp"].choices) == set(BACKENDS)
    assert SCHEMA["controller.rti_qp"].default == DEFAULT_BACKEND


def test_injected_qp_failure_falls_back_to_previous_plan(rti_loop, monkeypatch):
    ctl = rti_loop.controller
    calls = {"n": 0}

    def fail_every_third(out: QpOutcome) -> QpOutcome:
        calls["n"] += 1
        if calls["n"] % 3 == 0:
            return replace(out, status="PROXQP_MAX_ITER_REACHED")
        return out

    ctl.solver.qp_result_hook = fail_every_third
    try:
        r = _swing(rti_loop, RTI, CALM)
    finally:
        ctl.solver.qp_result_hook = None
    s = r.summary
    fallback = r["fallback"][:-1]
    assert s["solver_failures"] == int(fallback.sum()) >= 3
    _assert_inputs_in_bounds(r, rti_loop.system)
    # a fallback step applies the previous plan's next input, not a fresh decision
    k = int(np.flatnonzero(fallback)[0])
    assert k > 0


def test_ipopt_nan_falls_back_and_never_sends_nan(ipopt_loop, monkeypatch):
    ctl = ipopt_loop.controller
    real = ctl.solver.solve

    def poisoned(x0, P, guess=None):
        sol = real(x0, P, guess=guess)
        if poisoned.calls % 4 == 3:
            sol.U[:] = np.nan
        poisoned.calls += 1
        return sol

    poisoned.calls = 0
    monkeypatch.setattr(ctl.solver, "solve", poisoned)
    r = _swing(ipopt_loop, IPOPT, CALM)
    assert r.summary["solver_failures"] >= 3
    _assert_inputs_in_bounds(r, ipopt_loop.system)


def test_run_folder_files(tmp_path, robust_ipopt):
    out = robust_ipopt.save(tmp_path / "run")
    summary = json.loads((out / "summary.json").read_text())
    for key in ("collided", "min_clearance_m", "reached_target", "final_error_m", "min_mu",
                "mu0", "u_within_bounds", "solve_time_s", "n_steps", "slack_steps",
                "solver_failures", "safety", "solver", "subject", "halved_steps"):
        assert key in summary
    assert set(summary["solve_time_s"]) == {"median", "p95", "max"}
    assert summary["halved_steps"] == 0  # Ipopt takes no halved steps, and says so
    # the settings are what the scenario's file (the paper's) and overrides set, dotted
    from hneuro.io.tables import dotted
    assert summary["settings"] == {**dotted(load_scenario("paper").source),
                                   "controller.horizon": 10, "controller.safety": "robust"}
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header == list(TRAJECTORY_COLUMNS)
    rows = (out / "trajectory.csv").read_text().splitlines()[1:]
    assert len(rows) == summary["n_steps"] + 1
    assert (out / "leg.urdf").read_text().startswith("<?xml")


def test_cli_run_writes_outputs(tmp_path, capsys):
    scen = tmp_path / "scenario.toml"
    scen.write_text("[controller]\nhorizon = 10\n[disturbance]\nenabled = false\n")
    code = main(["run", str(subject_path("example")), "--scenario", str(scen), "--solver", "rti",
                 "--set", "controller.gamma_obstacle=300", "--safety", "nominal",
                 "--out", str(tmp_path / "out")])
    assert code == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["solver"] == "rti" and not summary["disturbance"]
    assert summary["safety"] == "nominal" and summary["gamma"]["obstacle"] == 300.0
    assert summary["settings"] == {"controller.horizon": 10, "disturbance.enabled": False,
                                   "controller.solver": "rti", "controller.safety": "nominal",
                                   "controller.gamma_obstacle": 300}
    assert "Obstacle: cleared by" in capsys.readouterr().out


def test_out_of_range_solver_output_never_leaves_the_controller(rti_loop, monkeypatch):
    ctl, sys = rti_loop.controller, rti_loop.system
    real = ctl.solver.solve
    wild = {"U0": np.array([5.0, -3.0, 2.0, -2.0, 1.5, -0.2])}

    def wild_solve(x0, P, guess=None):
        sol = real(x0, P, guess)
        sol.U[0] = wild["U0"]  # reported a success, yet out of every bound
        return sol

    monkeypatch.setattr(ctl.solver, "solve", wild_solve)
    ctl.reset()
    d = ctl.step(0, rti_loop.initial_state())
    assert not d.fallback
    assert np.array_equal(d.u, np.clip(wild["U0"], sys.u_min, sys.u_max))
    assert sys.u_min[1] == 0.0 and sys.u_min[0] == -1.0  # FES [0, 1], motors [-1, 1]
    wild["U0"] = np.array([np.inf, -np.inf, np.nan, 0.0, 0.5, 0.5])  # non-finite: a failure
    d = ctl.step(1, rti_loop.initial_state())
    assert d.fallback and np.all(np.isfinite(d.u))
    assert np.all(d.u >= sys.u_min) and np.all(d.u <= sys.u_max)
    ctl.reset()


def _poison_plant_after(monkeypatch, t_bad: float) -> None:
    from hneuro.model.plant import Plant

    real = Plant.derivative

    def derivative(self, t, s, u):
        out = real(self, t, s, u)
        if t > t_bad:
            out[4] = np.nan
        return out

    monkeypatch.setattr(Plant, "derivative", derivative)


def test_nan_plant_stops_the_run_with_a_partial_trajectory(rti_loop, monkeypatch, tmp_path):
    _poison_plant_after(monkeypatch, 0.1)
    r = _swing(rti_loop, RTI)
    s = r.summary
    assert s["status"] == "diverged"
    assert "non-finite at t = 0.10" in s["error"] and "control step 5" in s["error"]
    assert 4 <= s["n_steps"] <= 7  # stopped in the step that diverged, not at the end
    traj = np.column_stack([r[n] for n in ("q_hip", "q_knee", "dq_knee", "mu_df")])
    assert np.all(np.isfinite(traj))  # the last row is the last finite state
    out = r.save(tmp_path / "run")
    assert json.loads((out / "summary.json").read_text())["status"] == "diverged"


def test_cli_run_reports_divergence_and_keeps_the_files(tmp_path, monkeypatch, capsys):
    _poison_plant_after(monkeypatch, 0.1)
    scen = tmp_path / "scenario.toml"
    scen.write_text("[controller]\nhorizon = 10\n")
    code = main(["run", str(subject_path("example")), "--scenario", str(scen), "--solver", "rti",
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1 and "non-finite" in err and "partial trajectory" in err
    assert "Traceback" not in err
    assert (tmp_path / "out" / "trajectory.csv").read_text().count("\n") >= 5


def test_a_failed_qp_restarts_rti_instead_of_cascading(rti_loop, monkeypatch):
    ctl = rti_loop.controller
    state = {"step": None, "failed": False}

    def fail_once_at_step_3(out: QpOutcome) -> QpOutcome:
        if state["step"] == 3 and not state["failed"]:
            state["failed"] = True
            return replace(out, status="PROXQP_MAX_ITER_REACHED")
        return out

    def on_step(k, s, d, pred):
        state["step"] = k + 1  # the next feedback belongs to step k + 1

    ctl.solver.qp_result_hook = fail_once_at_step_3
    try:
        state["step"] = 0
        r = _swing(rti_loop, RTI, CALM, on_step=on_step)
    finally:
        ctl.solver.qp_result_hook = None
    fallback = r["fallback"][:-1]
    assert list(np.flatnonzero(fallback)) == [3]  # one failure, and the restart at 4 solved
    assert r.summary["reached_target"] and not r.summary["collided"]


def test_a_run_of_failures_applies_the_last_plan_in_order(rti_loop, monkeypatch):
    """After k consecutive failed solves the k-th input of the last successful plan is applied
    (not the same next input again); past its horizon the last one is held."""
    ctl = rti_loop.controller
    real = ctl.solver.solve
    calls = {"k": -1}
    failing = range(6, 6 + ctl.N + 3)  # longer than the horizon: the plan runs out
    plans: dict[int, np.ndarray] = {}

    def solve(x0, P, guess=None):
        calls["k"] += 1
        sol = real(x0, P, guess)
        plans[calls["k"]] = sol.U.copy()
        if calls["k"] in failing:
            sol.stats.success = False
        return sol

    monkeypatch.setattr(ctl.solver, "solve", solve)
    r = _swing(rti_loop, RTI, CALM)
    u = np.column_stack([r[f"u_{a}"] for a in ("hm", "kf", "ke", "km", "pf", "df")])
    last_ok = plans[failing.start - 1]
    lo, hi = rti_loop.system.u_min, rti_loop.system.u_max
    for j, k in enumerate(failing, start=1):
        if k >= len(u) - 1:
            break
        expected = np.clip(last_ok[min(j, len(last_ok) - 1)], lo, hi)
        np.testing.assert_array_equal(u[k], expected, err_msg=f"step {k}")
    assert r.summary["max_consecutive_failures"] == min(len(failing), len(u) - 1 - failing.start)
    assert r["fallback"][failing.start - 1] == 0 and r["fallback"][failing.start] == 1


def test_configure_refuses_another_structure_and_keeps_the_loop(rti_loop):
    rti_loop.configure(RTI)
    before = rti_loop.scenario
    for settings in ({"controller.horizon": 5}, {"controller.solver": "ipopt"},
                     {"controller.q_e": 50.0}, {"swing.duration_s": 0.8}):
        other = override(RTI, settings)
        assert structure_key(other) != structure_key(RTI)
        with pytest.raises(ValueError, match="build a new ClosedLoop"):
            rti_loop.configure(other)
        assert rti_loop.scenario is before  # nothing of it was set
    # the parameters of a structure are configured, nothing rebuilt
    ctl = rti_loop.controller
    solver = ctl.solver
    rti_loop.configure(override(RTI, {"controller.gamma_obstacle": 300.0,
                                      "controller.safety": "nominal", "obstacle.radius_m": 0.05}))
    assert (ctl.gamma_obstacle, ctl.safety, rti_loop.obstacle.radius) == (300.0, "nominal", 0.05)
    assert rti_loop.controller is ctl and ctl.solver is solver and ctl.N == 10


def test_a_configured_loop_flies_the_swing_of_a_fresh_one(example_subject, rti_loop):
    """Every parameter part changed at once — form, γ, obstacle, disturbance phases and scale,
    the person, the FES delay, the sensing — after other swings on the same loop: the same
    swing, to the bit, as a loop built for that scenario."""
    target = override(RTI, {
        "controller.safety": "robust-relaxed", "controller.gamma_obstacle": 300.0,
        "controller.fatigue_cbf": False, "controller.observer_time_constant_s": 0.05,
        "obstacle.along_swing": 0.45, "obstacle.radius_m": 0.035,
        "disturbance.random_phase": True, "disturbance.seed": 5, "disturbance.scale": 2.0,
        "mismatch.mass_scale": 1.1, "plant.fes_delay_s": 0.01,
        "sensing.q_noise_rad": 1e-3, "sensing.seed": 3})
    _swing(rti_loop, RTI, ROBUST)  # something else first
    configured = _swing(rti_loop, target)
    fresh = ClosedLoop(example_subject, target).run(progress=False)
    assert configured.summary["n_steps"] == fresh.summary["n_steps"] > 10
    for name, col in fresh.columns.items():
        if name not in TIMING:
            np.testing.assert_array_equal(configured[name], col, err_msg=name)
    np.testing.assert_array_equal(configured.samples_toe, fresh.samples_toe)
    s = configured.summary
    assert (s["safety"], s["fatigue_cbf"], s["gamma"]["obstacle"]) == ("robust-relaxed", False,
                                                                      300.0)
    assert s["mismatch"]["mass_scale"] == 1.1 and s["disturbance_scale"] == 2.0
    assert s["obstacle"]["radius_m"] == 0.035 and s["seed"] == 5
    assert s["min_clearance_m"] == fresh.summary["min_clearance_m"]


def _campaign_swing(name, trial, safety=None, rti_backend=None, **solver_kw):
    """One research campaign trial's swing (``experiments/NAME/spec.toml``, its first variant
    or that variant with another safety form), uncompiled; the loop and its result."""
    from hneuro.campaign.spec import (
        Variant,
        load_campaign,
        sample_trial,
        trial_scenario,
        trial_subject,
    )

    spec = load_campaign(ROOT / "experiments" / name / "spec.toml")
    setting = sample_trial(spec, trial)
    variant = spec.variants[0]
    if safety is not None:
        variant = Variant(tuple((k, safety if k == "controller.safety" else v)
                                for k, v in variant.overrides))
    scenario = trial_scenario(spec, variant, setting)
    assert scenario.controller.solver == "rti" and set(scenario.mismatch.flat().values()) == {1.0}
    if rti_backend is not None:
        scenario = override(scenario, {"controller.rti_qp": rti_backend})
    loop = ClosedLoop(trial_subject(setting), scenario, compiled=False)
    for attr, value in solver_kw.items():
        setattr(loop.controller.solver, attr, value)
    return loop, loop.run(progress=False)
@pytest.mark.parametrize(("name", "trial", "safety"), [("forms_discrete", 969, "nominal"),
                                                       ("forms_hpipm", 72, "robust-relaxed")])
def test_a_runaway_first_plan_is_halved_and_the_toe_stays_out(name, trial, safety):
    """Two of forms.toml's collisions on HPIPM: the first plan's full SQP step went where the
    leg model overflows (knee 97°, ankle 99°), 11-13 QPs failed on non-finite data and the toe
    entered the disc by 28 and 24 mm. Halving that step keeps it out, without a failed step.
    (Since HPIPM aims at a 1e-8 residual, trial 72's unhalved swing still fails 11 QPs but
    happens to clear the disc, +24 mm.)"""
    loop, old = _campaign_swing(name, trial, safety,  # the steps as they were
                                _halve_last_step=lambda lin, *rest: lin)
    assert old.summary["solver_failures"] > 10
    if trial == 969:
        assert old.summary["min_clearance_m"] < -0.02
    loop, new = _campaign_swing(name, trial, safety)
    assert new.summary["min_clearance_m"] > 0.0 and new.summary["solver_failures"] <= 1
    assert loop.controller.solver.step_halvings > 0
    _assert_inputs_in_bounds(new, loop.system)


def test_hpipm_and_the_condensed_qp_give_the_same_swing_where_the_toe_rides_the_disc():
    """forms_hpipm trial 108 (robust-relaxed): the toe slides along the disc at ~1 mm for 35
    steps. When HPIPM stopped at a 1e-6 KKT residual (steps 5e-3 from the QP's optimum) its swing
    entered the disc by 0.32 mm and the condensed ProxQP's cleared by 0.88 mm; aiming at
    qp_hpipm.HPIPM_TOL (1e-8) the two solvers' swings agreed to 5e-5 m. Since dx_0 left
    HPIPM's QP they agree to 0.45 mm at 1e-8 (HPIPM clears by 0.43 mm, ProxQP by 0.88; at 1e-9
    to 6 µm, but 1e-9 stalls some QPs: qp_hpipm.HPIPM_TOL): both clear, which is what matters
    here, and the bound below is that finding's, not the earlier 5e-5."""
    from hneuro.solvers.qp_hpipm import HpipmQp

    clearance = {}
    for backend in ("hpipm", "condensed"):
        loop, r = _campaign_swing("forms_hpipm", 108, "robust-relaxed", rti_backend=backend)
        clearance[backend] = r.summary["min_clearance_m"]
        assert isinstance(loop.controller.solver.qp, HpipmQp) == (backend == "hpipm")
        assert r.summary["solver_failures"] == 0
    assert clearance["hpipm"] > 0.0 and clearance["condensed"] > 0.0
    assert abs(clearance["hpipm"] - clearance["condensed"]) < 6e-4


def test_a_main_loop_step_into_a_non_finite_model_is_halved_and_the_leg_stays_sane():
    """forms_hpipm trial 132 (robust-relaxed, fatigue_prone, 4x disturbance): the feedback at
    step 3 put the plan at 477°. Every later QP failed on non-finite data or at its cap, the
    fallback applied that plan's inputs for 15 steps, the hip reached 232° and the toe entered
    the disc by 26.9 mm, with 50 failed steps. Halving that step at the next preparation keeps
    the plan, and the leg, where the model is finite."""
    loop, r = _campaign_swing("forms_hpipm", 132, "robust-relaxed")
    assert loop.controller.solver.step_halvings > 0 and r.summary["halved_steps"] > 0
    assert r.summary["solver_failures"] <= 2 and r.summary["min_clearance_m"] > 0.0
    assert np.degrees(np.abs(r["q_hip"]).max()) < 130.0
    _assert_inputs_in_bounds(r, loop.system)


def test_plain_rti_clears_forms_uncertain_trial_32():
    """forms_uncertain trial 32 (small subject, uncertain_person, exact model, the observer's
    bias): plain RTI's plan once switched sides late and the toe entered the disc by 0.97 mm
    (the observer's bias then set before each step's feedback). Entering the next preparation
    instead, the bias leaves plain RTI clear by +31.2 mm, in every rounding-level replica too
    (experiments/scripts/replicas.py). Uncompiled."""
    loop, r = _campaign_swing("forms_uncertain", 32)
    assert loop.observer.time_constant_s == 0.05 and r.summary["safety"] == "discrete"
    _assert_inputs_in_bounds(r, loop.system)
    assert r.summary["min_clearance_m"] > 0.02
