"""The run folder: the one declaration of its files, their columns and the summary's keys.

A run folder (written by ``RunResult.save``, read by :func:`read_run`) holds

- ``summary.json``: :class:`RunSummary`, what happened in numbers (:meth:`RunSummary.to_json`);
- ``trajectory.csv``: one row per control step plus a last row for the state after the last
  step, columns :data:`TRAJECTORY` (name, unit, meaning), declared by :class:`TrajectoryStep`;
- ``toe_samples.csv``: the true toe at every plant sample (:data:`TOE_SAMPLES`);
- ``prediction.csv``: the MPC's predicted toe path at every step (:data:`PREDICTION`);
- ``leg.urdf``: the leg the run used, and copies of ``subject.toml`` / ``scenario.toml``.
- ``plant.urdf``: the plant's leg (another person's when the plant is not the controller's
  subject: ``summary.json``'s ``plant_subject`` and ``mismatch``); ``leg.urdf`` stays the
  controller's model.

SI units throughout (s, m, rad); numbers are written as ``%.10g`` in the CSV files and exactly
(``repr``) in the JSON. The format is the one the closed loop wrote before this module existed,
byte for byte, so old folders read unchanged. Problems with a folder's files raise
:class:`~hneuro.io.errors.ConfigError` naming the file (and the line or key) and the problem.

This module is part of the bottom layer: numpy and the standard library only.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np

from hneuro.io.atomic import atomic_path, write_text_atomic
from hneuro.io.errors import ConfigError
from hneuro.io.mismatch import MISMATCH_KEYS
from hneuro.io.names import (
    ACTUATORS,
    ANKLE_MUSCLES,
    ESTIMATED_PARAMETERS,
    ESTIMATED_QUANTITIES,
    FES_MUSCLES,
    JOINTS,
    MOTORS,
)
from hneuro.io.records import OMIT_IF_NONE, Record, keys_field

SUMMARY_FILE = "summary.json"
TRAJECTORY_FILE = "trajectory.csv"
TOE_SAMPLES_FILE = "toe_samples.csv"
PREDICTION_FILE = "prediction.csv"
URDF_FILE = "leg.urdf"
PLANT_URDF_FILE = "plant.urdf"
SUBJECT_COPY = "subject.toml"
SCENARIO_COPY = "scenario.toml"

_FLOAT_FORMAT = "%.10g"  # ten significant digits: far below any physical resolution here

_JOINT_SENSE = {"hip": "hip flexion +", "knee": "knee flexion + (0 = straight)",
                "ankle": "ankle plantar flexion + (0 = neutral)"}
_ACTUATOR_LABEL = {"hm": "hip motor", "kf": "knee flexors", "ke": "knee extensors",
                   "km": "knee motor", "pf": "plantar flexors", "df": "dorsiflexors"}


@dataclass(frozen=True)
class Column:
    """One column of a run folder's CSV file: ``name``, ``unit`` ("1": dimensionless) and a
    one-line ``meaning``. ``required``: readers refuse a file without it (the plots and the
    replay need it); the others may be absent from folders written by older versions."""

    name: str
    unit: str
    meaning: str
    required: bool = True


def _columns(*cols: Column) -> Any:
    """A :class:`TrajectoryStep` field holding the values of ``cols``, in this order."""
    return field(metadata={"columns": cols})


def _columns_or_none(*cols: Column) -> Any:
    """As :func:`_columns`, for a field that may be left out (NaN: nothing to record)."""
    return field(default=None, metadata={"columns": cols})


def _joint_columns(prefix: str, unit: str, what: str,
                   required: bool = True) -> tuple[Column, ...]:
    return tuple(Column(f"{prefix}{j}", unit, f"{what}, {_JOINT_SENSE[j]}", required)
                 for j in JOINTS)


def _actuator_columns(prefix: str, what: str, note: str = "") -> tuple[Column, ...]:
    return tuple(Column(f"{prefix}{n}", "1", f"{what} of the {_ACTUATOR_LABEL[n]} "
                        f"({'[-1, 1]' if n in MOTORS else '[0, 1]'}{note})") for n in ACTUATORS)


@dataclass(frozen=True)
class TrajectoryStep:
    """One row of ``trajectory.csv``: the measured state at a control step and what the
    controller did there. The fields, in order, declare the file's columns (each field's
    ``columns`` metadata); a field with several columns takes a sequence in that order (the
    name tuples of :mod:`hneuro.io.names`). ``None`` for a decision field writes NaN: the last
    row is the state after the last step, where nothing was decided."""

    t: float = _columns(Column("t", "s", "time of the control step"))
    q: Sequence[float] = _columns(*_joint_columns("q_", "rad", "joint angle"))
    dq: Sequence[float] = _columns(*_joint_columns("dq_", "rad/s", "joint angular velocity",
                                                   required=False))
    toe: Sequence[float] = _columns(
        Column("x_toe", "m", "true toe x (forward) in the hip frame"),
        Column("z_toe", "m", "true toe z (up) in the hip frame"))
    toe_desired: Sequence[float] = _columns(
        Column("x_d", "m", "desired toe x (the reference path)"),
        Column("z_d", "m", "desired toe z (the reference path)"))
    mu: Sequence[float] = _columns(*(Column(f"mu_{m}", "1", f"fatigue state μ of the "
                                            f"{_ACTUATOR_LABEL[m]} (1 = fresh)")
                                     for m in FES_MUSCLES))
    a: Sequence[float] = _columns(*_actuator_columns("a_", "activation"))
    u: Sequence[float] | None = _columns(
        *_actuator_columns("u_", "applied input", "; NaN in the last row"))
    h: Sequence[float] = _columns(
        Column("h1", "m²", "obstacle barrier ‖z − z_c‖² − R² of the true toe"),
        *(Column(f"h{i + 2}", "1", f"fatigue barrier μ_{m} − μ₀_{m}")
          for i, m in enumerate(ANKLE_MUSCLES)))
    clearance_m: float = _columns(
        Column("clearance_m", "m", "toe distance outside the obstacle disc, ‖z − z_c‖ − R",
               required=False))
    solve_time_s: float | None = _columns(
        Column("solve_time_s", "s", "controller time for the step (wall clock)", False))
    preparation_time_s: float | None = _columns(
        Column("preparation_time_s", "s", "preparation phase of the step, before the state is "
           "measured (wall clock; 0 for Ipopt)",
               False))
    feedback_time_s: float | None = _columns(
        Column("feedback_time_s", "s", "feedback phase of the step, from the measured state "
               "(wall clock)", False))
    iterations: float | None = _columns(
        Column("iterations", "1", "solver iterations of the step", False))
    fallback: float | None = _columns(
        Column("fallback", "1", "1 if the solver failed and the previous plan's input was "
               "applied, else 0", False))
    slack_active: float | None = _columns(
        Column("slack_active", "1", "1 if a ZCBF slack was active in the solution, else 0",
               False))
    # What the controller believed (absent in folders written before it estimated a and μ).
    toe_model: Sequence[float] = _columns(
        Column("x_toe_model", "m", "toe x the controller believes: its own forward kinematics "
               "of the measured q", False),
        Column("z_toe_model", "m", "toe z the controller believes", False))
    mu_hat: Sequence[float] = _columns(*(Column(f"mu_hat_{m}", "1", f"the controller's "
                                                f"estimate of μ_{m}", False)
                                         for m in FES_MUSCLES))
    a_hat: Sequence[float] = _columns(*(Column(f"a_hat_{n}", "1", f"the controller's estimate "
                                               f"of a_{n}", False) for n in ACTUATORS))
    # The EKF's uncertainty and its estimate of the person (NaN with the open-loop estimate,
    # absent in folders written before the EKF): hneuro.control.ekf's PARAMETERS.
    mu_std: Sequence[float] | None = _columns_or_none(*(Column(
        f"mu_std_{m}", "1", f"standard deviation of the estimate of μ_{m} (EKF)", False)
        for m in FES_MUSCLES))
    theta_hat: Sequence[float] | None = _columns_or_none(*(Column(
        f"theta_hat_{p}", "1", f"estimated {p} of the person ÷ the subject file's (EKF)", False)
        for p in ESTIMATED_PARAMETERS))
    theta_std: Sequence[float] | None = _columns_or_none(*(Column(
        f"theta_std_{p}", "1", f"standard deviation of ln(theta_hat_{p}) (EKF)", False)
        for p in ESTIMATED_PARAMETERS))

    # The device's timing (hneuro.sim.closedloop; absent in folders written before it was
    # recorded, NaN in the last row).
    latency_s: float | None = _columns_or_none(Column(
        "latency_s", "s", "the device's work from the measurement to the command: the "
        "estimator's update and the solver's feedback (wall clock)", False))
    cycle_s: float | None = _columns_or_none(Column(
        "cycle_s", "s", "the device's whole work of the period: latency_s, then the margins, "
        "the estimator's prediction and the next preparation (wall clock)", False))
    applied_latency_s: float | None = _columns_or_none(Column(
        "applied_latency_s", "s", "how long into the period the plant still got the previous "
        "input ([controller] latency: 0 for none; the control step on a deadline miss)",
        False))
    deadline_miss: float | None = _columns_or_none(Column(
        "deadline_miss", "1", "1 if the command came after its period (latency = "
        "\"measured\"): the plant got the previous plan's next input instead, else 0",
        False))

    def values(self) -> tuple[float, ...]:
        """The row's numbers in :data:`TRAJECTORY_COLUMNS` order, as Python floats.

        A recorder keeps these, not the step: the step holds views of the caller's arrays, and
        keeping every measured state alive moves later heap allocations, on which ProxQP's
        vectorized sums (hence the RTI solution, at ~1e-12) depend."""
        out: list[float] = []
        for f in dataclasses.fields(self):
            cols, v = f.metadata["columns"], getattr(self, f.name)
            if v is None:
                out += [math.nan] * len(cols)
            elif len(cols) == 1:
                out.append(float(v))
            else:
                v = np.asarray(v, float).ravel()
                if v.size != len(cols):
                    raise ValueError(f"TrajectoryStep.{f.name}: {v.size} values for "
                                     f"{len(cols)} columns")
                out += [float(x) for x in v]
        return tuple(out)


#: trajectory.csv's wall-clock columns: the only ones two runs of one swing may differ in (with
#: ``[controller] latency = "measured"`` the plant feels them, and then everything may)
WALL_CLOCK_COLUMNS = ("solve_time_s", "preparation_time_s", "feedback_time_s", "latency_s",
                      "cycle_s")
TRAJECTORY: tuple[Column, ...] = tuple(
    c for f in dataclasses.fields(TrajectoryStep) for c in f.metadata["columns"])
TRAJECTORY_COLUMNS: tuple[str, ...] = tuple(c.name for c in TRAJECTORY)
REQUIRED_COLUMNS: tuple[str, ...] = tuple(c.name for c in TRAJECTORY if c.required)
TOE_SAMPLES: tuple[Column, ...] = (
    Column("t", "s", "plant sample time (the plant integrates at 1 ms or finer)"),
    Column("x_toe", "m", "true toe x (forward) in the hip frame"),
    Column("z_toe", "m", "true toe z (up) in the hip frame"))
PREDICTION: tuple[Column, ...] = (
    Column("step", "1", "control step k whose solution this is"),
    Column("node", "1", "node j = 0..N of the horizon (time t_k + j·dt)"),
    Column("x_toe", "m", "predicted toe x (forward) in the hip frame"),
    Column("z_toe", "m", "predicted toe z (up) in the hip frame"))


def trajectory_columns(rows: Sequence[Sequence[float]]) -> dict[str, np.ndarray]:
    """Rows (:meth:`TrajectoryStep.values`, one per control step) as ``trajectory.csv``'s
    columns: name → (n,) float array."""
    data = np.array(rows, float).reshape(len(rows), len(TRAJECTORY))
    return {name: data[:, i].copy() for i, name in enumerate(TRAJECTORY_COLUMNS)}


# --- summary.json ---------------------------------------------------------------------------



def _median_percentile_max(values: Sequence[float] | np.ndarray,
                           q: float) -> tuple[float, float, float]:
    """(median, q-th percentile, max) of ``values``; NaNs for none."""
    x = np.asarray(values, float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    return float(np.median(x)), float(np.percentile(x, q)), float(np.max(x))


@dataclass(frozen=True)
class Stats(Record):
    """Median, 95th percentile and maximum of a per-step quantity, in that quantity's unit."""

    median: float
    p95: float
    max: float

    @classmethod
    def of(cls, values: Sequence[float] | np.ndarray) -> Stats:
        """The statistics of ``values``; NaN for none (a swing that stopped at once)."""
        return cls(*_median_percentile_max(values, 95))


