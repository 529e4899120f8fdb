"""The solver interface: Ipopt and RTI are OcpSolvers and behave alike under one call sequence;
RTI's own policy (initialize from the guess, restart after a failed QP, reuse a preparation)."""

import dataclasses

import numpy as np
import pytest

from hneuro.solvers.description import simulate
from hneuro.solvers.ipopt import IpoptSolver
from hneuro.solvers.protocol import OcpSolver
from hneuro.solvers.rti import RtiSolver
from hneuro.solvers.toys import double_integrator, van_der_pol
from hneuro.solvers.transcription import Transcription

X0, P = np.array([1.5, 0.5]), np.array([1.0])


def _both(d):
    # compiled=False: nothing to gain from gcc on a toy; Ipopt keeps its default Hessian
    return {"ipopt": IpoptSolver(d, tol=1e-10, compiled=False),
            "rti": RtiSolver(d, qp_eps_abs=1e-10, compiled=False)}


def _fail(out):
    return dataclasses.replace(out, status="PROXQP_MAX_ITER_REACHED")


def test_both_solvers_are_ocp_solvers():
    d = van_der_pol()
    for solver in _both(d).values():
        assert isinstance(solver, OcpSolver)
        assert solver.desc is d
        x_end, X_sub = solver.integrator([1.0, 0.0], [0.0], [1.0])
        assert X_sub.shape == (2, d.n_sub)
    assert not isinstance(Transcription(d), OcpSolver)  # has no reset / prepare / solve


def _closed_loop(solver, d, x0, steps):
    """The interface's call sequence: reset, then solve(guess) -> plant step -> prepare."""
    solver.reset()
    x = np.asarray(x0, float)
    guess = (np.tile(x, (d.N + 1, 1)), np.zeros((d.N, d.nu)))  # a poor one: the state held
    sols = []
    for _ in range(steps):
        sol = solver.solve(x, P, guess)
        assert sol.success, sol.stats.status
        st = sol.stats
        assert st.feedback_time_s > 0 and st.preparation_time_s >= 0
        assert st.solve_time_s == st.preparation_time_s + st.feedback_time_s
        sols.append(sol)
        x = np.asarray(solver.integrator(x, sol.U[0], P)[0]).ravel()
        solver.prepare(P)
    return sols


def test_one_call_sequence_drives_both_to_the_same_optimum():
    # Linear dynamics, quadratic cost: one QP is the exact NLP, so every RTI step must land on
    # Ipopt's optimum, with the input bound active in the first steps.
    d = double_integrator(u_max=2.0)
    x0 = np.array([0.0, 0.0])
    runs = {name: _closed_loop(s, d, x0, 12) for name, s in _both(d).items()}
    assert np.isclose(np.abs(runs["ipopt"][0].U).max(), 2.0)
    for a, b in zip(runs["ipopt"], runs["rti"], strict=True):
        np.testing.assert_allclose(b.U, a.U, atol=1e-6)
        np.testing.assert_allclose(b.X, a.X, atol=1e-6)
    assert runs["ipopt"][1].stats.extra["warm_started"]  # Ipopt used its warm start, not the guess


def test_nonlinear_toy_same_closed_loop():
    d = van_der_pol()  # the input bound is active on several intervals
    runs = {name: _closed_loop(s, d, X0, 20) for name, s in _both(d).items()}
    # the first RTI step ran 10 SQP iterations from the guess: at the optimum
    np.testing.assert_allclose(runs["rti"][0].U, runs["ipopt"][0].U, atol=1e-5)
    # then one SQP iteration per step: the same swing, off by 0.045 only at the step where the
    # input leaves its lower bound (measured), and states within 5e-3
    applied = {n: np.array([s.U[0] for s in sols]) for n, sols in runs.items()}
    np.testing.assert_allclose(applied["rti"], applied["ipopt"], atol=0.05)
    states = {n: np.array([s.X[0] for s in sols]) for n, sols in runs.items()}
    np.testing.assert_allclose(states["rti"], states["ipopt"], atol=1e-2)


def test_ipopt_has_nothing_to_prepare():
    s = IpoptSolver(van_der_pol(), compiled=False)
    assert s.prepare(P) == 0.0
    assert s.solve(X0, P).stats.preparation_time_s == 0.0


def _other_guess(d):
    """A consistent guess far from the optimum: the rollout from X0 with u = +0.5 throughout."""
    U = np.full((d.N, d.nu), 0.5)
    return simulate(d, X0, U, np.tile(P, (d.N, 1))), U


def test_rti_restarts_from_the_guess_after_a_failed_qp():
    d = van_der_pol()
    G = _other_guess(d)

    def run(fail: bool):
        rti = RtiSolver(d, compiled=False)
        rti.reset()
        first = rti.solve(X0, P, G)
        assert first.success
        x1 = np.asarray(rti.integrator(X0, first.U[0], P)[0]).ravel()
        rti.prepare(P)
        rti.qp_result_hook = _fail if fail else None
        second = rti.solve(x1, P, G)
        rti.qp_result_hook = None
        assert second.success is not fail
        if fail:
            assert rti.prepare(P) == 0.0  # a restart is pending: nothing to prepare
        else:
            rti.prepare(P)
        return x1, rti.solve(x1, P, G)

    x1, restarted = run(fail=True)
    # what the restart must be: restart_sqp_iters (1) SQP iterations from G, then the step
    ref = RtiSolver(d, compiled=False)
    ref.initialize(x1, P, guess=G, sqp_iters=1)
    ref.prepare(P)
    expected = ref.feedback(x1)
    assert restarted.success
    np.testing.assert_allclose(restarted.X, expected.X, atol=1e-9)
    np.testing.assert_allclose(restarted.U, expected.U, atol=1e-9)
    # without the failure the guess is ignored: the step continues the solver's own plan
    _, continued = run(fail=False)
    assert np.max(np.abs(continued.U - expected.U)) > 1e-3


def test_rti_reuses_a_preparation_for_the_same_parameters():
    d = van_der_pol()
    rti = RtiSolver(d, compiled=False)
    rti.reset()
    first = rti.solve(X0, P)  # no guess: the rollout initializes
    t_prep = rti.prepare(P)
    assert t_prep > 0
    second = rti.solve(first.X[1], P)
    assert second.stats.preparation_time_s == t_prep  # reused, not redone
    # prepared for other parameters, then for these: the plan is shifted once, not twice
    rti.prepare(2.0 * P)
    rti.prepare(P)
    np.testing.assert_array_equal(rti.X[:-1], second.X[1:])
    third = rti.solve(second.X[1], np.tile(P, (d.N, 1)))  # the same P, as an (N, np) array
    assert third.success and third.stats.preparation_time_s > 0


@pytest.mark.parametrize("solver", ["ipopt", "rti"])
def test_reset_forgets_the_plan(solver):
    d = van_der_pol()
    s = _both(d)[solver]
    s.reset()
    a = s.solve(X0, P, _other_guess(d))
    s.solve(a.X[1], P)
    s.reset()
    again = s.solve(X0, P, _other_guess(d))  # the same first problem from the same guess
    np.testing.assert_allclose(again.U, a.U, atol=1e-9)
    assert again.stats.iterations == a.stats.iterations
