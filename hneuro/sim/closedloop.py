"""The closed loop (measure → solve → apply for one step → disturb), its record and its files.

``hneuro.run(subject, scenario, safety="robust", solver="ipopt")`` returns a :class:`RunResult`
with ``run_summary`` (a :class:`~hneuro.io.runfolder.RunSummary`, the numbers of
``summary.json``; ``summary`` is its JSON form, a dict) and per-step arrays (the columns of
``trajectory.csv``); ``result.save(DIR)`` writes the run folder. The folder's format — file
names, columns, summary keys — is declared once, in :mod:`hneuro.io.runfolder`. Clearance is
checked on every plant sample (the plant integrates at 1 ms or finer), not only at control steps.
"""

from __future__ import annotations

import functools
import time
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from hneuro.control.controller import Decision, MpcController, place_obstacle
from hneuro.control.estimator import ActivationFatigueEstimator
from hneuro.control.observer import AccelerationBiasObserver
from hneuro.control.problem import LAYOUT
from hneuro.control.reference import Reference, ReferenceSamples
from hneuro.io.errors import ConfigError
from hneuro.io.mismatch import Mismatch, mismatched_subject
from hneuro.io.names import ANKLE_MUSCLES, FES_MUSCLES
from hneuro.io.runfolder import (
    Gammas,
    Obstacle,
    RunSummary,
    Stats,
    Theorems,
    TheoremVerdict,
    TrajectoryStep,
    trajectory_columns,
    write_run,
)
from hneuro.io.scenario import NO_DISTURBANCE, Disturbance, Scenario, SensingSpec
from hneuro.io.subject import Subject
from hneuro.model.layout import MU, MUSCLE, A, Q, V, fatigue_of, pack_state
from hneuro.model.obstacle import ObstacleShape
from hneuro.model.plant import Plant, PlantDiverged
from hneuro.model.system import Neuroprosthesis
from hneuro.sim.sensing import Sensor
from hneuro.sim.theorems import OmegaMeter, TheoremInputs, theorem_check

PLANT_CACHE_SIZE = 4  # plant systems kept by set_plant
# The QPs' matrices are small (N·nu ≈ 120 rows), so BLAS threads only contend: with another
# process on this 2-core machine, OpenBLAS's two threads made the RTI preparation 5× slower
# (31 vs 6 ms per step) and a session 2.5× slower; with one thread the swing runs at the same
# speed as alone. Every swing runs with one BLAS thread (the caller's setting is restored).
BLAS_THREADS = 1
STOP_TOLERANCE_M2 = 1e-4  # the paper's stopping rule ‖z − z_d‖² ≤ 1e-4, at the landing point


def _one_blas_thread(method):
    """Run ``method`` with :data:`BLAS_THREADS` BLAS threads, restoring the caller's after."""
    @functools.wraps(method)
    def limited(*args, **kwargs):
        with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):
            return method(*args, **kwargs)
    return limited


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


@dataclass(frozen=True)
class SwingStart:
    """Activations and fatigue states at toe-off, true and as the controller estimates them:
    a session's swings after the first start from the end of the rest before them."""

    a: np.ndarray  # (6,) ACTUATORS order
    mu: np.ndarray  # (4,) FES_MUSCLES order
    a_hat: np.ndarray  # (6,) the estimator's
    mu_hat: np.ndarray  # (4,)