@dataclass(frozen=True)
class Quantiles(Record):
    """Median, 99th percentile and maximum of a per-step time [s] (a device lives on its
    worst steps)."""

    p50: float
    p99: float
    max: float

    @classmethod
    def of(cls, values: Sequence[float] | np.ndarray) -> Quantiles:
        """The quantiles of ``values``; NaN for none."""
        return cls(*_median_percentile_max(values, 99))


@dataclass(frozen=True)
class Gammas(Record):
    """The ZCBF rates γ₁ (obstacle) and γᵢ (fatigue) the swing ran with [1/s]."""

    obstacle: float
    fatigue: float


@dataclass(frozen=True)
class Obstacle(Record):
    """The obstacle: centre (x, z) [m] in the hip frame and radius [m] — of a disc, or for an
    ellipse ρ = √(a b) with its ``semi_axes_m`` (a, b) [m] along x and z before a rotation by
    ``angle_rad`` (counter-clockwise; both absent for a disc, see
    :mod:`hneuro.model.obstacle`)."""

    center_m: tuple[float, float]
    radius_m: float
    semi_axes_m: tuple[float, float] | None = field(default=None, metadata=OMIT_IF_NONE)
    angle_rad: float | None = field(default=None, metadata=OMIT_IF_NONE)

    def _check(self, file: str | Path, key: str) -> None:
        if not all(map(math.isfinite, (*self.center_m, self.radius_m))) or self.radius_m <= 0:
            raise ConfigError(file, key, "center_m must be finite and radius_m > 0")


