"""Reading a run folder (written by ``RunResult.save``) into :class:`RunData`.

Everything is in SI units as stored: seconds, metres, radians. Problems with the folder's files
raise :class:`hneuro.io.errors.ConfigError` naming the file and the problem, so the CLI can print
one line instead of a traceback.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hneuro.io.errors import ConfigError

SUMMARY_FILE = "summary.json"
TRAJECTORY_FILE = "trajectory.csv"
TOE_SAMPLES_FILE = "toe_samples.csv"
PREDICTION_FILE = "prediction.csv"
URDF_FILE = "leg.urdf"

FES_MUSCLES = ("kf", "ke", "pf", "df")
ACTUATORS = ("hm", "kf", "ke", "km", "pf", "df")
MOTORS = ("hm", "km")  # bounded in [-1, 1]; the FES channels are bounded in [0, 1]
JOINTS = ("hip", "knee", "ankle")

# Columns the plots and the replay cannot do without; extra columns are kept as they are.
REQUIRED_COLUMNS = (
    ("t",) + tuple(f"q_{j}" for j in JOINTS) + ("x_toe", "z_toe", "x_d", "z_d")
    + tuple(f"mu_{m}" for m in FES_MUSCLES) + tuple(f"a_{n}" for n in ACTUATORS)
    + tuple(f"u_{n}" for n in ACTUATORS) + ("h1", "h2", "h3")
)


@dataclass
class RunData:
    """One closed-loop run as loaded from its folder.

    ``columns`` maps each ``trajectory.csv`` header to a float array (one entry per control step,
    the last row being the final state). ``toe_samples`` is (n, 3) = [t s, x m, z m] at every
    plant sample; ``predictions`` maps a control step to the MPC's predicted toe path (N+1, 2) [m].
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

    @property
    def label(self) -> str:
        """A short name for legends: the safety form and solver, else the folder name."""
        s = self.summary
        if "safety" in s:
            return f"{s['safety']}/{s.get('solver', '?')}"
        return self.path.name


def _read_numeric_csv(file: Path, required: tuple[str, ...] = (),
                      min_rows: int = 1) -> tuple[list[str], np.ndarray]:
    """Header and an (n, m) float array; every row must be complete and numeric."""
    try:
        with open(file, newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(file, None, f"cannot read: {exc}") from None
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


def _read_summary(file: Path) -> dict:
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
    header, data = _read_numeric_csv(file, ("step", "node", "x_toe", "z_toe"), min_rows=0)
    col = {h: data[:, i] for i, h in enumerate(header)}
    out: dict[int, np.ndarray] = {}
    for k in np.unique(col["step"]).astype(int):
        sel = col["step"] == k
        order = np.argsort(col["node"][sel])
        out[int(k)] = np.column_stack([col["x_toe"][sel], col["z_toe"][sel]])[order]
    return out


def load_run(run_dir: str | Path) -> RunData:
    """Load a run folder. Raises ConfigError (file, problem) for anything missing or malformed.

    Required: ``summary.json``, ``trajectory.csv`` (all of :data:`REQUIRED_COLUMNS`, at least one
    complete numeric row) and ``leg.urdf``. Optional: ``toe_samples.csv``, ``prediction.csv``.
    """
    root = Path(run_dir)
    if not root.is_dir():
        raise ConfigError(root, None, "not a directory (expected a run folder)")
    for name in (SUMMARY_FILE, TRAJECTORY_FILE):
        if not (root / name).is_file():
            raise ConfigError(root / name, None,
                              "missing: this is not a run folder (hneuro run writes "
                              f"{SUMMARY_FILE} and {TRAJECTORY_FILE})")
    summary = _read_summary(root / SUMMARY_FILE)
    header, data = _read_numeric_csv(root / TRAJECTORY_FILE, REQUIRED_COLUMNS, min_rows=1)
    columns = {h: data[:, i].copy() for i, h in enumerate(header)}
    if np.any(np.diff(columns["t"]) <= 0):
        raise ConfigError(root / TRAJECTORY_FILE, "t", "times must increase strictly")
    urdf_file = root / URDF_FILE
    if not urdf_file.is_file():
        raise ConfigError(urdf_file, None, "missing: the replay needs the leg's URDF")
    urdf = urdf_file.read_text()
    if "<robot" not in urdf:
        raise ConfigError(urdf_file, None, "not a URDF (no <robot> element)")
    toe = np.zeros((0, 3))
    if (root / TOE_SAMPLES_FILE).is_file():
        h, d = _read_numeric_csv(root / TOE_SAMPLES_FILE, ("t", "x_toe", "z_toe"), min_rows=0)
        toe = d[:, [h.index("t"), h.index("x_toe"), h.index("z_toe")]]
    predictions = {}
    if (root / PREDICTION_FILE).is_file():
        predictions = _read_predictions(root / PREDICTION_FILE)
    return RunData(root, summary, columns, urdf, toe, predictions)
