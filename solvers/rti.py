"""Real-time iteration (RTI): one Gauss-Newton SQP step per control step, QPs by HPIPM or ProxQP.

Per control step (the two phases, also callable on their own):
  ``prepare(P)``   shift the last plan (X̄, Ū, S̄), linearize over the horizon (one mapped
                   casadi call), build every QP matrix that does not depend on x0; timed.
  ``feedback(x0)`` set dx_0 = x0 - x̄_0, solve the QP warm started from the previous duals
                   (primal guess: zero step, the current slacks), apply the full step; timed.

``solve(x0, P, guess)`` (the :class:`~hneuro.solvers.protocol.OcpSolver` interface) adds the
closed-loop policy: after ``reset`` it initializes the plan from ``guess`` with ``init_sqp_iters``
full SQP iterations; after a failed QP it re-initializes from ``guess`` with ``restart_sqp_iters``;
otherwise it reuses a ``prepare`` done in advance for the same P (or prepares now) and runs the
feedback. A step, of the initialization's or of the loop's, whose plan the next preparation cannot
linearize finitely is halved there until it can (:data:`MAX_STEP_HALVINGS`; checked on the
linearization that preparation computes anyway: a normal step pays a finiteness scan, 54 µs on
the leg at N = 20).
One QP step per control step, always: extra unshifted SQP iterations after the measurement
where the new plan violated its own rows (RTI correction iterations) were tried and removed — on
the mismatch campaigns their converged plans collided more often than plain RTI's
(experiments/safety_forms/notes.md).

QP: min sum 0.5||r_k + Jx dx_k + Ju du_k||^2 + 0.5||rN + JN dx_N||^2 + w sum s
        + 0.5*regularization*||(dx, du, s)||^2
    s.t. linearized dynamics, linearized path rows (with the same L1 slacks as Ipopt),
    u box, s >= 0. At a fixed point of unshifted iterations (dx = du = 0) this is a KKT point
    of the NLP, so iterating RTI on a fixed problem reaches the Ipopt optimum.

Backends (``backend=``):
  "hpipm"      the multiple-shooting QP, solved by HPIPM (interior point, Riccati recursion over
               the stages; casadi's ``conic`` plugin): O(N) per QP. The default.
  "condensed"  states eliminated, scaled, ProxQP dense: O(N^2) condensing and a dense QP of
               N(nu+ns) variables; fastest for short horizons and tiny models.
  "sparse"     the multiple-shooting QP for ProxQP's sparse backend.
On the leg (``hneuro bench``, example subject, robust-relaxed, median per step, N = 10 / 20 /
40 / 80): hpipm 6.4 / 9.3 / 19.1 / 39.8 ms, condensed 5.5 / 16.1 / 63.6 / 521 ms (docs/
speed.md); sparse needed hundreds of ProxQP iterations from N = 40 and failed. On the Van der
Pol toy (``python -m hneuro.solvers.toybench``, no path constraint) the condensed QP solved in
0.05-0.18 ms at N = 10-40 against sparse's 0.16-1.33 ms.
A step whose QP fails is a failed step (the plan kept, the next solve restarts from its
guess); a second backend solving the same QP again was tried and removed: not time-bounded, a
cold ProxQP ran its iteration caps for 20-49 s on QPs HPIPM had failed
(experiments/safety_forms/notes.md).
Known limitation of ProxQP: with soft path constraints (L1 slacks) in CLOSED loop it often
needs thousands of iterations / hits max_iter, worst for the unscaled sparse backend; such
steps are reported as failures (plan kept). Fixed-problem iteration converges.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import casadi as cs
import numpy as np
import numpy.typing as npt

from .description import FloatArray, Guess, OcpDescription
from .linearization import Linearization, Linearizer
from .qp_common import SOLVED, QpOutcome, QpSettings, ReusableQp
from .qp_condensed import CondensedQp
from .qp_hpipm import HpipmQp
from .qp_sparse import SparseQp
from .result import OcpSolution, SolveStats
from .transcription import Transcription, shift_trajectory

#: The QP backends by name (the module docstring compares them).
BACKENDS: dict[str, type[ReusableQp]] = {
    "condensed": CondensedQp, "sparse": SparseQp, "hpipm": HpipmQp}
DEFAULT_BACKEND = "hpipm"
# The first solve, and the solve after a failed QP, start from the caller's guess: a plan whose
# QP failed is a poor linearization point, and shifting it again failed again and again on the
# leg model (56 of 60 steps in one campaign trial, which then collided). The first solve runs 10
# full SQP iterations; a restart only 1, since 10 QPs that keep failing cost seconds.
DEFAULT_INIT_SQP_ITERS = 10
DEFAULT_RESTART_SQP_ITERS = 1
# A full SQP step from a poor first plan can land where the model itself is not finite (the leg:
# knee 97°, ankle 99°, 26 rad/s, where the passive moments overflow): every later QP then fails
# on non-finite data, and each restart takes the same step again. Such a step is halved, up to
# this many times, until the plan's linearization is finite. Without it, swings of the leg's
# safety-forms campaigns failed 11-13 steps that way and collided by 13 to 28 mm, and a plan
# stepped to 477° made 50 steps fail in a row; with the halving they cleared, with at most one
# failed step (the project's experiments/forms_hpipm).
MAX_STEP_HALVINGS = 5


def _finite(lin: Linearization) -> bool:
    """Whether every array of a linearization is finite (a QP can be built from it)."""
    return all(np.all(np.isfinite(getattr(lin, f.name))) for f in dataclasses.fields(lin))


class RtiSolver:
    """RTI controller for an :class:`OcpDescription`.

    Closed loop through the solver interface (the policy is in the module docstring)::

        rti.reset()
        while True:
            sol = rti.solve(x0, P, guess)         # sol.U[0] is applied
            rti.prepare(P_next)                   # while the plant moves

    or with the raw phases (no restart policy)::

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
        init_sqp_iters: int = DEFAULT_INIT_SQP_ITERS,
        restart_sqp_iters: int = DEFAULT_RESTART_SQP_ITERS,
    ) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {tuple(BACKENDS)}, got {backend!r}")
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
        self.qp: ReusableQp = BACKENDS[backend](self.tr, settings, regularization)
        # since construction: plans whose last SQP step the next preparation halved or undid
        # (the model overflowed at them), and the halvings (1/2 of what was left) that took
        self.halved_steps = self.step_halvings = 0
        self.init_sqp_iters = int(init_sqp_iters)
        self.restart_sqp_iters = int(restart_sqp_iters)
        self.qp_result_hook: Callable[[QpOutcome], QpOutcome] | None = None
        self.X: FloatArray | None = None  # current plan (N+1, nx)
        self.U: FloatArray | None = None  # (N, nu)
        self.S: FloatArray | None = None  # (N, n_soft)
        self.P: FloatArray | None = None  # parameters of the last preparation (N, np)
        self._needs_shift = False
        self._prepared = False
        self._prepared_P: FloatArray | None = None  # a copy: callers may pass views they mutate
        self._prep_time = 0.0
        self._restart = False  # the last solve's QP failed: the next solve starts from its guess
        self.shift_guard_used = False
        # the plan before the last feedback's step, until the next preparation has checked it
        self._stepped_from: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self._step_undone = False  # the last preparation went back to the plan before the step

    @property
    def integrator(self) -> cs.Function:
        """RK4 interval map (x, u, p) -> (x_end, X_sub) the plan follows."""
        return self.tr.F

    def counters(self) -> dict[str, int]:
        """Event counts since construction: ``halved_steps``, plans whose last SQP step the
        next preparation halved or undid."""
        return {"halved_steps": self.halved_steps}

    def reset(self) -> None:
        """Forget the plan, the QP warm start and any pending preparation or restart."""
        self.X = self.U = self.S = self.P = None
        self._needs_shift = self._prepared = self._restart = False
        self._prepared_P = None
        self._stepped_from = None
        self.shift_guard_used = False
        self.qp.reset()

    def _plan(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        if self.X is None or self.U is None or self.S is None:
            raise RuntimeError("RtiSolver has no plan: call solve or initialize first")
        return self.X, self.U, self.S

    # ---- trajectory handling -----------------------------------------------------------
    def initialize(
        self,
        x0: npt.ArrayLike,
        P: npt.ArrayLike,
        guess: Guess | None = None,
        sqp_iters: int = 0,
    ) -> OcpSolution | None:
        """Set the first plan from ``guess=(X, U)`` (or a rollout with u = clip(0)), then run
        ``sqp_iters`` full unshifted SQP iterations, each step halved where the model cannot
        take it (:meth:`prepare`); the plan is left prepared for P. Returns the last
        iteration's solution."""
        d = self.desc
        x, Pc = d.check_x0(x0), d.check_P(P)
        X, U = self.tr.first_plan(x, Pc, guess)
        self.X, self.U, self.P = X, U, Pc
        self.S = self.tr.min_slacks(X, U, Pc)
        self.qp.reset()  # a new problem: nothing of earlier ones may shape this one's solves
        self._needs_shift = self._prepared = self._restart = False
        self._stepped_from = None
        sol = None
        self.prepare(Pc, shift=False)
        for _ in range(sqp_iters):
            sol = self.feedback(x)
            # this preparation halves the step just taken if its plan cannot be linearized
            self.prepare(Pc, shift=False)
            if not sol.success or self._step_undone:
                break  # the same QP again, or no part of the step the model can take
        self._needs_shift = False  # the plan is for the current time: do not shift next
        return sol

    def _shift(self, P: FloatArray) -> None:
        self._shift_plan(P)
        self.qp.shift_duals()

    def _shift_plan(self, P: FloatArray) -> None:
        X, U, S = self._plan()
        x_app = self.tr.integrate(X[-1], U[-1], P[-1])
        self.X, self.U, self.S, self.shift_guard_used = shift_trajectory(X, U, S, x_app)

    def _halve_last_step(self, lin: Linearization,
                         stepped: tuple[FloatArray, FloatArray, FloatArray],
                         P: FloatArray, shifted: bool) -> Linearization:
        """``lin``, the linearization of the prepared plan, if it is finite or no feedback step
        led to that plan. Otherwise the last feedback's full step went where the model
        overflows: take 1/2, 1/4, … of it (:data:`MAX_STEP_HALVINGS`), and finally none of it,
        shifted as the plan was, until the linearization is finite. Returns the last
        linearization tried (the QP then fails on it if none was finite)."""
        self._step_undone = False
        if self._stepped_from is None or _finite(lin):
            return lin
        before = self._stepped_from
        self.halved_steps += 1
        for i in range(1, MAX_STEP_HALVINGS + 2):
            a = 0.5**i if i <= MAX_STEP_HALVINGS else 0.0
            self.X, self.U, self.S = (b + a * (n - b) for b, n in zip(before, stepped,
                                                                       strict=True))
            self.X[0] = stepped[0][0]  # the measured state the step was taken from
            if shifted:
                self._shift_plan(P)
            self.step_halvings += int(a > 0.0)
            self._step_undone = a == 0.0
            X, U, _ = self._plan()
            lin = self.lin(X, U, P)
            if _finite(lin):
                break
        return lin

    # ---- RTI phases -----------------------------------------------------------------------
    def prepare(self, P: npt.ArrayLike, shift: bool | None = None) -> float:
        """Preparation phase for parameters P (N, np); returns its wall time [s].

        ``shift=None`` shifts iff a feedback happened since the last initialize or preparation
        (``shift=False`` iterates on a fixed problem). Without a plan (after ``reset``), or when
        the next :meth:`solve` restarts from its guess, there is nothing to prepare: 0.0.
        """
        if self.X is None or self._restart:
            return 0.0
        t0 = time.perf_counter()
        Pc = self.desc.check_P(P)
        self.shift_guard_used = False
        shifted = bool(self._needs_shift if shift is None else shift)
        stepped = self._plan()
        if shifted:
            self._shift(Pc)
        # The plan now belongs to this preparation; only a feedback makes it one step old (a
        # second prepare before the feedback, for other P, must not shift it again).
        self._needs_shift = False
        self.P = Pc
        X, U, _ = self._plan()
        lin = self._halve_last_step(self.lin(X, U, Pc), stepped, Pc, shifted)
        self._stepped_from = None
        _, U, S = self._plan()
        self.qp.prepare(lin, U, S)
        self._prepared = True
        self._prepared_P = Pc.copy()
        self._prep_time = time.perf_counter() - t0
        return self._prep_time

    def feedback(self, x0: npt.ArrayLike) -> OcpSolution:
        """Feedback phase: solve the QP for the measured x0 (nx,) and apply the full step.

        On a QP failure (status not solved or non-finite result) the plan is left unchanged
        and returned with ``stats.success=False``.
        """
        if not self._prepared:
            raise RuntimeError("RtiSolver.prepare must be called before feedback")
        d = self.desc
        t0 = time.perf_counter()
        x = d.check_x0(x0)
        Xp, Up, _ = self._plan()
        dx0 = x - Xp[0]
        qp = self.qp
        out = self._raw(qp.solve(dx0))
        ok = out.ok
        status = out.status if ok or out.status not in SOLVED else "non-finite QP result"
        if ok:
            st = qp.step(out, dx0)
            X = Xp + st.dX
            U = np.clip(Up + st.dU, d.u_lb, d.u_ub)  # remove QP-tolerance bound violations
            S = np.maximum(st.S, 0.0)
            ok = all(np.all(np.isfinite(a)) for a in (X, U, S))
            status = status if ok else "non-finite step"
            if ok:
                X[0] = x  # dx_0 = x0 - x̄_0 holds up to QP tolerance; make it exact
                self._stepped_from = self._plan()
                self.X, self.U, self.S = X, U, S
                qp.accept(out)
        fb_time = time.perf_counter() - t0
        self._prepared = False
        self._needs_shift = True
        stats = SolveStats(
            status=status,
            success=ok,
            iterations=out.iterations,
            preparation_time_s=self._prep_time,
            feedback_time_s=fb_time,
            qp_iterations=out.iterations,
            extra={"qp_solve_time_s": out.solve_time_s, "shift_guard_used": self.shift_guard_used},
        )
        Xs, Us, Ss = (a.copy() for a in self._plan())
        Ps = self.P
        assert Ps is not None  # set by every preparation, and feedback needs one
        return OcpSolution(Xs, Us, Ss, stats, lambda: self.tr.total_cost(Xs, Us, Ss, Ps))

    def _raw(self, out: QpOutcome) -> QpOutcome:
        return out if self.qp_result_hook is None else self.qp_result_hook(out)

    def step(self, x0: npt.ArrayLike, P: npt.ArrayLike) -> OcpSolution:
        """prepare(P) followed by feedback(x0) (when preparation cannot be done in advance)."""
        self.prepare(P)
        return self.feedback(x0)

    # ---- the solver interface ------------------------------------------------------------
    def start(self, x0: npt.ArrayLike, P: npt.ArrayLike, guess: Guess | None = None) -> float:
        """The first plan before the state is measured: :meth:`initialize` from ``guess`` for
        the expected x0 with ``init_sqp_iters`` SQP iterations, left prepared for P, so that
        the first :meth:`solve` for P is a feedback only. Returns its wall time [s]."""
        t0 = time.perf_counter()
        self.initialize(x0, P, guess=guess, sqp_iters=self.init_sqp_iters)
        return time.perf_counter() - t0

    def solve(self, x0: npt.ArrayLike, P: npt.ArrayLike, guess: Guess | None = None) -> OcpSolution:
        """One closed-loop step for the measured x0 (nx,) and parameters P (N, np).

        After :meth:`reset` or a failed QP the plan is (re-)initialized from ``guess`` (a
        rollout if None) with ``init_sqp_iters`` / ``restart_sqp_iters`` SQP iterations, whose
        time counts as preparation; otherwise ``guess`` is ignored and a preparation done in
        advance for equal P is reused. ``stats.preparation_time_s`` is that preparation's time;
        ``stats.extra["prepared_in_advance"]`` says whether one was reused (False: the
        preparation ran here, after the measurement).
        """
        t0 = time.perf_counter()
        Pc = self.desc.check_P(P)
        in_advance = False
        if self.X is None or self._restart:
            iters = self.restart_sqp_iters if self._restart else self.init_sqp_iters
            self.initialize(x0, Pc, guess=guess, sqp_iters=iters)  # leaves the plan prepared
            prep = time.perf_counter() - t0
        elif self._prepared and self._prepared_P is not None and np.array_equal(
                self._prepared_P, Pc):
            prep, in_advance = self._prep_time, True
        else:
            prep = self.prepare(Pc)
        self._prep_time = prep
        sol = self.feedback(x0)
        self._restart = not sol.success
        sol.stats.extra["prepared_in_advance"] = in_advance
        return sol
