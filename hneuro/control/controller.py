"""The MPC-ZCBF controller (do-mpc's "controller"): one description, Ipopt or RTI behind it.

The controller holds its solver only through :class:`~hneuro.solvers.protocol.OcpSolver`: each
step calls ``solver.solve(x0, P, guess)`` with the reference as the guess, and
:meth:`MpcController.prepare` calls ``solver.prepare(P_next)`` while the plant moves. Which
solver it is (and its warm-start and restart policy) is decided once, in :func:`make_solver`.

Everything expensive is built once in the constructor — the casadi functions, the solver, the
reference on the whole control grid and the per-interval parameter table — so :meth:`step` only
slices arrays, calls the solver and checks its answer. A variant (safety form, fatigue ZCBFs on
or off, γ) changes parameter columns, never the solver — except where a form needs another OCP
structure (robust-relaxed's decay multipliers ω, the nominal rows backing both new robust forms;
:data:`~hneuro.control.barriers.Structure`): that OCP and its solver are built the first time the
form is asked for (:meth:`MpcController.set_variant`, never inside a swing) and kept.

Safety of the command: whatever the solver returns, the input that leaves :meth:`step` is finite
and inside [u_min, 1]. If the solver fails or returns non-finite values, the next input of the
previous plan (clipped) is used and the failure counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hneuro.control.barriers import FormFlags, Structure, form_flags
from hneuro.control.problem import LAYOUT, N_BARRIERS, MpcProblem, build_problem
from hneuro.control.reference import Reference, ReferenceSamples
from hneuro.io.errors import ConfigError
from hneuro.io.names import SOLVERS
from hneuro.io.scenario import ControllerSettings, Scenario
from hneuro.model.layout import MU, NA, NS, A, Q, V
from hneuro.model.obstacle import ObstacleShape
from hneuro.model.system import Neuroprosthesis
from hneuro.solvers.buffered import BufferedFunction
from hneuro.solvers.description import OcpDescription
from hneuro.solvers.ipopt import IpoptSolver
from hneuro.solvers.protocol import OcpSolver
from hneuro.solvers.result import OcpSolution
from hneuro.solvers.rti import RtiSolver

# Measured on the default swing at N = 20 (warm-started steps): the monotone barrier update took
# ~31 iterations per step, the adaptive update with the probing oracle 6-15. The Gauss-Newton
# Hessian leaves a dual-infeasibility floor (~1e-2, scaled) at points whose cost and constraints
# have converged; accepting after 5 such iterations with constraints met to 1e-6 removed the
# robust run's one 100-iteration failure and cut the cold start from 71 to 20 iterations, with
# identical clearances. Kept for the exact Hessian, the default since, whose solves mostly end
# converged in 6-20 iterations.
IPOPT_OPTIONS = {"ipopt.mu_strategy": "adaptive", "ipopt.mu_oracle": "probing",
                 "ipopt.acceptable_tol": 1e-1, "ipopt.acceptable_iter": 5,
                 "ipopt.acceptable_constr_viol_tol": 1e-6}


def make_solver(name: str, desc: OcpDescription, settings: ControllerSettings, *,
                rti_init_iters: int = 10, rti_restart_iters: int = 1,
                compiled: bool = True) -> OcpSolver:
    """The solver called ``name`` (one of :data:`~hneuro.io.names.SOLVERS`) for ``desc``, set up
    as the controller uses it (``settings``: the scenario's ``[controller]`` table; RTI's QP
    solver is its ``rti_qp``)."""
    if name == "ipopt":
        return IpoptSolver(desc, hessian=settings.hessian,
                           max_iter=settings.max_iter, max_cpu_time_s=settings.max_cpu_time_s,
                           start_max_iter=settings.start_max_iter,
                           start_max_cpu_time_s=settings.start_max_cpu_time_s, tol=1e-6,
                           ipopt_options=IPOPT_OPTIONS, compiled=compiled)
    if name == "rti":
        # A real-time step must end. Converging QPs of the default swing and of campaign trials
        # took at most 16 outer and ~200 inner iterations in all; a QP that does not converge
        # ran 200 outer x 1500 inner (~17 s) with ProxQP's inner cap. 40 x 50 bounds a failing
        # QP to ~0.1 s; it is then a fallback, not a stall.
        return RtiSolver(desc, backend=settings.rti_qp, qp_max_iter=40,
                         qp_max_iter_in=50, compiled=compiled, init_sqp_iters=rti_init_iters,
                         restart_sqp_iters=rti_restart_iters)
    raise ValueError(f"solver must be one of {SOLVERS}, got {name!r}")


@dataclass
class Decision:
    """What the controller decided at one control step."""

    u: np.ndarray  # (6,) applied input, within bounds
    solution: OcpSolution | None
    fallback: bool  # the solver failed; u comes from the previous plan
    solve_time_s: float  # [s] the solver's work for this step: preparation + feedback
    preparation_time_s: float  # [s] work without the measured state (RTI; Ipopt: 0)
    feedback_time_s: float  # [s] work after the state was measured (Ipopt: the whole solve)
    iterations: int  # Ipopt iterations, or the RTI feedback's QP iterations
    status: str
    slack_active: bool


def place_obstacle(scenario: Scenario, reference: Reference) -> ObstacleShape:
    """The scenario's obstacle disc: as configured, or centred on the desired path (lowered)."""
    obs = scenario.obstacle
    if obs.center_m is not None:
        return ObstacleShape.disc(obs.center_m, obs.radius_m)
    return ObstacleShape.disc(path_point(reference, obs.along_swing, obs.below_path_m),
                              obs.radius_m)


