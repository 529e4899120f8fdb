"""What a swing leaves behind: its per-step record, its plant samples and the summary of both.

:class:`SwingRecorder` is the closed loop's third part (configure → step loop → record): the step
loop hands it each step's truth, belief and decision and each plant step's samples; at the end it
turns them into a :class:`RunResult` — ``trajectory.csv``'s columns, the true toe at every plant
sample, the predicted toe paths, and the :class:`~hneuro.io.runfolder.RunSummary` with the
theorem checks. It only reads the loop it records (a
:class:`~hneuro.sim.closedloop.ClosedLoop`: its scenario, systems, controller, estimator,
observer and ω meter), never changes it, and does not import it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hneuro.control.controller import Decision
from hneuro.control.ekf import FilterState, log_ratios
from hneuro.io.names import ANKLE_MUSCLES, ESTIMATED_PARAMETERS, ESTIMATED_QUANTITIES
from hneuro.io.runfolder import (
    Gammas,
    Obstacle,
    Quantiles,
    RunSummary,
    Stats,
    Theorems,
    TheoremVerdict,
    TrajectoryStep,
    trajectory_columns,
    write_run,
)
from hneuro.io.scenario import Disturbance
from hneuro.io.tables import dotted
from hneuro.model.layout import MU, MUSCLE, A, Q, V
from hneuro.model.obstacle import ObstacleShape
from hneuro.model.plant import PlantStep
from hneuro.sim.theorems import TheoremInputs, theorem_check

COVERAGE_SIGMAS = 2.0  # an estimate covers the truth when |error| ≤ 2σ (+ EXACT)
EXACT = 1e-6  # errors this small are the integrators' (μ, and ϑ's log-ratios): none
_ANKLE = [MUSCLE[m] for m in ANKLE_MUSCLES]


@dataclass
class RunResult:
    """A finished closed-loop swing: its :class:`RunSummary` and per-step ``columns`` arrays
    (:data:`~hneuro.io.runfolder.TRAJECTORY_COLUMNS`, one entry per control step plus the final
    state)."""

    run_summary: RunSummary
    columns: dict[str, np.ndarray]
    samples_t: np.ndarray = field(repr=False)  # plant samples [s]
    samples_toe: np.ndarray = field(repr=False)  # (n, 2) true toe at every plant sample [m]
    predicted_toe: list[np.ndarray] = field(default_factory=list, repr=False)
    urdf: str = field(default="", repr=False)  # the controller's leg (for replay)
    plant_urdf: str = field(default="", repr=False)  # the plant's leg (another person's?)
    # the true state after the last step, and the controller's estimates (a, μ) then: what a
    # session carries into its rest (hneuro.sim.walk)
    end_state: np.ndarray | None = field(default=None, repr=False)
    end_estimate: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    end_filter: FilterState | None = field(default=None, repr=False)  # the EKF's, if it ran
    subject_file: Path | None = None
    scenario_file: Path | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    @property
    def summary(self) -> dict:
        """The summary's JSON form (the content of ``summary.json``): a fresh dict."""
        return self.run_summary.to_dict()

    def save(self, out_dir: str | Path) -> Path:
        """Write the run folder (``summary.json``, ``trajectory.csv``, …) into ``out_dir``;
        see :func:`hneuro.io.runfolder.write_run`."""
        return write_run(out_dir, summary=self.run_summary, columns=self.columns,
                         samples_t=self.samples_t, samples_toe=self.samples_toe,
                         predicted_toe=self.predicted_toe, urdf=self.urdf,
                         subject_file=self.subject_file, scenario_file=self.scenario_file,
                         plant_urdf=self.plant_urdf)


