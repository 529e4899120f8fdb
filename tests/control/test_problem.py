"""The MPC description: prediction = plant, the sampled input law = the paper's (12), barriers."""

from __future__ import annotations

import functools
from dataclasses import replace

import casadi as cs
import numpy as np
import pytest

import hneuro
from hneuro.control.barriers import form_flags
from hneuro.control.problem import LAYOUT, ParamLayout, build_problem
from hneuro.io.scenario import FatigueSpec, load_scenario
from hneuro.io.subject import load_subject
from hneuro.model.layout import pack_state
from hneuro.solvers.description import simulate

# the paper's controller (ε = 0, γ = 1500): the rows as the paper writes them
SETTINGS = replace(load_scenario("paper").controller, horizon=6, substeps=4)
MU_D = FatigueSpec().mu_d6()


@pytest.fixture(scope="module")
def problem(example_system):
    return build_problem(example_system, SETTINGS, MU_D)


@functools.cache
def _example_numbers() -> np.ndarray:
    return hneuro.Neuroprosthesis(load_subject("example")).numbers.values


def _params(N, zc=(0.1, -0.9), radius=0.04, safety="robust", fatigue=1.0):
    """Parameters of N intervals for the example subject (every problem here is built on it)."""
    numbers = _example_numbers()
    layout = ParamLayout(len(numbers))
    P = np.zeros((N, layout.size))
    sl = layout.slices
    P[:, sl["subject"]] = numbers
    P[:, sl["zc"]], P[:, sl["radius"]] = zc, radius
    P[:, sl["shape"]], P[:, sl["obstacle_on"]] = (1.0, 0.0, 1.0), 1.0  # a disc
    P[:, sl["gamma1"]], P[:, sl["gamma23"]] = 1500.0, 1500.0
    f = form_flags(safety, tunable_lambda=5.0)
    P[:, sl["beta"]], P[:, sl["rho"]] = f.beta, f.rho
    P[:, sl["xi_decay"]], P[:, sl["discrete"]] = f.xi_decay, f.discrete
    P[:, sl["fatigue_on"]] = fatigue
    P[:, sl["mu0_pf"]], P[:, sl["mu0_df"]] = 0.698, 0.698
    return P


def _inputs(N):
    t = np.arange(N)[:, None]
    return np.clip(np.hstack([0.3 * np.sin(t), 0.2 + 0.1 * np.cos(t), 0.1 + 0 * t,
                              -0.2 + 0 * t, 0.3 + 0.05 * t, 0.4 - 0.05 * t]), -1, 1)


def test_prediction_equals_plant_at_the_same_substep(example_system, problem):
    desc = problem.description
    x0 = pack_state([-0.17, 0.7, 0.35], [0.5, -1.0, 0.2], [0.2, 0.1, 0.05, 0.1, 0.1, 0.2],
                    [1.0, 1.0, 0.7, 0.7])
    U, P = _inputs(desc.N), _params(desc.N)
    X = simulate(desc, x0, U, P)
    plant = hneuro.Plant(example_system, dt_int=desc.dt / desc.n_sub)
    plant.reset(x0)
    states = [x0] + [plant.step(u, desc.dt).state for u in U]
    np.testing.assert_allclose(np.array(states), X, atol=1e-9, rtol=0)
    # the default 1 ms plant differs only by RK4's truncation error at 5 ms
    fine = hneuro.Plant(example_system)
    fine.reset(x0)
    err = max(np.abs(fine.step(u, desc.dt).state - x).max() for u, x in zip(U, X[1:],
                                                                             strict=True))
    assert err < 2e-3  # measured 3.6e-4 (rad/s) over a 6-step horizon


