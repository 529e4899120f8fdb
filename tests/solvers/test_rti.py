"""Real-time iteration: convergence to the Ipopt optimum, warm start, failure handling."""

import dataclasses

import numpy as np
import pytest

from hneuro.solvers.ipopt import IpoptSolver
from hneuro.solvers.qp_common import SOLVED
from hneuro.solvers.rti import RtiSolver
from hneuro.solvers.toys import double_integrator, van_der_pol

X0, P = np.array([1.5, 0.5]), np.array([1.0])


def _fixed_iterations(rti, n):
    rti.initialize(X0, P)
    for _ in range(n):
        rti.prepare(P, shift=False)
        sol = rti.feedback(X0)
        assert sol.success, sol.stats.status
    return sol


@pytest.mark.parametrize("backend", ["sparse", "condensed", "hpipm"])
def test_rti_fixed_problem_reaches_ipopt_optimum(backend):
    d = van_der_pol()  # input bound active on several intervals
    ref = IpoptSolver(d, hessian="exact", tol=1e-12).solve(X0, P)
    sol = _fixed_iterations(RtiSolver(d, backend=backend, qp_eps_abs=1e-10), 15)
    assert np.isclose(np.abs(ref.U).max(), 0.75)
    np.testing.assert_allclose(sol.X, ref.X, atol=1e-5)
    np.testing.assert_allclose(sol.U, ref.U, atol=1e-5)
    assert np.all(np.abs(sol.U) <= 0.75)
    assert sol.stats.preparation_time_s > 0 and sol.stats.feedback_time_s > 0


@pytest.mark.parametrize("backend", ["condensed", "hpipm"])
def test_rti_with_soft_path_constraint_reaches_ipopt_optimum(backend):
    d = van_der_pol(x2_min=-0.6)
    ref = IpoptSolver(d, hessian="exact", tol=1e-12).solve(X0, P)
    free = IpoptSolver(van_der_pol(), hessian="exact").solve(X0, P)
    assert free.X[:, 1].min() < -0.8 and ref.X[:, 1].min() > -0.6 - 1e-6  # constraint matters
    sol = _fixed_iterations(RtiSolver(d, backend=backend, qp_eps_abs=1e-10), 15)
    np.testing.assert_allclose(sol.X, ref.X, atol=1e-5)
    np.testing.assert_allclose(sol.U, ref.U, atol=1e-5)
    # slacks at QP tolerance (~1e-11) times slack_weight 1e6 shift the cost by ~1e-5
    np.testing.assert_allclose(sol.cost, ref.cost, rtol=1e-5)


def _closed_loop(rti, d, steps):
    rti.initialize(X0, P, sqp_iters=3)
    x, iters, sols = X0.copy(), [], []
    for _ in range(steps):
        rti.prepare(P)
        sol = rti.feedback(x)
        assert sol.success, sol.stats.status
        iters.append(sol.stats.qp_iterations)
        sols.append(sol)
        x = rti.tr.integrate(x, sol.U[0], P)
    return np.array(iters), sols


@pytest.mark.parametrize("backend", ["sparse", "condensed"])
def test_warm_start_reduces_qp_iterations(backend):
    d = van_der_pol()
    warm, sols = _closed_loop(RtiSolver(d, backend=backend, warm_start=True), d, 10)
    cold, _ = _closed_loop(RtiSolver(d, backend=backend, warm_start=False), d, 10)
    assert warm.sum() < cold.sum()
    for s in sols:  # bounds hold exactly in closed loop
        assert np.all(s.U <= d.u_ub) and np.all(s.U >= d.u_lb)