@dataclass(frozen=True)
class TheoremVerdict(Record):
    """One theorem checked on one swing (see :mod:`hneuro.sim.theorems`): ζ, ‖ω‖∞² and the
    bound on it (the paper's, and the proof's ``*_proof``), φ(‖ω‖∞), min h over the swing,
    whether the ZCBF condition was imposed exactly and whether the conclusion h + φ ≥ 0 held.
    ``finding``: hypothesis held and conclusion failed."""

    zeta: float
    omega_inf_sq: float
    enforced: bool
    phi: float
    min_h: float
    conclusion_held: bool
    omega_bound_sq: float
    bound_held: bool
    hypothesis_held: bool
    finding: bool
    omega_bound_sq_proof: float
    bound_held_proof: bool
    hypothesis_held_proof: bool
    finding_proof: bool


@dataclass(frozen=True, kw_only=True)
class Theorems(Record):
    """Theorem 1 (obstacle; None for a swing without one) and Theorem 2 for each ankle
    muscle (fatigue)."""

    theorem1: TheoremVerdict | None = field(default=None, metadata=OMIT_IF_NONE)
    theorem2_pf: TheoremVerdict
    theorem2_df: TheoremVerdict


@dataclass(frozen=True, kw_only=True)
class RunSummary(Record):
    """``summary.json``: what one closed-loop swing did, in SI units. Keys in file order.

    ``min_mu`` is the smallest fatigue state over every plant sample and ``mu0`` its floor, per
    ankle muscle; ``min_clearance_m`` is min ‖z_toe − z_c‖ − R over the plant samples [m];
    ``omega_inf`` the largest modelling error ‖ω‖ (see :mod:`hneuro.sim.theorems`) and
    ``omega_parts_inf`` that of each of its parts. ``preparation_time_s`` and
    ``feedback_time_s`` split ``solve_time_s`` into its phases (absent in folders written before
    every solver reported both).
    """

    # "ok", "diverged" (the plant's state became non-finite) or, a device over the socket
    # (hneuro device-sim), "watchdog": no fresh command within 1.5 periods, stimulation off
    status: str
    error: str | None  # what diverged or tripped, and when
    subject: str
    # The plant's subject (the controller's name when the plant is its model) and the
    # [mismatch] factors applied to it, every key (hneuro.io.mismatch.MISMATCH_KEYS), 1
    # included. Absent in folders written before the plant could be another person.
    plant_subject: str | None = field(default=None, metadata=OMIT_IF_NONE)
    mismatch: dict[str, float] | None = field(default=None,
                                              metadata={**OMIT_IF_NONE, "keys": MISMATCH_KEYS})
    safety: str  # robust | nominal | euclidean
    fatigue_cbf: bool
    solver: str  # ipopt | rti
    collided: bool
    min_clearance_m: float | None  # [m] over every plant sample, < 0: inside; None: no obstacle
    reached_target: bool
    final_error_m: float  # ‖z_toe − landing point‖ at the end [m]
    min_mu: dict[str, float] = keys_field(ANKLE_MUSCLES)
    mu0: dict[str, float] = keys_field(ANKLE_MUSCLES)
    u_within_bounds: bool
    solve_time_s: Stats  # per control step [s]
    iterations: Stats  # solver iterations per control step
    n_steps: int  # control steps taken
    slack_steps: int  # steps with an active ZCBF slack
    solver_failures: int  # steps that fell back to the previous plan
    gamma: Gammas
    obstacle: Obstacle | None  # None: a swing without an obstacle (a session's clear step)
    sampling_margin_m: float  # the OCP's clearance margin [m]
    landing_point_m: tuple[float, float]  # (x, z) [m]
    disturbance: bool
    disturbance_scale: float  # factor on both disturbance amplitudes
    seed: int | None  # random disturbance phase; None: the paper's
    dt_s: float  # control step [s]
    horizon: int  # MPC nodes N
    simulated_time_s: float  # n_steps · dt_s [s]
    wall_time_s: float  # the loop's wall-clock time [s]
    omega_inf: float  # max ‖ω‖ over the swing (ω mixes m, m/s and 1)
    omega_parts_inf: dict[str, float]  # epsilon [m], delta [m/s], chi, epsilon_mu [1]
    theorems: Theorems
    preparation_time_s: Stats | None = field(default=None, metadata=OMIT_IF_NONE)
    feedback_time_s: Stats | None = field(default=None, metadata=OMIT_IF_NONE)
    # What the device measured and estimated (absent in folders written before it estimated).
    full_state: bool | None = field(default=None, metadata=OMIT_IF_NONE)  # a, μ measured
    min_mu_estimated: dict[str, float] | None = field(
        default=None, metadata={**OMIT_IF_NONE, "keys": ANKLE_MUSCLES})
    accel_amplitude_deg_s2: float | None = field(default=None, metadata=OMIT_IF_NONE)  # used
    accel_fraction: float | None = field(default=None, metadata=OMIT_IF_NONE)  # of peak |q̈_d|
    fes_delay_s: float | None = field(default=None, metadata=OMIT_IF_NONE)
    sensing_delay_s: float | None = field(default=None, metadata=OMIT_IF_NONE)
    # the longest run of consecutive solver failures (each applied the plan's next input)
    max_consecutive_failures: int | None = field(default=None, metadata=OMIT_IF_NONE)
    # SQP steps into the model's overflow that a preparation halved or undid (solvers.rti;
    # the initialization's and the loop's; Ipopt takes none)
    halved_steps: int | None = field(default=None, metadata=OMIT_IF_NONE)
    toe_error_m: float | None = field(default=None, metadata=OMIT_IF_NONE)  # disc margin [m]
    # ε of [controller] length_uncertainty: the disc grown by ε‖z‖ per state
    length_uncertainty: float | None = field(default=None, metadata=OMIT_IF_NONE)
    # the joint-acceleration bias observer (hneuro.control.observer): its τ [s] (0: off) and
    # the largest |d̂| it reached [rad/s²]
    observer_time_constant_s: float | None = field(default=None, metadata=OMIT_IF_NONE)
    accel_bias_inf_rad_s2: float | None = field(default=None, metadata=OMIT_IF_NONE)
    # every scenario key the run's file and overrides set (dotted; the rest are the defaults
    # of ``hneuro schema scenario``): the effective settings, recorded once
    settings: dict[str, Any] | None = field(default=None, metadata=OMIT_IF_NONE)
    # The estimator ([estimator] kind) and the margins' κ; with the EKF, per estimated quantity
    # (mu_pf, mu_df, then hneuro.control.ekf's PARAMETERS) the fraction of steps whose ±2σ band
    # covered the truth, the largest |error|/σ over steps and quantities, and the estimate of
    # each parameter at the end (÷ the file's)
    estimator: str | None = field(default=None, metadata=OMIT_IF_NONE)
    margin_kappa: float | None = field(default=None, metadata=OMIT_IF_NONE)
    estimate_coverage: dict[str, float] | None = field(
        default=None, metadata={**OMIT_IF_NONE, "keys": ESTIMATED_QUANTITIES})
    estimate_worst_z: float | None = field(default=None, metadata=OMIT_IF_NONE)
    parameters_estimated: dict[str, float] | None = field(
        default=None, metadata={**OMIT_IF_NONE, "keys": ESTIMATED_PARAMETERS})
    # The device's timing ([controller] latency: "none", "measured" or a fixed time [s]): the
    # measured latency (measurement → command), the latency the plant felt, the whole work per
    # period, the commands that came after their period (the plant got the last plan's next
    # input), and the first plan's work before toe-off, apart from the steps (RTI's initial
    # SQP iterations).
    latency_mode: str | None = field(default=None, metadata=OMIT_IF_NONE)  # none|measured|fixed
    latency_s: Quantiles | None = field(default=None, metadata=OMIT_IF_NONE)
    applied_latency_s: Quantiles | None = field(default=None, metadata=OMIT_IF_NONE)
    cycle_s: Quantiles | None = field(default=None, metadata=OMIT_IF_NONE)
    deadline_misses: int | None = field(default=None, metadata=OMIT_IF_NONE)
    start_time_s: float | None = field(default=None, metadata=OMIT_IF_NONE)

    file_name: ClassVar[str] = SUMMARY_FILE


