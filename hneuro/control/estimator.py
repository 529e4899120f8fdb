"""What the controller believes about the states no device measures: activations and fatigue.

A hybrid neuroprosthesis measures joint angles and rates (encoders, IMUs); it measures neither
the activation a of a stimulated muscle nor its fatigue state μ. The controller therefore runs
its own model of (3) and (2) open loop from the inputs it sent — what a device without fatigue
sensing does — starting from the scenario's initial values:

- â: exact for a held input, â(t + Δt) = u + (â(t) − u) exp(−Δt / T_act) (activation.py);
- μ̂: (2) is linear in μ for a given a(t), μ̇ = −λ(t) μ + c(t) with λ = a/T_f + (1 − a)/T_r and
  c = μ_min a/T_f + (1 − a)/T_r; it is integrated with RK4 over the controller's own sub-steps
  along the exact â(t) (for a constant a, RK4's error on this slow linear ODE is ~(λh)⁵/120 ≈
  1e-17 at h = 5 ms: it equals the closed form of (2)).

The estimate never sees the plant: model error, the disturbance and a muscle that is weaker or
tires faster than the model all accumulate in â − a and μ̂ − μ, which is what the fatigue ZCBFs
then act on.
"""

from __future__ import annotations

import numpy as np

from hneuro.model.activation import activation_step
from hneuro.model.fatigue import fatigue_rate
from hneuro.model.layout import FES_INDEX
from hneuro.model.system import Neuroprosthesis


class ActivationFatigueEstimator:
    """Open-loop estimate of a (6,) and μ (4,) from the inputs sent; built once per model."""

    def __init__(self, system: Neuroprosthesis, n_sub: int):
        self.T_act = np.asarray(system.T_act, float)
        fat = system.fatigue
        self.T_f, self.T_r, self.mu_min = (np.asarray(x, float) for x in
                                           (fat.T_f, fat.T_r, fat.mu_min))
        self.u_min, self.u_max = system.u_min, system.u_max
        self.n_sub = int(n_sub)
        self.a = np.zeros(len(self.T_act))
        self.mu = np.ones(len(self.T_f))

    def reset(self, a0: np.ndarray, mu0: np.ndarray) -> None:
        """Start from the initial activations (6,) and fatigue states (4,) the swing assumes."""
        self.a = np.clip(np.asarray(a0, float), self.u_min, self.u_max)
        self.mu = np.clip(np.asarray(mu0, float), self.mu_min, 1.0)

    def _mu_rate(self, mu: np.ndarray, a_fes: np.ndarray) -> np.ndarray:
        return fatigue_rate(mu, a_fes, self.T_f, self.T_r, self.mu_min)

    def advance(self, u: np.ndarray, dt: float) -> None:
        """Hold the sent input u (6,) for dt [s]."""
        u = np.clip(np.asarray(u, float), self.u_min, self.u_max)
        h = dt / self.n_sub
        a, mu = self.a, self.mu
        for _ in range(self.n_sub):
            a_mid = activation_step(a, u, self.T_act, 0.5 * h)[FES_INDEX]
            a_end = activation_step(a, u, self.T_act, h)
            k1 = self._mu_rate(mu, a[FES_INDEX])
            k2 = self._mu_rate(mu + 0.5 * h * k1, a_mid)
            k3 = self._mu_rate(mu + 0.5 * h * k2, a_mid)
            k4 = self._mu_rate(mu + h * k3, a_end[FES_INDEX])
            mu = mu + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            a = a_end
        self.a, self.mu = a, np.clip(mu, self.mu_min, 1.0)
