"""The additive disturbance of the paper's Section V, configurable and seeded.

Over the swing the true plant sees d_q(t) = A_q sin(2π f t + φ) added to q̈ [rad/s²] (so its
integral reaches q̇ and q), d_a(t) = A_a sin(2π f t + φ) added to ȧ [1/s], and the time integral of
d_a, D_a(t) = A_a (cos φ − cos(2π f t + φ)) / (2π f), added to μ̇ (the paper: "its time integral was
added to μ̇"). Paper values: f = 2 Hz, A_q = 48.3 °/s² (15 % of the largest expected angular
acceleration), A_a = 0.025. With ``random_phase`` every channel draws its own phase from ``seed``.
"""

from __future__ import annotations

import numpy as np

from hneuro.io.scenario import Disturbance


class DisturbanceSampler:
    """Evaluates a :class:`Disturbance` at times t [s] (phases fixed once)."""

    def __init__(self, d: Disturbance):
        self.d = d
        self.omega = 2 * np.pi * d.frequency_hz
        self.phi_q, self.phi_a = d.phases()
        self.on = d.enabled

    def accel(self, t: float) -> np.ndarray:
        """d_q(t) (3,) [rad/s²] added to q̈."""
        if not self.on:
            return np.zeros(3)
        return self.d.accel_amplitude_rad_s2 * np.sin(self.omega * t + self.phi_q)

    def activation(self, t: float) -> np.ndarray:
        """d_a(t) (6,) [1/s] added to ȧ."""
        if not self.on:
            return np.zeros(6)
        return self.d.activation_amplitude * np.sin(self.omega * t + self.phi_a)

    def fatigue(self, t: float, fes_index: np.ndarray) -> np.ndarray:
        """D_a(t) for the FES channels (4,) [1/s] added to μ̇."""
        if not self.on:
            return np.zeros(len(fes_index))
        phi = self.phi_a[fes_index]
        return self.d.activation_amplitude * (np.cos(phi) - np.cos(self.omega * t + phi)) \
            / self.omega
