"""Actuators: two exoskeleton motors and four FES muscle groups, in the paper's order.

Order (length 6): ``hm, kf, ke, km, pf, df``. Active torque Γ = b(q, q̇) μ a with

    b = [[κ_h, 0,     0,      0,   0,     0    ],      hip
         [0,   ψ_kf, −ψ_ke,   κ_k, 0,     0    ],      knee
         [0,   0,     0,      0,   ψ_pf, −ψ_df ]]      ankle

and μ = diag(1, μ_kf, μ_ke, 1, μ_pf, μ_df). FES inputs and activations lie in [0, 1], motor ones in
[−1, 1] (κ [N·m] is the peak motor torque).
"""

from __future__ import annotations

import casadi as cs
import numpy as np

from hneuro.io.names import ACTUATORS, FES_MUSCLES, MOTORS
from hneuro.io.subject import Subject
from hneuro.model.muscles import muscle_torque

# Motors push both ways (u ∈ [−1, 1]); stimulation only activates (u ∈ [0, 1]).
U_MIN = np.array([-1.0 if n in MOTORS else 0.0 for n in ACTUATORS])
U_MAX = np.ones(len(ACTUATORS))


def actuator_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) bounds of inputs and activations, in ACTUATORS order."""
    return U_MIN.copy(), U_MAX.copy()


def b_matrix(q, v, subject: Subject):
    """b(q, q̇) (3x6) [N·m per unit activation] as a casadi expression."""
    exo = subject.exoskeleton
    psi = {g: muscle_torque(g, q, v, subject.muscles[g]) for g in FES_MUSCLES}
    zero = 0.0
    return cs.vertcat(
        cs.horzcat(exo.hip_motor_Nm, zero, zero, zero, zero, zero),
        cs.horzcat(zero, psi["kf"], -psi["ke"], exo.knee_motor_Nm, zero, zero),
        cs.horzcat(zero, zero, zero, zero, psi["pf"], -psi["df"]),
    )


def full_mu(mu4):
    """The six-entry fatigue vector (motors do not fatigue) from μ of kf, ke, pf, df."""
    return cs.vertcat(1.0, mu4[0], mu4[1], 1.0, mu4[2], mu4[3])


def activation_time_constants(subject: Subject) -> list:
    """T_act [s] per actuator, ACTUATORS order (numbers, or casadi values for a symbolic
    subject: :class:`hneuro.model.system.SymbolicModel`)."""
    m, t_motor = subject.muscles, subject.exoskeleton.motor_T_act_s
    return [t_motor, m["kf"].T_act_s, m["ke"].T_act_s, t_motor, m["pf"].T_act_s, m["df"].T_act_s]
