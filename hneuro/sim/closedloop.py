"""The closed loop (measure → solve → apply for one step → disturb), in three parts.

- **Build** (:class:`ClosedLoop`): the controller's system, reference, MPC and solver, the
  estimator, observer and ω meter — everything expensive, once per subject and scenario
  *structure* (:func:`structure_key`: horizon, Δt, solver, weights, …).
- **Configure** (:meth:`ClosedLoop.configure`): a scenario of the same structure — another safety
  form, γ, obstacle, disturbance, person (``[mismatch]``), FES delay or sensing — set as
  parameters on what is built; nothing is rebuilt but the plant's own system (kept for a few
  people). A scenario comes from a file or from :func:`hneuro.io.scenario.override`, the one way
  to vary a setting.
- **Run** (:meth:`ClosedLoop.run`): the step loop; a :class:`~hneuro.sim.recorder.SwingRecorder`
  keeps what happened and makes the :class:`~hneuro.sim.recorder.RunResult`.

``hneuro.run(subject, scenario)`` does all three once. The run folder's format — file names,
columns, summary keys — is declared once, in :mod:`hneuro.io.runfolder`. Clearance is checked on
every plant sample (the plant integrates at 1 ms or finer), not only at control steps.
"""

from __future__ import annotations

import functools
import time
from collections import deque
from dataclasses import dataclass, replace

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from hneuro.control.controller import Decision, MpcController, place_obstacle
from hneuro.control.ekf import FilterState, PersonEstimator
from hneuro.control.estimator import ActivationFatigueEstimator
from hneuro.control.margins import Margins
from hneuro.control.observer import AccelerationBiasObserver
from hneuro.control.problem import LAYOUT
from hneuro.control.reference import Reference
from hneuro.control.start import check_safe_start, toe_off_state
from hneuro.io.mismatch import Mismatch
from hneuro.io.names import ANKLE_MUSCLES
from hneuro.io.scenario import (
    NO_DISTURBANCE,
    ControllerSettings,
    Disturbance,
    EstimatorSpec,
    ObstacleSpec,
    Scenario,
    SensingSpec,
)
from hneuro.io.subject import Subject
from hneuro.model.layout import MU, NA, A, Q, fatigue_of, pack_state
from hneuro.model.obstacle import ObstacleShape
from hneuro.model.people import People
from hneuro.model.plant import Plant, PlantDiverged, PlantStep
from hneuro.model.system import Neuroprosthesis
from hneuro.sim.recorder import RunResult, SwingRecorder
from hneuro.sim.sensing import Sensor
from hneuro.sim.theorems import OmegaMeter

__all__ = ["ClosedLoop", "RunResult", "StepTiming", "SwingStart", "apply_period",
           "felt_latency", "run", "step_timing", "structure_key"]

# The QPs' matrices are small (N·nu ≈ 120 rows), so BLAS threads only contend: with another
# process on this 2-core machine, OpenBLAS's two threads made the RTI preparation 5× slower
# (31 vs 6 ms per step) and a session 2.5× slower; with one thread the swing runs at the same
# speed as alone. Every swing runs with one BLAS thread (the caller's setting is restored).
BLAS_THREADS = 1
STOP_TOLERANCE_M2 = 1e-4  # the paper's stopping rule ‖z − z_d‖² ≤ 1e-4, at the landing point
LATENCY_WINDOW = 10  # steps whose felt latency a "measured" loop expects (their median)
# [controller] keys a built controller takes as parameters (the rest shape its OCP or solver)
PARAMETER_CONTROLLER_KEYS = ("safety", "fatigue_cbf", "gamma_obstacle", "gamma_fatigue",
                             "observer_time_constant_s", "margin_kappa", "latency",
                             "latency_compensation")