@pytest.mark.parametrize("backend", ["sparse", "condensed", "hpipm"])
@pytest.mark.parametrize("kind", ["status", "nan"])
def test_injected_qp_failure_is_reported_and_plan_kept(backend, kind):
    d = van_der_pol()
    rti = RtiSolver(d, backend=backend)
    good = rti.initialize(X0, P, sqp_iters=2)

    def hook(out):
        if kind == "nan":
            return dataclasses.replace(out, x=out.x * np.nan)
        return dataclasses.replace(out, status="PROXQP_MAX_ITER_REACHED")

    rti.qp_result_hook = hook
    rti.prepare(P, shift=False)
    bad = rti.feedback(X0 + 0.1)
    assert not bad.success
    assert bad.stats.status not in SOLVED
    np.testing.assert_array_equal(bad.X, good.X)
    np.testing.assert_array_equal(bad.U, good.U)
    assert np.all(np.isfinite(bad.X)) and np.isfinite(bad.cost)
    rti.qp_result_hook = None  # the solver recovers on the next step
    rti.prepare(P, shift=False)
    assert rti.feedback(X0).success


def test_shift_guard_in_rti(monkeypatch):
    d = van_der_pol()
    rti = RtiSolver(d)
    rti.initialize(X0, P, sqp_iters=1)
    rti.prepare(P)
    rti.feedback(X0)
    last = rti.X[-1].copy()
    monkeypatch.setattr(rti.tr, "integrate", lambda x, u, p: np.full(2, np.inf))
    rti.prepare(P)  # shifts: the appended node would be inf
    assert rti.shift_guard_used
    np.testing.assert_array_equal(rti.X[-1], last)
    np.testing.assert_array_equal(rti.X[-2], last)
    assert rti.feedback(X0).success


def test_rti_rejects_bad_usage():
    rti = RtiSolver(van_der_pol())
    assert rti.prepare(P) == 0.0  # no plan yet: nothing to prepare ...
    with pytest.raises(RuntimeError, match="prepare"):  # ... so there is nothing to feed back
        rti.feedback(X0)
    with pytest.raises(ValueError, match="backend"):
        RtiSolver(van_der_pol(), backend="dense")


def test_runaway_plan_never_reaches_proxqp(monkeypatch):
    from hneuro.solvers import qp_condensed

    rti = RtiSolver(van_der_pol(), backend="condensed")
    rti.initialize(X0, P)
    assert rti.step(X0, P).success
    rti.X[:] = 1e200  # a plan that has run away: its linearization overflows
    rti._stepped_from = None  # and no earlier plan to halve back to
    calls = []
    monkeypatch.setattr(qp_condensed, "run_qp", lambda *a: calls.append(a))  # never called
    with np.errstate(all="raise"):  # and no floating-point warning may escape either
        sol = rti.step(X0, P)
    assert not sol.success and sol.stats.status == "non-finite QP data" and not calls
    assert np.all(np.isfinite(sol.U)) and np.all(np.abs(sol.U) <= 0.75)  # the plan kept


def _prepared(backend, d, X, U):
    rti = RtiSolver(d, backend=backend, qp_eps_abs=1e-10)
    rti.initialize(X0, P, guess=(X, U))
    rti.prepare(P, shift=False)
    return rti


@pytest.mark.parametrize("toy, dx0", [("vdp", (0.0, 0.0)), ("vdp", (0.05, -0.1)),
                                      ("di", (0.05, -0.1))])
def test_hpipm_qp_step_equals_the_condensed_one(toy, dx0):
    """The same QP (soft path rows active, input bounds active) solved in HPIPM's stage form and
    in the condensed form gives the same step: the backends differ only in how they solve it.
    With dx_0 ≠ 0 too: HPIPM's QP has no dx_0, whose terms move into stage 0's row bounds and
    its gradient (the double integrator's residual on the interval's end couples dx_0 with
    du_0; without a path row: the condensed ProxQP QP did not converge on its soft rows)."""
    d = van_der_pol(x2_min=-0.6) if toy == "vdp" else double_integrator(p_max=None)
    X = np.tile(X0, (d.N + 1, 1))  # a plan far from optimal: large steps, rows active
    U = np.zeros((d.N, d.nu))
    dx0 = np.array(dx0)
    steps = {}
    for backend in ("condensed", "hpipm"):
        rti = _prepared(backend, d, X, U)
        out = rti.qp.solve(dx0)
        assert out.ok, out.status
        steps[backend] = rti.qp.step(out, dx0)
    a, b = steps["condensed"], steps["hpipm"]
    assert np.abs(a.dU).max() > 0.1  # a real step, not a fixed point
    np.testing.assert_allclose(b.dU, a.dU, atol=1e-6)
    np.testing.assert_allclose(b.dX, a.dX, atol=1e-6)
    np.testing.assert_allclose(b.S, a.S, atol=1e-6)


