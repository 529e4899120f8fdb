"""Muscle torque generation and passive joint torques (casadi expressions, built once).

- ψ_j(q, q̇) = τ_max,j · ψ_l,j(θ) · ψ_v,j(ω): Anderson, Madigan & Nussbaum 2007 (J. Biomech. 40,
  Table 3). θ is the joint angle in Anderson's convention (knee flexion +, ankle *dorsiflexion* +,
  so θ_ankle = −q_ankle here); ω the group's shortening velocity.
- ψ_l(θ) = cos(c2 (θ − c3)) inside c3 ± π/(2 c2), 0 outside — smoothed as
  ½(c + sqrt(c² + ε²)) so the optimizer sees a C∞ function (ε = 0.02: ≤ 1 % residual torque).
- ψ_v: Anderson's concentric hyperbola for ω ≥ 0; for ω < 0 (eccentric) a rise to
  ψ_ecc = 1.1 + 0.2 c6 as ψ_ecc − (ψ_ecc − 1)·exp(ω / w), with w chosen so the slope at ω = 0
  matches the concentric branch (C¹; docs/parameters.md suggests w ≈ 0.5, this gives 0.3–1.5).
- Passive moments: Riener & Edrich 1999 (J. Biomech. 32), angles in degrees, plus viscous damping.
  The paper's F is the torque on the left of (1), opposing motion: F = −M_passive + D q̇.
"""

from __future__ import annotations

import casadi as cs
import numpy as np

from hneuro.io.subject import MuscleParams, Passive

LENGTH_SMOOTHING = 0.02

# group: (joint index, sign of θ relative to q, sign of ω relative to q̇)
MUSCLE_JOINTS = {"kf": (1, 1.0, 1.0), "ke": (1, 1.0, -1.0), "pf": (2, -1.0, 1.0),
                 "df": (2, -1.0, -1.0)}


def torque_length(theta, p: MuscleParams):
    c = cs.cos(p.c2 * (theta - p.c3_rad))
    return 0.5 * (c + cs.sqrt(c * c + LENGTH_SMOOTHING**2))


def eccentric_scale(p: MuscleParams) -> float:
    """w [rad/s] of the eccentric branch: matches the concentric slope (c4 − c5)/(2 c4 c5) at 0."""
    psi_ecc = 1.1 + 0.2 * p.c6
    return (psi_ecc - 1.0) * 2.0 * p.c4_rad_s * p.c5_rad_s / (p.c5_rad_s - p.c4_rad_s)


def torque_velocity(omega, p: MuscleParams):
    c4, c5 = p.c4_rad_s, p.c5_rad_s
    wc = cs.fmax(omega, 0.0)  # each branch only sees its own half-line: no pole is ever evaluated
    we = cs.fmin(omega, 0.0)
    conc = (2 * c4 * c5 + wc * (c5 - 3 * c4)) / (2 * c4 * c5 + wc * (2 * c5 - 4 * c4))
    psi_ecc = 1.1 + 0.2 * p.c6
    ecc = psi_ecc - (psi_ecc - 1.0) * cs.exp(we / eccentric_scale(p))
    return conc + ecc - 1.0


def muscle_torque(group: str, q, v, p: MuscleParams):
    """ψ_j(q, q̇) [N·m]: the torque of group ``group`` at full activation and μ = 1."""
    joint, s_theta, s_omega = MUSCLE_JOINTS[group]
    theta = s_theta * q[joint]
    omega = s_omega * v[joint]
    return p.tau_max_Nm * torque_length(theta, p) * torque_velocity(omega, p)


def riener_passive_moment(q):
    """Riener & Edrich 1999 passive elastic moments [N·m], positive along the positive angle."""
    deg = 180.0 / np.pi
    fh, fk, fa = q[0] * deg, q[1] * deg, q[2] * deg
    m_hip = (cs.exp(1.4655 - 0.0034 * fk - 0.0750 * fh)
             - cs.exp(1.3403 - 0.0226 * fk + 0.0305 * fh) + 8.072)
    m_knee = (cs.exp(1.800 - 0.0460 * fa - 0.0352 * fk + 0.0217 * fh)
              - cs.exp(-3.971 - 0.0004 * fa + 0.0495 * fk - 0.0128 * fh)
              - 4.820 + cs.exp(2.220 - 0.150 * fk))
    m_ankle = (cs.exp(2.1016 - 0.0843 * fa - 0.0176 * fk)
               - cs.exp(-7.9763 + 0.1949 * fa + 0.0008 * fk) - 1.792)
    return cs.vertcat(m_hip, m_knee, m_ankle)


def passive_torque(q, v, p: Passive):
    """F(q, q̇) [N·m] on the left side of (1): (−(elastic moment) + damping·q̇) × ``p.scale``;
    zero if disabled."""
    if not p.enabled:
        return cs.SX.zeros(3) if isinstance(q, cs.SX) else cs.DM.zeros(3)
    # Elementwise, not diag(damping) @ v: the damping and the scale may be casadi symbols (the
    # subject's numbers as inputs, hneuro.model.numbers).
    return p.scale * (-riener_passive_moment(q) + cs.vertcat(*p.damping) * v)