def test_sampled_law_matches_continuous_law(example_system):
    """u_k recovered from (e_x,k+1 − e_x,k)/Δt equals (12) with ȧ_v from AD, to O(Δt)."""
    s_sym = cs.SX.sym("s", 16)
    zd, dzd = np.array([0.05, -0.88]), np.zeros(2)
    ad = np.array([0.2, 0.1, 0.05, 0.1, 0.15, 0.2])
    prob = build_problem(example_system, SETTINGS, MU_D)
    a_v = prob.a_v(s_sym, zd, dzd, ad)  # constant reference: ȧ_v = ∂a_v/∂s · ṡ
    ode = example_system.function("ode")
    u_sym = cs.SX.sym("u", 6)
    a_v_dot = cs.Function("avd", [s_sym, u_sym], [cs.jacobian(a_v, s_sym) @ ode(s_sym, u_sym)])
    s0 = pack_state([0.2, 0.8, 0.1], [0.8, -1.5, 0.3], [0.1, 0.3, 0.1, -0.2, 0.2, 0.4],
                    [1.0, 1.0, 0.7, 0.7])
    u = np.array([0.4, 0.5, 0.0, -0.1, 0.3, 0.6])
    T = example_system.T_act
    errors = []
    for dt in (1e-3, 1e-4):
        desc = replace(build_problem(example_system, replace(SETTINGS, dt_s=dt, horizon=1),
                                     MU_D).description)
        s1 = simulate(desc, s0, u[None], _params(1))[1]
        ex0 = s0[6:12] - prob.a_v(s0, zd, dzd, ad).full().ravel()
        ex1 = s1[6:12] - prob.a_v(s1, zd, dzd, ad).full().ravel()
        nu = (ex1 - ex0) / dt
        u_law = s0[6:12] + T * (a_v_dot(s0, u).full().ravel() + nu)
        errors.append(np.abs(u_law - u).max())
    assert errors[1] < 0.2 * errors[0]  # first order: 10x smaller step, ~10x smaller gap
    assert errors[1] < 1e-2


@pytest.fixture(scope="module")
def problems(example_system, problem):
    """The OCP structure each form runs on (robust-relaxed: with ω; both new robust forms
    backed by the nominal rows)."""
    relaxed = build_problem(example_system, SETTINGS, MU_D, relaxed=True, backed=True)
    backed = build_problem(example_system, SETTINGS, MU_D, backed=True)
    return {"robust-relaxed": relaxed, "robust-tunable": backed}


@pytest.mark.parametrize("safety", hneuro.io.names.SAFETY_FORMS)
def test_barrier_row_signs(problem, problems, safety):
    prob = problems.get(safety, problem)
    desc = prob.description
    zc, R = np.array([0.1, -0.9]), 0.04
    P = _params(1, zc=zc, radius=R, safety=safety)[0]
    u = np.concatenate([np.zeros(6), np.ones(desc.nu - 6)])  # robust-relaxed: ω = 1
    # put the toe at a chosen distance from zc with zero joint velocity (ḣ = 0); the discrete
    # form compares with the same state one sample earlier: h (1 − e^(−γ h_s))
    rows = {}
    for label, dist in (("inside", 0.5 * R), ("on", R), ("outside", 2.0 * R)):
        s = _state_with_toe_at(prob, zc + np.array([0.0, dist]))
        rows[label] = desc.path_at(s, u, P, 1.0, s).full().ravel()
    assert rows["inside"][0] < 0
    assert rows["outside"][0] > 0
    if safety.startswith("robust"):
        assert rows["on"][0] < -1e-3  # the robust forms want ḣ ≥ ξ > 0 on the boundary
    else:
        assert abs(rows["on"][0]) < 1e-6
    if prob.backed:  # the nominal row beneath: zero on the boundary, the distance's sign
        assert rows["inside"][3] < 0 < rows["outside"][3]
        assert abs(rows["on"][3]) < 1e-6
        assert list(desc.slack_weights) == [SETTINGS.robust_slack_weight] * 3 + \
            [SETTINGS.slack_weight] * 3


