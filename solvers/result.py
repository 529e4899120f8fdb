"""Solution and statistics containers returned by every solver in this package."""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .description import FloatArray

#: A slack larger than this [constraint units] counts as "active" (constraint softened).
ACTIVE_SLACK_TOL = 1e-7


@dataclass
class SolveStats:
    """Outcome of one solve / control step, filled the same way by every solver.

    status: solver status string (Ipopt ``return_status`` or ProxQP status name).
    success: True only if the solver converged AND the returned arrays are finite.
    iterations: Ipopt iterations, or QP iterations of the RTI feedback step.
    preparation_time_s: wall time [s] of the work that needed no measured state (RTI:
        linearization and QP build, whether done in advance by ``prepare`` or inside ``solve``,
        plus any re-initialization; Ipopt: 0).
    feedback_time_s: wall time [s] of the work after the state was known (RTI: the QP and its
        step; Ipopt: the whole ``solve`` call).
    qp_iterations: ProxQP iterations (None for Ipopt).
    extra: solver-specific details (e.g. ``warm_started``, ``qp_solve_time_s``).
    """

    status: str
    success: bool
    iterations: int
    preparation_time_s: float
    feedback_time_s: float
    qp_iterations: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def solve_time_s(self) -> float:
        """The solver's work for this step [s]: preparation + feedback."""
        return self.preparation_time_s + self.feedback_time_s


@dataclass
class OcpSolution:
    """Trajectory returned by a solver; rows are time.

    X (N+1, nx) states, U (N, nu) inputs (inside the u bounds exactly),
    slacks (N, n_soft) soft-constraint slacks >= 0, cost = total cost at (X, U, slacks).
    The cost is evaluated on first access only: it walks the integrator again (0.6 ms on the
    leg model at N = 20) and the control loop never needs it.
    """

    X: FloatArray
    U: FloatArray
    slacks: FloatArray
    stats: SolveStats
    cost_of: Callable[[], float] = field(repr=False)

    @functools.cached_property
    def cost(self) -> float:
        """Total cost at (X, U, slacks)."""
        return float(self.cost_of())

    @property
    def success(self) -> bool:
        return self.stats.success

    @property
    def active_slacks(self) -> bool:
        """True if any soft constraint had to be relaxed (slack > ACTIVE_SLACK_TOL)."""
        return bool(self.slacks.size and np.max(self.slacks) > ACTIVE_SLACK_TOL)

    @property
    def u0(self) -> FloatArray:
        """First input (nu,) -- the one to apply in MPC."""
        u: FloatArray = self.U[0]
        return u
