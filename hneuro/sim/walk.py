"""Walking: a session of many swings of the stimulated leg, fatigue carried from one to the next.

``hneuro.walk(subject, scenario, session)`` runs :class:`~hneuro.io.session.Session`'s swings
on one :class:`~hneuro.sim.closedloop.ClosedLoop` (built once; each swing only changes the
obstacle, the reference of a risen step and the state at toe-off) and returns a
:class:`WalkResult`; ``result.save(DIR)`` writes the session folder
(:mod:`hneuro.io.sessionfolder`).

Between two swings the leg stands for ``rest_s``: its posture restarts at the swing-start
posture (the stance leg is not modelled), while a and μ evolve in closed form
(:mod:`hneuro.model.rest`) under the stance input — motors 0, each FES muscle its
``stance_activation`` — the true ones with the plant's time constants, the controller's
estimates with its model's (with ``[sensing] full_state`` the controller measures them
instead, and the estimate is not used).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from hneuro.control.controller import path_point, place_obstacle
from hneuro.control.reference import Reference
from hneuro.io.errors import ConfigError
from hneuro.io.names import ACTUATORS, ANKLE_MUSCLES, FES_MUSCLES
from hneuro.io.scenario import Scenario, override
from hneuro.io.session import Session
from hneuro.io.sessionfolder import SessionSummary, step_dir, write_session
from hneuro.io.subject import Subject
from hneuro.model.layout import FES_INDEX, MU, A
from hneuro.model.obstacle import ObstacleShape
from hneuro.model.rest import rest_activation, rest_fatigue
from hneuro.model.system import Neuroprosthesis
from hneuro.sim.closedloop import ClosedLoop, RunResult, SwingStart


@dataclass
class WalkResult:
    """A finished session: its summary, one ``steps.csv`` row per swing and every swing's
    :class:`~hneuro.sim.closedloop.RunResult`."""

    summary: SessionSummary
    rows: list[dict[str, float]]
    runs: list[RunResult] = field(repr=False)

    def save(self, out_dir: str | Path) -> Path:
        """Write the session folder: ``session.json``, ``steps.csv`` and ``steps/NNN/``."""
        for k, run in enumerate(self.runs, start=1):
            run.save(step_dir(out_dir, k))
        return write_session(out_dir, self.summary, self.rows)


def stance_input(session: Session) -> np.ndarray:
    """The input held during a rest (6,): motors 0, each FES muscle its stance activation."""
    u = np.zeros(len(ACTUATORS))
    u[FES_INDEX] = [session.stance_activation[m] for m in FES_MUSCLES]
    return u


def rest(system: Neuroprosthesis, a: np.ndarray, mu: np.ndarray, u: np.ndarray,
         duration: float) -> tuple[np.ndarray, np.ndarray]:
    """(a (6,), μ (4,)) after ``duration`` [s] of rest with ``u`` held, by ``system``'s (3), (2)."""
    fat = system.fatigue
    a_end = rest_activation(a, u, duration, system.T_act)
    mu_end = rest_fatigue(mu, a[FES_INDEX], u[FES_INDEX], duration, system.T_act[FES_INDEX],
                          fat.T_f, fat.T_r, fat.mu_min)
    return a_end, mu_end


