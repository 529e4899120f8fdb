"""FES muscle fatigue, the paper's (2): μ̇ = (μ_min − μ) a / T_f + (1 − μ)(1 − a) / T_r.

μ ∈ [μ_min, 1] is the fraction of fresh force capacity, a ∈ [0, 1] the activation, T_f and T_r
[s] the fatigue and recovery time constants. Arithmetic only, so the same function serves numpy
arrays and casadi expressions.
"""

from __future__ import annotations

import numpy as np


def fatigue_rate(mu, a, T_f, T_r, mu_min):
    """dμ/dt [1/s] elementwise."""
    return (mu_min - mu) * a / T_f + (1.0 - mu) * (1.0 - a) / T_r


def fatigue_closed_form(mu0, a, t, T_f, T_r, mu_min):
    """μ(t) under a constant activation a: the exact solution of (2) (numpy)."""
    rate = a / T_f + (1.0 - a) / T_r
    mu_inf = (mu_min * a / T_f + (1.0 - a) / T_r) / rate
    return mu_inf + (np.asarray(mu0) - mu_inf) * np.exp(-rate * np.asarray(t))

