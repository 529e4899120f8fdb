"""The zeroing control barrier functions (Section III) and the six safety forms.

- h₁ = ‖z̄ − z_c‖² − R² (20)-(21), obstacle disc of radius R [m] at z_c; ḣ₁ = 2 (z̄ − z_c)ᵀ ż̄.
  Robustifying term ξ₁ = 2(‖z_c − z_d + e‖² + ‖r − αe‖²) = 2(‖z_c − z̄‖² + ‖ė‖²) (Theorem 1).
  An ellipse is the quadratic form (z̄ − z_c)ᵀP(z̄ − z_c) − ρ² with its own ξ₁
  (:func:`obstacle_robust_term`); every form below applies to it unchanged.
- h₂ = μ̄_pf − μ₀,pf, h₃ = μ̄_df − μ₀,df (31); ḣ = μ̇ from (2);
  ξᵢ = ((μ_min − μ̄)² + ā²)/T_f + ((ā − 1)² + (μ̄ − 1)²)/T_r (Theorem 2).

Forms (:data:`~hneuro.io.names.SAFETY_FORMS`), each a row g ≥ 0 at every constrained sample:

- ``robust`` — the paper's (24), (34): ḣ + γh − ξ ≥ 0, exactly as written.
- ``nominal`` — ḣ + γh ≥ 0 (a ZCBF without the robust term).
- ``euclidean`` — h ≥ 0 (a distance constraint).
- ``robust-relaxed`` — ḣ + ω γh − ξ ≥ 0 with ω ≥ 0 a decision variable per barrier and stage,
  penalized towards 1 (optimal-decay CBF: Zeng, Li, Sreenath, "Safety-critical control using
  optimal-decay control barrier function with guaranteed point-wise feasibility", ACC 2021, the
  paper's ref. [20]). On the boundary (h = 0) it demands what ``robust`` demands; where h > 0 a
  large enough ω meets it for any input, so away from the boundary it can never be what makes
  the problem infeasible.
- ``robust-tunable`` — ḣ + γh − exp(−λ h/h_ref) ξ ≥ 0: tunable input-to-state safety (Alan,
  Taylor, He, Orosz, Ames, "Safe controller synthesis with tunable input-to-state safe control
  barrier functions", IEEE Control Systems Letters 6, 2022): the full robust margin on the
  boundary, fading with the distance from it. h_ref is the row's own scale (R² for the
  obstacle, 1/100 for fatigue), λ = ``[controller] tunable_lambda``.
- ``discrete`` — the discrete-time CBF h(x_{j+1}) ≥ (1 − λ) h(x_j) between consecutive
  constrained samples (Zeng, Zhang, Sreenath, "Safety-critical model predictive control with
  discrete-time control barrier function", ACC 2021, the paper's ref. [22]), with
  1 − λ = exp(−γ h_s) for a sample spacing h_s [s], the exact sampled decay of ḣ = −γh, so the
  γ sweeps mean the same for it. It carries no robust term, and its obstacle row is on h₁
  itself (subtracting h_s ξ(x_j), the robust term over one sample, and a row on h₁ + κḣ₁, an
  exponential CBF, were tried and removed: experiments/safety_forms/notes.md).

Never less safe than nominal. Neither robust-relaxed nor robust-tunable alone kept the toe out
of the disc at γ = 300 (single runs, both subjects, RTI): on the boundary both still demand
ḣ ≥ ξ ≥ 2R², and ξ grows with ‖ė‖² as the toe leaves its path to avoid the disc, so the rows
went infeasible, their slack let the toe in, while the nominal ZCBF cleared. (What RTI's one
Gauss-Newton step per control step linearizes, that is: Ipopt with the exact Hessian finds a safe
optimum of every form, the paper's too, at every γ of the sweep.) The two forms are
therefore *backed*: beneath their robust rows the OCP keeps the nominal rows ḣ + γh ≥ 0, and
the robust rows' slacks cost ``[controller] robust_slack_weight`` (default 10) against the
nominal rows' ``slack_weight`` (1e3). With exact L1 penalties this is a priority order: the
nominal condition gives way only where nothing satisfies it, the robust margin is added wherever
it can be, and a robust row that cannot hold costs margin, not safety. ``robust`` stays the
paper's, unbacked.

:func:`barrier_row` writes them all as one expression selected by the numbers of
:class:`FormFlags` (parameters of the OCP, so one built solver serves the paper's forms and
``discrete``; robust-relaxed's ω and the backing rows are structure, see :data:`Structure`).
The continuous forms hold at every integrator sub-step, not only at the shooting nodes
(docs/design.md §5).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as cs

from hneuro.io.names import SAFETY_FORMS


@dataclass(frozen=True)
class FormFlags:
    """The numbers that select a form in :func:`barrier_row` (all 0/1 but ``xi_decay``)."""

    beta: float  # 1: a condition on ḣ (CBF); 0: on h alone (distance)
    rho: float  # 1: with the robust term ξ
    xi_decay: float  # λ of robust-tunable (0: ξ at full weight everywhere)
    discrete: float  # 1: the discrete-time condition between samples
    relaxed: bool  # ω γ with decision variables ω (a structural choice: its own solver)
    backed: bool = False  # with the nominal rows beneath, at the higher slack weight

    @property
    def structure(self) -> tuple[bool, bool]:
        """What the OCP must be built with for this form: (relaxed, backed)."""
        return (self.relaxed, self.backed)


#: The OCP structures a form needs beyond parameter values: (relaxed, backed).
Structure = tuple[bool, bool]


def form_flags(form: str, *, tunable_lambda: float = 0.0) -> FormFlags:
    """The :class:`FormFlags` of a safety form (``tunable_lambda``: λ of robust-tunable)."""
    if form not in SAFETY_FORMS:
        raise ValueError(f"safety form must be one of {SAFETY_FORMS}, got {form!r}")
    return {
        "robust": FormFlags(1.0, 1.0, 0.0, 0.0, False),
        "nominal": FormFlags(1.0, 0.0, 0.0, 0.0, False),
        "euclidean": FormFlags(0.0, 0.0, 0.0, 0.0, False),
        "robust-relaxed": FormFlags(1.0, 1.0, 0.0, 0.0, True, True),
        "robust-tunable": FormFlags(1.0, 1.0, float(tunable_lambda), 0.0, False, True),
        "discrete": FormFlags(0.0, 0.0, 0.0, 1.0, False),
    }[form]


def obstacle_barrier(z, dz, z_c, radius, shape=None, length_uncertainty=0.0):
    """(h₁, ḣ₁) for toe position z, velocity dz [m, m/s] and an obstacle (z_c, ρ): a disc of
    radius ρ, or with ``shape`` P (2×2 symmetric, det 1) the ellipse
    h₁ = (z − z_c)ᵀ P (z − z_c) − ρ², ḣ₁ = 2 (z − z_c)ᵀ P ż (:mod:`hneuro.model.obstacle`).

    ``length_uncertainty`` ε: the person's thigh, shank and foot are (1 ± ε) × the model's.
    Scaled uniformly about the hip (what :attr:`~hneuro.io.mismatch.Mismatch.length_scale`
    does) they put the toe at s z, s ∈ [1 − ε, 1 + ε], at the same joint angles, so the true
    toe is within ε‖z‖ of the model's — Theorem 1's ε, bounded per state. ρ becomes
    ρ + √λ_max(P) ε‖z‖, which keeps every such toe out (‖v‖_P ≤ √λ_max ‖v‖), and ḣ₁ gains
    its rate. ε = 0 is the model's barrier, numerically exact.
    (The exact set — the closest of the toes s z — was tried first: inside the band its h₁
    depends on the toe's angle only, RTI's linearization saw nothing to gain in lifting the
    toe, and it collided more often than a fixed margin; see the git history.)
    """
    d = z - z_c
    Pd = d if shape is None else shape @ d
    dPd, h_dot = d.T @ Pd, 2.0 * (Pd.T @ dz)
    if length_uncertainty == 0.0:  # a build-time number: the model's barrier, no extra graph
        return dPd - radius**2, h_dot
    r = cs.sqrt(z.T @ z)
    grow = length_uncertainty * (1.0 if shape is None else _sqrt_lambda_max(shape))
    rho = radius + grow * r  # ρ + √λ_max ε‖z‖
    return dPd - rho**2, h_dot - 2.0 * rho * grow * (z.T @ dz) / r


def _sqrt_lambda_max(P):
    """√λ_max of a symmetric 2×2 P with det 1 (casadi): λ_max = t + √(t² − 1), t = tr P / 2."""
    t = 0.5 * (P[0, 0] + P[1, 1])
    return cs.sqrt(t + cs.sqrt(cs.fmax(t**2 - 1.0, 0.0)))


def obstacle_robust_term(z, de, z_c, shape=None):
    """ξ₁ = 2(‖P (z_c − z̄)‖² + ‖P ė‖²) [m²/s] (P = I for a disc: Theorem 1's ξ₁).

    Derivation for the ellipse, following the proof of Theorem 1. With d̄ = z̄ − z_c and the
    toe error ε = z̄ − z (22), the true barrier is
    h₁(x) = (d̄ − ε)ᵀP(d̄ − ε) − ρ² = h₁(x̄) − 2 d̄ᵀPε + εᵀPε, the analogue of (26); its time
    derivative is that of (27) with every product uᵀv of a nominal vector u ∈ {z_c − z̄, ė}
    and an error vector v ∈ {ε, δ − αε} replaced by (P u)ᵀ v, and εᵀ(δ − αε) by
    εᵀP(δ − αε). Young's inequality 2 (P u)ᵀ v ≥ −‖P u‖² − ‖v‖² moves the nominal part into
    ξ₁ = 2(‖P(z_c − z̄)‖² + ‖P ė‖²), leaving error-only terms whose coefficients are those of
    (28)–(29) times at most λ_max(P) (= max(a, b)/min(a, b) ≥ 1): ζ grows by that factor, the
    condition (24) keeps its form. For a circle P = I and every step is the paper's.
    """
    d = z_c - z
    if shape is not None:
        d, de = shape @ d, shape @ de
    return 2.0 * (d.T @ d + de.T @ de)


def fatigue_barrier(mu, mu_dot, mu0):
    """(hᵢ, ḣᵢ) = (μ − μ₀, μ̇)."""
    return mu - mu0, mu_dot


def fatigue_robust_term(mu, a, T_f, T_r, mu_min):
    """ξᵢ of Theorem 2 [1/s]."""
    return ((mu_min - mu) ** 2 + a**2) / T_f + ((a - 1.0) ** 2 + (mu - 1.0) ** 2) / T_r


def barrier_row(h, h_dot, xi, gamma, beta, rho, *, omega=1.0, xi_decay=0.0, h_ref=1.0,
                discrete=0.0, h_prev=0.0, xi_prev=0.0, h_s=1.0):
    """The constraint g ≥ 0 of a form (its numbers from :func:`form_flags`):

    (1 − δ) [β (ḣ + ω γ h − ρ e^(−λ h/h_ref) ξ) + (1 − β) h]
    + δ [h − e^(−γ h_s) h_prev − ρ h_s ξ_prev],

    δ = ``discrete``, λ = ``xi_decay``; h_prev and ξ_prev at the previous sample, h_s [s]
    apart. With the defaults (ω = 1, λ = 0, δ = 0) it is the paper's ḣ + γh − ρξ, numerically
    exact.

    The term ρ h_s ξ_prev is zero in every form (:func:`form_flags`: the discrete form has
    ρ = 0, the others δ = 0); it stays in the expression because the OCP takes ρ and δ as
    parameters, so the term is part of the compiled graph, and without it the generated code
    rounds differently: the plans moved by ~1e-15 and the closed loop by more. Kept, the OCP
    computes what it computed when the discrete form could take the term, to the bit.
    """
    # cs.exp takes floats and symbols alike
    weight = cs.exp(-xi_decay * h / h_ref)
    continuous = beta * (h_dot + omega * gamma * h - rho * weight * xi) + (1.0 - beta) * h
    sampled = h - cs.exp(-gamma * h_s) * h_prev - rho * h_s * xi_prev
    return (1.0 - discrete) * continuous + discrete * sampled
