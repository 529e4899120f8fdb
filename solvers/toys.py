"""Small toy OCPs used by the tests and the benchmark (generic, no application model)."""

from __future__ import annotations

import casadi as cs
import numpy as np

from .description import OcpDescription


def double_integrator(
    *,
    N: int = 20,
    dt: float = 0.1,
    n_sub: int = 2,
    u_max: float = 10.0,
    q: tuple[float, float] = (10.0, 1.0),
    r_u: float = 0.1,
    q_terminal: tuple[float, float] = (50.0, 5.0),
    p_max: float | None = None,
    soft: bool = True,
) -> OcpDescription:
    """x = [position m, velocity m/s], u = acceleration m/s^2, p = [position reference m].

    Stage residual uses the INTEGRATED end state: r = [sqrt(q) * (x_end - [p_ref, 0]); sqrt(r_u) u].
    Optional path constraint position <= p_max (soft by default).
    """
    x, u, p, s = cs.SX.sym("x", 2), cs.SX.sym("u", 1), cs.SX.sym("p", 1), cs.SX.sym("s")
    ode = cs.Function("ode", [x, u, p, s], [cs.vertcat(x[1], u)])
    xe = cs.SX.sym("xe", 2)
    ref = cs.vertcat(p[0], 0)
    Wq = np.sqrt(np.asarray(q))
    stage = cs.Function("r", [x, u, p, xe], [cs.vertcat(Wq * (xe - ref), np.sqrt(r_u) * u)])
    term = cs.Function("rN", [x, p], [np.sqrt(np.asarray(q_terminal)) * (x - ref)])
    bound = None if p_max is None else (x[0], -np.inf, p_max, soft)
    return _one_input_ocp(ode, stage, term, (x, u, p, s), bound, u_max, dt, N, n_sub)

def van_der_pol(
    *,
    N: int = 20,
    dt: float = 0.1,
    n_sub: int = 2,
    u_max: float = 0.75,
    x2_min: float | None = None,
) -> OcpDescription:
    """Van der Pol oscillator, x = [x1, x2], u in [-u_max, u_max], p = [mu].

    x1' = x2, x2' = mu (1 - x1^2) x2 - x1 + u; r = [x; 0.3 u] on the node state, rN = 3 x.
    Optional soft path constraint x2 >= x2_min (time-varying through s to exercise s).
    """
    x, u, p, s = cs.SX.sym("x", 2), cs.SX.sym("u", 1), cs.SX.sym("p", 1), cs.SX.sym("s")
    xdot = cs.vertcat(x[1], p[0] * (1 - x[0] ** 2) * x[1] - x[0] + u)
    ode = cs.Function("ode", [x, u, p, s], [xdot])
    xe = cs.SX.sym("xe", 2)
    stage = cs.Function("r", [x, u, p, xe], [cs.vertcat(x, 0.3 * u)])
    term = cs.Function("rN", [x, p], [3.0 * x])
    bound = None if x2_min is None else (x[1] + 0.0 * s, x2_min, np.inf, True)
    return _one_input_ocp(ode, stage, term, (x, u, p, s), bound, u_max, dt, N, n_sub)


#: One path row of a toy: (expression c(x, u, p, s), lower bound, upper bound, soft?).
Bound = tuple[cs.SX, float, float, bool]


def _one_input_ocp(ode: cs.Function, stage: cs.Function, term: cs.Function,
                   syms: tuple[cs.SX, cs.SX, cs.SX, cs.SX], bound: Bound | None, u_max: float,
                   dt: float, N: int, n_sub: int) -> OcpDescription:
    """The toys' common description: u in [-u_max, u_max], optional path row lc <= c <= uc."""
    path = lc = uc = soft = None
    if bound is not None:
        expr, lo, hi, is_soft = bound
        path = cs.Function("c", list(syms), [expr])
        lc, uc, soft = np.array([lo]), np.array([hi]), np.array([is_soft])
    return OcpDescription(ode=ode, dt=dt, N=N, n_sub=n_sub, stage_residual=stage,
                          terminal_residual=term, u_lb=np.array([-u_max]),
                          u_ub=np.array([u_max]), path_constraint=path, lc=lc, uc=uc, soft=soft)