def test_hpipm_kkt_residual_is_small_at_its_solution_and_large_away_from_it():
    """The residual the acceptance of a capped HPIPM iterate rests on: at HPIPM's solution it
    is near HPIPM's target (1e-8); moving the solution by 1e-3 makes it large."""
    from hneuro.solvers.qp_hpipm import HPIPM_TOL

    d = van_der_pol(x2_min=-0.6)
    rti = RtiSolver(d, backend="hpipm")  # the default eps_abs: HPIPM aims at HPIPM_TOL
    rti.initialize(X0, P, guess=(np.tile(X0, (d.N + 1, 1)), np.zeros((d.N, d.nu))))
    rti.prepare(P, shift=False)
    out = rti.qp.solve(np.zeros(d.nx))
    assert out.status == "HPIPM_SOLVED"
    assert rti.qp.kkt_residual() <= 10 * HPIPM_TOL
    rti.qp._out["x"][d.nx] += 1e-3  # the first input
    assert rti.qp.kkt_residual() > 1e-5


def test_a_capped_hpipm_iterate_is_used_exactly_when_it_meets_eps_abs(monkeypatch):
    """HPIPM aims at 1e-8; an iterate that ran out of iterations is used (HPIPM_ACCEPTABLE, a
    solved status) if its KKT residual meets QpSettings.eps_abs, and is a failure if not."""
    from hneuro.solvers import qp_hpipm

    d = van_der_pol(x2_min=-0.6)
    X, U = np.tile(X0, (d.N + 1, 1)), np.zeros((d.N, d.nu))
    seen = set()
    for cap in range(1, 30):
        monkeypatch.setattr(qp_hpipm, "HPIPM_MAX_ITER", cap)
        rti = _prepared("hpipm", d, X, U)  # qp_eps_abs 1e-10: aims at 1e-9
        rti.qp._accept_tol = 1e-6
        out = rti.qp.solve(np.zeros(d.nx))
        r = rti.qp.kkt_residual()
        if out.iterations < cap:  # converged to its target before the cap
            assert out.status == "HPIPM_SOLVED"
            break
        assert (out.status == "HPIPM_ACCEPTABLE") == (r <= 1e-6), (cap, out.status, r)
        assert (out.status in SOLVED) == (r <= 1e-6)
        seen.add(out.status)
    assert "HPIPM_ACCEPTABLE" in seen and len(seen) == 2  # both sides of eps_abs were met


def test_hpipm_solves_do_not_depend_on_earlier_ones():
    """Solving QP A, then B, then A again gives A's solution to the bit (casadi's HPIPM
    interface keeps state between evaluations of one buffer; the backend must not)."""
    d = van_der_pol(x2_min=-0.6)
    rti = _prepared("hpipm", d, np.tile(X0, (d.N + 1, 1)), np.zeros((d.N, d.nu)))
    first = rti.qp.solve(np.zeros(d.nx))
    other = rti.qp.solve(np.array([0.3, -0.2]))
    again = rti.qp.solve(np.zeros(d.nx))
    assert first.ok and other.ok and again.ok
    assert np.abs(other.x - first.x).max() > 1e-3
    np.testing.assert_array_equal(again.x, first.x)