SummaryPath = tuple[str | int, ...]


def summary_field_type(path: SummaryPath) -> type:
    """The type (bool, int, float or str) of the summary entry at ``path``, e.g.
    ``("min_mu", "pf")`` or ``("obstacle", "center_m", 0)``. Raises KeyError if the summary
    declares no such entry and TypeError if it is not a single value."""
    tp: Any = RunSummary
    meta: Mapping[str, Any] = {}
    for p in path:
        tp = _strip_none(tp)
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if isinstance(tp, type) and issubclass(tp, Record):
            fields = {f.name: f for f in dataclasses.fields(tp)}
            if p not in fields:
                raise KeyError(f"{tp.__name__} has no field {p!r} (path {path})")
            meta, tp = fields[p].metadata, typing.get_type_hints(tp)[p]
        elif origin is tuple and isinstance(p, int) and 0 <= p < len(args):
            meta, tp = {}, args[p]
        elif origin is dict and isinstance(p, str) and p in meta.get("keys", ()):
            meta, tp = {}, args[1]
        else:
            raise KeyError(f"no entry {p!r} in the summary (path {path})")
    tp = _strip_none(tp)
    if tp not in (bool, int, float, str):
        raise TypeError(f"summary entry {path} is a {tp}, not a single value")
    return tp


