"""Ipopt multiple-shooting solver against independent references."""

import casadi as cs
import numpy as np
import pytest

from hneuro.solvers.description import OcpDescription
from hneuro.solvers.hessian import exact_hessian
from hneuro.solvers.ipopt import IpoptSolver
from hneuro.solvers.toys import double_integrator, van_der_pol
from hneuro.solvers.transcription import Transcription


def lq_reference(N, dt, q, r_u, qN, x0, p_ref):
    """Exact discrete optimum of the double integrator by linear least squares (no bounds)."""
    A = np.array([[1.0, dt], [0.0, 1.0]])
    B = np.array([dt**2 / 2, dt])
    # x_k = A^k x0 + sum_j A^(k-1-j) B u_j  ->  X = Phi x0 + Gam U
    Phi = [np.linalg.matrix_power(A, k) for k in range(N + 1)]
    Gam = np.zeros((N + 1, 2, N))
    for k in range(1, N + 1):
        for j in range(k):
            Gam[k, :, j] = Phi[k - 1 - j] @ B
    ref = np.array([p_ref, 0.0])
    rows, rhs = [], []
    for k in range(N):  # stage k uses x_end = x_{k+1}
        W = np.diag(np.sqrt(q))
        rows.append(W @ Gam[k + 1]), rhs.append(-W @ (Phi[k + 1] @ x0 - ref))
        e = np.zeros((1, N))
        e[0, k] = np.sqrt(r_u)
        rows.append(e), rhs.append(np.zeros(1))
    WN = np.diag(np.sqrt(qN))
    rows.append(WN @ Gam[N]), rhs.append(-WN @ (Phi[N] @ x0 - ref))
    U = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    X = np.array([Phi[k] @ x0 + Gam[k] @ U for k in range(N + 1)])
    return X, U


@pytest.mark.parametrize("hessian", ["exact", "gauss-newton"])
def test_double_integrator_matches_lq_optimum(hessian):
    d = double_integrator(N=20, dt=0.1, u_max=100.0)
    x0 = np.array([0.2, -0.5])
    sol = IpoptSolver(d, hessian=hessian, tol=1e-12).solve(x0, [1.0])
    X, U = lq_reference(20, 0.1, (10.0, 1.0), 0.1, (50.0, 5.0), x0, 1.0)
    assert sol.success and sol.stats.status == "Solve_Succeeded"
    assert np.abs(U).max() < 100.0  # bounds inactive, so the unconstrained LQ is the optimum
    np.testing.assert_allclose(sol.U.ravel(), U, atol=1e-6)
    np.testing.assert_allclose(sol.X, X, atol=1e-6)
    assert sol.X.shape == (21, 2) and sol.U.shape == (20, 1) and sol.slacks.shape == (20, 0)
    assert sol.stats.iterations > 0 and sol.stats.feedback_time_s > 0
    assert sol.stats.preparation_time_s == 0.0  # nothing of an Ipopt solve can be done early


def test_bounds_hold_exactly():
    d = double_integrator(u_max=2.0)
    sol = IpoptSolver(d, hessian="exact").solve([0.0, 0.0], [1.0])
    assert sol.success
    assert np.isclose(sol.U.max(), 2.0)  # active bound ...
    assert np.all(sol.U <= 2.0) and np.all(sol.U >= -2.0)  # ... never exceeded


def test_soft_path_constraint_respected_at_substeps():
    d = double_integrator(p_max=0.5, n_sub=4)
    sol = IpoptSolver(d, hessian="exact", tol=1e-10).solve([0.0, 0.0], [1.0])
    free = IpoptSolver(double_integrator(n_sub=4), hessian="exact").solve([0.0, 0.0], [1.0])
    assert free.X[:, 0].max() > 0.9  # unconstrained optimum goes to ~1
    c = Transcription(d).constraint_values(sol.X, sol.U, np.ones((20, 1)))
    assert sol.success and not sol.active_slacks
    assert c.max() <= 0.5 + 1e-6
    assert c.max() > 0.5 - 1e-3  # and the constraint is active


def test_infeasible_soft_constraint_reports_active_slacks():
    # starting at p = 0.4 with v = 3 m/s and |a| <= 2: p <= 0.5 cannot hold early on
    d = double_integrator(p_max=0.5, u_max=2.0)
    sol = IpoptSolver(d, hessian="exact", tol=1e-10).solve([0.4, 3.0], [0.0])
    assert sol.success and sol.active_slacks
    c = Transcription(d).constraint_values(sol.X, sol.U, np.zeros((20, 1)))
    # softened rows: c <= 0.5 + s holds per interval, with s the smallest such slack
    np.testing.assert_allclose(
        np.maximum(c.max(axis=1)[:, 0] - 0.5, 0), sol.slacks[:, 0], atol=1e-6
    )
    assert np.all(sol.U >= -2.0) and np.isfinite(sol.cost)


