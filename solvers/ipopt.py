"""Multiple-shooting NLP of an :class:`OcpDescription` solved with Ipopt (via casadi nlpsol).

NLP variables w = [vec X (N+1)*nx, vec U N*nu, vec S N*n_soft] (row-major of the (time, dim)
arrays), parameters p = [x0 (nx), vec P (N*np)]. Constraints g = [X_0 - x0; continuity
F(x_k,u_k,p_k) - x_{k+1}; path rows (see transcription.RowMap)]. The NLP and both Ipopt
instances (cold and warm start) are built once in the constructor.

Hessian options:
* ``"exact"``: the exact Hessian of the Lagrangian, assembled from compiled per-sub-step blocks
  (:mod:`~hneuro.solvers.hessian`).
* ``"gauss-newton"``: custom ``hess_lag`` = sigma * J_r^T J_r of the stacked residuals
  (constraint curvature ignored; the slack cost is linear and contributes nothing).
  casadi's Ipopt interface expects ``hess_lag`` with inputs (x, p, lam_f, lam_g) and one output,
  the UPPER triangular part of the Hessian ("triu:hess:gamma:x:x").

Default: exact (the controller's too, scenario key ``hessian``). Both Hessians' functions are
compiled to C (``compiled=True``).
On the Van der Pol toy (``toys.van_der_pol``, N=20, n_sub=2, tol 1e-10, cold start,
``python -m hneuro.solvers.toybench``) the exact Hessian takes 10 iterations, Gauss-Newton 16,
to the same optimum (cost 22.8923116531); their times vary 2x between runs on the 2-core machine
(exact 6.5-11 ms, Gauss-Newton 9-16 ms, 2026-12-17). On the linear double integrator both take
8 iterations.

Initial guess of a solve: the shifted previous primal-dual solution (warm start) if there is one,
else the caller's ``guess=(X, U)``, else a rollout with u = clip(0). ``reset`` forgets the warm
start, so ``reset`` then ``solve(..., guess)`` starts from the guess.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as cs
import numpy as np
import numpy.typing as npt

from .codegen import codegen_enabled, compile_function
from .description import FloatArray, Guess, OcpDescription
from .hessian import exact_hessian
from .result import OcpSolution, SolveStats
from .transcription import Transcription, shift_blocks, shift_trajectory, substep_grid

DEFAULT_HESSIAN = "exact"


@dataclass(frozen=True)
class NlpParts:
    """The Functions the NLP graph calls: the RK4 sub-step (x, u, p, s) -> x⁺, the stage
    residual and the path constraint (None: the OCP has none). ``compiled``: they are compiled
    C called from an MX graph (else the description's own SX Functions, expanded into an SX
    graph)."""

    substep: cs.Function
    stage: cs.Function
    path: cs.Function | None
    compiled: bool


def nlp_parts(desc: OcpDescription, tr: Transcription, compiled: bool) -> NlpParts:
    """The sub-step, stage residual and path constraint, compiled to C with their Jacobians
    (cached on disk) when ``compiled`` and a compiler is there. The exact Hessian comes from
    compiled blocks of its own (hessian.exact_hessian), never through these calls."""
    plain = (tr.substep, desc.stage_residual, desc.path_constraint)
    if not (compiled and codegen_enabled()):
        return NlpParts(*plain, False)
    # Input 2 of each is p, the per-interval parameters (OcpDescription's signatures), never a
    # decision: no Jacobian block for it.
    parts = (compile_function(tr.substep, with_jacobian=True, parameters=(2,)),
             compile_function(plain[1].expand(), with_jacobian=True, parameters=(2,)),
             None if plain[2] is None else compile_function(plain[2].expand(),
                                                            with_jacobian=True,
                                                            parameters=(2,)))
    # compile_function hands back its argument on failure or while it compiles in the
    # background; the NLP is either all compiled (MX around C) or all SX, never mixed.
    if any(c is not None and not c.is_a("External") for c in parts):
        return NlpParts(*plain, False)
    return NlpParts(*parts, True)


@dataclass(frozen=True)
class NlpVariables:
    """The NLP's symbols (casadi MX for compiled parts, else SX; Any: the stubs have no common
    type). Decision blocks: nodes X (nx, N+1), inputs U (nu, N), slacks S (n_soft, N), lifted
    sub-step states Z (nx, N*(n_sub-1)); parameters: the measured state x0 (nx) and the
    per-interval P (np, N). ``w``, ``p``: the stacked vectors (module docstring); ``sizes``:
    the lengths of w's four blocks."""

    X: Any
    U: Any
    S: Any
    Z: Any
    x0: Any
    P: Any
    w: Any
    p: Any
    sizes: tuple[int, int, int, int]