class ClosedLoop:
    """Plant + controller for one subject and scenario; :meth:`run` performs one swing.

    Build once and call :meth:`run` for several variants: the controller (and its solver) is
    reused, only parameters change.

    The plant is another person when ``plant_subject`` is given or the scenario has a
    ``[mismatch]``: :attr:`plant_subject` is ``mismatched_subject(plant_subject or subject,
    scenario.mismatch)`` (the factors apply to the given plant subject), simulated on its own
    :attr:`plant_system` (its URDF, segments, muscles, passive moments and motors, its own
    Pinocchio model), built here once. The controller keeps ``subject``'s model; the true toe
    (clearance, collision, ``x_toe``/``z_toe``, ``toe_samples.csv``) is the plant leg's. A plant
    equal to ``subject`` reuses the controller's system: the run is then today's, bit for bit.
    """

    def __init__(self, subject: Subject, scenario: Scenario | None = None, *,
                 solver: str = "ipopt", safety: str | None = None, fatigue_cbf: bool = True,
                 system: Neuroprosthesis | None = None, rti_backend: str | None = None,
                 compiled: bool = True, plant_subject: Subject | None = None):
        self.subject = subject
        self.scenario = scenario or Scenario()
        self.system = system or Neuroprosthesis(subject)
        # Plant systems of mismatched subjects (set_plant), by mismatch: a campaign worker's
        # variants of one trial share one, and a few trials back are kept.
        self._plants: OrderedDict[tuple, Neuroprosthesis] = OrderedDict()
        self.plant_subject = mismatched_subject(plant_subject or subject, self.scenario.mismatch)
        self.plant_system = self._system_of(self.plant_subject)
        sc = self.scenario
        # Errors about the swing name the scenario file, or the subject's with the defaults.
        self.file = sc.file or subject.file
        self.reference = Reference(self.system, sc.swing, mu_d=sc.fatigue.mu_d6(), file=self.file)
        self.reference.check_feasible()
        self.obstacle = place_obstacle(sc, self.reference)
        self.check_safe_start()  # before anything expensive is built
        self.controller = MpcController(self.system, sc, self.reference, self.obstacle,
                                        solver=solver, safety=safety, fatigue_cbf=fatigue_cbf,
                                        rti_backend=rti_backend, compiled=compiled)
        desc = self.controller.problem.description
        self._fk_nodes = self.system.leg.casadi()["fk"].map(desc.N + 1)  # predicted toe paths
        # What the device measures (q, q̇, late and noisy) and what it estimates instead of
        # measuring (a, μ, from the inputs it sent): built once, reset per swing.
        self.sensor = Sensor(sc.sensing, sc.plant_dt_s)
        self.estimator = ActivationFatigueEstimator(self.system, desc.n_sub)
        model = self.controller.problem.model_integrator()
        self.observer = AccelerationBiasObserver(model, LAYOUT.slices["accel_bias"],
                                                 sc.controller.dt_s,
                                                 sc.controller.observer_time_constant_s)
        self.omega = OmegaMeter(self.system.leg, model,
                                desc.n_sub, self.scenario.controller.alpha,
                                true_leg=self.plant_system.leg)

    def set_plant(self, mismatch: Mismatch, *, fes_delay_s: float | None = None,
                  sensing: SensingSpec | None = None) -> None:
        """The plant of the next swings, without rebuilding the controller: the controller's
        subject changed by ``mismatch`` (as the scenario's ``[mismatch]`` would), with FES delay
        ``fes_delay_s`` [s] and ``sensing`` (None: unchanged). The summary then records these as
        the scenario's. The plant's system (~65 ms to build) is kept for the last few
        mismatches, so the variants of one campaign trial share it."""
        sc = self.scenario
        self.scenario = replace(sc, mismatch=mismatch, sensing=sensing or sc.sensing,
                                fes_delay_s=sc.fes_delay_s if fes_delay_s is None else fes_delay_s)
        self.plant_subject = mismatched_subject(self.subject, mismatch)
        self.plant_system = self._system_of(self.plant_subject, key=tuple(mismatch.flat().items()))
        self.omega.true_leg = self.plant_system.leg
        if sensing is not None:
            self.sensor = Sensor(sensing, sc.plant_dt_s)

    def _system_of(self, plant: Subject, key: tuple | None = None) -> Neuroprosthesis:
        """The plant's system: the controller's own when the plant is its subject (the run is
        then today's, bit for bit), else its own (kept by ``key`` if given)."""
        if plant == self.subject:
            return self.system
        if key is None:
            return Neuroprosthesis(plant)
        if key in self._plants:
            self._plants.move_to_end(key)
        else:
            self._plants[key] = Neuroprosthesis(plant)
            while len(self._plants) > PLANT_CACHE_SIZE:
                self._plants.popitem(last=False)
        return self._plants[key]

    def set_obstacle(self, obstacle: ObstacleShape | None) -> None:
        """The obstacle of the next swings (a disc, an ellipse, or None: none); nothing is
        rebuilt."""
        self.controller.set_obstacle(obstacle)
        self.obstacle = obstacle
        self.check_safe_start()

    def set_reference(self, reference: Reference) -> None:
        """The desired swing of the next swings (a session's risen step), checked feasible;
        the obstacle stays where it is. Nothing is rebuilt."""
        reference.check_feasible()
        self.reference = reference
        self.controller.set_reference(reference)

    def check_safe_start(self) -> None:
        """Refuse a swing that starts outside the safe sets: Theorems 1 and 2 keep x in C′ only
        if it starts there, so a toe inside the disc at t₀, or μ_pf, μ_df below μ₀ at t₀, is bad
        input (:class:`ConfigError`), not a run to report."""
        s0 = self.initial_state(self.reference.sample([0.0]))
        z0 = self.system.leg.fk(s0[Q])
        h1 = float(self.obstacle.barrier(z0)[0]) if self.obstacle is not None else 0.0
        if h1 < 0.0:
            key = "obstacle.center_m" if self.scenario.obstacle.center_m is not None else "obstacle"
            raise ConfigError(self.file, key,
                              f"the toe starts inside the obstacle (h1(t0) = {h1:.3g} m² < 0, "
                              f"{1e3 * self.obstacle.clearance(z0)[0]:+.1f} mm clearance); the "
                              f"barrier guarantee needs a safe start")
        mu0 = self.scenario.fatigue.mu0
        for m in ANKLE_MUSCLES:
            mu = float(fatigue_of(s0, m))
            if mu < mu0[m]:
                raise ConfigError(self.file, f"fatigue.mu_initial.{m}",
                                  f"mu_{m}(t0) = {mu:g} lies below its floor mu0 = {mu0[m]:g}; "
                                  f"the fatigue guarantee needs a safe start")

    def initial_state(self, g: ReferenceSamples | None = None) -> np.ndarray:
        """Toe-off: on the reference at rest, activations at the reference, μ(t₀) (``g``: the
        reference samples whose first row is t₀; default the controller's grid)."""
        g = self.controller.grid if g is None else g
        lo, hi = self.system.u_min, self.system.u_max
        m = self.scenario.fatigue.mu_initial
        return pack_state(g.q[0], g.dq[0], np.clip(g.a[0], lo, hi),
                          [m[g] for g in FES_MUSCLES])

    @_one_blas_thread
    def run(self, *, safety: str | None = None, fatigue_cbf: bool | None = None,
            disturbance: bool | Disturbance = True, seed: int | None = None,
            gamma_obstacle: float | None = None, gamma_fatigue: float | None = None,
            accel_scale: float = 1.0, progress: bool | None = None, on_step=None,
            start: SwingStart | None = None,
            observer_time_constant_s: float | None = None,
            rti_corrections: int | None = None) -> RunResult:
        """One swing. ``on_step(k, state, decision, toe_prediction)`` is called after each
        solve (for live views). ``disturbance``: on/off for the scenario's, or a
        :class:`Disturbance` to use instead; ``accel_scale`` multiplies both its amplitudes.
        ``start``: a and μ at toe-off, true and estimated (default: the reference's a and the
        scenario's μ(t₀), known exactly). ``observer_time_constant_s``: τ [s] of the joint-
        acceleration bias observer, 0 off (:mod:`hneuro.control.observer`; default the
        scenario's ``[controller] observer_time_constant_s``). ``rti_corrections``: RTI's
        correction iterations per step (:mod:`hneuro.solvers.rti`; default the scenario's
        ``[controller] rti_corrections``; Ipopt ignores it).

        If the plant's state becomes non-finite the swing stops there: the result holds the
        trajectory so far, ``run_summary.status == "diverged"`` and ``run_summary.error`` says
        when and which states.
        """
        ctl, sc, sys = self.controller, self.scenario, self.system
        ctl.set_variant(safety or ctl.safety,
                        ctl.fatigue_cbf if fatigue_cbf is None else fatigue_cbf,
                        gamma_obstacle, gamma_fatigue)
        ctl.reset()
        self.omega.reset()
        self.observer.set_time_constant(sc.controller.observer_time_constant_s
                                        if observer_time_constant_s is None
                                        else observer_time_constant_s)
        self.observer.reset()
        if rti_corrections is not None and rti_corrections < 0:
            raise ValueError(f"rti_corrections must be >= 0, got {rti_corrections}")
        rti = ctl.solver_name == "rti"
        if rti:  # a plain attribute of the built solver: nothing rebuilt
            ctl.solver.corrections = (sc.controller.rti_corrections if rti_corrections is None
                                      else int(rti_corrections))
        dist = disturbance if isinstance(disturbance, Disturbance) else sc.disturbance
        disturbed = bool(disturbance is not False and dist.enabled)
        if seed is not None:
            dist = replace(dist, seed=seed, random_phase=True)
        peak_qdd = self.reference.peak_acceleration()
        if dist.accel_fraction is not None:  # the paper's reading: a fraction of the peak |q̈_d|
            dist = replace(dist, accel_amplitude_rad_s2=dist.accel_fraction * peak_qdd)
        dist = replace(dist, accel_amplitude_rad_s2=dist.accel_amplitude_rad_s2 * accel_scale,
                       activation_amplitude=dist.activation_amplitude * accel_scale)
        plant_dist = dist if disturbed else NO_DISTURBANCE
        plant = Plant(self.plant_system, plant_dist, dt_int=sc.plant_dt_s,
                      fes_delay_s=sc.fes_delay_s)
        s_start = self.initial_state()
        if start is not None:
            s_start[A], s_start[MU] = start.a, start.mu
        plant.reset(s_start)
        self.sensor.reset(s_start)
        if start is None:
            self.estimator.reset(s_start[A], s_start[MU])
        else:
            self.estimator.reset(start.a_hat, start.mu_hat)
        leg, obstacle = self.plant_system.leg, self.obstacle  # the true toe: the plant's
        ctl_leg = self.system.leg  # the believed toe: the controller's
        landing = self.reference.landing_point
        n_max = int(np.ceil(sc.time_limit / ctl.dt))
        rec: list[tuple[float, ...]] = []  # TrajectoryStep.values(), one per control step
        decisions: list[Decision] = []
        sample_t, sample_toe = [0.0], [leg.fk(plant.state[Q])]
        mu_min = plant.state[MU].copy()  # over every plant sample
        predicted = []
        reached = False
        error: str | None = None
        wall0 = time.perf_counter()
        bar = tqdm(total=n_max, desc=f"{self.subject.name} {ctl.safety}/{ctl.solver_name}",
                   unit="step", disable=(None if progress is None else not progress),
                   leave=False)
        u_ok = True
        halved_before = ctl.solver.halved_steps if rti else 0  # RTI counts since it was built
        last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        k = 0
        for k in range(n_max):
            s = plant.state.copy()  # the truth
            s_ctl = self._belief()  # what the controller knows of it
            # the last step's model error, seen in this measurement
            bias = (self.observer.update(*last, s_ctl)
                    if last is not None and self.observer.enabled else None)
            t = k * ctl.dt
            d = ctl.step(k, s_ctl)
            p_k = ctl.parameters(k)[0]  # the step's own parameter row (with a faded bias: a copy)
            last = (s_ctl, d.u, p_k)  # what the model predicted the step from
            if bias is not None:  # in the plans from step k + 1 on, set after step k: RTI
                # prepared step k's QP while the plant moved, and a bias set before it would
                # redo that preparation after the measurement, inside the feedback
                ctl.set_accel_bias(k + 1, bias)
            u_ok &= bool(np.all(np.isfinite(d.u)) and np.all(d.u >= sys.u_min)
                         and np.all(d.u <= sys.u_max))
            z = leg.fk(s[Q])
            z_model = ctl_leg.fk(s_ctl[Q])
            X = d.solution.X if d.solution is not None else None
            toe_pred = np.asarray(self._fk_nodes(X[:, Q].T)).T if X is not None else None
            predicted.append(toe_pred)
            g = ctl.grid
            rec.append(self._record(t, s, z, g.z[k], d, self._barriers(z, s),
                                    self._clearance(z)[0], s_ctl, z_model).values())
            decisions.append(d)
            if on_step is not None:
                on_step(k, s, d, toe_pred)
            try:
                step = plant.step(d.u, ctl.dt)
            except PlantDiverged as exc:
                error = f"{exc} at control step {k}; the run stopped there"
                break
            self.sensor.record(step.samples)
            self.estimator.advance(d.u, ctl.dt)
            ctl.prepare(k + 1)  # RTI: the next linearization while the plant moves
            # ω: the controller's nominal model run from what it believed at the step's start
            self.omega.update(s_ctl, d.u, p_k, step.samples)
            for ts, ss in zip(step.times[1:], step.samples[1:], strict=True):
                sample_t.append(ts)
                sample_toe.append(leg.fk(ss[Q]))
            np.minimum(mu_min, step.samples[1:, MU].min(axis=0), out=mu_min)
            bar.update(1)
            z_new = leg.fk(plant.state[Q])
            if np.sum((z_new - landing) ** 2) <= STOP_TOLERANCE_M2 and (k + 1) * ctl.dt >= \
                    0.5 * self.reference.duration:
                reached = True
                break
        bar.close()
        wall = time.perf_counter() - wall0
        # final row: the state after the last step
        s = plant.state.copy()
        s_ctl = self._belief()
        k_end = len(rec)
        z = leg.fk(s[Q])
        rec.append(self._record(k_end * ctl.dt, s, z,
                                ctl.grid.z[min(k_end, len(ctl.grid.z) - 1)], None,
                                self._barriers(z, s), self._clearance(z)[0], s_ctl,
                                ctl_leg.fk(s_ctl[Q])).values())
        toe = np.array(sample_toe)
        clearance = self._clearance(toe)
        cols = trajectory_columns(rec)
        n_slack = int(sum(d.slack_active for d in decisions))
        n_fail = int(sum(d.fallback for d in decisions))
        mu0 = sc.fatigue.mu0
        fat = sys.fatigue
        verdicts = theorem_check(TheoremInputs(
            omega_inf=self.omega.norm_max, alpha=sc.controller.alpha,
            gamma_obstacle=ctl.gamma_obstacle, gamma_fatigue=ctl.gamma_fatigue,
            radius_m=None if obstacle is None else obstacle.radius, mu0=dict(mu0),
            T_f={m: float(fat.T_f[MUSCLE[m]]) for m in ANKLE_MUSCLES},
            T_r={m: float(fat.T_r[MUSCLE[m]]) for m in ANKLE_MUSCLES},
            min_h1_m2=None if obstacle is None else float(obstacle.barrier(toe).min()),
            shape_gain=1.0 if obstacle is None else obstacle.stretch,
            min_h={m: float(mu_min[MUSCLE[m]] - mu0[m]) for m in ANKLE_MUSCLES},
            mu_min={m: float(fat.mu_min[MUSCLE[m]]) for m in ANKLE_MUSCLES},
            robust_obstacle=ctl.safety == "robust",
            robust_fatigue=ctl.safety == "robust" and ctl.fatigue_cbf,
            exact=n_slack == 0 and n_fail == 0, fatigue_measured=sc.sensing.full_state))
        summary = RunSummary(
            status="ok" if error is None else "diverged",
            error=error,
            subject=self.subject.name,
            plant_subject=self.plant_subject.name,
            mismatch=sc.mismatch.flat(),
            safety=ctl.safety,
            fatigue_cbf=ctl.fatigue_cbf,
            solver=ctl.solver_name,
            collided=bool(np.any(clearance < 0.0)),
            min_clearance_m=None if obstacle is None else float(clearance.min()),
            reached_target=bool(reached),
            final_error_m=float(np.linalg.norm(z - landing)),
            min_mu={m: float(mu_min[MUSCLE[m]]) for m in ANKLE_MUSCLES},
            mu0=dict(mu0),
            u_within_bounds=bool(u_ok),
            solve_time_s=Stats.of([d.solve_time_s for d in decisions]),
            iterations=Stats.of([d.iterations for d in decisions]),
            n_steps=len(decisions),
            slack_steps=n_slack,
            solver_failures=n_fail,
            max_consecutive_failures=_longest_run([d.fallback for d in decisions]),
            corrected_steps=int(sum(d.corrections > 0 for d in decisions)) if rti else None,
            halved_steps=ctl.solver.halved_steps - halved_before if rti else None,
            toe_error_m=float(sc.controller.toe_error_m),
            length_uncertainty=float(sc.controller.length_uncertainty),
            observer_time_constant_s=self.observer.time_constant_s,
            accel_bias_inf_rad_s2=self.observer.d_inf,
            gamma=Gammas(obstacle=ctl.gamma_obstacle, fatigue=ctl.gamma_fatigue),
            obstacle=_obstacle_record(obstacle),
            sampling_margin_m=float(ctl.margin),
            landing_point_m=(float(landing[0]), float(landing[1])),
            disturbance=disturbed,
            disturbance_scale=float(accel_scale),
            seed=seed,
            dt_s=ctl.dt,
            horizon=ctl.N,
            simulated_time_s=float(len(decisions) * ctl.dt),
            wall_time_s=float(wall),
            omega_inf=self.omega.norm_max,
            omega_parts_inf=dict(self.omega.part_max),
            # a verdict key theorems.py adds but the schema lacks fails here, not in a reader
            theorems=Theorems(**{name: TheoremVerdict(**v) for name, v in verdicts.items()}),
            # every solver reports both phases (Ipopt: no preparation, all of it feedback)
            preparation_time_s=Stats.of([d.preparation_time_s for d in decisions]),
            feedback_time_s=Stats.of([d.feedback_time_s for d in decisions]),
            full_state=sc.sensing.full_state,
            # what the controller worked from: its estimate, or the measured μ with full_state
            min_mu_estimated={m: float(cols[f"mu_hat_{m}"].min()) for m in ANKLE_MUSCLES},
            accel_amplitude_deg_s2=float(np.rad2deg(plant_dist.accel_amplitude_rad_s2)),
            accel_fraction=float(plant_dist.accel_amplitude_rad_s2 / peak_qdd),
            fes_delay_s=sc.fes_delay_s,
            sensing_delay_s=sc.sensing.delay_s,
        )
        return RunResult(summary, cols, np.array(sample_t), toe, predicted,
                         urdf=self.system.leg.urdf, plant_urdf=self.plant_system.leg.urdf,
                         subject_file=self.subject.file, scenario_file=sc.file,
                         end_state=s, end_estimate=(self.estimator.a.copy(),
                                                    self.estimator.mu.copy()))

    def _belief(self) -> np.ndarray:
        """The state the controller works from: the measured q, q̇ (late, noisy) and its
        estimates of a and μ — or, with ``[sensing] full_state``, the measured a and μ."""
        q, dq, late = self.sensor.measure()
        if self.scenario.sensing.full_state:
            return pack_state(q, dq, late[A], late[MU])
        return pack_state(q, dq, self.estimator.a, self.estimator.mu)

    def _barriers(self, z: np.ndarray, s: np.ndarray) -> np.ndarray:
        """True h₁ [m²] (‖z − z_c‖² − R² for a disc; NaN without an obstacle), h₂ = μ_pf − μ₀,
        h₃ = μ_df − μ₀ (no OCP margin)."""
        mu0 = self.scenario.fatigue.mu0
        h1 = np.nan if self.obstacle is None else float(self.obstacle.barrier(z)[0])
        return np.array([h1, *(fatigue_of(s, m) - mu0[m] for m in ANKLE_MUSCLES)])

    def _clearance(self, points: np.ndarray) -> np.ndarray:
        """The true toe's signed distance [m] to the obstacle at ``points`` (n, 2) or (2,):
        < 0 inside; +inf without an obstacle (nothing to collide with)."""
        if self.obstacle is None:
            return np.full(len(np.atleast_2d(points)), np.inf)
        return self.obstacle.clearance(points)

    @staticmethod
    def _record(t: float, s: np.ndarray, z: np.ndarray, zd: np.ndarray, d: Decision | None,
                h: np.ndarray, clearance: float, s_ctl: np.ndarray,
                z_model: np.ndarray) -> TrajectoryStep:
        """One row of ``trajectory.csv``: the true state s at time t [s], the true toe z and its
        reference zd [m], barriers h, clearance [m], and what the controller believed: s_ctl,
        toe z_model [m]; d None: the final state, no decision."""
        return TrajectoryStep(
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


def run(subject: Subject, scenario: Scenario | None = None, *, safety: str | None = None,
        solver: str = "ipopt", fatigue_cbf: bool = True, disturbance: bool = True,
        seed: int | None = None, progress: bool | None = None, on_step=None,
        plant_subject: Subject | None = None) -> RunResult:
    """One closed-loop swing (builds plant and controller; see :class:`ClosedLoop`, also for
    ``plant_subject``)."""
    loop = ClosedLoop(subject, scenario, solver=solver, safety=safety, fatigue_cbf=fatigue_cbf,
                      plant_subject=plant_subject)
    return loop.run(disturbance=disturbance, seed=seed, progress=progress, on_step=on_step)