def path_point(reference: Reference, along_swing: float, below_path_m: float) -> np.ndarray:
    """The point ``below_path_m`` [m] under the desired toe path at ``along_swing`` (fraction
    of the swing time): where an obstacle "on the path" is centred."""
    z = reference.sample([along_swing * reference.duration]).z[0]
    return z - np.array([0.0, below_path_m])


class MpcController:
    """Robust MPC with zeroing CBFs for one subject and scenario.

    ``compiled=False`` skips the C compilation of the derivative functions. They take the
    subject's numbers as inputs, so a machine compiles them once per model structure and
    safety form, then every subject loads them from the cache.
    """

    def __init__(self, system: Neuroprosthesis, scenario: Scenario, reference: Reference,
                 obstacle: ObstacleShape | None, *, solver: str = "ipopt",
                 safety: str | None = None, fatigue_cbf: bool = True,
                 rti_init_iters: int = 10,
                 rti_restart_iters: int = 1, problem: MpcProblem | None = None,
                 compiled: bool = True):
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
        self.system, self.scenario, self.reference = system, scenario, reference
        c = scenario.controller
        self.settings = c
        self.dt, self.N = c.dt_s, c.horizon
        self.mu_d = scenario.fatigue.mu_d6()
        self.solver_name = solver

        def build(structure: Structure) -> tuple[MpcProblem, OcpSolver]:
            relaxed, backed = structure
            given = problem is not None and (problem.relaxed, problem.backed) == structure
            prob = problem if given else build_problem(system, c, self.mu_d, relaxed=relaxed,
                                                       backed=backed)
            return prob, make_solver(solver, prob.description, c,
                                     rti_init_iters=rti_init_iters,
                                     rti_restart_iters=rti_restart_iters, compiled=compiled)

        self._build = build
        self._built: dict[Structure, tuple[MpcProblem, OcpSolver]] = {}
        self._predictors: dict[Structure, BufferedFunction] = {}  # per OCP structure (ahead)
        self.problem, self.solver = self._structure(self._flags(safety or c.safety).structure)
        n_steps = int(np.ceil(scenario.time_limit / self.dt)) + 1
        self.P_all = np.zeros((n_steps + self.N, self.problem.layout.size))
        # The model's numbers are inputs of the compiled OCP (one compile per structure).
        self.P_all[:, self.problem.layout.slices["subject"]] = system.numbers.values
        self.obstacle = obstacle
        self.set_reference(reference)
        self.set_variant(safety or c.safety, fatigue_cbf)
        self.reset()

    def _flags(self, safety: str) -> FormFlags:
        c = self.settings
        flags = form_flags(safety, tunable_lambda=c.tunable_lambda)
        if flags.discrete and c.enforce == "nodes" and c.substeps > 1:
            raise ConfigError(self.scenario.file, "controller.enforce",
                              "the discrete safety form compares consecutive sub-steps; with "
                              "enforce = \"nodes\" it needs substeps = 1 (or another form)")
        return flags

    def _structure(self, structure: Structure) -> tuple[MpcProblem, OcpSolver]:
        """The OCP and solver of a structure (robust-relaxed's ω, backing rows), built once."""
        if structure not in self._built:
            self._built[structure] = self._build(structure)
            self._predictors[structure] = BufferedFunction(self._built[structure][0].predictor())
        self._predictor = self._predictors[structure]
        return self._built[structure]

    # ------------------------------------------------------------ parameters
    def _fill_reference_columns(self, g: ReferenceSamples) -> None:
        sl, P = LAYOUT.slices, self.P_all
        n = len(P)
        lo, hi = self.system.u_min, self.system.u_max
        ad = np.clip(g.a, lo, hi)
        P[:, sl["zd0"]], P[:, sl["dzd0"]], P[:, sl["ad0"]] = g.z[:n], g.dz[:n], ad[:n]
        P[:, sl["zd1"]], P[:, sl["dzd1"]], P[:, sl["ad1"]] = g.z[1:n + 1], g.dz[1:n + 1], \
            ad[1:n + 1]

    def set_reference(self, reference: Reference) -> None:
        """The desired swing (a session's risen step gets its own): sampled on the whole control
        grid plus one horizon, so that steps only slice it; nothing is rebuilt. The obstacle is
        placed again, since its sampling margin depends on the reference's toe speed."""
        self.reference = reference
        self.grid = reference.sample(self.dt * np.arange(len(self.P_all) + 1))
        self._fill_reference_columns(self.grid)
        self.set_obstacle(self.obstacle)

    def sampling_margin(self, curvature_radius: float) -> float:
        """Inflation δ [m] of the obstacle in the OCP covering the gap between checked samples.

        The barrier rows hold at the sub-step states, every h = Δt/n_sub (or at the nodes only,
        h = Δt, with ``enforce = "nodes"``); between two samples on the boundary an arc of the
        toe path can cut into the obstacle by up to the sagitta (v h)² / (8 r) (v: toe speed,
        1.2 × the reference's peak; r: the boundary's smallest radius of curvature, R for a
        disc, b²/a for an ellipse with a ≥ b). Without it every form grazed the disc by 0.2 mm
        even with no disturbance, which says nothing about robustness.
        """
        c = self.settings
        if c.sampling_margin_m is not None:
            return c.sampling_margin_m
        v = 1.2 * float(np.max(np.linalg.norm(self.grid.dz, axis=1)))
        h = c.dt_s if c.enforce == "nodes" else c.dt_s / c.substeps
        return (v * h) ** 2 / (8.0 * curvature_radius)

    def set_obstacle(self, obstacle: ObstacleShape | None) -> None:
        """The true obstacle (None: none — its rows become 1 ≥ 0); the OCP sees it inflated by
        the sampling margin and by the bound on the model's toe error (``[controller]
        toe_error_m``)."""
        sl, P = LAYOUT.slices, self.P_all
        self.obstacle = obstacle
        P[:, sl["obstacle_on"]] = 0.0 if obstacle is None else 1.0
        if obstacle is None:  # any finite disc keeps the switched-off rows' values finite
            obstacle = ObstacleShape.disc((0.0, -10.0), 1.0)
            self.margin = 0.0
        else:
            a, b = obstacle.semi_axes
            self.margin = self.sampling_margin(min(a, b) ** 2 / max(a, b))
        # (r + δ) + 0.0 is r + δ exactly: toe_error_m = 0 leaves today's radius to the bit
        seen = obstacle.inflated(self.margin + self.settings.toe_error_m)
        P[:, sl["zc"]] = seen.center_array
        self._radius = seen.radius  # what set_margins adds to
        P[:, sl["radius"]] = seen.radius
        S = seen.shape_matrix()
        P[:, sl["shape"]] = (S[0, 0], S[0, 1], S[1, 1])

    def set_variant(self, safety: str, fatigue_cbf: bool, gamma_obstacle: float | None = None,
                    gamma_fatigue: float | None = None) -> None:
        """Switch safety form / fatigue ZCBFs / γ (an OCP structure not built yet — see the
        module docstring — is built here, once)."""
        sl, c = LAYOUT.slices, self.settings
        flags = self._flags(safety)
        self.problem, self.solver = self._structure(flags.structure)
        self.safety, self.fatigue_cbf = safety, bool(fatigue_cbf)
        self.gamma_obstacle = gamma_obstacle or c.gamma_obstacle
        self.gamma_fatigue = gamma_fatigue or c.gamma_fatigue
        P = self.P_all
        P[:, sl["gamma1"]] = self.gamma_obstacle
        P[:, sl["gamma23"]] = self.gamma_fatigue
        P[:, sl["beta"]], P[:, sl["rho"]] = flags.beta, flags.rho
        P[:, sl["xi_decay"]], P[:, sl["discrete"]] = flags.xi_decay, flags.discrete
        P[:, sl["fatigue_on"]] = 1.0 if fatigue_cbf else 0.0
        self.clear_margins()  # the floors μ₀ (and the disc) as the scenario gives them

    def set_accel_bias(self, k: int, bias: np.ndarray) -> None:
        """The model's joint-acceleration bias [rad/s²] (:mod:`hneuro.control.observer`) for
        every step from k on; :meth:`reset` sets it back to 0."""
        self.P_all[k:, LAYOUT.slices["accel_bias"]] = bias

    def set_model_numbers(self, k: int, theta: np.ndarray) -> None:
        """The model's numbers θ (:class:`~hneuro.model.numbers.SubjectNumbers` order) for
        every step from k on: an estimator's estimate of the person (:mod:`hneuro.control.ekf`);
        :meth:`reset` sets the subject's own back."""
        self.P_all[k:, self.problem.layout.slices["subject"]] = theta

    def set_margins(self, k: int, radius: np.ndarray, floor: np.ndarray) -> None:
        """Back-offs for the horizon of step k (:mod:`hneuro.control.margins`): the disc the
        OCP avoids grown by ``radius`` (N,) [m], the fatigue floors μ₀ raised by ``floor``
        (N, 2) [-] (pf, df); later rows keep the scenario's. :meth:`reset` clears them."""
        sl, P = LAYOUT.slices, self.P_all
        n = min(len(radius), len(P) - k)
        if n <= 0:
            return
        rows = slice(k, k + n)
        P[rows, sl["radius"]] = (self._radius + radius[:n])[:, None]
        mu0 = self.scenario.fatigue.mu0
        P[rows, sl["mu0_pf"]] = (mu0["pf"] + floor[:n, 0])[:, None]
        P[rows, sl["mu0_df"]] = (mu0["df"] + floor[:n, 1])[:, None]

    def clear_margins(self) -> None:
        """The disc as :meth:`set_obstacle` placed it and the scenario's floors μ₀ on every
        row: no margins."""
        sl, P = LAYOUT.slices, self.P_all
        P[:, sl["radius"]] = self._radius
        P[:, sl["mu0_pf"]] = self.scenario.fatigue.mu0["pf"]
        P[:, sl["mu0_df"]] = self.scenario.fatigue.mu0["df"]

    def parameters(self, k: int) -> np.ndarray:
        """P (N, np) for the horizon starting at control step k: a view of the table (the
        observer's bias held over the whole horizon)."""
        k = min(k, len(self.P_all) - self.N)
        return self.P_all[k:k + self.N]

    def reset(self) -> None:
        """Forget warm starts and the previous plan (before a new swing)."""
        for _, solver in self._built.values():
            solver.reset()
        self._plan: np.ndarray | None = None
        self._plan_age = 0
        self.set_accel_bias(0, 0.0)
        self.set_model_numbers(0, self.system.numbers.values)
        self.clear_margins()

    # ------------------------------------------------------------ guesses
    def reference_guess(self, k: int, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Initial guess from the reference: (q_d, q̇_d, clipped a_d, current μ) and U = a_d."""
        g, N = self.grid, self.N
        idx = np.minimum(np.arange(k, k + N + 1), len(g.t) - 1)
        lo, hi = self.system.u_min, self.system.u_max
        X = np.empty((N + 1, NS))
        X[:, Q], X[:, V] = g.q[idx], g.dq[idx]
        X[:, A] = np.clip(g.a[idx], lo, hi)
        X[:, MU] = s[MU]
        X[0] = s
        U = np.clip(g.a[idx[1:]], lo, hi)
        if self.problem.relaxed:  # the decay multipliers start at their target, 1
            U = np.hstack([U, np.ones((N, N_BARRIERS))])
        return X, U

    # ------------------------------------------------------------ the step
    def prepare(self, k: int) -> float:
        """The solver's preparation for step k, before its state is measured (RTI: linearize,
        condense; Ipopt: nothing).

        Call it while the plant runs step k-1; :meth:`step` then only does the feedback.
        Returns its wall time [s] (0 when the solver has nothing to prepare).
        """
        return self.solver.prepare(self.parameters(k))

    def start(self, s0: np.ndarray) -> float:
        """The first plan, before the swing's state is measured (in stance, or in a session's
        rest): the solver's :meth:`~hneuro.solvers.protocol.OcpSolver.start` for the expected
        toe-off state s0 (16,), with step 0's parameters and the reference as the guess. RTI's
        initial SQP iterations then happen here, not inside step 0. Call it after
        :meth:`reset`; returns its wall time [s]."""
        return self.solver.start(s0, self.parameters(0), self.reference_guess(0, s0))

    def ahead(self, k: int, s: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """The state s (16,) carried forward by the model over h [s] (0 ≤ h < Δt) under the
        held input u (6,), with step k's parameters: what the plan of a command that takes
        effect h after its measurement starts from (latency compensation). h = 0: s itself."""
        if h <= 0.0:
            return s
        x = self._predictor(s, u, self.parameters(k)[0], np.array([h]))[0].ravel()
        return x if np.all(np.isfinite(x)) else s

    def held_input(self) -> np.ndarray | None:
        """The last plan's next input, within bounds (None before a first plan): what the
        device applies when a step's command is not there in time (a deadline miss)."""
        if self._plan is None:
            return None
        u = self._plan[min(self._plan_age + 1, len(self._plan) - 1)]
        return np.clip(u, self.system.u_min, self.system.u_max)

    def step(self, k: int, s: np.ndarray) -> Decision:
        """Decide the input for control step k from the measured state s (16,)."""
        # The solver uses the reference guess only when it has no plan of its own (after a
        # reset, RTI after a failed QP); building it costs ~25 µs against milliseconds per
        # solve, so it is built every step rather than asking the solver whether it needs one.
        guess = self.reference_guess(k, s)
        sol = self.solver.solve(s, self.parameters(k), guess)
        st = sol.stats
        ok = bool(sol.success and np.all(np.isfinite(sol.U)))
        lo, hi = self.system.u_min, self.system.u_max
        if ok:
            self._plan, self._plan_age = sol.U[:, :NA].copy(), 0  # (robust-relaxed: without ω)
            u = self._plan[0]
        else:
            self._plan_age += 1
            if self._plan is not None:
                u = self._plan[min(self._plan_age, len(self._plan) - 1)]
            else:  # no plan yet: the reference activation is the best safe guess
                u = guess[1][0, :NA]
        u = np.clip(np.nan_to_num(u, nan=0.0), lo, hi)
        return Decision(u=u, solution=sol, fallback=not ok, solve_time_s=st.solve_time_s,
                        preparation_time_s=st.preparation_time_s,
                        feedback_time_s=st.feedback_time_s, iterations=int(st.iterations),
                        status=st.status, slack_active=bool(sol.active_slacks))