def test_relaxed_decay_multipliers_relax_away_from_the_boundary_only(problems):
    """ḣ + ωγh − ξ: a large ω meets the row outside the disc, no ω helps on the boundary."""
    prob = problems["robust-relaxed"]
    zc, R = np.array([0.1, -0.9]), 0.04
    P = _params(1, zc=zc, radius=R, safety="robust-relaxed")[0]
    P[LAYOUT.slices["gamma1"]] = 10.0  # γh₁ = 1.0 R² < ξ₁ ≈ 2.2 R² at 1.05 R
    for dist, helps in ((1.05 * R, True), (R, False)):
        s = _state_with_toe_at(prob, zc + np.array([0.0, dist]))
        row = {om: float(prob.description.path_at(
            s, np.concatenate([np.zeros(6), np.full(3, om)]), P, 1.0, s)[0]) for om in (1, 50)}
        assert row[1] < 0
        assert (row[50] > 0) == helps


def test_tunable_weight_fades_the_robust_term_away_from_the_boundary(problem, problems):
    zc, R = np.array([0.1, -0.9]), 0.04
    s = _state_with_toe_at(problem, zc + np.array([0.0, 1.5 * R]))
    rows = {f: float((problems.get(f, problem)).description.path_at(
        s, np.concatenate([np.zeros(6), np.ones(problems.get(f, problem).description.nu - 6)]),
        _params(1, zc=zc, radius=R, safety=f)[0], 1.0, s)[0])
        for f in ("robust", "nominal", "robust-tunable")}
    # h₁/R² = 1.25: the weight is e^(−6.25), so tunable lies between robust and nominal
    assert rows["robust"] < rows["robust-tunable"] < rows["nominal"]
    gap = (rows["nominal"] - rows["robust-tunable"]) / (rows["nominal"] - rows["robust"])
    assert gap == pytest.approx(np.exp(-5.0 * 1.25), rel=1e-9)


def test_fatigue_rows_switch_off(problem):
    path = problem.description.path_constraint
    s = _state_with_toe_at(problem, np.array([0.3, -0.7]))
    s[12:16] = [1.0, 1.0, 0.69, 0.69]  # below μ₀ = 0.698
    s[6:12] = 0.5
    on = path(s, np.zeros(6), _params(1, fatigue=1.0)[0], 1.0, s).full().ravel()
    off = path(s, np.zeros(6), _params(1, fatigue=0.0)[0], 1.0, s).full().ravel()
    assert on[1] < 0 and on[2] < 0
    assert off[1] > 0 and off[2] > 0


def _ellipse_params(shape, safety="nominal"):
    """The OCP parameters of ``shape`` as the controller writes them (no margin)."""
    P = _params(1, zc=shape.center, radius=shape.radius, safety=safety)[0]
    S = shape.shape_matrix()
    P[LAYOUT.slices["shape"]] = (S[0, 0], S[0, 1], S[1, 1])
    return P


@pytest.mark.parametrize("safety", ["nominal", "euclidean", "robust"])
def test_ellipse_rows_have_the_barriers_sign(problem, safety):
    """At rest (ḣ = 0) the scaled row is γh/ρ² (nominal), h/ρ² (Euclidean) — the ellipse's
    h on, inside and outside its boundary — and the robust row is negative on it."""
    from hneuro.model.obstacle import ObstacleShape

    shape = ObstacleShape((0.1, -0.9), (0.06, 0.025), 0.3)
    P = _ellipse_params(shape, safety)
    c, sn = np.cos(0.3), np.sin(0.3)
    up = np.array([-sn, c])  # the rotated z semi-axis: the boundary is 0.025 m along it
    for scale, sign in ((0.5, -1), (1.0, 0), (2.0, 1)):
        toe = shape.center_array + scale * 0.025 * up
        s = _state_with_toe_at(problem, toe)
        row = float(problem.description.path_at(s, np.zeros(6), P, 1.0, s)[0])
        h = float(shape.barrier(toe)[0])
        if safety == "robust":
            if sign == 0:
                assert row < -1e-3  # ḣ ≥ ξ > 0 wanted on the boundary
            continue
        gain = 1500.0 if safety == "nominal" else 1.0
        assert row == pytest.approx(gain * h / shape.radius**2, rel=1e-9, abs=1e-9)
        assert np.sign(round(row, 6)) == sign