def nlp_variables(desc: OcpDescription, sym: Callable[..., Any]) -> NlpVariables:
    """Fresh NLP symbols made by ``sym`` (cs.MX.sym or cs.SX.sym)."""
    N, nx, nu, ns, npar, nsub = desc.N, desc.nx, desc.nu, desc.n_soft, desc.np_, desc.n_sub
    X = sym("X", nx, N + 1)
    U = sym("U", nu, N)
    S = sym("S", ns, N)
    # Lifted sub-step states Z (all but the last sub-step of each interval, interval-major):
    # every RK4 sub-step becomes its own shooting interval with the input held over the
    # interval's n_sub sub-steps. Path constraints and residuals then depend on local
    # variables only, so the NLP Jacobian never differentiates through a chain of sub-steps
    # (on the 16-state leg model that cut the constraint Jacobian ~4x).
    nz = N * (nsub - 1)
    Z = sym("Z", nx, nz)
    x0 = sym("x0", nx)
    P = sym("P", npar, N)
    w = cs.vertcat(cs.vec(X), cs.vec(U), cs.vec(S), cs.vec(Z))
    p = cs.vertcat(x0, cs.vec(P))
    return NlpVariables(X, U, S, Z, x0, P, w, p, ((N + 1) * nx, N * nu, N * ns, nz * nx))


@dataclass(frozen=True)
class NlpConstraints:
    """g (symbolic, ng) with its bounds lbg ≤ g ≤ ubg (ng,)."""

    g: Any
    lbg: FloatArray
    ubg: FloatArray


def nlp_constraints(desc: OcpDescription, tr: Transcription, parts: NlpParts,
                    v: NlpVariables) -> NlpConstraints:
    """g = [X_0 − x0; sub-step continuity; path rows with their slacks] (module docstring)."""
    d, X, N, nx, nsub = desc, v.X, desc.N, desc.nx, desc.n_sub
    grid = substep_grid(X, v.U, v.Z, v.P, nsub)
    Yint = parts.substep.map(N * nsub)(grid.start, grid.u, grid.p, grid.s_start)
    g = [X[:, 0] - v.x0, cs.vec(Yint - grid.end)]
    rows = tr.rows
    lbg = [np.zeros(nx), np.zeros(N * nsub * nx)]
    ubg = [np.zeros(nx), np.zeros(N * nsub * nx)]
    ns, path = d.n_soft, parts.path
    if rows.m and path is not None:  # path rows exist only with a path constraint
        # a sub-step's start is its previous state (the node for the first sub-step)
        prev = (grid.start,) if d.path_uses_prev else ()
        Csub = path.map(N * nsub)(grid.end, grid.u, grid.p, grid.s_end, *prev)  # (nc, N*n_sub)
        C = cs.reshape(Csub, d.nc * nsub, N)  # sub-step major within each interval
        M = rows.slack_incidence(ns)
        G = C[rows.src.tolist(), :] + cs.mtimes(cs.DM(M), v.S) if ns else C[rows.src.tolist(), :]
        g.append(cs.vec(G))
        lbg.append(np.tile(rows.lo, N))
        ubg.append(np.tile(rows.hi, N))
    return NlpConstraints(cs.vertcat(*g), np.concatenate(lbg), np.concatenate(ubg))


def variable_bounds(desc: OcpDescription,
                    sizes: tuple[int, int, int, int]) -> tuple[FloatArray, FloatArray]:
    """(lbx, ubx) of w: free nodes and lifted states, the input bounds, slacks ≥ 0."""
    N, ns = desc.N, desc.n_soft
    lbx = np.concatenate([np.full(sizes[0], -np.inf), np.tile(desc.u_lb, N), np.zeros(N * ns),
                          np.full(sizes[3], -np.inf)])
    ubx = np.concatenate([np.full(sizes[0], np.inf), np.tile(desc.u_ub, N),
                          np.full(N * ns, np.inf), np.full(sizes[3], np.inf)])
    return lbx, ubx


def stacked_residuals(desc: OcpDescription, stage: cs.Function, v: NlpVariables) -> Any:
    """R = [vec of the N stage residuals; terminal residual]: the cost is ½‖R‖² + slack cost.
    The stage residual sees the next node as x_end (equal to F(x_k, u_k) when feasible)."""
    N = desc.N
    return cs.vertcat(
        cs.vec(stage.map(N)(v.X[:, :N], v.U, v.P, v.X[:, 1:])),
        desc.terminal_residual(v.X[:, N], v.P[:, N - 1]),
    )