def summary_value(summary: RunSummary | Mapping[str, Any], path: SummaryPath) -> Any:
    """The entry at ``path`` of a summary (typed, or its JSON form as a dict); None where an
    optional part is absent (an open-loop run has no ``estimate_coverage``)."""
    v: Any = summary.to_dict() if isinstance(summary, RunSummary) else summary
    for p in path:
        if v is None:
            return None
        v = v.get(p) if isinstance(v, Mapping) else v[p]
    return v


def _strip_none(tp: Any) -> Any:
    if typing.get_origin(tp) in (types.UnionType, typing.Union):
        (tp,) = [a for a in typing.get_args(tp) if a is not type(None)]
    return tp


# --- writing --------------------------------------------------------------------------------

def write_run(out_dir: str | Path, *, summary: RunSummary, columns: Mapping[str, Any],
              samples_t: np.ndarray, samples_toe: np.ndarray,
              predicted_toe: Sequence[np.ndarray | None] = (), urdf: str = "",
              subject_file: str | Path | None = None,
              scenario_file: str | Path | None = None, plant_urdf: str = "") -> Path:
    """Write a run folder; returns its path.

    ``columns``: exactly :data:`TRAJECTORY_COLUMNS`, each (n,); ``samples_t`` (m,) [s] and
    ``samples_toe`` (m, 2) [m]: the true toe at every plant sample; ``predicted_toe[k]``: the
    predicted toe path (N+1, 2) [m] at step k, or None where the solver gave none (no
    ``prediction.csv`` if there is none at all). The subject and scenario files are copied if
    given and present; ``urdf`` is written as ``leg.urdf`` (the controller's model) and
    ``plant_urdf`` as ``plant.urdf`` (the plant's leg), each if given. Each file is replaced
    atomically, so a killed run leaves old or new files, never half of one.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if set(columns) != set(TRAJECTORY_COLUMNS):
        raise ValueError("trajectory columns differ from the schema: missing "
                         f"{sorted(set(TRAJECTORY_COLUMNS) - set(columns))}, extra "
                         f"{sorted(set(columns) - set(TRAJECTORY_COLUMNS))}")
    write_text_atomic(out / SUMMARY_FILE, summary.to_json())
    rows = np.column_stack([np.asarray(columns[n], float) for n in TRAJECTORY_COLUMNS])
    # csv.writer's default \r\n line ends: the files written before this module had them
    with atomic_path(out / TRAJECTORY_FILE) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRAJECTORY_COLUMNS)
        for row in rows:
            w.writerow([_FLOAT_FORMAT % v for v in row])
    _write_numeric(out / TOE_SAMPLES_FILE, TOE_SAMPLES,
                   np.column_stack([samples_t, samples_toe]))
    pred = [np.column_stack([np.full(len(z), k), np.arange(len(z)), z])
            for k, z in enumerate(predicted_toe) if z is not None]
    if pred:
        _write_numeric(out / PREDICTION_FILE, PREDICTION, np.vstack(pred))
    if urdf:
        write_text_atomic(out / URDF_FILE, urdf)
    if plant_urdf:
        write_text_atomic(out / PLANT_URDF_FILE, plant_urdf)
    for src, name in ((subject_file, SUBJECT_COPY), (scenario_file, SCENARIO_COPY)):
        if src is not None and Path(src).is_file():
            write_text_atomic(out / name, Path(src).read_text())
    return out


def _write_numeric(file: Path, cols: tuple[Column, ...], data: np.ndarray) -> None:
    with atomic_path(file) as tmp:
        np.savetxt(tmp, data, delimiter=",", header=",".join(c.name for c in cols),
                   comments="", fmt=_FLOAT_FORMAT)


# --- reading --------------------------------------------------------------------------------

@dataclass
class RunFolder:
    """One closed-loop run as read from its folder (SI units as stored).

    ``summary`` is ``summary.json`` as stored (a dict: folders written by older versions may
    lack keys; :func:`load_summary` parses it strictly into a :class:`RunSummary`).
    ``columns`` maps each ``trajectory.csv`` header to a float array (one entry per control
    step, the last row being the final state; columns outside the schema are kept).
    ``toe_samples`` is (n, 3) = [t s, x m, z m] at every plant sample; ``predictions`` maps a
    control step to the MPC's predicted toe path (N+1, 2) [m].
    """

    path: Path
    summary: dict
    columns: dict[str, np.ndarray]
    urdf: str
    toe_samples: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), repr=False)
    predictions: dict[int, np.ndarray] = field(default_factory=dict, repr=False)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    @property
    def t(self) -> np.ndarray:
        """Control-step times [s]."""
        return self.columns["t"]

    @property
    def q(self) -> np.ndarray:
        """Joint angles (n, 3) hip, knee, ankle [rad]."""
        return np.column_stack([self.columns[f"q_{j}"] for j in JOINTS])

    @property
    def toe(self) -> np.ndarray:
        """Actual toe (n, 2) [m] at control steps."""
        return np.column_stack([self.columns["x_toe"], self.columns["z_toe"]])

    @property
    def toe_desired(self) -> np.ndarray:
        """Desired toe (n, 2) [m] at control steps."""
        return np.column_stack([self.columns["x_d"], self.columns["z_d"]])

    @property
    def obstacle(self) -> tuple[np.ndarray, float] | None:
        """Obstacle centre (x, z) [m] and radius [m], or None if the summary has none."""
        ob = self.summary.get("obstacle")
        if not ob:
            return None
        return np.asarray(ob["center_m"], float), float(ob["radius_m"])

    @property
    def mu0(self) -> dict[str, float]:
        """Fatigue floors μ₀ of pf and df (dimensionless); empty if not recorded."""
        return {k: float(v) for k, v in (self.summary.get("mu0") or {}).items()}


_Folder = TypeVar("_Folder", bound=RunFolder)


def _read_numeric_csv(file: Path, required: Sequence[str] = (),
                      min_rows: int = 1) -> tuple[list[str], np.ndarray]:
    """Header and an (n, m) float array; every row must be complete and numeric."""
    try:
        with open(file, newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(file, None, f"cannot read: {exc}") from None
    except csv.Error as exc:
        raise ConfigError(file, None, f"not a CSV file: {exc}") from None
    rows = [r for r in rows if r]  # a trailing blank line is not an error
    if not rows:
        raise ConfigError(file, None, "empty file (no header)")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise ConfigError(file, None, f"missing columns: {', '.join(missing)}")
    if len(set(header)) != len(header):
        raise ConfigError(file, None, "duplicate column names in the header")
    body = rows[1:]
    if len(body) < min_rows:
        raise ConfigError(file, None, f"needs at least {min_rows} data row(s), has {len(body)}")
    data = np.empty((len(body), len(header)))
    for i, row in enumerate(body):
        line = i + 2  # 1-based, after the header
        if len(row) != len(header):
            raise ConfigError(file, f"line {line}",
                              f"has {len(row)} fields, the header has {len(header)} "
                              "(truncated or ragged file)")
        for j, cell in enumerate(row):
            try:
                data[i, j] = float(cell)
            except ValueError:
                raise ConfigError(file, f"line {line}",
                                  f"column {header[j]!r}: {cell!r} is not a number") from None
    return header, data


def _read_summary_dict(file: Path) -> dict:
    """``summary.json`` as stored, checked as far as the readers rely on it (the obstacle)."""
    try:
        summary = json.loads(file.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(file, None, f"cannot read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(file, None, f"not valid JSON: {exc}") from None
    if not isinstance(summary, dict):
        raise ConfigError(file, None, "must hold a JSON object")
    ob = summary.get("obstacle")
    if ob is not None:
        try:
            c = [float(x) for x in ob["center_m"]]
            r = float(ob["radius_m"])
        except (KeyError, TypeError, ValueError):
            raise ConfigError(file, "obstacle",
                              "needs center_m [x, z] and radius_m (numbers)") from None
        if len(c) != 2 or not all(map(math.isfinite, c + [r])) or r <= 0:
            raise ConfigError(file, "obstacle", "center_m must be [x, z] and radius_m > 0")
    return summary


def _read_predictions(file: Path) -> dict[int, np.ndarray]:
    header, data = _read_numeric_csv(file, [c.name for c in PREDICTION], min_rows=0)
    col = {h: data[:, i] for i, h in enumerate(header)}
    out: dict[int, np.ndarray] = {}
    for k in np.unique(col["step"]).astype(int):
        sel = col["step"] == k
        order = np.argsort(col["node"][sel])
        out[int(k)] = np.column_stack([col["x_toe"][sel], col["z_toe"][sel]])[order]
    return out


def _check_folder(root: Path) -> None:
    if not root.is_dir():
        raise ConfigError(root, None, "not a directory (expected a run folder)")
    for name in (SUMMARY_FILE, TRAJECTORY_FILE):
        if not (root / name).is_file():
            raise ConfigError(root / name, None,
                              "missing: this is not a run folder (hneuro run writes "
                              f"{SUMMARY_FILE} and {TRAJECTORY_FILE})")


def read_run(run_dir: str | Path, cls: type[_Folder] = RunFolder) -> _Folder:
    """Read a run folder into ``cls`` (:class:`RunFolder` or a subclass). Raises
    :class:`ConfigError` (file, problem) for anything missing or malformed.

    Required: ``summary.json``, ``trajectory.csv`` (all of :data:`REQUIRED_COLUMNS`, at least
    one complete numeric row, strictly increasing ``t``) and ``leg.urdf``. Optional:
    ``toe_samples.csv``, ``prediction.csv``.
    """
    root = Path(run_dir)
    _check_folder(root)
    summary = _read_summary_dict(root / SUMMARY_FILE)
    header, data = _read_numeric_csv(root / TRAJECTORY_FILE, REQUIRED_COLUMNS, min_rows=1)
    columns = {h: data[:, i].copy() for i, h in enumerate(header)}
    if np.any(np.diff(columns["t"]) <= 0):
        raise ConfigError(root / TRAJECTORY_FILE, "t", "times must increase strictly")
    urdf_file = root / URDF_FILE
    if not urdf_file.is_file():
        raise ConfigError(urdf_file, None, "missing: the replay needs the leg's URDF")
    try:
        urdf = urdf_file.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(urdf_file, None, f"cannot read: {exc}") from None
    if "<robot" not in urdf:
        raise ConfigError(urdf_file, None, "not a URDF (no <robot> element)")
    toe = np.zeros((0, 3))
    if (root / TOE_SAMPLES_FILE).is_file():
        names = [c.name for c in TOE_SAMPLES]
        h, d = _read_numeric_csv(root / TOE_SAMPLES_FILE, names, min_rows=0)
        toe = d[:, [h.index(n) for n in names]]
    predictions = {}
    if (root / PREDICTION_FILE).is_file():
        predictions = _read_predictions(root / PREDICTION_FILE)
    return cls(root, summary, columns, urdf, toe, predictions)


def load_summary(run_dir: str | Path) -> RunSummary:
    """A run folder's ``summary.json`` parsed strictly into a :class:`RunSummary` (every key
    declared there, each of its type); :class:`ConfigError` names the file and the key."""
    root = Path(run_dir)
    _check_folder(root)
    file = root / SUMMARY_FILE
    try:
        text = file.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(file, None, f"cannot read: {exc}") from None
    return RunSummary.from_json(text, file=file)
