"""Margins from what the estimator does not know: the barriers backed off along the plan.

Zero-order robust optimization (zoRO: Zanelli, Frey, Messerer, Diehl, "Zero-order robust
nonlinear model predictive control with ellipsoidal uncertainty sets", IFAC NMPC 2021; acados's
``zoro``) with a constant-parameter uncertainty: after each solve, the estimator's covariance
Σ₀ of z = [s, ϑ] (:mod:`hneuro.control.ekf`) is carried along the plan by the filter's own
transition Jacobians, Σⱼ₊₁ = Φⱼ Σⱼ Φⱼᵀ (ϑ constant: what the parameters leave unknown grows
with the plan's length), and each barrier of the next plan is tightened by κ of its standard
deviation there. The filter's process noise is left out: it stands for model error between two
measurements, and carried open loop over a 0.4 s plan (no re-planning) its 10 rad/s² grew
the toe's σ to ~0.2 m, a disc no swing could clear; the MPC re-plans every step, so what
matters along a plan is what stays unknown, the parameters and the present state.

- obstacle: the disc the OCP avoids grows by κ σₙ,ⱼ √λ_max(P_shape), σₙ² = nᵀ J Σ_qq Jᵀ n the
  toe's variance along the barrier's normal n (J the toe Jacobian at the planned q). For a
  disc, h₁ = ‖d‖² − ρ² backed off by κ√(∇hᵀ Σ ∇h) = 2κ‖d‖σₙ is (ρ + κσₙ)² − ρ² on the
  boundary, to first order;
- fatigue: the rows act on μ̂ − κσ_μ,ⱼ, i.e. on the floor μ₀ + κσ_μ,ⱼ.

The OCP keeps its structure: both margins are per-interval parameters (the disc's radius and
μ₀), set for the next step's horizon like the observer's bias, so the QP is not touched. The
tightening uses the plan of this step: interval i of the next horizon spans this plan's nodes
i + 1 and i + 2 and takes the larger σ of the two. κ = 0 is the paper's barrier, unchanged.
"""

from __future__ import annotations

import numpy as np

from hneuro.control.ekf import NZ, PersonEstimator
from hneuro.io.names import ANKLE_MUSCLES
from hneuro.model.layout import MU, MUSCLE, Q
from hneuro.model.obstacle import ObstacleShape
from hneuro.model.system import Neuroprosthesis
from hneuro.solvers.buffered import BufferedFunction

_MU_ROWS = [MU.start + MUSCLE[m] for m in ANKLE_MUSCLES]


class Margins:
    """The back-offs of one loop (built once); :meth:`of_plan` after each solve."""

    def __init__(self, system: Neuroprosthesis, estimator: PersonEstimator, N: int):
        self.estimator, self.N = estimator, int(N)
        leg = system.leg.casadi()
        # Called through numpy buffers (the same values as the ordinary calls): converting the
        # 20 sparse Jacobians' DM to numpy took as long as evaluating them (1.2 of 2.45 ms per
        # step at N = 20: experiments/tail_speed).
        self._fk = BufferedFunction(leg["fk"].map(self.N + 1))
        self._J = BufferedFunction(leg["J"].map(self.N + 1))
        # the filter's Jacobians along a plan
        self._Phi = BufferedFunction(estimator.step.map(self.N))

    def propagate(self, X: np.ndarray, U: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Σⱼ (N + 1, NZ, NZ) at the plan's nodes: X (N + 1, NS), U (N, ≥ NA), P (N, np)."""
        est = self.estimator
        U = U[:, :est.system.u_min.size]  # robust-relaxed's ω do not move the leg
        Phi = est.transitions(self._Phi, est.plan_states(X, U), U, P)
        Sigma = np.empty((len(X), NZ, NZ))
        Sigma[0] = est.P
        for j, F in enumerate(Phi):
            Sigma[j + 1] = F @ Sigma[j] @ F.T
        return Sigma

    def of_plan(self, X: np.ndarray, U: np.ndarray, P: np.ndarray, kappa: float,
                obstacle: ObstacleShape | None) -> tuple[np.ndarray, np.ndarray] | None:
        """(radius back-off (N,) [m], floor back-off (N, 2) [-] for pf, df): the next step's
        intervals, from this step's plan X, U with its parameter rows P. None when the plan
        leaves the model's range (a non-finite Jacobian): the caller keeps the margins it has,
        rather than setting NaN into the OCP or dropping them."""
        with np.errstate(invalid="ignore", over="ignore"):
            Sigma = self.propagate(X, U, P)
        if not np.all(np.isfinite(Sigma)):
            return None
        sig_mu = np.sqrt(np.maximum(Sigma[:, _MU_ROWS, _MU_ROWS], 0.0))  # (N+1, 2)
        sig_toe = np.zeros(len(X))
        if obstacle is not None:
            Xq = X[:, Q].T
            z = self._fk(Xq)[0].T  # (N+1, 2)
            J = self._J(Xq)[0].reshape(2, len(X), 3).transpose(1, 0, 2)
            S = obstacle.shape_matrix()
            g = (z - obstacle.center_array) @ S.T
            n = g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
            Jn = np.einsum("ni,nij->nj", n, J)  # (N+1, 3): nᵀJ
            Sqq = Sigma[:, Q, Q]
            var = np.einsum("ni,nij,nj->n", Jn, Sqq, Jn)
            sig_toe = np.sqrt(np.maximum(var, 0.0)) * np.sqrt(np.linalg.eigvalsh(S)[-1])
        nodes = np.arange(self.N)
        first, second = np.minimum(nodes + 1, self.N), np.minimum(nodes + 2, self.N)
        radius = kappa * np.maximum(sig_toe[first], sig_toe[second])
        floor = kappa * np.maximum(sig_mu[first], sig_mu[second])
        return radius, floor

