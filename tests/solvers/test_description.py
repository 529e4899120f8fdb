"""OCP description validation, RK4 integrator, rollout and shift helpers."""

import casadi as cs
import numpy as np
import pytest

from hneuro.solvers.description import OcpDescription, rk4_step, simulate
from hneuro.solvers.toys import double_integrator
from hneuro.solvers.transcription import Transcription, shift_blocks, shift_trajectory


def test_rk4_is_exact_for_double_integrator():
    d = double_integrator(dt=0.1, n_sub=3)
    F = rk4_step(d)
    x_end, X_sub = F([0.3, -1.0], [2.0], [0.0])
    h = 0.1 / 3
    # exact solution p(t) = p0 + v0 t + a t^2/2 at the sub-step times j*h
    t = h * np.arange(1, 4)
    expected_p = 0.3 - 1.0 * t + t**2
    np.testing.assert_allclose(np.asarray(X_sub)[0], expected_p, atol=1e-14)
    np.testing.assert_allclose(np.asarray(x_end).ravel(), [expected_p[-1], -1.0 + 2.0 * 0.1])


def test_simulate_shapes_and_values():
    d = double_integrator(N=5)
    X = simulate(d, [0.0, 1.0], np.zeros((5, 1)), np.zeros((5, 1)))
    assert X.shape == (6, 2)
    np.testing.assert_allclose(X[:, 0], 0.1 * np.arange(6), atol=1e-14)


def _fns():
    x, u, p, s = cs.SX.sym("x", 2), cs.SX.sym("u"), cs.SX.sym("p"), cs.SX.sym("s")
    xe = cs.SX.sym("xe", 2)
    return dict(
        ode=cs.Function("f", [x, u, p, s], [cs.vertcat(x[1], u)]),
        stage_residual=cs.Function("r", [x, u, p, xe], [cs.vertcat(x, u)]),
        terminal_residual=cs.Function("rN", [x, p], [x]),
        c=cs.Function("c", [x, u, p, s], [cs.vertcat(x, u)]),
    )


def test_shape_validation_messages():
    f = _fns()
    base = dict(
        ode=f["ode"],
        dt=0.1,
        N=3,
        n_sub=1,
        stage_residual=f["stage_residual"],
        terminal_residual=f["terminal_residual"],
        u_lb=[-1.0],
        u_ub=[1.0],
    )
    OcpDescription(**base)  # valid
    with pytest.raises(ValueError, match="path_constraint returns 3 rows but lc has 2"):
        OcpDescription(**base, path_constraint=f["c"], lc=np.zeros(2), uc=np.ones(3))
    with pytest.raises(ValueError, match="u_lb must have 1 entries"):
        OcpDescription(**{**base, "u_lb": [-1.0, -1.0]})
    with pytest.raises(ValueError, match="soft has 1"):
        OcpDescription(**base, path_constraint=f["c"], lc=np.zeros(3), uc=np.ones(3), soft=[True])
    with pytest.raises(ValueError, match=r"terminal_residual must take 2 inputs \(x, p\), got 4"):
        OcpDescription(**{**base, "terminal_residual": f["stage_residual"]})
    with pytest.raises(ValueError, match="dt must be"):
        OcpDescription(**{**base, "dt": -0.1})
    d = OcpDescription(**base)
    with pytest.raises(ValueError, match=r"P must have shape \(N, np\) = \(3, 1\)"):
        d.check_P(np.zeros((4, 1)))


def test_shift_guard_replaces_non_finite_node():
    X = np.arange(8.0).reshape(4, 2)
    U = np.array([[1.0], [2.0], [3.0]])
    S = np.zeros((3, 0))
    Xs, Us, _, guard = shift_trajectory(X, U, S, np.array([np.nan, 1.0]))
    assert guard
    np.testing.assert_array_equal(Xs[-1], X[-1])
    np.testing.assert_array_equal(Xs[:-1], X[1:])
    np.testing.assert_array_equal(Us.ravel(), [2.0, 3.0, 3.0])
    Xs, _, _, guard = shift_trajectory(X, U, S, np.array([9.0, 9.0]))
    assert not guard and np.all(Xs[-1] == 9.0)


def test_shift_blocks():
    np.testing.assert_array_equal(shift_blocks(np.arange(6.0), 3), [2, 3, 4, 5, 4, 5])


def test_min_slacks_measure_substep_violation():
    d = double_integrator(N=2, n_sub=4, p_max=0.5)
    tr = Transcription(d)
    X = simulate(d, [0.0, 10.0], np.zeros((2, 1)), np.zeros((2, 1)))  # p = 10 t
    S = tr.min_slacks(X, np.zeros((2, 1)), np.zeros((2, 1)))
    np.testing.assert_allclose(S.ravel(), [1.0 - 0.5, 2.0 - 0.5], atol=1e-12)