class SwingRecorder:
    """One swing's record, filled by the step loop of ``loop`` (its plant starting at
    ``s0``), turned into a :class:`RunResult` by :meth:`result`."""

    def __init__(self, loop: Any, s0: np.ndarray, disturbance: Disturbance,
                 peak_qdd: float, start_time_s: float = 0.0):
        self.loop = loop
        self.start_time_s = start_time_s  # the first plan's work, before toe-off [s]
        self.timings: list[Any] = []  # the closed loop's StepTiming per step
        self.disturbance, self.peak_qdd = disturbance, peak_qdd
        self.rows: list[tuple[float, ...]] = []  # TrajectoryStep.values(), one per step
        self.decisions: list[Decision] = []
        self.predicted: list[np.ndarray | None] = []
        self.sample_t = [0.0]
        self.sample_toe = [loop.plant_system.leg.fk(s0[Q])]
        self.mu_min = s0[MU].copy()  # over every plant sample
        self.u_ok = True
        # the EKF's errors against the truth, normalised by its σ, per step and quantity
        self.z_scores: list[np.ndarray] = []
        self._pending: TrajectoryStep | None = None  # a step's row waiting for its timing
        self.truth_log = (log_ratios(loop.system.numbers, loop.plant_system.numbers)
                          if loop.filtering else None)

    def step(self, t: float, s: np.ndarray, s_ctl: np.ndarray, d: Decision | None,
             toe_pred: np.ndarray | None = None, timing: Any = None) -> None:
        """Control step at time t [s]: the true state s, the controller's belief s_ctl, its
        decision d (None: the final state, after the last step) and the step's
        :class:`~hneuro.sim.closedloop.StepTiming` — or, when the timing is known only after
        the step's remaining work (which moves the estimator on), record now and give it to
        :meth:`timed`."""
        loop = self.loop
        z = loop.plant_system.leg.fk(s[Q])
        g = loop.controller.grid
        zd = g.z[min(len(self.rows), len(g.z) - 1)]
        est = _estimate(loop, s, self.truth_log, self.z_scores)
        row = _trajectory_step(t, s, z, zd, d, loop.barriers(z, s), loop.clearance(z)[0],
                               s_ctl, loop.system.leg.fk(s_ctl[Q]), est)
        if d is None:
            self.rows.append(row.values())
            return
        self._pending = row
        if timing is not None:
            self.timed(timing)
        self.decisions.append(d)
        self.predicted.append(toe_pred)
        sys = loop.system
        self.u_ok &= bool(np.all(np.isfinite(d.u)) and np.all(d.u >= sys.u_min)
                          and np.all(d.u <= sys.u_max))

    def timed(self, timing: Any) -> None:
        """The last step's :class:`~hneuro.sim.closedloop.StepTiming`: its row is written."""
        row, self._pending = self._pending, None
        if row is None:
            raise RuntimeError("timed() needs a step() with a decision before it")
        self.rows.append(replace(row, latency_s=timing.latency, cycle_s=timing.cycle,
                                 applied_latency_s=timing.applied,
                                 deadline_miss=float(timing.missed)).values())
        self.timings.append(timing)

    def samples(self, step: PlantStep) -> None:
        """The plant samples of one control step (the first is the last one seen)."""
        leg = self.loop.plant_system.leg
        for ts, ss in zip(step.times[1:], step.samples[1:], strict=True):
            self.sample_t.append(ts)
            self.sample_toe.append(leg.fk(ss[Q]))
        np.minimum(self.mu_min, step.samples[1:, MU].min(axis=0), out=self.mu_min)

    def result(self, s_end: np.ndarray, *, reached: bool, error: str | None,
               wall_time_s: float, halved_steps: int) -> RunResult:
        """The finished swing, ending in the true state ``s_end``."""
        loop = self.loop
        toe = np.array(self.sample_toe)
        cols = trajectory_columns(self.rows)
        summary = self._summary(toe, cols, s_end, reached=reached, error=error,
                                wall_time_s=wall_time_s, halved_steps=halved_steps)
        est = loop.estimator
        return RunResult(summary, cols, np.array(self.sample_t), toe, self.predicted,
                         urdf=loop.system.leg.urdf, plant_urdf=loop.plant_system.leg.urdf,
                         subject_file=loop.subject.file, scenario_file=loop.scenario.file,
                         end_state=s_end, end_estimate=(est.a.copy(), est.mu.copy()),
                         end_filter=loop.ekf.state() if loop.filtering else None)

    def _theorems(self, toe: np.ndarray, exact: bool) -> Theorems:
        loop = self.loop
        ctl, sc, fat, obstacle = loop.controller, loop.scenario, loop.system.fatigue, loop.obstacle
        mu0 = sc.fatigue.mu0
        verdicts = theorem_check(TheoremInputs(
            omega_inf=loop.omega.norm_max, alpha=sc.controller.alpha,
            gamma_obstacle=ctl.gamma_obstacle, gamma_fatigue=ctl.gamma_fatigue,
            radius_m=None if obstacle is None else obstacle.radius, mu0=dict(mu0),
            T_f={m: float(fat.T_f[MUSCLE[m]]) for m in ANKLE_MUSCLES},
            T_r={m: float(fat.T_r[MUSCLE[m]]) for m in ANKLE_MUSCLES},
            min_h1_m2=None if obstacle is None else float(obstacle.barrier(toe).min()),
            shape_gain=1.0 if obstacle is None else obstacle.stretch,
            min_h={m: float(self.mu_min[MUSCLE[m]] - mu0[m]) for m in ANKLE_MUSCLES},
            mu_min={m: float(fat.mu_min[MUSCLE[m]]) for m in ANKLE_MUSCLES},
            robust_obstacle=ctl.safety == "robust",
            robust_fatigue=ctl.safety == "robust" and ctl.fatigue_cbf,
            exact=exact, fatigue_measured=sc.sensing.full_state))
        # a verdict key theorems.py adds but the schema lacks fails here, not in a reader
        return Theorems(**{name: TheoremVerdict(**v) for name, v in verdicts.items()})

    def _summary(self, toe: np.ndarray, cols: dict[str, np.ndarray], s_end: np.ndarray, *,
                 reached: bool, error: str | None, wall_time_s: float,
                 halved_steps: int) -> RunSummary:
        loop = self.loop
        ctl, sc, obstacle, decisions = loop.controller, loop.scenario, loop.obstacle, \
            self.decisions
        clearance = loop.clearance(toe)
        landing = loop.reference.landing_point
        z = loop.plant_system.leg.fk(s_end[Q])
        n_slack = int(sum(d.slack_active for d in decisions))
        n_fail = int(sum(d.fallback for d in decisions))
        dist = self.disturbance
        return RunSummary(
            status="ok" if error is None else "diverged", error=error,
            subject=loop.subject.name, plant_subject=loop.plant_subject.name,
            mismatch=sc.mismatch.flat(), safety=ctl.safety, fatigue_cbf=ctl.fatigue_cbf,
            solver=ctl.solver_name,
            collided=bool(np.any(clearance < 0.0)),
            min_clearance_m=None if obstacle is None else float(clearance.min()),
            reached_target=bool(reached),
            final_error_m=float(np.linalg.norm(z - landing)),
            min_mu={m: float(self.mu_min[MUSCLE[m]]) for m in ANKLE_MUSCLES},
            mu0=dict(sc.fatigue.mu0), u_within_bounds=bool(self.u_ok),
            solve_time_s=Stats.of([d.solve_time_s for d in decisions]),
            iterations=Stats.of([d.iterations for d in decisions]),
            n_steps=len(decisions), slack_steps=n_slack, solver_failures=n_fail,
            max_consecutive_failures=_longest_run([d.fallback for d in decisions]),
            halved_steps=halved_steps,
            toe_error_m=float(sc.controller.toe_error_m),
            length_uncertainty=float(sc.controller.length_uncertainty),
            observer_time_constant_s=loop.observer.time_constant_s,
            accel_bias_inf_rad_s2=loop.observer.d_inf,
            gamma=Gammas(obstacle=ctl.gamma_obstacle, fatigue=ctl.gamma_fatigue),
            obstacle=_obstacle_record(obstacle), sampling_margin_m=float(ctl.margin),
            landing_point_m=(float(landing[0]), float(landing[1])),
            disturbance=dist.enabled, disturbance_scale=float(sc.disturbance.scale),
            seed=sc.disturbance.seed if sc.disturbance.random_phase else None,
            dt_s=ctl.dt, horizon=ctl.N, simulated_time_s=float(len(decisions) * ctl.dt),
            wall_time_s=float(wall_time_s), omega_inf=loop.omega.norm_max,
            omega_parts_inf=dict(loop.omega.part_max),
            theorems=self._theorems(toe, exact=n_slack == 0 and n_fail == 0),
            # every solver reports both phases (Ipopt: no preparation, all of it feedback)
            preparation_time_s=Stats.of([d.preparation_time_s for d in decisions]),
            feedback_time_s=Stats.of([d.feedback_time_s for d in decisions]),
            full_state=sc.sensing.full_state,
            # what the controller worked from: its estimate, or the measured μ with full_state
            min_mu_estimated={m: float(cols[f"mu_hat_{m}"].min()) for m in ANKLE_MUSCLES},
            accel_amplitude_deg_s2=float(np.rad2deg(dist.accel_amplitude_rad_s2)),
            accel_fraction=float(dist.accel_amplitude_rad_s2 / self.peak_qdd),
            fes_delay_s=sc.fes_delay_s, sensing_delay_s=sc.sensing.delay_s,
            settings=dict(sorted(dotted(sc.source).items())),
            # the margins' κ as it acted: the open-loop estimate carries none
            estimator=sc.estimator.kind,
            margin_kappa=float(sc.controller.margin_kappa) if loop.filtering else 0.0,
            **self._estimate_summary(cols),
            **self._timing_summary(),
        )

    def _timing_summary(self) -> dict:
        """The device's timing over the steps (:class:`RunSummary`'s latency entries)."""
        mode = self.loop.scenario.controller.latency
        tm = [t for t in self.timings if t is not None]
        return {"latency_mode": mode if isinstance(mode, str) else "fixed",
                "latency_s": Quantiles.of([t.latency for t in tm]),
                "applied_latency_s": Quantiles.of([t.applied for t in tm]),
                "cycle_s": Quantiles.of([t.cycle for t in tm]),
                "deadline_misses": int(sum(t.missed for t in tm)),
                "start_time_s": float(self.start_time_s)}

    def _estimate_summary(self, cols: dict[str, np.ndarray]) -> dict:
        """The EKF's coverage, worst normalised error and final estimates (none open loop)."""
        if not self.z_scores:
            return {}
        Z = np.abs(np.array(self.z_scores))  # (steps, ESTIMATED_QUANTITIES)
        return {"estimate_coverage": {q: float(np.mean(Z[:, i] <= COVERAGE_SIGMAS))
                                      for i, q in enumerate(ESTIMATED_QUANTITIES)},
                "estimate_worst_z": float(np.max(Z)),
                "parameters_estimated": {p: float(cols[f"theta_hat_{p}"][-1])
                                         for p in ESTIMATED_PARAMETERS}}


