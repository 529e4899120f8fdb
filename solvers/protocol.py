"""The one interface an MPC loop needs of a solver; Ipopt and RTI implement it (acados later).

Per control step k, with P_k the parameters (N, np) of the horizon starting at step k::

    solver.reset()                        # before a new problem (a new swing)
    solver.start(x0_expected, P_0, guess) # optional, before x0 is measured: the first plan
    while running:
        sol = solver.solve(x0, P_k, guess) # feedback for the measured state x0 (nx,)
        apply(sol.U[0])                    # sol.stats says how it went (success, times)
        solver.prepare(P_next)             # while the plant moves: the work that needs no x0

``guess = (X (N+1, nx), U (N, nu))`` is an initialization the solver uses only when it has
nothing better of its own: on the first solve after :meth:`~OcpSolver.reset`, and whenever its
own policy says its plan is unusable (RTI: after a failed QP). Passing it every step is cheap and
keeps the caller from knowing which solver it holds.

Statistics come back in ``sol.stats`` (:class:`~hneuro.solvers.result.SolveStats`), filled the
same way by every solver: ``preparation_time_s`` (work without the measured state, done in
advance or inside this call), ``feedback_time_s`` (work after x0 was known), ``iterations``,
``status``, ``success``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import casadi as cs
from numpy.typing import ArrayLike

from .description import Guess, OcpDescription
from .result import OcpSolution


@runtime_checkable
class OcpSolver(Protocol):
    """A solver of one :class:`OcpDescription`, used step by step in closed loop."""

    @property
    def desc(self) -> OcpDescription:
        """The problem this solver was built for."""
        ...

    @property
    def integrator(self) -> cs.Function:
        """The discretization the solver plans with: (x, u, p) -> (x_end, X_sub), the RK4 map
        of :func:`~hneuro.solvers.description.rk4_step` (a peer solving the same OCP, or a
        caller rolling out a plan, uses this one)."""
        ...

    def reset(self) -> None:
        """Forget warm starts, plans and pending preparations; the next solve uses its guess."""
        ...

    def prepare(self, P: ArrayLike) -> float:
        """Do the work for the next :meth:`solve` that needs no measured state, for parameters
        P (N, np); return its wall time [s]. A no-op (0.0) when there is nothing to prepare."""
        ...

    def start(self, x0: ArrayLike, P: ArrayLike, guess: Guess | None = None) -> float:
        """Before the first :meth:`solve` after :meth:`reset`: the work of a first plan for the
        expected initial state x0 and parameters P (step 0's), done before the state is
        measured (in a swing's stance); return its wall time [s]. A no-op (0.0) for a solver
        whose first solve cannot be prepared."""
        ...

    def counters(self) -> dict[str, int]:
        """Event counts since construction (``halved_steps``: SQP steps a preparation halved
        or undid; a solver without such events reports 0)."""
        ...

    def solve(self, x0: ArrayLike, P: ArrayLike, guess: Guess | None = None) -> OcpSolution:
        """Feedback for the measured state x0 (nx,) with parameters P (N, np); ``guess`` is
        used only when the solver has nothing better (see the module docstring)."""
        ...
