"""The paper's error coordinates and virtual input (Section II-C), as casadi expressions.

For the nominal joint-space state s = [q, q̇, a, μ] and the reference (z_d, ż_d, a_d) at the same
time:

- e = z_d − z̄ (5), ė = ż_d − J q̇, r = ė + α e (6)                      [m], [m/s]
- b̄_z = (Jᵀ)† b, the task-space input map (2x6)                         [N per unit activation]
- a_v = μ̄⁻¹ μ_d a_d + k₁ (b̄_z μ̄)† r, the virtual input                 [-]
- e_x = ā − a_v, the backstepping error                                  [-]
- μ̃ = (μ_pf − μ_d,pf, μ_df − μ_d,df), the fatigue error                 [-]

a_v does not depend on a, so the input law has no algebraic loop. With antagonist columns of
opposite sign the pseudo-inverse asks one muscle of each pair for negative activation, so e_x
cannot reach zero for FES (docs/design.md §5): the cost lives with that.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as cs

from hneuro.io.names import ANKLE_MUSCLES
from hneuro.model import layout
from hneuro.model.actuation import full_mu
from hneuro.model.layout import MU, Q, V
from hneuro.model.system import SymbolicModel


@dataclass
class ErrorCoordinates:
    """casadi expressions of one state against one reference sample."""

    z: cs.SX  # toe position (2,)
    dz: cs.SX  # toe velocity (2,)
    e: cs.SX
    de: cs.SX
    r: cs.SX
    a_v: cs.SX
    e_x: cs.SX
    mu_tilde: cs.SX
    J: cs.SX


def pinv_rows(A):
    """Right pseudo-inverse Aᵀ (A Aᵀ)⁻¹ of a full-row-rank matrix (casadi)."""
    return A.T @ cs.inv(A @ A.T)


def task_space_input_map(J, b):
    """b_z = (Jᵀ)† b = (J Jᵀ)⁻¹ J b (2x6)."""
    return cs.solve(J @ J.T, J @ b)


def error_coordinates(model: SymbolicModel, s, z_d, dz_d, a_d, mu_d, alpha: float,
                      k1: float) -> ErrorCoordinates:
    """Error coordinates of state ``s`` (16,) against a reference sample (casadi)."""
    q, v, mu4 = s[Q], s[V], s[MU]
    J = model.J(q)
    z = model.fk(q)
    dz = J @ v
    e = z_d - z
    de = dz_d - dz
    r = de + alpha * e
    b = model.b(q, v)
    mu6 = full_mu(mu4)
    A = task_space_input_map(J, b) @ cs.diag(mu6)
    a_v = (mu_d / mu6) * a_d + k1 * (pinv_rows(A) @ r)
    e_x = s[layout.A] - a_v
    mu_tilde = cs.vertcat(*(mu4[layout.MUSCLE[m]] - mu_d[layout.ACTUATOR[m]]
                            for m in ANKLE_MUSCLES))
    return ErrorCoordinates(z, dz, e, de, r, a_v, e_x, mu_tilde, J)


def task_space_inertia_sqrt(model: SymbolicModel, q, J):
    """U = chol(M) J† (3x2): Uᵀ U = (Jᵀ)† M J† = M_z, so rᵀ M_z r = ‖U r‖²."""
    M = model.M(q)
    J_pinv = J.T @ cs.inv(J @ J.T)
    return cs.chol(M) @ J_pinv