def test_runaway_plan_never_reaches_hpipm(monkeypatch):
    rti = RtiSolver(van_der_pol(), backend="hpipm")
    rti.initialize(X0, P)
    assert rti.step(X0, P).success
    rti.X[:] = 1e200
    rti._stepped_from = None  # no earlier plan to halve back to
    calls = []
    monkeypatch.setattr(rti.qp, "_evaluate", lambda: calls.append(1))
    with np.errstate(over="ignore", invalid="ignore"):
        sol = rti.step(X0, P)
    assert not sol.success and sol.stats.status == "non-finite QP data" and not calls
    assert np.all(np.isfinite(sol.U)) and np.all(np.abs(sol.U) <= 0.75)


def test_a_step_is_one_qp_even_where_its_plan_violates_its_own_rows():
    """Plain RTI: a solve is the prepared QP's one step, also where a measurement 1.0 away
    leaves the new plan violating its own row between the nodes (x2 >= -0.3; 0.0057 beyond its
    slacks). No further iteration from the same measurement (RTI's correction iterations, tried
    and removed) and no second QP solver: exactly the feedback taken by hand."""
    d = van_der_pol(x2_min=-0.3)
    by_solve, by_hand = RtiSolver(d, backend="hpipm"), RtiSolver(d, backend="hpipm")
    for rti in (by_solve, by_hand):
        rti.initialize(X0, P, sqp_iters=3)  # leaves the plan prepared for P
    qps = []
    by_solve.qp_result_hook = lambda out: qps.append(out.status) or out
    x = X0 + np.array([1.0, -1.0])
    sol, ref = by_solve.solve(x, P), by_hand.feedback(x)
    assert sol.success and len(qps) == 1
    assert sol.stats.extra["prepared_in_advance"]
    np.testing.assert_array_equal(sol.X, ref.X)
    np.testing.assert_array_equal(sol.U, ref.U)
    # the new plan breaks its own nonlinear row beyond its slacks at some sub-step: what a
    # correction would have iterated on, and what this solver leaves to the next step
    x2 = by_solve.tr.constraint_values(sol.X, sol.U, d.check_P(P))[:, :, 0]  # (N, n_sub)
    assert np.max(-0.3 - (x2 + sol.slacks[:, :1])) > 1e-3
    # a failed QP is a failed step, the plan kept: never solved again by another backend
    by_solve.prepare(P)
    kept = by_solve.X.copy()
    by_solve.qp_result_hook = lambda out: dataclasses.replace(out, status="HPIPM_MAX_ITER")
    bad = by_solve.feedback(x)
    assert not bad.success
    np.testing.assert_array_equal(bad.X, kept)
    assert set(bad.stats.extra) == {"qp_solve_time_s", "shift_guard_used"}


@pytest.mark.parametrize("bad", [1, 3])
def test_an_initialization_step_into_a_non_finite_model_is_halved(monkeypatch, bad):
    d = van_der_pol(x2_min=-0.6)
    full = RtiSolver(d, backend="hpipm")
    start = full.tr.first_plan(X0, np.tile(P, (d.N, 1)), None)
    full.initialize(X0, P, sqp_iters=1)
    halved = RtiSolver(d, backend="hpipm")
    _nan_linearizations_for(halved, monkeypatch, bad, after=1)  # the first plan's is finite
    halved.initialize(X0, P, sqp_iters=1)
    a = 0.5**bad  # the full step is checked first: bad checks fail, the bad-th halving holds
    np.testing.assert_allclose(halved.U, start[1] + a * (full.U - start[1]), atol=1e-12)
    np.testing.assert_allclose(halved.X[1:], start[0][1:] + a * (full.X[1:] - start[0][1:]),
                               atol=1e-12)
    assert halved.step_halvings == bad and full.step_halvings == 0
    np.testing.assert_array_equal(halved.X[0], X0)


def test_initialization_stops_where_no_halving_is_finite(monkeypatch):
    from hneuro.solvers.rti import MAX_STEP_HALVINGS

    d = van_der_pol()
    rti = RtiSolver(d, backend="hpipm")
    start = rti.tr.first_plan(X0, np.tile(P, (d.N, 1)), None)
    _nan_linearizations_for(rti, monkeypatch, 1000, where=lambda X, U: np.any(U != start[1]))
    rti.initialize(X0, P, sqp_iters=5)
    np.testing.assert_array_equal(rti.U, start[1])  # back where it started, and stopped there
    assert rti.step_halvings == MAX_STEP_HALVINGS