def structure_key(scenario: Scenario) -> str:
    """What a built :class:`ClosedLoop` cannot change by :meth:`~ClosedLoop.configure`: the
    scenario without its parameter parts (obstacle, disturbance, plant, sensing, mismatch and
    :data:`PARAMETER_CONTROLLER_KEYS`, the estimator). Two scenarios with the same key share
    one loop."""
    defaults = ControllerSettings()
    ctl = replace(scenario.controller,
                  **{k: getattr(defaults, k) for k in PARAMETER_CONTROLLER_KEYS})
    bare = replace(scenario, obstacle=ObstacleSpec(), disturbance=Disturbance(),
                   plant_dt_s=0.0, fes_delay_s=0.0, sensing=SensingSpec(), mismatch=Mismatch(),
                   estimator=EstimatorSpec(), controller=ctl, file=None)
    return repr(bare)


def _one_blas_thread(method):
    """Run ``method`` with :data:`BLAS_THREADS` BLAS threads, restoring the caller's after."""
    @functools.wraps(method)
    def limited(*args, **kwargs):
        with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):
            return method(*args, **kwargs)
    return limited


@dataclass(frozen=True)
class SwingStart:
    """Activations and fatigue states at toe-off, true and as the controller estimates them:
    a session's swings after the first start from the end of the rest before them."""

    a: np.ndarray  # (6,) ACTUATORS order
    mu: np.ndarray  # (4,) FES_MUSCLES order
    a_hat: np.ndarray  # (6,) the estimator's
    mu_hat: np.ndarray  # (4,)
    filter: FilterState | None = None  # the EKF's, when it estimates (hneuro.control.ekf)


@dataclass(frozen=True)
class StepTiming:
    """One step's timing [s]: the device's measured ``latency`` (measurement → command) and
    ``cycle`` (the period's whole work), the latency the plant felt (``applied``; the whole
    period when the command ``missed`` it) and how late the next step's work begins."""

    latency: float
    cycle: float
    applied: float
    missed: bool
    late_by_next: float


