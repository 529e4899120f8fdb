"""Solution and statistics containers returned by every solver in this package."""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

#: A slack larger than this [constraint units] counts as "active" (constraint softened).
ACTIVE_SLACK_TOL = 1e-7


@dataclass
class SolveStats:
    """Outcome of one solve / control step.

    status: solver status string (Ipopt ``return_status`` or ProxQP status name).
    success: True only if the solver converged AND the returned arrays are finite.
    iterations: Ipopt iterations, or QP iterations of the RTI feedback step.
    wall_time_s: wall time of the call [s] (RTI: feedback time).
    preparation_time_s / feedback_time_s: RTI phase timings [s] (None for Ipopt).
    qp_iterations: ProxQP iterations (None for Ipopt).
    """

    status: str
    success: bool
    iterations: int
    wall_time_s: float
    preparation_time_s: float | None = None
    feedback_time_s: float | None = None
    qp_iterations: int | None = None
    extra: dict = field(default_factory=dict)


@dataclass
class OcpSolution:
    """Trajectory returned by a solver; rows are time.

    X (N+1, nx) states, U (N, nu) inputs (inside the u bounds exactly),
    slacks (N, n_soft) soft-constraint slacks >= 0, cost = total cost at (X, U, slacks).
    The cost is evaluated on first access only: it walks the integrator again (0.6 ms on the
    leg model at N = 20) and the control loop never needs it.
    """

    X: np.ndarray
    U: np.ndarray
    slacks: np.ndarray
    stats: SolveStats
    cost_of: Callable[[], float] = field(repr=False)

    @functools.cached_property
    def cost(self) -> float:
        return float(self.cost_of())

    @property
    def success(self) -> bool:
        return self.stats.success

    @property
    def active_slacks(self) -> bool:
        """True if any soft constraint had to be relaxed (slack > ACTIVE_SLACK_TOL)."""
        return bool(self.slacks.size and np.max(self.slacks) > ACTIVE_SLACK_TOL)

    @property
    def u0(self) -> np.ndarray:
        """First input (nu,) -- the one to apply in MPC."""
        return self.U[0]
