"""Real-time iteration (RTI): one Gauss-Newton SQP step per control step, QPs by ProxQP.

Per control step:
  ``prepare(P)``   shift the last plan (X̄, Ū, S̄), linearize over the horizon (one mapped
                   casadi call), build every QP matrix that does not depend on x0; timed.
  ``feedback(x0)`` set dx_0 = x0 - x̄_0, solve the QP warm started from the previous duals
                   (primal guess: zero step, the current slacks), apply the full step; timed.

QP: min sum 0.5||r_k + Jx dx_k + Ju du_k||^2 + 0.5||rN + JN dx_N||^2 + w sum s
        + 0.5*regularization*||(dx, du, s)||^2
    s.t. linearized dynamics, linearized path rows (with the same L1 slacks as Ipopt),
    u box, s >= 0. At a fixed point of unshifted iterations (dx = du = 0) this is a KKT point
    of the NLP, so iterating RTI on a fixed problem reaches the Ipopt optimum.

Backends (``backend=``): "sparse" (ProxQP sparse, multiple-shooting QP) or "condensed"
(states eliminated, scaled, ProxQP dense). Measured with ``python -m hneuro.solvers.toybench``
(Van der Pol toy, no path constraint, 30 closed-loop steps, warm start, 2 cores, medians):
  per-QP solve  N=10: sparse 0.16 ms, condensed 0.05 ms;  N=20: 0.40 vs 0.09 ms;
                N=40: 1.33 vs 0.18 ms  (feedback incl. step: 0.23/0.13, 0.49/0.17, 1.47/0.28 ms)
  preparation 0.4-0.8 ms for both.  -> default "condensed".
Known limitation: with soft path constraints (L1 slacks, weight 1e6) in CLOSED loop, ProxQP
often needs thousands of iterations / hits max_iter, worst for the unscaled sparse backend;
such steps are reported as failures (plan kept). Fixed-problem iteration converges.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from hneuro.solvers.description import OcpDescription
from hneuro.solvers.linearization import Linearizer
from hneuro.solvers.qp_common import QpOutcome, QpSettings
from hneuro.solvers.qp_condensed import CondensedQp
from hneuro.solvers.qp_sparse import SparseQp
from hneuro.solvers.result import OcpSolution, SolveStats
from hneuro.solvers.transcription import Transcription, shift_trajectory

DEFAULT_BACKEND = "condensed"


class RtiSolver:
    """RTI controller for an :class:`OcpDescription`.

    Typical loop::

        rti.initialize(x0, P, sqp_iters=5)        # or guess=(X, U) e.g. from Ipopt
        while True:
            rti.prepare(P)                        # before the measurement arrives
            sol = rti.feedback(x0)                # sol.U[0] is applied

    ``qp_result_hook`` (callable QpOutcome -> QpOutcome, or None) is applied to every raw QP
    result before it is checked; tests use it to inject failures.
    """

    def __init__(
        self,
        desc: OcpDescription,
        *,
        backend: str = DEFAULT_BACKEND,
        regularization: float = 1e-8,
        qp_eps_abs: float = 1e-6,
        qp_max_iter: int = 10000,
        qp_max_iter_in: int = 1500,
        warm_start: bool = True,
        update_preconditioner: bool | None = None,
        compiled: bool = True,
    ) -> None:
        if backend not in ("sparse", "condensed"):
            raise ValueError(f"backend must be 'sparse' or 'condensed', got {backend!r}")
        self.desc = desc
        self.backend = backend
        self.tr = Transcription(desc)
        self.lin = Linearizer(self.tr, compiled=compiled)
        if update_preconditioner is None:
            # The condensed QP is scaled by us; re-equilibrating it every step cost 3 ms of the
            # leg model's 5 ms preparation at N = 20 for no change in iterations.
            update_preconditioner = backend == "sparse"
        settings = QpSettings(
            eps_abs=qp_eps_abs,
            max_iter=qp_max_iter,
            max_iter_in=qp_max_iter_in,
            warm_start=warm_start,
            update_preconditioner=update_preconditioner,
        )
        qp_cls = SparseQp if backend == "sparse" else CondensedQp
        self.qp = qp_cls(self.tr, settings, regularization)
        self.qp_result_hook: Callable[[QpOutcome], QpOutcome] | None = None
        self.X: np.ndarray | None = None  # current plan (N+1, nx)
        self.U: np.ndarray | None = None  # (N, nu)
        self.S: np.ndarray | None = None  # (N, n_soft)
        self.P: np.ndarray | None = None
        self._needs_shift = False
        self._prepared = False
        self._prep_time = 0.0
        self.shift_guard_used = False

    # ---- trajectory handling -----------------------------------------------------------
    def initialize(
        self,
        x0,
        P,
        guess: tuple[np.ndarray, np.ndarray] | None = None,
        sqp_iters: int = 0,
    ) -> OcpSolution | None:
        """Set the first plan from ``guess=(X, U)`` (or a rollout with u = clip(0)), then run
        ``sqp_iters`` full unshifted SQP iterations. Returns the last iteration's solution."""
        d = self.desc
        x0, P = d.check_x0(x0), d.check_P(P)
        if guess is not None:
            X, U = d.check_guess(guess)
        else:
            U = np.tile(np.clip(np.zeros(d.nu), d.u_lb, d.u_ub), (d.N, 1))
            X = np.empty((d.N + 1, d.nx))
            X[0] = x0
            for k in range(d.N):
                X[k + 1] = self.tr.integrate(X[k], U[k], P[k])
            if not np.all(np.isfinite(X)):  # unstable open loop: constant-state guess
                X = np.tile(x0, (d.N + 1, 1))
        self.X, self.U, self.P = X, U, P
        self.S = self.tr.min_slacks(X, U, P)
        self.qp.reset()  # a new problem: nothing of earlier ones may shape this one's solves
        self._needs_shift = False
        sol = None
        for _ in range(sqp_iters):
            self.prepare(P, shift=False)
            sol = self.feedback(x0)
            if not sol.success:  # the plan is unchanged: the next iteration is the same QP
                break
        self._needs_shift = False  # the plan is for the current time: do not shift next
        return sol

    def _shift(self, P: np.ndarray) -> None:
        x_app = self.tr.integrate(self.X[-1], self.U[-1], P[-1])
        self.X, self.U, self.S, self.shift_guard_used = shift_trajectory(
            self.X, self.U, self.S, x_app
        )
        self.qp.shift_duals()

    # ---- RTI phases -----------------------------------------------------------------------
    def prepare(self, P, shift: bool | None = None) -> float:
        """Preparation phase; ``shift=None`` shifts iff a feedback happened since the last
        initialize (``shift=False`` iterates on a fixed problem). Returns its wall time [s]."""
        if self.X is None:
            raise RuntimeError("RtiSolver.initialize must be called before prepare")
        t0 = time.perf_counter()
        P = self.desc.check_P(P)
        self.shift_guard_used = False
        if self._needs_shift if shift is None else shift:
            self._shift(P)
        self.P = P
        lin = self.lin(self.X, self.U, P)
        self.qp.prepare(lin, self.U, self.S)
        self._prepared = True
        self._prep_time = time.perf_counter() - t0
        return self._prep_time

    def feedback(self, x0) -> OcpSolution:
        """Feedback phase: solve the QP for the measured x0 (nx,) and apply the full step.

        On a QP failure (status not solved or non-finite result) the plan is left unchanged
        and returned with ``stats.success=False``.
        """
        if not self._prepared:
            raise RuntimeError("RtiSolver.prepare must be called before feedback")
        d = self.desc
        t0 = time.perf_counter()
        x0 = d.check_x0(x0)
        dx0 = x0 - self.X[0]
        out = self.qp.solve(dx0)
        if self.qp_result_hook is not None:
            out = self.qp_result_hook(out)
        ok = out.ok
        status = out.status if ok or out.status != "PROXQP_SOLVED" else "non-finite QP result"
        if ok:
            st = self.qp.step(out, dx0)
            X = self.X + st.dX
            U = np.clip(self.U + st.dU, d.u_lb, d.u_ub)  # remove QP-tolerance bound violations
            S = np.maximum(st.S, 0.0)
            ok = all(np.all(np.isfinite(a)) for a in (X, U, S))
            status = status if ok else "non-finite step"
            if ok:
                X[0] = x0  # dx_0 = x0 - x̄_0 holds up to QP tolerance; make it exact
                self.X, self.U, self.S = X, U, S
                self.qp.accept(out)
        fb_time = time.perf_counter() - t0
        self._prepared = False
        self._needs_shift = True
        stats = SolveStats(
            status=status,
            success=ok,
            iterations=out.iterations,
            wall_time_s=fb_time,
            preparation_time_s=self._prep_time,
            feedback_time_s=fb_time,
            qp_iterations=out.iterations,
            extra={"qp_solve_time_s": out.solve_time_s, "shift_guard_used": self.shift_guard_used},
        )
        X, U, S, P = self.X.copy(), self.U.copy(), self.S.copy(), self.P
        return OcpSolution(X, U, S, stats, lambda: self.tr.total_cost(X, U, S, P))

    def step(self, x0, P) -> OcpSolution:
        """prepare(P) followed by feedback(x0) (when preparation cannot be done in advance)."""
        self.prepare(P)
        return self.feedback(x0)