class ClosedLoop:
    """Plant + controller for one subject and scenario structure; :meth:`configure` sets a
    scenario, :meth:`run` performs one swing.

    The plant is another person when ``plant_subject`` is given or the scenario has a
    ``[mismatch]``: :attr:`plant_subject` is ``mismatched_subject(plant_subject or subject,
    scenario.mismatch)``, simulated on its own :attr:`plant_system` (its URDF, segments,
    muscles, passive moments and motors, its own Pinocchio model). The controller keeps
    ``subject``'s model; the true toe (clearance, collision, ``toe_samples.csv``) is the plant
    leg's. A plant equal to ``subject`` reuses the controller's system: the run is then the
    same, bit for bit, as without a plant of its own.

    ``compiled=False`` skips the C compilation of the derivatives (right for a subject used for
    one swing only). ``check_swing=False`` builds even when the subject's actuators cannot
    produce the desired swing's torque (:meth:`Reference.check_feasible`, a file's error
    otherwise): a campaign's model of a heavier person is such a subject, and its swing is
    still the experiment.
    """

    def __init__(self, subject: Subject, scenario: Scenario | None = None, *,
                 system: Neuroprosthesis | None = None,
                 compiled: bool = True, plant_subject: Subject | None = None,
                 check_swing: bool = True):
        sc = scenario or Scenario()
        self.subject = subject
        self.system = system or Neuroprosthesis(subject)
        self.people = People(self.system, plant_subject or subject)
        # Errors about the swing name the scenario file, or the subject's with the defaults.
        self.file = sc.file or subject.file
        self.reference = Reference(self.system, sc.swing, mu_d=sc.fatigue.mu_d6(), file=self.file)
        if check_swing:
            self.reference.check_feasible()
        self.scenario = sc
        self.obstacle = place_obstacle(sc, self.reference)
        # before anything expensive is built
        check_safe_start(self.system, self.reference, self.obstacle, sc, self.file)
        c = sc.controller
        self.controller = MpcController(self.system, sc, self.reference, self.obstacle,
                                        solver=c.solver, safety=c.safety,
                                        fatigue_cbf=c.fatigue_cbf,
                                        compiled=compiled)
        desc = self.controller.problem.description
        # What the device estimates instead of measuring: a, μ from the inputs it sent, or
        # with the EKF (built when a scenario first asks for it) also the person's numbers.
        self.open_loop = ActivationFatigueEstimator(self.system, desc.n_sub)
        self.ekf: PersonEstimator | None = None
        self.margins: Margins | None = None
        self._compiled = compiled
        model = self.controller.problem.model_integrator()
        self.observer = AccelerationBiasObserver(model, LAYOUT.slices["accel_bias"], c.dt_s,
                                                 c.observer_time_constant_s)
        self._fk_nodes = self.system.leg.casadi()["fk"].map(desc.N + 1)  # predicted toe paths
        self.omega = OmegaMeter(self.system.leg, model, desc.n_sub, c.alpha,
                                true_leg=self.system.leg)
        self._structure = structure_key(sc)
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # observer's step
        # the input the plant holds until the next command takes effect, and the latencies
        # the plant felt lately (what latency compensation expects, "measured")
        self._u_held = np.zeros(NA)
        self._felt: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self.configure(sc)

    # ------------------------------------------------------------ configure
    def configure(self, scenario: Scenario) -> None:
        """The scenario of the next swings, set as parameters on what is built: what the
        device senses, the safety form and its gains, the fatigue ZCBFs, the obstacle, the
        observer and the person (``[mismatch]``; FES delay and disturbance are read per swing).
        A scenario of another structure (:func:`structure_key`) needs a new loop:
        :class:`ValueError`."""
        if structure_key(scenario) != self._structure:
            raise ValueError("this scenario changes what the loop was built for (horizon, Δt, "
                             "solver, weights, swing, …): build a new ClosedLoop")
        self.scenario, c = scenario, scenario.controller
        self.file = scenario.file or self.subject.file
        # What the device measures (q, q̇, late and noisy): reset per swing.
        self.sensor = Sensor(scenario.sensing, scenario.plant_dt_s)
        self.controller.set_variant(c.safety, c.fatigue_cbf, c.gamma_obstacle, c.gamma_fatigue)
        self.obstacle = place_obstacle(scenario, self.reference)
        self.controller.set_obstacle(self.obstacle)
        check_safe_start(self.system, self.reference, self.obstacle, scenario, self.file)
        self.observer.set_time_constant(c.observer_time_constant_s)
        self.plant_subject, self.plant_system = self.people.of(scenario.mismatch)
        self.omega.true_leg = self.plant_system.leg
        if scenario.estimator.kind == "ekf":
            if self.ekf is None:
                problem = self.controller.problem
                self.ekf = PersonEstimator(self.system, problem.model_integrator(),
                                           problem.layout, c.dt_s, compiled=self._compiled)
                self.margins = Margins(self.system, self.ekf, c.horizon)
            self.ekf.configure(scenario.estimator, scenario.sensing)

    @property
    def filtering(self) -> bool:
        """The EKF estimates (``[estimator] kind = "ekf"``), not the open-loop model."""
        return self.scenario.estimator.kind == "ekf"

    @property
    def estimator(self) -> ActivationFatigueEstimator | PersonEstimator:
        """What estimates a and μ this swing (``.a``, ``.mu``)."""
        return self.ekf if self.filtering else self.open_loop

    def set_obstacle(self, obstacle: ObstacleShape | None) -> None:
        """The obstacle of the next swings (a disc, an ellipse, or None: none), for a
        session's own obstacles; nothing is rebuilt."""
        self.controller.set_obstacle(obstacle)
        self.obstacle = obstacle
        check_safe_start(self.system, self.reference, obstacle, self.scenario, self.file)

    def set_reference(self, reference: Reference) -> None:
        """The desired swing of the next swings (a session's risen step), checked feasible;
        the obstacle stays where it is. Nothing is rebuilt."""
        reference.check_feasible()
        self.reference = reference
        self.controller.set_reference(reference)

    def initial_state(self) -> np.ndarray:
        """Toe-off on the controller's grid (:func:`~hneuro.control.start.toe_off_state`)."""
        return toe_off_state(self.system, self.controller.grid,
                             self.scenario.fatigue.mu_initial)

    # ------------------------------------------------------------ run
    def plant_disturbance(self) -> tuple[Disturbance, float]:
        """The disturbance the plant sees this swing (its amplitude resolved against the
        reference's peak |q̈_d| and scaled), and that peak [rad/s²]."""
        dist = self.scenario.disturbance
        peak_qdd = self.reference.peak_acceleration()
        if dist.accel_fraction is not None:  # the paper's reading: a fraction of the peak |q̈_d|
            dist = replace(dist, accel_amplitude_rad_s2=dist.accel_fraction * peak_qdd)
        dist = replace(dist, accel_amplitude_rad_s2=dist.accel_amplitude_rad_s2 * dist.scale,
                       activation_amplitude=dist.activation_amplitude * dist.scale)
        return (dist if dist.enabled else NO_DISTURBANCE), peak_qdd

    def _begin(self, start: SwingStart | None) -> tuple[Plant, SwingRecorder]:
        """Reset everything a swing could leave behind; the plant at toe-off."""
        plant, s0, dist, peak_qdd = self.begin_plant(start)
        start_time = self.begin_controller(start)
        return plant, SwingRecorder(self, s0, dist, peak_qdd, start_time)

    def begin_plant(self, start: SwingStart | None = None
                    ) -> tuple[Plant, np.ndarray, Disturbance, float]:
        """The person's side of a swing's start (what a device simulates): the plant at
        toe-off with this swing's disturbance, the sensor and the ω meter reset. Returns the
        plant, its state at toe-off, the disturbance and the reference's peak |q̈_d|
        (:meth:`plant_disturbance`). ``start`` as for :meth:`run`."""
        sc = self.scenario
        self.omega.reset()
        dist, peak_qdd = self.plant_disturbance()
        plant = Plant(self.plant_system, dist, dt_int=sc.plant_dt_s, fes_delay_s=sc.fes_delay_s)
        s0 = self.initial_state()
        if start is not None:
            s0[A], s0[MU] = start.a, start.mu
        plant.reset(s0)
        self.sensor.reset(s0)
        return plant, s0, dist, peak_qdd

    def begin_controller(self, start: SwingStart | None = None) -> float:
        """The controller's side of a swing's start (what a server does before toe-off): the
        controller, observer and estimator reset to what it believes at toe-off, and the first
        plan prepared (:meth:`MpcController.start`, not inside step 0). Returns that
        preparation's time [s]. ``start`` as for :meth:`run`."""
        ctl = self.controller
        ctl.reset()
        self.observer.reset()
        believed = self.initial_state()  # what the controller expects at toe-off
        if start is not None:
            believed[A], believed[MU] = start.a_hat, start.mu_hat
        if self.filtering:
            self.ekf.reset(believed, None if start is None else start.filter)
        else:
            self.open_loop.reset(believed[A], believed[MU])
        self._last = None  # the observer's previous step
        # until step 0's command: in stance the device drove the activations it believes in
        self._u_held = believed[A].copy()
        return ctl.start(believed)

    @_one_blas_thread
    def run(self, *, start: SwingStart | None = None, progress: bool | None = None,
            on_step=None) -> RunResult:
        """One swing of the configured scenario. ``on_step(k, state, decision, toe_prediction)``
        is called after each solve (for live views). ``start``: a and μ at toe-off, true and
        estimated (default: the reference's a and the scenario's μ(t₀), known exactly).

        Each step is the device's period: measure, :meth:`decide` (the command), then
        :meth:`after_command` (the work for the next step) — both timed — and the plant runs
        the period. With ``[controller] latency`` the plant gets the previous input for the
        latency into the period (:func:`apply_period`). The first plan is prepared before toe-off
        (:meth:`MpcController.start`), its time reported apart (``start_time_s``).

        If the plant's state becomes non-finite the swing stops there: the result holds the
        trajectory so far, ``run_summary.status == "diverged"`` and ``run_summary.error`` says
        when and which states.
        """
        ctl = self.controller
        plant, rec = self._begin(start)
        landing = self.reference.landing_point
        n_max = int(np.ceil(self.scenario.time_limit / ctl.dt))
        reached, error = False, None
        wall0 = time.perf_counter()
        bar = tqdm(total=n_max, desc=f"{self.subject.name} {ctl.safety}/{ctl.solver_name}",
                   unit="step", disable=(None if progress is None else not progress),
                   leave=False)
        halved_before = ctl.solver.counters()["halved_steps"]
        late_by = 0.0  # [s] how late this step's work starts (the last ones overran)
        for k in range(n_max):
            s = plant.state.copy()  # the truth
            q, dq, late = self.sensor.measure()
            u_prev = self._u_held  # what the plant holds until this step's command
            u_held = ctl.held_input()  # what the device applies if this command comes late
            t0 = time.perf_counter()
            s_ctl, d = self.decide(k, q, dq, late)
            latency = time.perf_counter() - t0
            toe_pred = self.predicted_toe(d)
            rec.step(k * ctl.dt, s, s_ctl, d, toe_pred)  # the estimate the command came from
            if on_step is not None:
                on_step(k, s, d, toe_pred)
            mode = self.scenario.controller.latency
            applied, missed = felt_latency(mode, ctl.dt, latency, late_by)
            t1 = time.perf_counter()
            p_k = self.after_command(k, s_ctl, d, applied_s=applied,
                                     u_before=u_held if missed and u_held is not None
                                     else u_prev)
            timing = step_timing(mode, ctl.dt, latency, latency + time.perf_counter() - t1,
                                 late_by)
            rec.timed(timing)
            late_by = timing.late_by_next
            self.note_latency(timing.applied)
            try:
                step = apply_period(plant, d.u, u_prev if u_held is None or not timing.missed
                                    else u_held, timing, ctl.dt)
            except PlantDiverged as exc:
                error = f"{exc} at control step {k}; the run stopped there"
                break
            self.sensor.record(step.samples)
            # ω: the controller's nominal model run from what it believed at the step's start
            self.omega.update(s_ctl, d.u, p_k, step.samples)
            rec.samples(step)
            bar.update(1)
            z_new = self.plant_system.leg.fk(plant.state[Q])
            if np.sum((z_new - landing) ** 2) <= STOP_TOLERANCE_M2 and (k + 1) * ctl.dt >= \
                    0.5 * self.reference.duration:
                reached = True
                break
        bar.close()
        wall = time.perf_counter() - wall0
        s_end = plant.state.copy()
        rec.step(len(rec.rows) * ctl.dt, s_end, self._belief(*self.sensor.measure()), None)
        return rec.result(s_end, reached=reached, error=error, wall_time_s=wall,
                          halved_steps=ctl.solver.counters()["halved_steps"] - halved_before)

    # ------------------------------------------------------------ the device's work
    def decide(self, k: int, q: np.ndarray, dq: np.ndarray,
               late: np.ndarray | None = None) -> tuple[np.ndarray, Decision]:
        """From step k's measurement (q [rad], q̇ [rad/s]; ``late``: the whole delayed true
        state, read only with ``[sensing] full_state``) to its command: the estimator's
        update and the solver's feedback — the latency a device feels. Returns the belief the
        controller worked from and its decision (``d.u`` within bounds)."""
        s_ctl = self._belief(q, dq, late)
        x0 = s_ctl
        h = self.expected_latency()
        if h > 0.0 and self.scenario.controller.latency_compensation:
            x0 = self.controller.ahead(k, s_ctl, self._u_held, h)
        return s_ctl, self.controller.step(k, x0)

    def note_latency(self, felt: float) -> None:
        """How far into its period [s] the last command took effect (what the plant, or a
        device over the socket, felt): what ``latency = "measured"`` compensation expects."""
        if np.isfinite(felt) and felt >= 0.0:
            self._felt.append(float(felt))

    def expected_latency(self) -> float:
        """The latency [s] the next command is expected to take effect after its measurement
        (``[controller] latency``: 0 for none, the fixed time, or the median of the last
        :data:`LATENCY_WINDOW` steps' felt latencies when measured)."""
        mode = self.scenario.controller.latency
        if mode == "none":
            return 0.0
        if mode == "measured":
            return float(np.median(self._felt)) if self._felt else 0.0
        return float(mode)

    def predicted_toe(self, d: Decision) -> np.ndarray | None:
        """The toe path (N + 1, 2) [m] of decision d's plan on the controller's leg (None
        without a plan)."""
        X = d.solution.X if d.solution is not None else None
        return np.asarray(self._fk_nodes(X[:, Q].T)).T if X is not None else None

    def after_command(self, k: int, s_ctl: np.ndarray, d: Decision, *,
                      applied_s: float | None = None,
                      u_before: np.ndarray | None = None) -> np.ndarray:
        """The work after step k's command has left, before the next measurement: the bias
        observer (its estimate in the plans from k + 1 on: RTI prepares step k + 1 next), the
        estimator's numbers and margins, its prediction over the period, and the next RTI
        preparation. Returns step k's own parameter row (what the model predicted from).

        The estimator and the observer predict the period with the input the plant got: the
        previous one (``u_before``, default the last command) for ``applied_s`` [s] (default
        :meth:`expected_latency`; the period on a deadline miss), then ``d.u`` — the open-loop
        estimate exactly, in two parts; the EKF and the observer, whose transitions are the
        OCP's interval, with the period's mean input, the zero-order hold to first order. Told
        the command acted all period, the filter learnt the latency as the person (10 ms: the
        EKF's default collided in 6 of 6 people where its consider form, which learns nothing,
        cleared all by 63-97 mm)."""
        ctl = self.controller
        p_k = ctl.parameters(k)[0].copy()
        h = self.expected_latency() if applied_s is None else applied_s
        before = self._u_held if u_before is None else u_before
        w = min(max(h / ctl.dt, 0.0), 1.0)
        u_eff = d.u if w == 0.0 else w * before + (1.0 - w) * d.u
        if self._last is not None and self.observer.enabled:
            ctl.set_accel_bias(k + 1, self.observer.update(*self._last, s_ctl))
        self._last = (s_ctl, u_eff, p_k)
        self._u_held = d.u  # until the next command takes effect
        if self.filtering:
            self._adapt(k, d, d.solution.X if d.solution is not None else None)
            self.ekf.advance(u_eff, p_k)
        elif 0.0 < w < 1.0:  # the open-loop estimate integrates in closed form: exactly
            self.open_loop.advance(before, w * ctl.dt)
            self.open_loop.advance(d.u, (1.0 - w) * ctl.dt)
        else:
            self.open_loop.advance(before if w == 1.0 else d.u, ctl.dt)
        ctl.prepare(k + 1)  # RTI: the next linearization while the plant moves
        return p_k

    def _adapt(self, k: int, d, X: np.ndarray | None) -> None:
        """After step k's solve: the EKF's numbers become the model of the plans from k + 1 on
        (``[estimator] adapt``), and its uncertainty along this plan their margins
        (``[controller] margin_kappa``)."""
        ctl, sc = self.controller, self.scenario
        if sc.estimator.adapt:
            ctl.set_model_numbers(k + 1, self.ekf.theta)
        kappa = sc.controller.margin_kappa
        if kappa > 0.0 and X is not None and d.solution is not None:
            backoff = self.margins.of_plan(X, d.solution.U, ctl.parameters(k), kappa,
                                           self.obstacle)
            if backoff is not None:  # else the margins set at the steps before stay
                ctl.set_margins(k + 1, *backoff)

    def _belief(self, q: np.ndarray, dq: np.ndarray, late: np.ndarray | None) -> np.ndarray:
        """The state the controller works from: the measured q, q̇ (late, noisy) and its
        estimates of a and μ — or, with ``[sensing] full_state``, the measured a and μ (from
        ``late``, the delayed true state). The EKF takes the measurement in first."""
        if self.scenario.sensing.full_state:
            if late is None:
                raise ValueError("[sensing] full_state needs the measured a and μ")
            return pack_state(q, dq, late[A], late[MU])
        if self.filtering:
            self.ekf.update(q, dq)
        return pack_state(q, dq, self.estimator.a, self.estimator.mu)

    def barriers(self, z: np.ndarray, s: np.ndarray) -> np.ndarray:
        """True h₁ [m²] (‖z − z_c‖² − R² for a disc; NaN without an obstacle), h₂ = μ_pf − μ₀,
        h₃ = μ_df − μ₀ (no OCP margin)."""
        mu0 = self.scenario.fatigue.mu0
        h1 = np.nan if self.obstacle is None else float(self.obstacle.barrier(z)[0])
        return np.array([h1, *(fatigue_of(s, m) - mu0[m] for m in ANKLE_MUSCLES)])

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """The true toe's signed distance [m] to the obstacle at ``points`` (n, 2) or (2,):
        < 0 inside; +inf without an obstacle (nothing to collide with)."""
        if self.obstacle is None:
            return np.full(len(np.atleast_2d(points)), np.inf)
        return self.obstacle.clearance(points)


