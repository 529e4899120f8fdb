"""A synthetic run folder built in a second from the example subject's reference swing.

The closed loop takes a minute or two, too slow for tests; the reference gives a physically
consistent leg motion (joint angles, toe path from the same URDF), and the other columns get
plausible values in the ranges the real loop writes.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import hneuro
from hneuro.control.reference import Reference
from hneuro.io.bundled import subject_path
from hneuro.viz.rundata import ACTUATORS, FES_MUSCLES, JOINTS, MOTORS

DT_S = 0.02
HORIZON = 6
MU0 = 0.698


def write_synthetic_run(out: Path, system: hneuro.Neuroprosthesis) -> Path:
    """Write summary.json, trajectory.csv, toe_samples.csv, prediction.csv and leg.urdf."""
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
    clearance = np.linalg.norm(z - centre, axis=1) - radius
    mu = np.column_stack([np.ones(n), np.ones(n), 0.7 - 0.0015 * t / t[-1],
                          0.7 - 0.001 * t / t[-1]])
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
    cols |= {"h1": clearance * (clearance + 2 * radius), "h2": mu[:, 2] - MU0,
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
        "collided": bool(clearance.min() < 0), "min_clearance_m": float(clearance.min()),
        "reached_target": True, "final_error_m": float(np.linalg.norm(z[-1] - z_d[-1])),
        "min_mu": {"pf": float(mu[:, 2].min()), "df": float(mu[:, 3].min())},
        "mu0": {"pf": MU0, "df": MU0}, "u_within_bounds": True,
        "solve_time_s": {"median": 0.01, "p95": 0.012, "max": 0.02}, "n_steps": n - 1,
        "slack_steps": 0, "solver_failures": 0,
        "obstacle": {"center_m": [float(c) for c in centre], "radius_m": radius},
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