def test_ellipse_robust_term_reduces_to_the_discs():
    import casadi as cs

    from hneuro.control.barriers import obstacle_barrier, obstacle_robust_term

    z, de, zc = cs.DM([0.12, -0.85]), cs.DM([0.3, -0.2]), cs.DM([0.1, -0.9])
    eye = cs.DM.eye(2)
    assert float(obstacle_robust_term(z, de, zc, eye)) == float(obstacle_robust_term(z, de, zc))
    assert float(obstacle_robust_term(z, de, zc)) == pytest.approx(
        2 * (0.02**2 + 0.05**2 + 0.3**2 + 0.2**2))
    h, hd = obstacle_barrier(z, de, zc, 0.04, eye)
    h0, hd0 = obstacle_barrier(z, de, zc, 0.04)
    assert (float(h), float(hd)) == (float(h0), float(hd0))
    # a stretched P weighs the nominal vectors by it: ξ = 2(‖P d‖² + ‖P ė‖²)
    Pm = cs.DM([[2.0, 0.0], [0.0, 0.5]])
    d = np.array([-0.02, -0.05])
    expect = 2 * (np.sum((np.diag([2.0, 0.5]) @ d) ** 2) + np.sum((np.diag([2.0, 0.5]) @
                                                                   [0.3, -0.2]) ** 2))
    assert float(obstacle_robust_term(z, de, zc, Pm)) == pytest.approx(expect)


def test_obstacle_rows_switch_off(problem):
    s = _state_with_toe_at(problem, np.array([0.1, -0.9]))  # at the disc's centre
    P = _params(1)[0]
    on = float(problem.description.path_at(s, np.zeros(6), P, 1.0, s)[0])
    P[LAYOUT.slices["obstacle_on"]] = 0.0
    off = float(problem.description.path_at(s, np.zeros(6), P, 1.0, s)[0])
    assert on < 0 and off == 1.0


_LEG_CACHE = {}


def _state_with_toe_at(problem, target):
    """A state at rest whose toe sits at ``target`` (hip-knee IK, ankle at 0)."""
    from hneuro.io.bundled import subject_path

    if "leg" not in _LEG_CACHE:
        _LEG_CACHE["leg"] = hneuro.Leg.from_subject(hneuro.load_subject(subject_path("example")))
    leg = _LEG_CACHE["leg"]
    q = np.array([0.2, 0.6, 0.0])
    for _ in range(60):
        q[:2] += np.linalg.lstsq(leg.J(q)[:, :2], target - leg.fk(q), rcond=None)[0]
    assert np.linalg.norm(leg.fk(q) - target) < 1e-10
    return pack_state(q, np.zeros(3), np.full(6, 0.1), [1.0, 1.0, 0.7, 0.7])


def test_terminal_cost_is_V_of_section_IV(example_system, problem):
    """½‖terminal residual‖² (what every solver minimizes) equals V = ½eᵀe + ½rᵀM̄_z r +
    ½e_xᵀe_x + ½μ̃ᵀμ̃, with e, r and M̄_z = (Jᵀ)†MJ† from Pinocchio at random states."""
    leg, rng = example_system.leg, np.random.default_rng(7)
    term = problem.description.terminal_residual
    sl = LAYOUT.slices
    for _ in range(5):
        q = np.array([-0.2, 0.6, 0.2]) + rng.uniform(-0.3, 0.3, 3)
        v = rng.uniform(-1.0, 1.0, 3)
        a = rng.uniform(0.0, 1.0, 6)
        mu = rng.uniform(0.6, 1.0, 4)
        s = pack_state(q, v, a, mu)
        zd, dzd, ad = leg.fk(q) + rng.uniform(-0.05, 0.05, 2), rng.uniform(-1, 1, 2), \
            rng.uniform(0, 1, 6)
        p = _params(1)[0]
        p[sl["zd1"]], p[sl["dzd1"]], p[sl["ad1"]] = zd, dzd, ad
        J = leg.J(q)
        e = zd - leg.fk(q)
        r = (dzd - J @ v) + SETTINGS.alpha * e
        J_pinv = J.T @ np.linalg.inv(J @ J.T)
        M_z = J_pinv.T @ leg.M(q) @ J_pinv
        e_x = a - np.asarray(problem.a_v(s, zd, dzd, ad)).ravel()
        mu_tilde = mu[2:] - MU_D[4:]
        V = 0.5 * (e @ e + r @ M_z @ r + e_x @ e_x + mu_tilde @ mu_tilde)
        rN = np.asarray(term(s, p)).ravel()
        assert 0.5 * rN @ rN == pytest.approx(V, rel=1e-9)


