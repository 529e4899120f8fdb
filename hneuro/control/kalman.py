"""The discrete extended Kalman filter, on a casadi Function that returns its own Jacobian.

Nothing here knows about legs: the leg's filter (:mod:`hneuro.control.ekf`) and the tests'
double integrator use the same two steps. The transition is a casadi Function
``step(z, *inputs) -> (z_next, Φ)`` with Φ = ∂z_next/∂z (built once, compiled with the rest);
measurements are a linear selection H z of the state (joint angles and rates), as a device's
encoders are.

- predict: z ← f(z, …), P ← Φ P Φᵀ + Q;
- update: K = P Hᵀ (H P Hᵀ + R)⁻¹, z ← z + K (y − H z), P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ
  (Joseph's form: symmetric and positive semi-definite in floating point, whatever K is).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as cs
import numpy as np

from hneuro.solvers.buffered import BufferedFunction


class ExtendedKalmanFilter:
    """Mean ``z`` (n,) and covariance ``P`` (n, n) of a state measured as ``H z`` + noise.

    ``step``: ``(z, *inputs) -> (z_next, Φ)``; ``H`` (m, n); ``project``: applied to the mean
    after each predict and update (bounds the physics imposes: activations in [0, 1], …).
    """

    def __init__(self, step: cs.Function, H: np.ndarray,
                 project: Callable[[np.ndarray], np.ndarray] | None = None):
        self.step = step
        # through numpy buffers: the same values as ``step``'s ordinary call, without its DM
        # conversions (0.06 instead of 0.21 ms a call on the leg: experiments/tail_speed)
        self._step = BufferedFunction(step)
        self.H = np.asarray(H, float)
        self.project = project or (lambda z: z)
        n = self.H.shape[1]
        self.z = np.zeros(n)
        self.P = np.eye(n)
        self._I = np.eye(n)

    def reset(self, z0: np.ndarray, P0: np.ndarray) -> None:
        self.z = self.project(np.array(z0, float))
        self.P = np.array(P0, float)

    def predict(self, Q: np.ndarray, *inputs) -> np.ndarray:
        """Advance one step with process noise covariance ``Q`` (n, n); returns Φ."""
        z_next, Phi = self._step(self.z, *inputs)
        z_next = z_next.ravel()
        if not (np.all(np.isfinite(z_next)) and np.all(np.isfinite(Phi))):
            return Phi  # a step the model cannot take teaches nothing; keep the estimate
        self.z = self.project(z_next)
        self.P = Phi @ self.P @ Phi.T + Q
        return Phi

    def update(self, y: np.ndarray, R: np.ndarray,
               frozen: np.ndarray | None = None) -> np.ndarray:
        """Correct with the measurement ``y`` (m,) of noise covariance ``R`` (m, m); returns
        the innovation y − H z (before the correction). A non-finite ``y`` is ignored.

        ``frozen`` (n,) bool: states the measurement does not correct (their gain rows are
        zero: the Schmidt–Kalman "consider" filter, which keeps their covariance honest
        instead of learning them; Joseph's form is right for any gain)."""
        y = np.asarray(y, float)
        innovation = y - self.H @ self.z
        if not np.all(np.isfinite(innovation)):
            return innovation
        H, P = self.H, self.P
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T  # P Hᵀ S⁻¹ (S and P symmetric)
        if frozen is not None:
            K[frozen] = 0.0
        self.z = self.project(self.z + K @ innovation)
        IKH = self._I - K @ H
        self.P = IKH @ P @ IKH.T + K @ R @ K.T
        return innovation

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of every state (n,)."""
        return np.sqrt(np.maximum(np.diag(self.P), 0.0))