def step_timing(mode: str | float, dt: float, latency: float, cycle: float,
                late_by: float) -> StepTiming:
    """A step's timing under ``[controller] latency = mode`` ("none", "measured" or a fixed
    time [s]), control step ``dt`` [s]: the measured ``latency`` [s] (measurement → command)
    and ``cycle`` [s] (the period's whole work), and ``late_by`` [s], how late the step's
    work began because the steps before overran (measured mode only).

    Measured: the plant feels ``late_by + latency``; at or past the period the command missed
    it, and whatever of ``late_by + cycle`` runs past the period delays the next step."""
    applied, missed = felt_latency(mode, dt, latency, late_by)
    late_by_next = max(0.0, late_by + cycle - dt) if mode == "measured" else 0.0
    return StepTiming(latency, cycle, applied, missed, late_by_next)


def felt_latency(mode: str | float, dt: float, latency: float,
                 late_by: float) -> tuple[float, bool]:
    """How far into its period [s] a command computed in ``latency`` [s] takes effect, and
    whether it missed the period (then: the whole period), under ``[controller] latency =
    mode`` (:func:`step_timing`); known as soon as the command is."""
    if mode == "none":
        return 0.0, False
    if mode == "measured":
        felt = late_by + latency
        return (dt, True) if felt >= dt else (felt, False)
    return float(mode), False


