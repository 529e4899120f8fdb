"""The stance between two swings of a session: activations and fatigue at rest, in closed form.

During a rest of t [s] the input u is held (motors 0, each FES muscle its stance activation), so
(3) gives a(s) = u + (a₀ − u) e^(−s/T_act) exactly, and (2), linear in μ for a given a(s),

    μ̇ = −λ(s) μ + c(s),   λ = a/T_f + (1 − a)/T_r,   c = μ_min a/T_f + (1 − a)/T_r,

has the solution μ(t) = e^(−Λ(t)) [μ₀ + ∫₀ᵗ c(s) e^(Λ(s)) ds] with
Λ(s) = s/T_r + (1/T_f − 1/T_r) A(s) and A(s) = ∫₀ˢ a = u s + (a₀ − u) T_act (1 − e^(−s/T_act)),
both in closed form. The remaining integral has a smooth integrand (no elementary primitive:
an exponential of an exponential) and is evaluated by Gauss–Legendre quadrature on panels a
fraction of T_act long, exact to rounding. For a₀ = u it reduces to
:func:`~hneuro.model.fatigue.fatigue_closed_form`. numpy only.
"""

from __future__ import annotations

import numpy as np

from hneuro.model.activation import activation_step

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(16)
_PANELS_PER_TAU = 2  # panels per activation time constant (at least 4 in all)


def rest_activation(a0, u, t: float, T_act) -> np.ndarray:
    """a after holding ``u`` for ``t`` [s] from ``a0`` (elementwise)."""
    return activation_step(np.asarray(a0, float), np.asarray(u, float), np.asarray(T_act, float),
                           float(t))


def rest_fatigue(mu0, a0, u, t: float, T_act, T_f, T_r, mu_min) -> np.ndarray:
    """μ after ``t`` [s] of rest from μ₀ and a₀ with ``u`` held (per FES muscle, elementwise;
    T_act, T_f, T_r [s] and μ_min of the same muscles)."""
    mu0, a0, u, T_act, T_f, T_r, mu_min = (np.asarray(x, float) for x in
                                           (mu0, a0, u, T_act, T_f, T_r, mu_min))
    t = float(t)
    if t == 0.0:
        return mu0.copy()

    def big_lambda(s):  # Λ(s), s (m,) → (m, n_muscles)
        s = s[:, None]
        A = u * s + (a0 - u) * T_act * (1.0 - np.exp(-s / T_act))
        return s / T_r + (1.0 / T_f - 1.0 / T_r) * A

    n_panels = max(4, int(np.ceil(_PANELS_PER_TAU * t / float(T_act.min()))))
    edges = np.linspace(0.0, t, n_panels + 1)
    half = 0.5 * np.diff(edges)
    s = ((edges[:-1] + half)[:, None] + half[:, None] * _NODES[None]).ravel()
    w = (half[:, None] * _WEIGHTS[None]).ravel()
    a = u + (a0 - u) * np.exp(-s[:, None] / T_act)
    c = mu_min * a / T_f + (1.0 - a) / T_r
    L_t = big_lambda(np.array([t]))[0]
    # e^(Λ(s) − Λ(t)) ≤ 1: the integrand scaled so nothing overflows on long rests
    integral = np.sum(w[:, None] * c * np.exp(big_lambda(s) - L_t), axis=0)
    return mu0 * np.exp(-L_t) + integral