def gauss_newton_hessian(sym: Callable[..., Any], R: Any, v: NlpVariables,
                         ng: int) -> cs.Function:
    """casadi's ``hess_lag`` (x, p, lam_f, lam_g) -> triu(σ J_Rᵀ J_R): the Gauss-Newton
    Hessian of ½‖R‖² (constraint curvature ignored, the linear slack cost has none)."""
    sigma = sym("sigma")
    lam_g = sym("lam_g", ng)
    J = cs.jacobian(R, v.w)
    H = sigma * cs.mtimes(J.T, J)
    return cs.Function("nlp_hess_l", [v.w, v.p, sigma, lam_g], [cs.triu(H)],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])


def ipopt_base_options(*, max_iter: int, max_cpu_time_s: float, tol: float, print_level: int,
                       expand: bool) -> dict[str, Any]:
    """nlpsol options both instances share (``max_cpu_time_s`` [s, CPU] per solve; ``expand``:
    the NLP is an SX graph to expand, not MX around compiled calls)."""
    return {
        "ipopt.max_iter": int(max_iter),
        "ipopt.max_cpu_time": float(max_cpu_time_s),
        "ipopt.tol": float(tol),
        "ipopt.print_level": int(print_level),
        "print_time": False,
        "show_eval_warnings": False,  # NaN at rejected trial points is Ipopt's business
        "expand": expand,
        "ipopt.sb": "yes",
    }


def cold_options(base: dict[str, Any], start_max_iter: int | None,
                 start_max_cpu_time_s: float | None) -> dict[str, Any]:
    """The cold instance's options. A cold solve has no plan to start from (a swing's first,
    computed before the swing starts, as RTI's start-up iterations are); it may get more room
    than a warm one (None: the same)."""
    cold = dict(base)
    if start_max_iter is not None:
        cold["ipopt.max_iter"] = int(start_max_iter)
    if start_max_cpu_time_s is not None:
        cold["ipopt.max_cpu_time"] = float(start_max_cpu_time_s)
    return cold


def warm_options(base: dict[str, Any]) -> dict[str, Any]:
    """The warm instance's options. Interior-point warm start: start close to the old active
    set with a small barrier parameter μ and small pushes off the bounds."""
    warm = dict(base)
    warm.update(
        {
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-6,
            "ipopt.warm_start_mult_bound_push": 1e-6,
            "ipopt.mu_init": 1e-4,
        }
    )
    return warm


