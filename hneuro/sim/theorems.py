"""The modelling error ω of Theorems 1 and 2, measured in closed loop, and the theorems checked.

ω = [ε, δ, χ, ε_μ] (14 entries): toe position error ε = z̄ − z [m] (22), δ = ε̇ + αε [m/s] (23),
activation error χ = ā − a and fatigue error ε_μ = μ̄ − μ (33), where x̄ is the controller's
nominal model and x the true plant. A sampled MPC restarts its nominal state from the measurement
at every control step, so over one step ω is the gap between the nominal model run open loop from
the measured state with the applied input and the true plant; :class:`OmegaMeter` compares them at
every integrator sub-step time of the model. ‖ω‖∞ is the largest Euclidean norm over the swing.

What the theorems claim, with φ from the comparison lemma on their closing inequalities (30) and
(38), ḣ ≥ −γh − ζ‖ω̄‖², which keep h ≥ −ζ‖ω̄‖²/γ: φ(v) = ζv²/γ.

- Theorem 1 (obstacle): ζ₁ = (α² + 5α + 3)/2, b₁ = −inf h₁ = R² (the toe at the disc's centre);
  conclusion h₁(x) + φ₁(‖ω‖∞) ≥ 0 throughout.
- Theorem 2 (fatigue, i = pf, df): ζᵢ = ¼(1/T_f + 1/T_r + 2|1/T_r − 1/T_f|), bᵢ = −inf hᵢ =
  μ₀ᵢ − μ_min,i (μ ≥ μ_min by (2)); conclusion hᵢ(x) + φᵢ ≥ 0.

Two readings of the bound on ‖ω̄‖², both reported. The paper prints ‖ω̄‖² < b₁²γ₁/ζ₁ after (30)
and ‖ω̄‖² < γᵢμ₀ᵢ/ζᵢ for Theorem 2 (``omega_bound_sq``, ``bound_held``, ``hypothesis_held``,
``finding``). The comparison lemma its proofs invoke keeps h ≥ −ζ‖ω̄‖²/γ inside the domain (18),
h + b > 0, only while ζ‖ω̄‖²/γ < b, i.e. ‖ω̄‖² < bγ/ζ with b from (17): b₁γ₁/ζ₁ = R²γ₁/ζ₁ and
(μ₀ᵢ − μ_min,i)γᵢ/ζᵢ (the ``*_proof`` keys). For R < 1 m the proof's Theorem 1 bound is the
looser one (R² > R⁴); for Theorem 2 it is the tighter one (μ₀ − μ_min < μ₀). The paper's bound
is the stated hypothesis; counts and findings use it unless a key says ``proof``.

The theorems also assume their ZCBF conditions (24), (34) hold, which only the ``robust`` form
imposes (the fatigue ones only with the fatigue ZCBFs on), and exactly (no active slack, no
solver fallback), on the true state: Theorem 2's (34) counts as imposed only in a loop that
measures μ (``full_state``); the device's loop imposes it on its estimate μ̂.
:func:`theorem_check` reports the bound and the enforcement separately.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as cs
import numpy as np

from hneuro.model.layout import MU, A, Q, V
from hneuro.model.leg import Leg

OMEGA_PARTS = ("epsilon", "delta", "chi", "epsilon_mu")


class OmegaMeter:
    """Accumulates ‖ω‖∞ over a swing, one control step at a time (built once, :meth:`reset`).

    ``leg`` is the controller's model (the nominal toe z̄), ``true_leg`` the plant's (the true
    toe z; default the same leg): when the plant is another person, ε includes its other
    kinematics.
    """

    def __init__(self, leg: Leg, interval: cs.Function, n_sub: int, alpha: float,
                 true_leg: Leg | None = None):
        self.leg, self.F, self.n_sub, self.alpha = leg, interval, n_sub, float(alpha)
        self.true_leg = true_leg or leg
        self.reset()

    def reset(self) -> None:
        self.norm_max = 0.0
        self.part_max = dict.fromkeys(OMEGA_PARTS, 0.0)

    @staticmethod
    def _toe(leg: Leg, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Toe positions and velocities (k, 2) of states (k, 16) on ``leg``."""
        z = np.array([leg.fk(x[Q]) for x in states])
        dz = np.array([leg.J(x[Q]) @ x[V] for x in states])
        return z, dz

    def update(self, s0: np.ndarray, u: np.ndarray, p: np.ndarray, samples: np.ndarray) -> float:
        """One control step: measured start state s0 (16,), applied u (6,), the step's parameter
        row p and the plant's samples (n+1, 16) from s0 on. Returns this step's largest ‖ω‖."""
        n = len(samples) - 1
        nominal = np.asarray(self.F(s0, u, p)[1]).T  # (n_sub, 16): the model at j·h, j = 1..
        # Compare where both have a state: every sub-step if the plant's grid contains it.
        if n % self.n_sub == 0:
            true = samples[(n // self.n_sub) * np.arange(1, self.n_sub + 1)]
        else:
            nominal, true = nominal[-1:], samples[-1:]
        (zn, dzn), (zt, dzt) = self._toe(self.leg, nominal), self._toe(self.true_leg, true)
        eps = zn - zt
        parts = {"epsilon": eps, "delta": (dzn - dzt) + self.alpha * eps,
                 "chi": nominal[:, A] - true[:, A],
                 "epsilon_mu": nominal[:, MU] - true[:, MU]}
        sq = {k: np.sum(x * x, axis=1) for k, x in parts.items()}
        for k, v in sq.items():
            self.part_max[k] = max(self.part_max[k], float(np.sqrt(v.max())))
        worst = float(np.sqrt(sum(sq.values()).max()))
        self.norm_max = max(self.norm_max, worst)
        return worst


@dataclass(frozen=True)
class TheoremInputs:
    """What one swing gives the theorem check (SI units; h from the true state at every plant
    sample)."""

    omega_inf: float
    alpha: float
    gamma_obstacle: float
    gamma_fatigue: float
    radius_m: float | None  # ρ of the obstacle [m]; None: a swing without one
    mu0: dict[str, float]  # pf, df
    T_f: dict[str, float]
    T_r: dict[str, float]
    min_h1_m2: float | None
    min_h: dict[str, float]  # pf, df: min μ − μ₀
    mu_min: dict[str, float]  # pf, df: the floor of (2), for Theorem 2's b = μ₀ − μ_min
    robust_obstacle: bool  # (24) imposed
    robust_fatigue: bool  # (34) imposed
    exact: bool  # no active slack and no solver fallback
    # (34) acts on the true μ only when μ is measured; with μ estimated it acts on μ̂, and
    # μ − μ̂ integrates the activation error through (2) over the whole swing, which φ, built
    # from one step's ω, does not bound (a default-campaign swing ended with the true μ_df
    # 7.4e-5 below μ₀ and μ̂ 9.7e-4 above it; with μ measured, 4.9e-5 above: experiments/default)
    fatigue_measured: bool = True
    # λ_max of the obstacle's shape matrix P (1 for a disc): an ellipse's ζ₁ is this times the
    # disc's (hneuro.control.barriers.obstacle_robust_term)
    shape_gain: float = 1.0


def theorem_check(x: TheoremInputs) -> dict:
    """Per theorem: the required bound on ‖ω̄‖² (the paper's and the proof's), whether it
    held, φ(‖ω‖∞), whether the ZCBF condition was imposed exactly, and whether the conclusion
    h + φ ≥ 0 held throughout.

    ``finding`` (``finding_proof``) is True when the whole hypothesis held (the paper's (the
    proof's) bound and the enforcement) and the conclusion failed: a counterexample to the
    theorem as implemented.
    """
    w2 = x.omega_inf**2
    out = {}
    if x.radius_m is not None and x.min_h1_m2 is not None:
        zeta1 = x.shape_gain * (x.alpha**2 + 5.0 * x.alpha + 3.0) / 2.0
        b1 = x.radius_m**2
        out["theorem1"] = _verdict(
            bound=b1**2 * x.gamma_obstacle / zeta1, bound_proof=b1 * x.gamma_obstacle / zeta1,
            w2=w2, phi=zeta1 * w2 / x.gamma_obstacle,
            min_h=x.min_h1_m2, enforced=x.robust_obstacle and x.exact, zeta=zeta1)
    for g in ("pf", "df"):
        inv_f, inv_r = 1.0 / x.T_f[g], 1.0 / x.T_r[g]
        zeta = 0.25 * (inv_f + inv_r + 2.0 * abs(inv_r - inv_f))
        out[f"theorem2_{g}"] = _verdict(
            bound=x.gamma_fatigue * x.mu0[g] / zeta,
            bound_proof=x.gamma_fatigue * (x.mu0[g] - x.mu_min[g]) / zeta,
            w2=w2, phi=zeta * w2 / x.gamma_fatigue,
            min_h=x.min_h[g], enforced=x.robust_fatigue and x.exact and x.fatigue_measured,
            zeta=zeta)
    return out


def _verdict(*, bound: float, bound_proof: float, w2: float, phi: float, min_h: float,
             enforced: bool, zeta: float) -> dict:
    enforced = bool(enforced)
    conclusion = bool(min_h + phi >= 0.0)
    out = {"zeta": zeta, "omega_inf_sq": w2, "enforced": enforced, "phi": phi, "min_h": min_h,
           "conclusion_held": conclusion}
    for suffix, b in (("", bound), ("_proof", bound_proof)):
        held = bool(w2 < b)
        out |= {f"omega_bound_sq{suffix}": b, f"bound_held{suffix}": held,
                f"hypothesis_held{suffix}": held and enforced,
                f"finding{suffix}": held and enforced and not conclusion}
    return out