def apply_period(plant: Plant, u: np.ndarray, u_before: np.ndarray, timing: StepTiming,
                 dt: float) -> PlantStep:
    """One period ``dt`` [s] on the plant: ``u_before`` for the latency the plant feels
    (``timing.applied``, resolved to the plant's integration step), then the new command
    ``u``; on a deadline miss ``u_before`` (then the last plan's next input) for the whole
    period. The samples of both parts, as one :class:`PlantStep`."""
    n = int(round(timing.applied / plant.dt_int))
    if timing.missed or n >= int(round(dt / plant.dt_int)):
        return plant.step(u_before, dt)
    if n == 0:
        return plant.step(u, dt)
    first = plant.step(u_before, n * plant.dt_int)
    rest = plant.step(u, dt - n * plant.dt_int)
    return PlantStep(rest.state, np.concatenate([first.times, rest.times[1:]]),
                     np.vstack([first.samples, rest.samples[1:]]),
                     first.saturated or rest.saturated)


def run(subject: Subject, scenario: Scenario | None = None, *, progress: bool | None = None,
        on_step=None, plant_subject: Subject | None = None) -> RunResult:
    """One closed-loop swing of ``scenario`` (builds plant and controller; see
    :class:`ClosedLoop`, also for ``plant_subject``). Vary a setting with
    :func:`hneuro.io.scenario.override`: ``run(s, override(sc, {"controller.safety":
    "robust"}))``."""
    loop = ClosedLoop(subject, scenario, plant_subject=plant_subject)
    return loop.run(progress=progress, on_step=on_step)

