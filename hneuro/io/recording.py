"""A calibration recording: what a device records while a calibration protocol runs.

A recording is a folder of two files, the format ``hneuro calibrate`` writes and ``hneuro
identify`` reads; a lab's own recording in this format works the same way.

``recording.csv``: one row per sample, at a fixed rate, columns

- ``t_s``: time [s] from the start, strictly increasing, evenly spaced;
- ``q_hip_rad``, ``q_knee_rad``, ``q_ankle_rad``: measured joint angles [rad] (hneuro's sign
  convention: hip and knee flexion positive, ankle plantar flexion positive);
- ``v_hip_rad_s``, ``v_knee_rad_s``, ``v_ankle_rad_s``: measured joint velocities [rad/s];
- ``u_hm``, ``u_kf``, ``u_ke``, ``u_km``, ``u_pf``, ``u_df``: every command sent, held until
  the next row: motors as a fraction of their peak torque in [−1, 1], stimulation as a
  fraction of the maximum the clinician set in [0, 1];
- optional ``tau_hm_Nm``, ``tau_km_Nm``: measured motor torques [N·m], if the device has them.

``recording.json``: ``{"format": 1, "rate_hz": …, "protocol": {…}, "blocks": [{"name", "kind",
"start_s", "end_s", "excites": [subject keys]}], "units": {column: unit}, …}`` — the protocol as
run, the rate, and which block excites which of the subject's numbers (``fes_delay_s``, the
FES delay, is the one key that is not a subject file's).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hneuro.io.atomic import write_text_atomic
from hneuro.io.errors import ConfigError
from hneuro.io.names import ACTUATORS, JOINTS

FORMAT = 1
CSV_FILE = "recording.csv"
JSON_FILE = "recording.json"
BLOCK_KINDS = ("motors", "stimulation", "fatigue", "rest")
MOTOR_TORQUES = ("hm", "km")
# The one key a block may excite that is not a subject key: the FES electromechanical delay
# (the plant's is a scenario setting, plant.fes_delay_s; nothing in the controller uses it).
DELAY_KEY = "fes_delay_s"

Q_COLUMNS = tuple(f"q_{j}_rad" for j in JOINTS)
V_COLUMNS = tuple(f"v_{j}_rad_s" for j in JOINTS)
U_COLUMNS = tuple(f"u_{a}" for a in ACTUATORS)
TAU_COLUMNS = tuple(f"tau_{m}_Nm" for m in MOTOR_TORQUES)
REQUIRED = ("t_s", *Q_COLUMNS, *V_COLUMNS, *U_COLUMNS)
UNITS = {"t_s": "s", **dict.fromkeys(Q_COLUMNS, "rad"), **dict.fromkeys(V_COLUMNS, "rad/s"),
         **dict.fromkeys(U_COLUMNS, "-"), **dict.fromkeys(TAU_COLUMNS, "N·m")}
MIN_SAMPLES = 50
# A sample interval may deviate from the nominal by this fraction (a logger's jitter): more is a
# gap, which would bias every derivative the identification takes.
SPACING_TOLERANCE = 0.01


@dataclass(frozen=True)
class Block:
    """One part of a protocol: ``kind`` (:data:`BLOCK_KINDS`), its time span [s] and the
    subject keys it excites (e.g. ``segments.thigh.mass_kg``, ``muscles.kf.tau_max_Nm``)."""

    name: str
    kind: str
    start_s: float
    end_s: float
    excites: tuple[str, ...] = ()

    def mask(self, t: np.ndarray) -> np.ndarray:
        return (t >= self.start_s) & (t < self.end_s)


@dataclass(frozen=True)
class Recording:
    """Samples (n) of a calibration recording: ``t`` [s] (n,), measured ``q`` [rad] and ``v``
    [rad/s] (n, 3, JOINTS order), commands ``u`` [-] (n, 6, ACTUATORS order), measured
    ``motor_torque`` [N·m] (n, 2: hip, knee) or None, the protocol's ``blocks`` and ``meta``
    (recording.json as read)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    blocks: tuple[Block, ...]
    motor_torque: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    source: Path | None = None

    @property
    def rate_hz(self) -> float:
        return 1.0 / float(np.median(np.diff(self.t)))

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    def blocks_of(self, kind: str) -> tuple[Block, ...]:
        return tuple(b for b in self.blocks if b.kind == kind)