class IpoptSolver:
    """Ipopt on the multiple-shooting NLP; ``solve`` warm starts from the shifted last solution.

    Implements :class:`~hneuro.solvers.protocol.OcpSolver`; ``prepare`` has nothing to do (every
    part of an Ipopt solve needs the measured state).

    ``max_iter`` and ``max_cpu_time_s`` [s, CPU] bound each solve; ``start_max_iter`` and
    ``start_max_cpu_time_s`` (None: the same) bound a cold one, which has no previous solution
    to start from.

    Attributes after a solve: ``last_primal`` (w), ``last_lam_g``, ``last_lam_x`` (Ipopt duals,
    casadi sign convention) and ``last_solution`` (:class:`OcpSolution`).
    """

    def __init__(
        self,
        desc: OcpDescription,
        *,
        hessian: str = DEFAULT_HESSIAN,
        max_iter: int = 100,
        max_cpu_time_s: float = 1e4,
        start_max_iter: int | None = None,
        start_max_cpu_time_s: float | None = None,
        tol: float = 1e-8,
        print_level: int = 0,
        warm_start: bool = True,
        ipopt_options: dict[str, Any] | None = None,
        compiled: bool = True,
    ) -> None:
        if hessian not in ("gauss-newton", "exact"):
            raise ValueError(f"hessian must be 'gauss-newton' or 'exact', got {hessian!r}")
        self.desc = d = desc
        self.tr = tr = Transcription(desc)
        self.hessian = hessian
        self.warm_start = warm_start
        # The parts build the graph in the order this constructor built it when it was one
        # body: a reordered graph could change Ipopt's iterates at rounding level.
        parts = nlp_parts(d, tr, compiled)
        self.compiled = parts.compiled
        # casadi's stubs have no common type for the MX and SX graphs: symbols are Any here.
        sym: Callable[..., Any] = cs.MX.sym if self.compiled else cs.SX.sym
        v = nlp_variables(d, sym)
        self._nw, self._np = v.w.numel(), v.p.numel()
        self._sizes = v.sizes
        cons = nlp_constraints(d, tr, parts, v)
        self._ng = cons.g.numel()
        self._lbg, self._ubg = cons.lbg, cons.ubg
        self._lbx, self._ubx = variable_bounds(d, self._sizes)
        R = stacked_residuals(d, parts.stage, v)
        f = 0.5 * cs.sumsqr(R) + d.slack_cost(v.S) if d.n_soft else 0.5 * cs.sumsqr(R)
        nlp = {"x": v.w, "p": v.p, "f": f, "g": cons.g}
        base = ipopt_base_options(max_iter=max_iter, max_cpu_time_s=max_cpu_time_s, tol=tol,
                                  print_level=print_level, expand=not self.compiled)
        if hessian == "gauss-newton":
            base["hess_lag"] = gauss_newton_hessian(sym, R, v, self._ng)
        else:
            base["hess_lag"] = exact_hessian(d, tr, compiled=self.compiled)
        base.update(ipopt_options or {})
        self._cold = cs.nlpsol("ocp_cold", "ipopt", nlp,
                               cold_options(base, start_max_iter, start_max_cpu_time_s))
        self._warm = cs.nlpsol("ocp_warm", "ipopt", nlp, warm_options(base))
        self.last_primal: FloatArray | None = None
        self.last_lam_g: FloatArray | None = None
        self.last_lam_x: FloatArray | None = None
        self.last_solution: OcpSolution | None = None
        self.shift_guard_used = False

    # ---- packing -------------------------------------------------------------------------
    def pack(self, X: FloatArray, U: FloatArray, S: FloatArray, Z: FloatArray) -> FloatArray:
        """The NLP's primal vector w of nodes X, inputs U, slacks S and lifted sub-states Z."""
        return np.concatenate([X.reshape(-1), U.reshape(-1), S.reshape(-1), Z.reshape(-1)])

    def unpack(self, w: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(X, U, S) of a primal vector (the lifted sub-states are internal)."""
        d = self.desc
        a, b, c, _ = self._sizes
        return (
            w[:a].reshape(d.N + 1, d.nx),
            w[a : a + b].reshape(d.N, d.nu),
            w[a + b : a + b + c].reshape(d.N, d.n_soft),
        )

    def substates(self, X: FloatArray, U: FloatArray, P: FloatArray) -> FloatArray:
        """Lifted sub-step states (N*(n_sub-1), nx) integrated from the nodes of (X, U)."""
        d = self.desc
        Xsub: FloatArray = self.tr._F_map(X[:-1].T, U.T, P.T)[1].full()  # (nx, N*n_sub)
        Xsub = Xsub.T.reshape(d.N, d.n_sub, d.nx)[:, : d.n_sub - 1]
        return Xsub.reshape(-1, d.nx)

    def _initial_rollout(self, x0: FloatArray, P: FloatArray) -> Guess:
        d = self.desc
        u = np.clip(np.zeros(d.nu), d.u_lb, d.u_ub)
        X = np.empty((d.N + 1, d.nx))
        X[0] = x0
        for k in range(d.N):
            X[k + 1] = self.tr.integrate(X[k], u, P[k])
        if not np.all(np.isfinite(X)):  # unstable open loop: fall back to a constant state
            X = np.tile(x0, (d.N + 1, 1))
        return X, np.tile(u, (d.N, 1))

    def _shifted_guess(
        self, x0: FloatArray, P: FloatArray, w: FloatArray, lx: FloatArray, lg: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """The last solution (w, its duals lx, lg) shifted by one interval, starting at x0."""
        d = self.desc
        X, U, S = self.unpack(w)
        x_app = self.tr.integrate(X[-1], U[-1], P[-1])
        X, U, S, self.shift_guard_used = shift_trajectory(X, U, S, x_app)
        X[0] = x0
        a, b, c, _ = self._sizes
        nx, N = d.nx, d.N
        lam_x = np.concatenate(
            [
                shift_blocks(lx[:a], N + 1),
                shift_blocks(lx[a : a + b], N),
                shift_blocks(lx[a + b : a + b + c], N),
                shift_blocks(lx[a + b + c :], N),
            ]
        )
        nd = N * d.n_sub * nx  # lifted continuity rows, interval-major
        lam_g = np.concatenate(
            [lg[:nx], shift_blocks(lg[nx : nx + nd], N), shift_blocks(lg[nx + nd :], N)]
        )
        return X, U, S, lam_x, lam_g

    # ---- the solver interface ------------------------------------------------------------
    @property
    def integrator(self) -> cs.Function:
        """RK4 interval map (x, u, p) -> (x_end, X_sub) of the NLP's dynamics."""
        return self.tr.F

    def prepare(self, P: npt.ArrayLike) -> float:
        """Nothing to do before the state is measured (the interface's preparation): 0.0 [s]."""
        return 0.0

    def start(self, x0: npt.ArrayLike, P: npt.ArrayLike, guess: Guess | None = None) -> float:
        """Nothing to prepare: Ipopt's first solve is a cold start from the guess and the
        measured state (bounded by ``start_max_iter``). 0.0 [s]."""
        return 0.0

    def solve(self, x0: npt.ArrayLike, P: npt.ArrayLike, guess: Guess | None = None) -> OcpSolution:
        """Solve the OCP from initial state x0 (nx,) with parameters P (N, np).

        Initial guess: the shifted previous primal-dual solution, else ``guess=(X (N+1,nx),
        U (N,nu))``, else a rollout with u = clip(0) (call :meth:`reset` first to start from a
        guess). Returns an :class:`OcpSolution`; on a non-finite Ipopt result the initial guess
        is returned with success=False. ``stats.feedback_time_s`` is the wall time of this call.
        """
        t_start = time.perf_counter()
        d = self.desc
        x = d.check_x0(x0)
        Pc = d.check_P(P)
        lam_x = lam_g = None
        self.shift_guard_used = False
        w_last, lx_last, lg_last = self.last_primal, self.last_lam_x, self.last_lam_g
        if self.warm_start and w_last is not None and lx_last is not None and lg_last is not None:
            X, U, S, lam_x, lam_g = self._shifted_guess(x, Pc, w_last, lx_last, lg_last)
        else:
            X, U = d.check_guess(guess) if guess is not None else self._initial_rollout(x, Pc)
            S = self.tr.min_slacks(X, U, Pc)
        w0 = self.pack(X, U, S, self.substates(X, U, Pc))
        args = dict(
            x0=w0,
            p=np.concatenate([x, Pc.reshape(-1)]),
            lbx=self._lbx,
            ubx=self._ubx,
            lbg=self._lbg,
            ubg=self._ubg,
        )
        solver = self._cold
        if lam_x is not None and lam_g is not None:
            args.update(lam_x0=lam_x, lam_g0=lam_g)
            solver = self._warm
        t0 = time.perf_counter()
        out = solver(**args)
        ipopt_time = time.perf_counter() - t0
        st = solver.stats()
        w: FloatArray = out["x"].full().reshape(-1)
        lg: FloatArray = out["lam_g"].full().reshape(-1)
        lx: FloatArray = out["lam_x"].full().reshape(-1)
        finite = bool(
            np.all(np.isfinite(w)) and np.all(np.isfinite(lg)) and np.all(np.isfinite(lx))
        )
        status = str(st.get("return_status", "unknown"))
        success = bool(st.get("success", False)) and finite
        if finite:
            self.last_primal, self.last_lam_g, self.last_lam_x = w, lg, lx
        else:
            w = w0  # never hand out NaN: return the (finite) initial guess instead
        Xs, Us, Ss = self.unpack(w)
        Us = np.clip(Us, d.u_lb, d.u_ub)  # Ipopt may relax bounds by ~1e-8
        Ss = np.maximum(Ss, 0.0)
        Xs, Us, Ss = Xs.copy(), Us.copy(), Ss.copy()
        stats = SolveStats(
            status=status,
            success=success,
            iterations=int(st.get("iter_count", -1)),
            preparation_time_s=0.0,
            feedback_time_s=time.perf_counter() - t_start,
            extra={"warm_started": solver is self._warm, "shift_guard_used": self.shift_guard_used,
                   "ipopt_time_s": ipopt_time},
        )
        sol = OcpSolution(Xs, Us, Ss, stats, lambda: self.tr.total_cost(Xs, Us, Ss, Pc))
        if finite:
            self.last_solution = sol
        return sol

    def counters(self) -> dict[str, int]:
        """Event counts since construction: Ipopt takes no halved steps."""
        return {"halved_steps": 0}

    def reset(self) -> None:
        """Forget the warm start (the next solve starts from its guess, else a rollout)."""
        self.last_primal = self.last_lam_g = self.last_lam_x = None
        self.last_solution = None
