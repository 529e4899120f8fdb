"""The safety forms' rows on a system small enough to check by hand: a double integrator."""

from __future__ import annotations

import casadi as cs
import numpy as np
import pytest

from hneuro.control.barriers import barrier_row, form_flags
from hneuro.io.names import SAFETY_FORMS
from hneuro.solvers.description import OcpDescription
from hneuro.solvers.ipopt import IpoptSolver
from hneuro.solvers.rti import RtiSolver
from hneuro.solvers.transcription import Transcription

WALL, GAMMA, DT, NSUB = 1.0, 20.0, 0.1, 2  # h = WALL − position; γ [1/s]; Δt, sub-steps


def _discrete_wall(N: int = 15) -> OcpDescription:
    """Position → 1.5 (past the wall at 1), held back by the discrete form's row (hard)."""
    x, xp, u, p, s = (cs.SX.sym(n, k) for n, k in (("x", 2), ("xp", 2), ("u", 1), ("p", 1),
                                                    ("s", 1)))
    f = form_flags("discrete")
    row = barrier_row(WALL - x[0], -x[1], 0.0, GAMMA, f.beta, f.rho, discrete=f.discrete,
                      h_prev=WALL - xp[0], h_s=DT / NSUB)
    xe = cs.SX.sym("xe", 2)
    return OcpDescription(
        ode=cs.Function("ode", [x, u, p, s], [cs.vertcat(x[1], u)]), dt=DT, N=N, n_sub=NSUB,
        stage_residual=cs.Function("r", [x, u, p, xe], [cs.vertcat(10 * (xe[0] - 1.5),
                                                                   0.1 * u)]),
        terminal_residual=cs.Function("rN", [x, p], [10 * (x[0] - 1.5)]),
        u_lb=np.array([-5.0]), u_ub=np.array([5.0]),
        path_constraint=cs.Function("c", [x, u, p, s, xp], [row]), lc=np.zeros(1),
        uc=np.full(1, np.inf), soft=np.zeros(1, bool))


def _plan(desc: OcpDescription, solver: str) -> tuple[np.ndarray, np.ndarray]:
    """(h, ḣ) at every sub-step of the plan from rest at 0 (the start included)."""
    X0, U0 = np.zeros((desc.N + 1, 2)), np.zeros((desc.N, 1))
    P = np.zeros((desc.N, 1))
    s = IpoptSolver(desc) if solver == "ipopt" else RtiSolver(desc, compiled=False,
                                                              init_sqp_iters=30)
    sol = s.solve(np.zeros(2), P, (X0, U0))
    assert sol.success
    F = Transcription(desc).F
    x = [np.zeros(2)]
    for k in range(desc.N):
        x += list(np.asarray(F(sol.X[k], sol.U[k], P[k])[1]).T)  # (n_sub, 2)
    x = np.array(x)
    return WALL - x[:, 0], -x[:, 1]


@pytest.mark.parametrize("solver", ["ipopt", "rti"])
def test_discrete_form_keeps_the_sampled_decay(solver):
    """h(x_{j+1}) ≥ e^(−γ h_s) h(x_j) at every pair of consecutive sub-steps of the plan,
    active where the tracking cost pushes the mass at the wall."""
    h, _ = _plan(_discrete_wall(), solver)
    ratio = np.exp(-GAMMA * DT / NSUB)
    assert np.all(h[1:] >= ratio * h[:-1] - 1e-6)
    assert np.min(h) > -1e-9  # never past the wall
    assert np.any(np.isclose(h[1:], ratio * h[:-1], atol=1e-5))  # and the rows did bind


def test_every_form_has_flags():
    flags = {f: form_flags(f, tunable_lambda=5.0) for f in SAFETY_FORMS}
    assert flags["robust"] == form_flags("robust")  # the paper's form ignores the new options
    assert flags["discrete"].rho == 0.0  # the discrete form has no robust term
    assert flags["robust-tunable"].xi_decay == 5.0
    assert flags["robust-relaxed"].relaxed and not flags["robust-tunable"].relaxed
    assert [f for f in SAFETY_FORMS if flags[f].backed] == ["robust-relaxed", "robust-tunable"]
    with pytest.raises(ValueError, match="safety form"):
        form_flags("robust-ish")