class Walk:
    """A session on one closed loop: build once, :meth:`run` the swings."""

    def __init__(self, subject: Subject, scenario: Scenario | None = None,
                 session: Session | None = None, *, plant_subject: Subject | None = None,
                 compiled: bool = True):
        self.session = session or Session.default()
        self.loop = ClosedLoop(subject, scenario, plant_subject=plant_subject,
                               compiled=compiled)
        self.scenario = self.loop.scenario
        self._level = self.loop.reference
        self._risen: dict[float, Reference] = {}  # rise [m] -> its reference, built once
        self.file = self.session.file or self.scenario.file or subject.file
        for step in range(1, self.session.steps + 1):  # bad rises fail before any swing runs
            self.reference_of(step)

    def reference_of(self, step: int) -> Reference:
        """Swing ``step``'s reference: the scenario's, or for a rise one landing that much
        higher (feasibility checked; an infeasible one is bad input naming the step)."""
        rise = self.session.rise_of(step)
        if rise == 0.0:
            return self._level
        if rise not in self._risen:
            level = self._level
            target = level.landing_point + np.array([0.0, rise])
            spec = replace(level.spec, landing_point_m=(float(target[0]), float(target[1])))
            key = self._rise_key(step)
            try:
                ref = Reference(self.loop.system, spec, mu_d=level.mu_d, file=self.file)
                ref.check_feasible()
            except ConfigError as exc:
                raise ConfigError(self.file, key, f"step {step} cannot land {rise:+g} m "
                                  f"higher: {exc.problem}") from None
            self._risen[rise] = ref
        return self._risen[rise]

    def _rise_key(self, step: int) -> str:
        index = max(i for i, r in enumerate(self.session.rises, 1) if step >= r.from_step)
        return f"walk.rises[{index}].rise_m"

    def obstacle_of(self, step: int, reference: Reference) -> ObstacleShape | None:
        """Swing ``step``'s obstacle, placed on its own reference's path (None: none)."""
        if self.session.scenario_obstacle:
            return place_obstacle(self.scenario, reference)
        ob = self.session.obstacle_of(step)
        if ob is None:
            return None
        center = path_point(reference, ob.along_swing, ob.below_path_m)
        return ObstacleShape((float(center[0]), float(center[1])), ob.semi_axes_m,
                             ob.angle_rad)

    def _prepare(self, step: int) -> float:
        """Set the loop up for swing ``step``; returns its rise [m]."""
        loop = self.loop
        ref = self.reference_of(step)
        if ref is not loop.reference:
            loop.set_reference(ref)
        try:
            loop.set_obstacle(self.obstacle_of(step, ref))
        except ConfigError as exc:
            index = [i for i, ob in enumerate(self.session.obstacles, 1)
                     if ob.steps is None or step in ob.steps]
            key = f"walk.obstacles[{index[-1]}]" if index else "obstacle"
            raise ConfigError(self.file, key, f"step {step}: {exc.problem}") from None
        return self.session.rise_of(step)

    def run(self, *, seed: int | None = None, progress: bool | None = None) -> WalkResult:
        """Every swing of the session in order. ``seed``: swing k draws random disturbance
        phases from (seed, k); None: the scenario's disturbance on every swing."""
        loop, session = self.loop, self.session
        u_rest = stance_input(session)
        wall0 = time.perf_counter()
        start: SwingStart | None = None
        rows: list[dict[str, float]] = []
        runs: list[RunResult] = []
        t_session = 0.0
        bar = tqdm(total=session.steps, desc=f"walk {loop.subject.name}", unit="step",
                   disable=None if progress is None else not progress)
        for step in range(1, session.steps + 1):
            if seed is not None:
                step_seed = int(np.random.SeedSequence([seed, step]).generate_state(1)[0])
                loop.configure(override(self.scenario, {"disturbance.seed": step_seed,
                                                        "disturbance.random_phase": True}))
            rise = self._prepare(step)
            result = loop.run(progress=False, start=start)
            runs.append(result)
            rows.append(self._row(step, result, rise, t_session))
            bar.update(1)
            t_session += result.run_summary.simulated_time_s + session.rest_s
            if result.run_summary.status != "ok":
                break
            s_end, (a_hat, mu_hat) = result.end_state, result.end_estimate
            a, mu = rest(loop.plant_system, s_end[A], s_end[MU], u_rest, session.rest_s)
            carried = None
            if result.end_filter is not None:  # the EKF, through the rest at its estimates
                carried = loop.ekf.after_rest(result.end_filter, u_rest, session.rest_s)
                a_hat, mu_hat = carried.z[A], carried.z[MU]
            else:
                a_hat, mu_hat = rest(loop.system, a_hat, mu_hat, u_rest, session.rest_s)
            start = SwingStart(a=a, mu=mu, a_hat=a_hat, mu_hat=mu_hat, filter=carried)
        bar.close()
        return WalkResult(self._summary(rows, runs, t_session - session.rest_s,
                                        time.perf_counter() - wall0), rows, runs)

    def _row(self, step: int, result: RunResult, rise: float, t0: float) -> dict[str, float]:
        """The ``steps.csv`` row of one swing (true μ unless estimated is said)."""
        s, c = result.run_summary, result.columns
        exo = self.loop.plant_subject.exoskeleton
        clearance = np.nan if s.min_clearance_m is None else s.min_clearance_m
        row = {"step": step, "collided": float(s.collided), "min_clearance_m": clearance,
               "reached_target": float(s.reached_target), "final_error_m": s.final_error_m}
        for m in ANKLE_MUSCLES:
            row[f"mu_{m}_start"] = float(c[f"mu_{m}"][0])
            row[f"mu_{m}_end"] = float(c[f"mu_{m}"][-1])
            row[f"mu_hat_{m}_end"] = float(c[f"mu_hat_{m}"][-1])
            row[f"mean_a_{m}"] = float(np.mean(c[f"a_{m}"][:-1]))
        row |= {
            "min_mu_df": s.min_mu["df"],
            "peak_hip_flexion_deg": float(np.rad2deg(np.max(c["q_hip"]))),
            "peak_knee_flexion_deg": float(np.rad2deg(np.max(c["q_knee"]))),
            "peak_hip_torque_Nm": float(exo.hip_motor_Nm * np.max(np.abs(c["a_hm"]))),
            "peak_knee_torque_Nm": float(exo.knee_motor_Nm * np.max(np.abs(c["a_km"]))),
            "slack_steps": s.slack_steps, "solver_failures": s.solver_failures,
            "solve_time_median_s": s.solve_time_s.median, "rise_m": rise,
            "start_time_s": t0, "duration_s": s.simulated_time_s,
        }
        return row

    def _summary(self, rows: list[dict[str, float]], runs: list[RunResult], sim_time: float,
                 wall: float) -> SessionSummary:
        loop, session = self.loop, self.session
        mu0 = self.scenario.fatigue.mu0
        first: dict[str, int | None] = {}
        min_mu: dict[str, float] = {}
        for m in ANKLE_MUSCLES:
            lows = [r.run_summary.min_mu[m] for r in runs]
            min_mu[m] = float(min(lows))
            first[m] = next((k for k, v in enumerate(lows, 1) if v < mu0[m]), None)
        s0 = runs[0].run_summary
        return SessionSummary(
            subject=loop.subject.name, plant_subject=loop.plant_subject.name,
            safety=s0.safety, fatigue_cbf=s0.fatigue_cbf, solver=s0.solver,
            steps=session.steps, steps_walked=len(runs),
            collisions=int(sum(r["collided"] for r in rows)),
            reached=int(sum(r["reached_target"] for r in rows)), rest_s=session.rest_s,
            mu0=dict(mu0), min_mu=min_mu, first_step_below_mu0=first,
            simulated_time_s=float(sim_time), wall_time_s=float(wall),
            session_file=None if session.file is None else str(session.file))


def walk(subject: Subject, scenario: Scenario | None = None, session: Session | None = None,
         *, plant_subject: Subject | None = None, seed: int | None = None,
         progress: bool | None = None) -> WalkResult:
    """A walking session (builds the loop once; see :class:`Walk`). The controller, its
    solver and the disturbance are the scenario's: vary them with
    :func:`hneuro.io.scenario.override`."""
    w = Walk(subject, scenario, session, plant_subject=plant_subject)
    return w.run(seed=seed, progress=progress)

