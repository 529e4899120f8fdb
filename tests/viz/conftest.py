"""A synthetic run folder built in a second from the example subject's reference swing, and a
synthetic session folder of three such swings (a disc, an ellipse, no obstacle).

The closed loop takes a minute or two, too slow for tests; the reference gives a physically
consistent leg motion (joint angles, toe path from the same URDF), and the other columns get
plausible values in the ranges the real loop writes.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

import hneuro
from hneuro.control.reference import Reference
from hneuro.io.bundled import subject_path
from hneuro.io.names import SOLVERS
from hneuro.io.sessionfolder import STEP_COLUMNS, SessionSummary, step_dir, write_session
from hneuro.model.obstacle import ObstacleShape
from hneuro.viz.rundata import ACTUATORS, FES_MUSCLES, JOINTS, MOTORS

# A code shown on its own, where a clinician reads words: an actuator, a solver or the safety
# form whose code is a plain word (not inside a word, as pf in "plantarflexors" or kf in u_kf).
CODE = re.compile(r"(?<![\w-])(" + "|".join(ACTUATORS + SOLVERS + ("discrete",)) +
                  r")(?![\w-])")

DT_S = 0.02
HORIZON = 6
MU0 = 0.698
DISC = "disc"  # the default obstacle: a disc of radius 4 cm on the desired path
ELLIPSE_AXES_M = (0.06, 0.025)
ELLIPSE_ANGLE_RAD = 0.5


def write_synthetic_run(out: Path, system: hneuro.Neuroprosthesis, *, obstacle: str | None = DISC,
                        mu_start: tuple[float, float] = (0.7, 0.7),
                        estimates: bool = False) -> Path:
    """Write summary.json, trajectory.csv, toe_samples.csv, prediction.csv and leg.urdf.

    ``obstacle``: "disc", "ellipse" (semi-axes :data:`ELLIPSE_AXES_M` turned by
    :data:`ELLIPSE_ANGLE_RAD`) or None (a null obstacle: NaN clearance). ``mu_start``: μ_pf and
    μ_df at t = 0. ``estimates``: also write the controller's μ̂ columns."""
    out.mkdir(parents=True, exist_ok=True)
    ref = Reference(system)
    t = np.arange(0.0, 0.7, DT_S)
    smp = ref.sample(t)
    n = len(t)
    z_d = smp.z
    # the actual toe: the reference plus a small, smooth tracking error, via the real FK
    q = smp.q + 0.02 * np.sin(np.pi * t / t[-1])[:, None] * np.array([1.0, -0.5, 0.3])
    z = np.array([system.leg.fk(qi) for qi in q])
    # obstacle on the desired path, centre half a radius below it (as place_obstacle does)
    i_ob = n // 3
    radius = 0.04
    centre = z_d[i_ob] - np.array([0.0, 0.5 * radius])
    shape = {DISC: ObstacleShape.disc(centre, radius),
             # an ellipse below the path, clear of the toe (it reaches 3.6 cm above its centre)
             "ellipse": ObstacleShape(tuple(centre - [0.0, 0.03]), ELLIPSE_AXES_M,
                                      ELLIPSE_ANGLE_RAD),
             None: None}[obstacle]
    if shape is None:
        clearance = h1 = np.full(n, np.nan)
    else:
        clearance, h1 = shape.clearance(z), shape.barrier(z)
    mu = np.column_stack([np.ones(n), np.ones(n), mu_start[0] - 0.0015 * t / t[-1],
                          mu_start[1] - 0.001 * t / t[-1]])
    a = np.clip(smp.a, 0.0, 1.0)
    u = np.clip(a + 0.05 * np.cos(7 * t)[:, None], 0.0, 1.0)
    for m in MOTORS:
        j = ACTUATORS.index(m)
        u[:, j] = np.clip(smp.a[:, j] + 0.05, -1.0, 1.0)
    u[-1] = np.nan  # the final row is the state after the last step: no input
    cols: dict[str, np.ndarray] = {"t": t}
    for i, j in enumerate(JOINTS):
        cols[f"q_{j}"] = q[:, i]
    for i, j in enumerate(JOINTS):
        cols[f"dq_{j}"] = smp.dq[:, i]
    cols |= {"x_toe": z[:, 0], "z_toe": z[:, 1], "x_d": z_d[:, 0], "z_d": z_d[:, 1]}
    for i, m in enumerate(FES_MUSCLES):
        cols[f"mu_{m}"] = mu[:, i]
    for i, name in enumerate(ACTUATORS):
        cols[f"a_{name}"] = a[:, i]
    for i, name in enumerate(ACTUATORS):
        cols[f"u_{name}"] = u[:, i]
    if estimates:  # the controller's estimates: a little off the truth
        for i, m in enumerate(FES_MUSCLES):
            cols[f"mu_hat_{m}"] = mu[:, i] + 0.0005
    cols |= {"h1": h1, "h2": mu[:, 2] - MU0,
             "h3": mu[:, 3] - MU0, "clearance_m": clearance,
             "solve_time_s": np.full(n, 0.01), "iterations": np.full(n, 12.0),
             "fallback": np.zeros(n), "slack_active": np.zeros(n)}
    names = list(cols)
    with open(out / "trajectory.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in np.column_stack([cols[k] for k in names]):
            w.writerow([f"{v:.10g}" for v in row])
    summary = {
        "subject": "example", "safety": "robust", "fatigue_cbf": True, "solver": "ipopt",
        "collided": bool(shape is not None and clearance.min() < 0),
        "min_clearance_m": None if shape is None else float(clearance.min()),
        "reached_target": True, "final_error_m": float(np.linalg.norm(z[-1] - z_d[-1])),
        "min_mu": {"pf": float(mu[:, 2].min()), "df": float(mu[:, 3].min())},
        "mu0": {"pf": MU0, "df": MU0}, "u_within_bounds": True,
        "solve_time_s": {"median": 0.01, "p95": 0.012, "max": 0.02}, "n_steps": n - 1,
        "slack_steps": 0, "solver_failures": 0,
        "obstacle": None if shape is None else {
            "center_m": list(shape.center), "radius_m": shape.radius,
            **({} if shape.is_disc else {"semi_axes_m": list(shape.semi_axes),
                                         "angle_rad": shape.angle_rad})},
        "landing_point_m": [float(c) for c in z_d[-1]], "dt_s": DT_S, "horizon": HORIZON,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    ts = np.arange(0.0, t[-1] + 1e-9, 0.001)
    zs = np.column_stack([np.interp(ts, t, z[:, 0]), np.interp(ts, t, z[:, 1])])
    np.savetxt(out / "toe_samples.csv", np.column_stack([ts, zs]), delimiter=",",
               header="t,x_toe,z_toe", comments="", fmt="%.10g")
    pred = []
    for k in range(n - 1):
        idx = np.minimum(np.arange(k, k + HORIZON + 1), n - 1)
        pred.append(np.column_stack([np.full(HORIZON + 1, k), np.arange(HORIZON + 1),
                                     z_d[idx]]))
    np.savetxt(out / "prediction.csv", np.vstack(pred), delimiter=",",
               header="step,node,x_toe,z_toe", comments="", fmt="%.10g")
    (out / "leg.urdf").write_text(system.leg.urdf)
    return out


@pytest.fixture(scope="session")
def viz_system() -> hneuro.Neuroprosthesis:
    return hneuro.Neuroprosthesis(hneuro.load_subject(subject_path("example")))


@pytest.fixture(scope="session")
def synthetic_run_dir(tmp_path_factory, viz_system) -> Path:
    """A complete, valid run folder (read-only for tests: copy it before breaking it)."""
    return write_synthetic_run(tmp_path_factory.mktemp("run") / "synthetic", viz_system)


SESSION_OBSTACLES = (DISC, "ellipse", None)  # swings 1, 2, 3
REST_S = 1.0


def write_synthetic_session(out: Path, system: hneuro.Neuroprosthesis) -> Path:
    """A session folder of three synthetic swings (:data:`SESSION_OBSTACLES`), each starting
    :data:`REST_S` after the previous one ends, μ carried over (recovering a little at rest)."""
    rows, t0, mu = [], 0.0, (0.7, 0.7)
    for k, kind in enumerate(SESSION_OBSTACLES, start=1):
        d = write_synthetic_run(step_dir(out, k), system, obstacle=kind, mu_start=mu,
                                estimates=True)
        summary = json.loads((d / "summary.json").read_text())
        with open(d / "trajectory.csv", newline="") as fh:
            table = list(csv.DictReader(fh))
        col = {name: np.array([float(r[name]) for r in table]) for name in table[0]}
        duration = float(col["t"][-1])
        c = summary["min_clearance_m"]
        row = {name: 0.0 for name in STEP_COLUMNS}
        row |= {
            "step": k, "collided": float(summary["collided"]),
            "min_clearance_m": np.nan if c is None else c, "reached_target": 1.0,
            "final_error_m": summary["final_error_m"],
            "mu_pf_start": col["mu_pf"][0], "mu_pf_end": col["mu_pf"][-1],
            "mu_df_start": col["mu_df"][0], "mu_df_end": col["mu_df"][-1],
            "mu_hat_pf_end": col["mu_hat_pf"][-1], "mu_hat_df_end": col["mu_hat_df"][-1],
            "min_mu_df": col["mu_df"].min(),
            "peak_hip_flexion_deg": np.degrees(col["q_hip"].max()),
            "peak_knee_flexion_deg": np.degrees(col["q_knee"].max()),
            "peak_hip_torque_Nm": 20.0 + k, "peak_knee_torque_Nm": 10.0 + 2 * k,
            "mean_a_pf": np.nanmean(col["a_pf"]), "mean_a_df": np.nanmean(col["a_df"]),
            "solve_time_median_s": 0.01, "start_time_s": t0, "duration_s": duration,
        }
        rows.append(row)
        t0 += duration + REST_S
        mu = (col["mu_pf"][-1] + 0.0004, col["mu_df"][-1] + 0.0003)  # a little recovery
    collisions = int(sum(r["collided"] for r in rows))
    summary = SessionSummary(
        subject="example", plant_subject="example", safety="robust", fatigue_cbf=True,
        solver="rti", steps=len(rows), steps_walked=len(rows), collisions=collisions,
        reached=len(rows), rest_s=REST_S, mu0={"pf": MU0, "df": MU0},
        min_mu={"pf": float(min(r["mu_pf_end"] for r in rows)),
                "df": float(min(r["min_mu_df"] for r in rows))},
        first_step_below_mu0={"pf": None, "df": None}, simulated_time_s=t0 - REST_S,
        wall_time_s=1.0)
    return write_session(out, summary, rows)


@pytest.fixture(scope="session")
def synthetic_session_dir(tmp_path_factory, viz_system) -> Path:
    """A complete, valid session folder (read-only for tests: copy it before breaking it)."""
    return write_synthetic_session(tmp_path_factory.mktemp("session") / "walk", viz_system)


class RecordingWindow:
    """A meshcat window that keeps the commands sent to it (their lowered dicts) instead of
    sending them to a server: a scene can be built and checked without one."""

    def __init__(self):
        self.commands: list[dict] = []

    def send(self, command) -> None:
        self.commands.append(command.lower())

    def last(self, kind: str, path: str) -> dict | None:
        """The last command of type ``kind`` on the scene path ``path`` (under /meshcat)."""
        full = f"/meshcat/{path}"
        found = [c for c in self.commands if c["type"] == kind and c["path"] == full]
        return found[-1] if found else None


@pytest.fixture
def recording_vis():
    """A meshcat Visualizer on a :class:`RecordingWindow` (``vis.window``)."""
    import meshcat

    return meshcat.Visualizer(window=RecordingWindow())