def test_warm_start_and_guess():
    d = van_der_pol()
    s = IpoptSolver(d, hessian="exact", tol=1e-10)
    x0, P = np.array([1.5, 0.5]), np.array([1.0])
    cold = s.solve(x0, P)
    x1 = cold.X[1]
    junk = (np.full((21, 2), 5.0), np.zeros((20, 1)))
    warm = s.solve(x1, P, guess=junk)  # the shifted warm start wins over a guess
    ref = IpoptSolver(d, hessian="exact", tol=1e-10).solve(x1, P)
    assert warm.stats.extra["warm_started"]
    np.testing.assert_allclose(warm.U, ref.U, atol=1e-6)
    assert warm.stats.iterations < ref.stats.iterations
    s.reset()
    g = s.solve(x0, P, guess=(cold.X, cold.U))
    # after reset the guess is used: Ipopt starts cold (duals unknown) but at the optimum
    assert not g.stats.extra["warm_started"] and g.stats.iterations <= cold.stats.iterations
    np.testing.assert_allclose(g.U, cold.U, atol=1e-6)


def test_default_hessian_is_the_controllers():
    from hneuro.io.scenario import ControllerSettings

    s = IpoptSolver(double_integrator())
    assert s.hessian == "exact" == ControllerSettings().hessian


def _curved_ocp():
    """A toy whose every Lagrangian term is curved: a pendulum-like ODE, a residual in sin(x),
    and soft and hard path rows that use the previous sub-step's state (the fifth input). The
    third input does not move the state (like robust-relaxed's ω)."""
    x, u, p, s = cs.SX.sym("x", 2), cs.SX.sym("u", 3), cs.SX.sym("p", 1), cs.SX.sym("s")
    xp, xe = cs.SX.sym("xp", 2), cs.SX.sym("xe", 2)
    ode = cs.Function("ode", [x, u, p, s], [cs.vertcat(x[1], -p[0] * cs.sin(x[0]) + u[0] * u[1]
                                                       + s * x[1] ** 2)])
    stage = cs.Function("r", [x, u, p, xe],
                        [cs.vertcat(cs.sin(xe[0]) - p[0], x[1] * u[0], u[0], u[1], u[2] - 0.3)])
    term = cs.Function("rN", [x, p], [cs.vertcat(x[0] ** 2 - p[0], cs.exp(x[1]))])
    path = cs.Function("c", [x, u, p, s, xp], [cs.vertcat(x[0] * xp[1] + u[0] ** 2 * u[2],
                                                          cs.cos(x[1]) * u[1] - s * xp[0] ** 2)])
    return OcpDescription(ode=ode, dt=0.1, N=4, n_sub=3, stage_residual=stage,
                          terminal_residual=term, u_lb=-np.ones(3), u_ub=np.ones(3),
                          path_constraint=path, lc=np.array([-1.0, -np.inf]),
                          uc=np.array([2.0, 0.5]), soft=np.array([True, False]))


@pytest.mark.parametrize("compiled", [False, True])
def test_exact_hessian_equals_casadis_of_the_whole_nlp(compiled):
    d = _curved_ocp()
    s = IpoptSolver(d, hessian="exact", compiled=compiled, tol=1e-10)
    plain = s if not compiled else IpoptSolver(d, compiled=False)  # an SX NLP, twice derivable
    f, g = plain._cold.get_function("nlp_f"), plain._cold.get_function("nlp_g")
    w, p = cs.SX.sym("w", s._nw), cs.SX.sym("p", s._np)
    sigma, lam = cs.SX.sym("sigma"), cs.SX.sym("lam", s._ng)
    lag = sigma * f(w, p) + cs.dot(lam, g(w, p))
    ref = cs.Function("ref", [w, p, sigma, lam], [cs.triu(cs.hessian(lag, w)[0])])
    ours = exact_hessian(d, s.tr, compiled=compiled)
    rng = np.random.default_rng(3)
    args = [rng.normal(size=s._nw), rng.normal(size=s._np), 0.7, rng.normal(size=s._ng)]
    H_ref, H = ref(*args).full(), ours(*args).full()
    assert np.abs(H_ref).max() > 1.0 and np.abs(np.tril(H_ref, -1)).max() == 0.0
    np.testing.assert_allclose(H, H_ref, rtol=1e-12, atol=1e-12)
    # and Ipopt converges on it, to the Gauss-Newton solver's point
    x0, P = np.array([0.3, -0.2]), np.full((4, 1), 0.5)
    a = s.solve(x0, P)
    b = IpoptSolver(d, hessian="gauss-newton", compiled=compiled, tol=1e-10).solve(x0, P)
    assert a.success and b.success
    np.testing.assert_allclose(a.U, b.U, atol=1e-6)


def test_a_cold_solve_has_its_own_limits():
    d = van_der_pol()
    x0 = np.array([1.0, 0.0])
    capped = IpoptSolver(d, max_iter=500, start_max_iter=2)
    first = capped.solve(x0, [0.0])
    assert first.stats.iterations == 2 and not first.success
    second = capped.solve(x0, [0.0])  # warm: the per-solve limit
    assert second.success and second.stats.iterations > 2
    free = IpoptSolver(d, max_iter=500).solve(x0, [0.0])
    assert free.success and free.stats.iterations > 2


def test_non_finite_result_is_a_failure(monkeypatch):
    d = double_integrator()
    s = IpoptSolver(d, hessian="exact")
    real = s._cold

    def bad(**kw):
        out = real(**kw)
        out["x"] = out["x"] * np.nan
        return out

    monkeypatch.setattr(s, "_cold", bad)
    monkeypatch.setattr(bad, "stats", real.stats, raising=False)
    sol = s.solve([0.0, 0.0], [1.0])
    assert not sol.success
    assert np.all(np.isfinite(sol.X)) and np.all(np.isfinite(sol.U))
