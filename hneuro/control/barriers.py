"""The zeroing control barrier functions (Section III) and the three safety forms.

- h₁ = ‖z̄ − z_c‖² − R² (20)-(21), obstacle disc of radius R [m] at z_c; ḣ₁ = 2 (z̄ − z_c)ᵀ ż̄.
  Robustifying term ξ₁ = 2(‖z_c − z_d + e‖² + ‖r − αe‖²) = 2(‖z_c − z̄‖² + ‖ė‖²) (Theorem 1).
- h₂ = μ̄_pf − μ₀,pf, h₃ = μ̄_df − μ₀,df (31); ḣ = μ̇ from (2);
  ξᵢ = ((μ_min − μ̄)² + ā²)/T_f + ((ā − 1)² + (μ̄ − 1)²)/T_r (Theorem 2).

Forms (:data:`SAFETY_FORMS`): ``robust`` ḣ ≥ −γh + ξ (24), (34); ``nominal`` ḣ ≥ −γh;
``euclidean`` h ≥ 0. :func:`barrier_row` writes all three as one expression g ≥ 0 selected by two
0/1 parameters (β: CBF vs. plain distance, ρ: robust term on/off), so one solver serves every form
and γ can be swept without rebuilding. These are continuous-time conditions; the OCP enforces them
at every integrator sub-step, not only at the shooting nodes (design.md §5).
"""

from __future__ import annotations

from hneuro.io.names import SAFETY_FORMS


def form_flags(form: str) -> tuple[float, float]:
    """(β, ρ) for a safety form: β = 1 uses the CBF condition, ρ = 1 adds the robust term."""
    if form not in SAFETY_FORMS:
        raise ValueError(f"safety form must be one of {SAFETY_FORMS}, got {form!r}")
    return {"robust": (1.0, 1.0), "nominal": (1.0, 0.0), "euclidean": (0.0, 0.0)}[form]


def obstacle_barrier(z, dz, z_c, radius):
    """(h₁, ḣ₁) for toe position z, velocity dz [m, m/s] and a disc (z_c, R)."""
    d = z - z_c
    return d.T @ d - radius**2, 2.0 * (d.T @ dz)


def obstacle_robust_term(z, de, z_c):
    """ξ₁ = 2(‖z_c − z̄‖² + ‖ė‖²) [m²/s]."""
    d = z_c - z
    return 2.0 * (d.T @ d + de.T @ de)


def fatigue_barrier(mu, mu_dot, mu0):
    """(hᵢ, ḣᵢ) = (μ − μ₀, μ̇)."""
    return mu - mu0, mu_dot


def fatigue_robust_term(mu, a, T_f, T_r, mu_min):
    """ξᵢ of Theorem 2 [1/s]."""
    return ((mu_min - mu) ** 2 + a**2) / T_f + ((a - 1.0) ** 2 + (mu - 1.0) ** 2) / T_r


def barrier_row(h, h_dot, xi, gamma, beta, rho):
    """The constraint g ≥ 0 of a form: β (ḣ + γh − ρξ) + (1 − β) h."""
    return beta * (h_dot + gamma * h - rho * xi) + (1.0 - beta) * h