def test_node_only_enforcement_keeps_the_rows_at_the_nodes_only(example_system, problem):
    """enforce = "nodes": sub-step rows are 1 (always met), node rows are the sub-step ones."""
    nodes = build_problem(example_system, replace(SETTINGS, enforce="nodes"), MU_D)
    x = pack_state([-0.17, 0.7, 0.35], [0.5, -1.0, 0.2], [0.2, 0.1, 0.05, 0.1, 0.1, 0.2],
                   [1.0, 1.0, 0.7, 0.7])
    u, p = _inputs(1)[0], _params(1, zc=(0.15, -0.85))[0]
    every = problem.description.path_constraint
    only = nodes.description.path_constraint
    for frac in (0.25, 0.5, 0.75):
        np.testing.assert_array_equal(np.asarray(only(x, u, p, frac, x)).ravel(), np.ones(3))
    at_node = np.asarray(every(x, u, p, 1.0, x)).ravel()
    assert not np.allclose(at_node, 1.0)  # the check below compares real rows
    np.testing.assert_allclose(np.asarray(only(x, u, p, 1.0, x)).ravel(), at_node, rtol=1e-12)


def test_the_node_only_setup_runs_with_no_margin(example_subject, tmp_path):
    """The paper's likely set-up: rows at the nodes only, no sampling margin."""
    from hneuro.io.scenario import load_scenario, override
    from hneuro.sim.closedloop import ClosedLoop

    path = tmp_path / "nodes.toml"
    path.write_text('[controller]\nenforce = "nodes"\nsampling_margin_m = 0.0\nhorizon = 5\n'
                    'safety = "robust-relaxed"\n')  # the default, discrete, needs every sub-step
    sc = load_scenario(path)
    assert sc.controller.enforce == "nodes" and sc.controller.sampling_margin_m == 0.0
    loop = ClosedLoop(example_subject, override(sc, {"controller.solver": "rti"}),
                      compiled=False)
    s = loop.run(progress=False).summary
    assert s["sampling_margin_m"] == 0.0 and s["reached_target"]
    assert s["max_consecutive_failures"] <= s["solver_failures"]