def write_recording(folder: str | Path, rec: Recording, extra: dict[str, Any] | None = None
                    ) -> Path:
    """``recording.csv`` and ``recording.json`` into ``folder`` (created); returns the folder."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    columns = list(REQUIRED) + (list(TAU_COLUMNS) if rec.motor_torque is not None else [])
    data = [rec.t[:, None], rec.q, rec.v, rec.u]
    if rec.motor_torque is not None:
        data.append(rec.motor_torque)
    table = np.hstack(data)
    lines = [",".join(columns)] + [",".join(repr(float(x)) for x in row) for row in table]
    write_text_atomic(out / CSV_FILE, "\n".join(lines) + "\n")
    meta = {"format": FORMAT, "rate_hz": rec.rate_hz, **rec.meta, **(extra or {}),
            "blocks": [{"name": b.name, "kind": b.kind, "start_s": b.start_s,
                        "end_s": b.end_s, "excites": list(b.excites)} for b in rec.blocks],
            "units": {c: UNITS[c] for c in columns}}
    write_text_atomic(out / JSON_FILE, json.dumps(meta, indent=1, ensure_ascii=False) + "\n")
    return out


def read_recording(folder: str | Path) -> Recording:
    """The recording in ``folder``; :class:`ConfigError` naming the file and the column or key
    for a missing file or column, a non-number, NaN, too few samples, uneven spacing (a gap),
    or a block outside the recording."""
    root = Path(folder)
    csv_path, json_path = root / CSV_FILE, root / JSON_FILE
    for path in (csv_path, json_path):
        if not path.is_file():
            raise ConfigError(root, None, f"not a calibration recording: no {path.name} in it")
    meta = _read_meta(json_path)
    header, rows = _read_rows(csv_path)
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise ConfigError(csv_path, missing[0], f"column missing (a recording needs "
                          f"{', '.join(REQUIRED)})")
    table = np.array(rows, dtype=float).reshape(len(rows), len(header))
    col = {name: table[:, i] for i, name in enumerate(header)}
    for name in header:
        bad = np.flatnonzero(~np.isfinite(col[name]))
        if bad.size:
            raise ConfigError(csv_path, name, f"not a finite number at row {bad[0] + 2} "
                              f"(t = {col['t_s'][bad[0]]:g} s)" if name != "t_s" else
                              f"not a finite number at row {bad[0] + 2}")
    t = col["t_s"]
    if len(t) < MIN_SAMPLES:
        raise ConfigError(csv_path, None, f"too short: {len(t)} samples, at least "
                          f"{MIN_SAMPLES} needed")
    dt = np.diff(t)
    nominal = float(np.median(dt))
    if nominal <= 0 or np.any(dt <= 0):
        raise ConfigError(csv_path, "t_s", "times must increase strictly")
    uneven = np.flatnonzero(np.abs(dt - nominal) > SPACING_TOLERANCE * nominal)
    if uneven.size:
        i = int(uneven[0])
        raise ConfigError(csv_path, "t_s", f"a gap: {dt[i]:g} s between t = {t[i]:g} and "
                          f"{t[i + 1]:g} s, the recording's spacing is {nominal:g} s")
    blocks = _blocks(json_path, meta, t)
    tau = (np.column_stack([col[c] for c in TAU_COLUMNS])
           if all(c in header for c in TAU_COLUMNS) else None)
    return Recording(t=t, q=np.column_stack([col[c] for c in Q_COLUMNS]),
                     v=np.column_stack([col[c] for c in V_COLUMNS]),
                     u=np.column_stack([col[c] for c in U_COLUMNS]), blocks=blocks,
                     motor_torque=tau, meta=meta, source=root)


def _read_meta(path: Path) -> dict[str, Any]:
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(path, None, f"not readable JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise ConfigError(path, None, "must be a JSON object")
    if meta.get("format") != FORMAT:
        raise ConfigError(path, "format", f"must be {FORMAT}, got {meta.get('format')!r}")
    return meta


def _read_rows(path: Path) -> tuple[list[str], list[list[float]]]:
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = [h.strip() for h in next(reader, [])]
        rows = []
        for n, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(header):
                raise ConfigError(path, None, f"row {n} has {len(row)} values, the header "
                                  f"{len(header)}")
            try:
                rows.append([float(x) for x in row])
            except ValueError:
                bad = next(h for h, x in zip(header, row, strict=True) if not _is_number(x))
                raise ConfigError(path, bad, f"row {n}: not a number") from None
    return header, rows


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _blocks(path: Path, meta: dict[str, Any], t: np.ndarray) -> tuple[Block, ...]:
    raw = meta.get("blocks")
    if not isinstance(raw, list) or not raw:
        raise ConfigError(path, "blocks", "must list the protocol's blocks")
    out = []
    for i, b in enumerate(raw):
        key = f"blocks[{i}]"
        if not isinstance(b, dict):
            raise ConfigError(path, key, "must be an object")
        if b.get("kind") not in BLOCK_KINDS:
            raise ConfigError(path, f"{key}.kind", f"must be one of {', '.join(BLOCK_KINDS)}, "
                              f"got {b.get('kind')!r}")
        try:
            start, end = float(b["start_s"]), float(b["end_s"])
        except (KeyError, TypeError, ValueError):
            raise ConfigError(path, key, "needs numbers start_s and end_s") from None
        if not (math.isfinite(start) and math.isfinite(end) and start < end):
            raise ConfigError(path, key, f"start_s < end_s needed, got {start:g}, {end:g}")
        if start < t[0] - 1e-9 or end > t[-1] + (t[1] - t[0]) + 1e-9:
            raise ConfigError(path, key, f"{start:g}-{end:g} s lies outside the recording's "
                              f"{t[0]:g}-{t[-1]:g} s")
        excites = b.get("excites", [])
        if not isinstance(excites, list) or not all(isinstance(k, str) for k in excites):
            raise ConfigError(path, f"{key}.excites", "must be a list of subject keys")
        out.append(Block(str(b.get("name", f"block {i}")), b["kind"], start, end,
                         tuple(excites)))
    return tuple(out)