def _nan_linearizations_for(rti, monkeypatch, calls, after=0, where=None):
    """After ``after`` true ones, the next ``calls`` linearizations (of the plans ``where(X, U)``
    holds for, if given) are NaN — plans where the model overflows — then true again."""
    real, seen, left = rti.lin, [0], [calls]

    def lin(X, U, P):
        out = real(X, U, P)
        seen[0] += 1
        if seen[0] <= after or (where is not None and not where(X, U)):
            return out
        left[0] -= 1
        return dataclasses.replace(out, A=np.full_like(out.A, np.nan)) if left[0] >= 0 else out

    monkeypatch.setattr(rti, "lin", lin)


def _one_step(d):
    """A solver after one closed-loop step from a measurement off its plan (a real step), and
    the plans before and after that step."""
    rti = RtiSolver(d, backend="hpipm")
    rti.initialize(X0, P, sqp_iters=2)
    rti.prepare(P)
    before = tuple(a.copy() for a in rti._plan())
    assert rti.feedback(X0 + np.array([0.2, -0.1])).success
    after = tuple(a.copy() for a in rti._plan())
    return rti, before, after


def _shifted_blend(rti, before, after, a):
    from hneuro.solvers.transcription import shift_trajectory

    X, U, S = (b + a * (n - b) for b, n in zip(before, after, strict=True))
    X[0] = after[0][0]
    Pc = rti.desc.check_P(P)
    return shift_trajectory(X, U, S, rti.tr.integrate(X[-1], U[-1], Pc[-1]))[:3]


@pytest.mark.parametrize("bad", [1, 3])
def test_a_step_whose_plan_cannot_be_linearized_is_halved_before_the_next_qp(monkeypatch, bad):
    """forms_hpipm trial 132: one feedback's full step put the plan at 477°; every QP after it
    failed on non-finite data, the fallback applied that plan's inputs and the leg whirled. The
    next preparation now takes 1/2, 1/4, … of that step, shifted, until its linearization is
    finite, and the QP is built from it."""
    d = van_der_pol(x2_min=-0.6)
    rti, before, after = _one_step(d)
    assert np.abs(after[1] - before[1]).max() > 1e-2
    _nan_linearizations_for(rti, monkeypatch, bad)
    rti.prepare(P)
    expect = _shifted_blend(rti, before, after, 0.5**bad)
    for got, want in zip(rti._plan(), expect, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-12)
    assert rti.step_halvings == bad and rti.halved_steps == 1
    sol = rti.feedback(rti.X[0])
    assert sol.success, sol.stats.status


def test_where_no_halving_can_be_linearized_the_plan_before_the_step_is_used(monkeypatch):
    from hneuro.solvers.rti import MAX_STEP_HALVINGS

    d = van_der_pol(x2_min=-0.6)
    rti, before, after = _one_step(d)
    _nan_linearizations_for(rti, monkeypatch, MAX_STEP_HALVINGS + 1)  # all but "no step"
    rti.prepare(P)
    for got, want in zip(rti._plan(), _shifted_blend(rti, before, after, 0.0), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-12)
    assert rti.step_halvings == MAX_STEP_HALVINGS and rti.feedback(rti.X[0]).success
    rti2, _, _ = _one_step(d)  # nothing finite at all: the QP fails on its data, as before
    _nan_linearizations_for(rti2, monkeypatch, 1000)
    rti2.prepare(P)
    assert rti2.feedback(rti2.X[0]).stats.status == "non-finite QP data"


def test_steps_with_a_finite_linearization_are_never_halved():
    d = van_der_pol(x2_min=-0.6)
    rti = RtiSolver(d, backend="hpipm")
    _closed_loop(rti, d, 20)
    assert rti.step_halvings == 0 and rti.halved_steps == 0
