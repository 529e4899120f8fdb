"""The session folder of ``hneuro walk``: the one declaration of its files and columns.

A session folder holds

- ``session.json``: :class:`SessionSummary`, the session in numbers;
- ``steps.csv``: one row per swing, columns :data:`STEPS` (name, unit, meaning);
- ``steps/NNN/``: the run folder of swing NNN (1-based, three digits), as ``hneuro run``
  writes it (:mod:`hneuro.io.runfolder`).

μ values are the true fatigue states unless the column says estimated. SI units but the
joint flexion, which is in degrees (a clinician's number, as the column's name says).
numpy and the standard library only.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from hneuro.io.atomic import atomic_path, write_text_atomic
from hneuro.io.errors import ConfigError
from hneuro.io.names import ANKLE_MUSCLES
from hneuro.io.records import Record, keys_field
from hneuro.io.runfolder import Column, _read_numeric_csv

SESSION_FILE = "session.json"
STEPS_FILE = "steps.csv"
STEPS_DIR = "steps"

STEPS: tuple[Column, ...] = (
    Column("step", "1", "swing number in the session (1-based)"),
    Column("collided", "1", "1 if the true toe entered the obstacle, else 0"),
    Column("min_clearance_m", "m", "smallest toe clearance of the swing (NaN: no obstacle)"),
    Column("reached_target", "1", "1 if the toe reached its landing point"),
    Column("final_error_m", "m", "toe distance from the landing point at the end"),
    *(Column(f"mu_{m}_{when}", "1", f"true μ_{m} at the swing's {when}")
      for m in ANKLE_MUSCLES for when in ("start", "end")),
    *(Column(f"mu_hat_{m}_end", "1", f"the controller's μ_{m} at the swing's end")
      for m in ANKLE_MUSCLES),
    Column("min_mu_df", "1", "smallest true μ_df over the swing's plant samples"),
    Column("peak_hip_flexion_deg", "deg", "largest hip flexion angle of the swing"),
    Column("peak_knee_flexion_deg", "deg", "largest knee flexion angle of the swing"),
    Column("peak_hip_torque_Nm", "N·m", "largest |hip motor torque| of the swing"),
    Column("peak_knee_torque_Nm", "N·m", "largest |knee motor torque| of the swing"),
    *(Column(f"mean_a_{m}", "1", f"mean {m} activation over the swing's control steps")
      for m in ANKLE_MUSCLES),
    Column("slack_steps", "1", "control steps with an active ZCBF slack"),
    Column("solver_failures", "1", "control steps that fell back to the previous plan"),
    Column("solve_time_median_s", "s", "median controller time per step"),
    Column("rise_m", "m", "how much higher than its start this swing lands"),
    Column("start_time_s", "s", "when the swing starts, from the session's start"),
    Column("duration_s", "s", "simulated time of the swing"),
)
STEP_COLUMNS = tuple(c.name for c in STEPS)


@dataclass(frozen=True)
class SessionSummary(Record):
    """``session.json``: what a walking session did (SI units)."""

    subject: str
    plant_subject: str
    safety: str
    fatigue_cbf: bool
    solver: str
    steps: int  # swings asked for
    steps_walked: int  # swings run (fewer only if one diverged)
    collisions: int  # swings in which the true toe entered an obstacle
    reached: int  # swings that reached their landing point
    rest_s: float  # between two swings [s]
    mu0: dict[str, float] = keys_field(ANKLE_MUSCLES)
    min_mu: dict[str, float] = keys_field(ANKLE_MUSCLES)  # true, over every plant sample
    # the first swing during which the true μ fell below μ₀ (None: never)
    first_step_below_mu0: dict[str, int | None] = keys_field(ANKLE_MUSCLES)
    simulated_time_s: float = 0.0  # swings and rests [s]
    wall_time_s: float = 0.0  # [s]
    session_file: str | None = field(default=None)

    file_name: ClassVar[str] = SESSION_FILE


def write_session(out_dir: str | Path, summary: SessionSummary,
                  rows: list[dict[str, float]]) -> Path:
    """Write ``session.json`` and ``steps.csv`` (``rows``: one dict per swing, every
    :data:`STEP_COLUMNS` key) into ``out_dir``; the run folders are written by the caller."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for i, row in enumerate(rows):
        if set(row) != set(STEP_COLUMNS):
            raise ValueError(f"step row {i} differs from the schema: missing "
                             f"{sorted(set(STEP_COLUMNS) - set(row))}, extra "
                             f"{sorted(set(row) - set(STEP_COLUMNS))}")
    with atomic_path(out / STEPS_FILE) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(STEP_COLUMNS)
        for row in rows:
            w.writerow([f"{float(row[c]):.10g}" for c in STEP_COLUMNS])
    write_text_atomic(out / SESSION_FILE, summary.to_json())
    return out


def step_dir(out_dir: str | Path, step: int) -> Path:
    """The run folder of swing ``step`` (1-based)."""
    return Path(out_dir) / STEPS_DIR / f"{step:03d}"


@dataclass
class SessionFolder:
    """A session folder as read back: ``summary`` (the JSON dict), ``steps`` (column → array)
    and the run folders ``step_dirs`` in step order."""

    root: Path
    summary: dict[str, Any]
    steps: dict[str, np.ndarray]
    step_dirs: list[Path]


def is_session(path: str | Path) -> bool:
    """Whether ``path`` is a session folder (it has ``session.json``)."""
    return (Path(path) / SESSION_FILE).is_file()


def read_session(path: str | Path) -> SessionFolder:
    """Read a session folder; :class:`ConfigError` names the file and the problem."""
    root = Path(path)
    file = root / SESSION_FILE
    try:
        text = file.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(file, None, f"cannot read: {exc}") from None
    summary = SessionSummary.from_json(text, file=file).to_dict()
    header, data = _read_numeric_csv(root / STEPS_FILE, STEP_COLUMNS, min_rows=1)
    steps = {h: data[:, i].copy() for i, h in enumerate(header)}
    dirs = [step_dir(root, int(k)) for k in steps["step"]]
    for d in dirs:
        if not d.is_dir():
            raise ConfigError(d, None, "missing: steps.csv lists this swing's run folder")
    return SessionFolder(root, summary, steps, dirs)