def test_discrete_at_the_nodes_only_is_one_clear_error(tmp_path, capsys):
    """The discrete form needs consecutive samples: with enforce = "nodes" and sub-steps it is
    bad input (one line, file and key, exit 2, no run folder), not a traceback."""
    from hneuro.cli import main

    path = tmp_path / "nodes.toml"
    path.write_text('[controller]\nenforce = "nodes"\nhorizon = 5\nsafety = "nominal"\n')
    out = tmp_path / "out"
    assert main(["run", "example", "--safety", "discrete", "--scenario", str(path), "--solver",
                 "rti", "--out", str(out)]) == 2
    err = capsys.readouterr().err  # the option against the file: named as typed
    assert "command line: --safety:" in err and "substeps = 1" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
    # the same setting in the scenario itself is refused when the file is read
    path.write_text('[controller]\nenforce = "nodes"\nsafety = "discrete"\n')
    assert main(["run", "example", "--scenario", str(path), "--out", str(out)]) == 2
    assert "controller.safety" in capsys.readouterr().err
    # a file that leaves the form to the run reads; a run on the default form (discrete) is
    # refused, one line naming enforce, nothing written
    path.write_text('[controller]\nenforce = "nodes"\nhorizon = 5\n')
    assert main(["run", "example", "--scenario", str(path), "--solver", "rti", "--out",
                 str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: controller.enforce:" in err and "substeps = 1" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


EPS = 0.03  # the person's segment lengths within (1 ± EPS) × the model's


@pytest.fixture(scope="module")
def grown(example_system):
    """The problem with [controller] length_uncertainty = EPS (structure, built once)."""
    return build_problem(example_system, replace(SETTINGS, length_uncertainty=EPS), MU_D)


@pytest.mark.parametrize("shape", [None, "ellipse"])
def test_length_uncertainty_keeps_every_toe_of_the_range_out(problem, grown, shape):
    """With ε > 0 the Euclidean row is h₁ of the disc (ellipse) grown by √λ_max ε‖z‖; where it
    is ≥ 0, every toe s z of a leg s × the model's, s ∈ [1 − ε, 1 + ε], is outside the
    obstacle; ε = 0 is the model's row."""
    from hneuro.model.obstacle import ObstacleShape

    obstacle = (ObstacleShape.disc((0.2, -0.82), 0.04) if shape is None
                else ObstacleShape((0.2, -0.82), (0.06, 0.025), 0.3))
    lam = max(np.linalg.eigvalsh(obstacle.shape_matrix()))
    P = _ellipse_params(obstacle, "euclidean")
    eps = EPS
    outside = guarded = 0
    for toe in ([0.2, -0.875], [0.21, -0.74], [0.12, -0.81], [0.3, -0.8], [0.2, -0.9],
                [0.28, -0.9]):
        z = np.array(toe)
        s = _state_with_toe_at(problem, z)
        model = float(problem.description.path_at(s, np.zeros(6), P, 1.0, s)[0])
        assert model == pytest.approx(float(obstacle.barrier(z)[0]) / obstacle.radius**2,
                                      rel=1e-12)
        row = float(grown.description.path_at(s, np.zeros(6), P, 1.0, s)[0])
        d = z - obstacle.center_array
        rho = obstacle.radius + np.sqrt(lam) * eps * np.linalg.norm(z)
        assert row == pytest.approx((d @ obstacle.shape_matrix() @ d - rho**2)
                                    / obstacle.radius**2, rel=1e-12)
        toes = [k * z for k in np.linspace(1 - eps, 1 + eps, 2001)]
        closest = min(float(obstacle.barrier(t)[0]) for t in toes) / obstacle.radius**2
        if row >= 0:
            outside += 1
            assert closest >= 0
        else:
            guarded += model >= 0  # outside for the model, not for every leg of the range
    assert outside >= 2 and guarded >= 1  # both cases were exercised


def test_length_uncertainty_rate_is_the_grown_barriers_rate(grown):
    """ḣ₁ of the nominal row is the time derivative of the grown disc's h₁ (its radius moves
    with ‖z‖), checked by a finite difference along a joint-velocity direction."""
    from hneuro.model.obstacle import ObstacleShape

    obstacle = ObstacleShape.disc((0.2, -0.82), 0.04)
    P_n, P_e = _ellipse_params(obstacle, "nominal"), _ellipse_params(obstacle, "euclidean")
    s = _state_with_toe_at(grown, np.array([0.21, -0.875]))
    v = np.array([0.4, -0.7, 0.3])
    s[3:6] = v
    u = np.zeros(6)
    h_dot = (float(grown.description.path_at(s, u, P_n, 1.0, s)[0])
             - 1500.0 * float(grown.description.path_at(s, u, P_e, 1.0, s)[0]))
    dt = 1e-6
    sp, sm = s.copy(), s.copy()
    sp[:3] += dt * v
    sm[:3] -= dt * v
    fd = (float(grown.description.path_at(sp, u, P_e, 1.0, sp)[0])
          - float(grown.description.path_at(sm, u, P_e, 1.0, sm)[0])) / (2 * dt)
    assert abs(h_dot) > 1e-2  # the toe moves relative to the disc
    assert h_dot == pytest.approx(fd, rel=1e-5)
