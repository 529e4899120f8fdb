"""Where each named quantity sits in the state s = [q, q̇, a, μ] and the input u.

s (16) = [q (3) rad, q̇ (3) rad/s, a (6) activations in ACTUATORS order, μ (4) fatigue states of
the FES muscles]; u (6) in ACTUATORS order. Code indexes these vectors through the slices and
name maps below, never by number.
"""

from __future__ import annotations

import numpy as np

from hneuro.io.names import ACTUATORS, FES_MUSCLES, JOINTS, MOTORS

NQ = len(JOINTS)
NA = len(ACTUATORS)
NMU = len(FES_MUSCLES)
NS = 2 * NQ + NA + NMU
Q = slice(0, NQ)
V = slice(NQ, 2 * NQ)
A = slice(2 * NQ, 2 * NQ + NA)
MU = slice(2 * NQ + NA, NS)

JOINT = {name: i for i, name in enumerate(JOINTS)}  # index in q, q̇, τ
ACTUATOR = {name: i for i, name in enumerate(ACTUATORS)}  # index in u, a
MUSCLE = {name: i for i, name in enumerate(FES_MUSCLES)}  # index in μ
FES_INDEX = np.array([ACTUATOR[m] for m in FES_MUSCLES])  # each muscle's entry of u and a
MOTOR_INDEX = np.array([ACTUATOR[m] for m in MOTORS])

STATE_NAMES = (
    [f"q_{j}" for j in JOINTS] + [f"dq_{j}" for j in JOINTS]
    + [f"a_{n}" for n in ACTUATORS] + [f"mu_{m}" for m in FES_MUSCLES]
)


def activation_of(s, muscle: str):
    """The activation a of an FES muscle in state s (numpy or casadi)."""
    return s[A.start + ACTUATOR[muscle]]


def fatigue_of(s, muscle: str):
    """The fatigue state μ of an FES muscle in state s (numpy or casadi)."""
    return s[MU.start + MUSCLE[muscle]]


def pack_state(q, v, a, mu) -> np.ndarray:
    """s (16,) from q (3,), q̇ (3,), a (6,) and μ (4,)."""
    return np.concatenate([np.asarray(q, float), np.asarray(v, float), np.asarray(a, float),
                           np.asarray(mu, float)])
