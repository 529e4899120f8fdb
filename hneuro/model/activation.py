"""Activation dynamics, the paper's (3): ȧ = (u − a) / T_act, for FES and motors alike.

A sampled controller holds u over a step; then the exact step is
a(t + Δt) = u + (a(t) − u)·exp(−Δt / T_act). Arithmetic and exp only: numpy or casadi.
"""

from __future__ import annotations

import numpy as np


def activation_rate(a, u, T_act):
    """da/dt [1/s] elementwise."""
    return (u - a) / T_act


def activation_step(a, u, T_act, dt, exp=np.exp):
    """Exact activation after holding ``u`` for ``dt`` [s] (pass ``exp=casadi.exp`` for SX)."""
    return u + (a - u) * exp(-dt / T_act)