def _estimate(loop: Any, s: np.ndarray, truth_log: np.ndarray | None,
              z_scores: list[np.ndarray]) -> tuple | None:
    """(σ_μ (4,), ϑ̂ as ratios, σ_ϑ) of the EKF now, its normalised errors appended to
    ``z_scores``: |error| beyond :data:`EXACT` over σ (an error within it is none: the plant
    integrates finer than the filter, and a known μ(t₀) has σ = 0); None open loop."""
    if not loop.filtering:
        return None
    ekf = loop.ekf
    mu_std, th, th_std = ekf.mu_std, ekf.log_parameters, ekf.log_parameter_std
    err = np.concatenate([ekf.mu[_ANKLE] - s[MU][_ANKLE], th - truth_log])
    std = np.concatenate([mu_std[_ANKLE], th_std])
    excess = np.maximum(np.abs(err) - EXACT, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        zs = np.where(excess == 0.0, 0.0, excess / std)
    z_scores.append(zs)
    return mu_std, np.exp(th), th_std


def _trajectory_step(t: float, s: np.ndarray, z: np.ndarray, zd: np.ndarray,
                     d: Decision | None, h: np.ndarray, clearance: float, s_ctl: np.ndarray,
                     z_model: np.ndarray, estimate: tuple | None = None) -> TrajectoryStep:
    """One row of ``trajectory.csv``: the true state s at time t [s], the true toe z and its
    reference zd [m], barriers h, clearance [m], and what the controller believed: s_ctl,
    toe z_model [m], the EKF's ``estimate`` (:func:`_estimate`); d None: the final state, no
    decision."""
    mu_std, theta_hat, theta_std = estimate if estimate is not None else (None, None, None)
    return TrajectoryStep(
        mu_std=mu_std, theta_hat=theta_hat, theta_std=theta_std,
        toe_model=z_model, mu_hat=s_ctl[MU], a_hat=s_ctl[A],
        t=t, q=s[Q], dq=s[V], toe=z, toe_desired=zd, mu=s[MU], a=s[A], h=h,
        clearance_m=clearance, u=None if d is None else d.u,
        solve_time_s=None if d is None else d.solve_time_s,
        preparation_time_s=None if d is None else d.preparation_time_s,
        feedback_time_s=None if d is None else d.feedback_time_s,
        iterations=None if d is None else d.iterations,
        fallback=None if d is None else float(d.fallback),
        slack_active=None if d is None else float(d.slack_active))


def _obstacle_record(obstacle: ObstacleShape | None) -> Obstacle | None:
    """The summary's obstacle entry (semi-axes and angle only for an ellipse)."""
    if obstacle is None:
        return None
    center = (float(obstacle.center[0]), float(obstacle.center[1]))
    if obstacle.is_disc:
        return Obstacle(center_m=center, radius_m=obstacle.radius)
    return Obstacle(center_m=center, radius_m=obstacle.radius,
                    semi_axes_m=tuple(map(float, obstacle.semi_axes)),
                    angle_rad=float(obstacle.angle_rad))


def _longest_run(flags: list[bool]) -> int:
    """The length of the longest run of True in ``flags``."""
    best = run = 0
    for f in flags:
        run = run + 1 if f else 0
        best = max(best, run)
    return best
