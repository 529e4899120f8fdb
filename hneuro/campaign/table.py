"""The campaign's table: one row per (trial, variant), appended as trials finish.

``trials.csv`` is the campaign's only state. Every finished trial is one line, written, flushed
and fsynced at once, so a campaign killed at any moment keeps everything it finished; a line torn
by the kill (or any row that does not parse) is dropped when the file is read back, and the
trial it held simply runs again. Rows are keyed by (trial, variant) and kept once. When a
campaign ends the file is rewritten (atomically) in trial order.

Values are written exactly (``repr`` of floats round-trips). Two runs of a campaign agree on
every sampled value; their computed results agree to about 1e-12 relative, not to the bit:
Eigen's vectorized kernels inside ProxQP sum in an order that depends on where the solver's
memory lies, which differs between processes. Where a swing passes a switching point (a slack
opening, a QP failing) that difference can grow: between a 1- and a 2-worker run of the
600-swing default campaign, 531 rows agreed to 1e-9, the worst to 1.4e-3, and one row's
``slack_steps`` differed by one. Timings (:data:`TIMING_COLUMNS`) differ, of course.

The columns since the plant became another person (:data:`PLANT_COLUMNS`: the variant's
``full_state``, the drawn FES delay and sensing, one ``mismatch_<key>`` per factor — every
factor, drawn or fixed, so the header does not depend on the spec — and the run's
``min_mu_estimated_pf/df``) come after the older ones, then the grids' :data:`GRID_COLUMNS`
(the run's horizon, γ₁ and longest run of solver failures), then :data:`OBSERVER_COLUMNS` (the
bias observer's τ and largest estimate), then :data:`CORRECTION_COLUMNS` (RTI's steps that ran a
correction iteration). :func:`read_trials` reads an older
table too (those
columns then hold None); resuming one is refused, since its rows came from the older loop.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hneuro.io.atomic import atomic_path
from hneuro.io.errors import ConfigError
from hneuro.io.mismatch import MISMATCH_KEYS
from hneuro.io.runfolder import RunSummary, SummaryPath, summary_field_type, summary_value


def mismatch_column(key: str) -> str:
    """The column of a flat mismatch key: ``muscles.df.tau_max_scale`` →
    ``mismatch_muscles_df_tau_max_scale``."""
    return "mismatch_" + key.replace(".", "_")


def _setting(name: str, kind: type) -> tuple[str, type, None]:
    """A column set by the campaign (the trial's sampled setting, its status, its attempts)."""
    return name, kind, None


def _summary(name: str, *path: str | int) -> tuple[str, type, SummaryPath]:
    """A column copied from the swing's summary at ``path`` (default: the key ``name``); its
    type is the summary field's (:class:`~hneuro.io.runfolder.RunSummary`)."""
    path = path or (name,)
    return name, summary_field_type(path), path


# trials.csv column prefix → the summary's theorem; verdict column suffix → its field
_THEOREMS = (("thm1", "theorem1"), ("thm2_pf", "theorem2_pf"), ("thm2_df", "theorem2_df"))
_VERDICT = (("bound_sq", "omega_bound_sq"), ("bound_held", "bound_held"),
            ("bound_sq_proof", "omega_bound_sq_proof"), ("bound_held_proof", "bound_held_proof"),
            ("enforced", "enforced"), ("phi", "phi"), ("min_h", "min_h"),
            ("conclusion_held", "conclusion_held"))
# The table's columns in file order (existing trials.csv files and reports rely on it).
_DECLARED: tuple[tuple[str, type, SummaryPath | None], ...] = (
    _setting("trial", int), _setting("variant", str), _setting("safety", str),
    _setting("fatigue_cbf", bool), _setting("solver", str),
    _setting("status", str), _setting("error", str), _setting("attempts", int),
    _summary("subject"),  # error rows: the subject file's name, as there is no summary
    _setting("height_m", float), _setting("mass_kg", float),
    _setting("obstacle_along_swing", float), _setting("obstacle_below_path_m", float),
    _setting("obstacle_radius_m", float),
    _summary("obstacle_x_m", "obstacle", "center_m", 0),
    _summary("obstacle_z_m", "obstacle", "center_m", 1),
    _setting("accel_amplitude_deg_s2", float), _setting("activation_amplitude", float),
    _setting("frequency_hz", float), _setting("phase_rad", float),
    _summary("collided"), _summary("min_clearance_m"), _summary("reached_target"),
    _summary("final_error_m"), _summary("min_mu_pf", "min_mu", "pf"),
    _summary("min_mu_df", "min_mu", "df"), _summary("mu0_pf", "mu0", "pf"),
    _summary("mu0_df", "mu0", "df"), _summary("n_steps"), _summary("slack_steps"),
    _summary("solver_failures"), _summary("omega_inf"),
    *(_summary(f"{short}_{col}", "theorems", name, key)
      for short, name in _THEOREMS for col, key in _VERDICT),
    _summary("solve_time_median_s", "solve_time_s", "median"),
    _summary("solve_time_p95_s", "solve_time_s", "p95"),
    _summary("solve_time_max_s", "solve_time_s", "max"),
    _summary("wall_time_s"),
    # the plant as another person, what the device sensed and what it estimated; after the
    # older columns, so an older table's header is a prefix of this one
    _setting("full_state", bool), _setting("fes_delay_s", float),
    _setting("sensing_delay_s", float), _setting("q_noise_rad", float),
    _setting("dq_noise_rad_s", float), _setting("sensing_seed", int),
    *(_setting(mismatch_column(k), float) for k in MISMATCH_KEYS),
    _summary("min_mu_estimated_pf", "min_mu_estimated", "pf"),
    _summary("min_mu_estimated_df", "min_mu_estimated", "df"),
    # the grids' controller settings and the fallback's longest run (issue 12)
    _summary("horizon"), _summary("gamma_obstacle", "gamma", "obstacle"),
    _summary("max_consecutive_failures"),
    # the joint-acceleration bias observer (issue 12)
    _summary("observer_time_constant_s"), _summary("accel_bias_inf_rad_s2"),
    # RTI's correction iterations (issue 12)
    _summary("corrected_steps"),
)
COLUMNS: tuple[tuple[str, type], ...] = tuple((n, kind) for n, kind, _ in _DECLARED)
FROM_SUMMARY: dict[str, SummaryPath] = {n: p for n, _, p in _DECLARED if p is not None}
NAMES = tuple(n for n, _ in COLUMNS)
TYPES = dict(COLUMNS)
TIMING_COLUMNS = ("solve_time_median_s", "solve_time_p95_s", "solve_time_max_s", "wall_time_s")
PLANT_COLUMNS = NAMES[NAMES.index("full_state"):NAMES.index("horizon")]
GRID_COLUMNS = NAMES[NAMES.index("horizon"):NAMES.index("observer_time_constant_s")]
OBSERVER_COLUMNS = NAMES[NAMES.index("observer_time_constant_s"):NAMES.index("corrected_steps")]
CORRECTION_COLUMNS = NAMES[NAMES.index("corrected_steps"):]
# The widths of the older tables a report still reads: before PLANT_COLUMNS, before GRID_COLUMNS,
# before the observer's columns, before RTI's corrections.
_OLDER_WIDTHS = (NAMES.index("full_state"), NAMES.index("horizon"),
                 NAMES.index("observer_time_constant_s"), NAMES.index("corrected_steps"))
MISMATCH_COLUMNS = {k: mismatch_column(k) for k in MISMATCH_KEYS}  # flat key → column
MAX_ERROR_CHARS = 400

Key = tuple[int, str]


def setting_columns(variant, setting, attempts: int) -> dict:
    """The columns known before the swing runs (a recorded error keeps them too)."""
    return {
        "trial": setting.index, "variant": variant.name, "safety": variant.safety,
        "fatigue_cbf": variant.fatigue_cbf, "solver": variant.solver, "attempts": attempts,
        "subject": Path(setting.subject_file).stem, "height_m": setting.height_m,
        "mass_kg": setting.mass_kg, "obstacle_along_swing": setting.along_swing,
        "obstacle_below_path_m": setting.below_path_m, "obstacle_radius_m": setting.radius_m,
        "accel_amplitude_deg_s2": setting.accel_amplitude_deg_s2,
        "activation_amplitude": setting.activation_amplitude,
        "frequency_hz": setting.frequency_hz, "phase_rad": setting.phase_rad,
        "full_state": variant.full_state, "fes_delay_s": setting.fes_delay_s,
        "sensing_delay_s": setting.sensing_delay_s, "q_noise_rad": setting.q_noise_rad,
        "dq_noise_rad_s": setting.dq_noise_rad_s, "sensing_seed": setting.sensing_seed,
        **{c: setting.mismatch[k] for k, c in MISMATCH_COLUMNS.items()},
    }


def result_row(variant, setting, s: RunSummary | Mapping[str, Any], attempts: int) -> dict:
    """A finished swing's row from its summary (``RunResult.run_summary``, or its JSON form
    ``RunResult.summary``): the setting columns and every :data:`FROM_SUMMARY` column."""
    row = setting_columns(variant, setting, attempts)
    row.update({"status": "ok", "error": ""})
    summary = s.to_dict() if isinstance(s, RunSummary) else s
    row.update({name: summary_value(summary, path) for name, path in FROM_SUMMARY.items()})
    return row


def error_row(variant, setting, message: str, attempts: int) -> dict:
    row = setting_columns(variant, setting, attempts)
    one_line = " | ".join(str(message).splitlines()).strip() or "unknown error"
    row.update({"status": "error", "error": one_line[:MAX_ERROR_CHARS]})
    return row


def _format(value, kind: type) -> str:
    if value is None:
        return ""
    if kind is bool:
        return "true" if value else "false"
    if kind is float:
        return repr(float(value))
    if kind is str:  # one physical line per row: the reader splits on newlines
        return " | ".join(str(value).splitlines())
    return str(value)


def _parse(text: str, kind: type):
    if text == "":
        return "" if kind is str else None
    if kind is bool:
        if text not in ("true", "false"):
            raise ValueError(f"not a boolean: {text!r}")
        return text == "true"
    return kind(text)


def format_line(row: dict) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(
        [_format(row.get(n), TYPES[n]) for n in NAMES])
    return buf.getvalue()


class TrialStore:
    """``trials.csv`` of one campaign folder: read back (tolerantly), appended to, finalized."""

    def __init__(self, path: str | Path, *, older_ok: bool = False):
        self.path = Path(path)
        # older_ok: a table written before PLANT_COLUMNS or GRID_COLUMNS existed reads (they
        # hold None); only
        # for reading, since appending would mix rows of two versions of the loop
        self.older_ok = older_ok
        self.rows: dict[Key, dict] = {}
        self.dropped = 0  # lines that did not parse (torn by a kill) or repeated a key
        self._fh = None

    def load(self) -> dict[Key, dict]:
        """Read the rows already on disk; a missing file is an empty campaign."""
        self.rows, self.dropped = {}, 0
        if not self.path.exists():
            return self.rows
        text = self.path.read_text(encoding="utf-8")
        lines = text.split("\n")
        if not lines or not lines[0]:
            return self.rows
        header = tuple(next(csv.reader([lines[0]])))
        older = self.older_ok and any(header == NAMES[:w] for w in _OLDER_WIDTHS)
        if header != NAMES and not older:
            raise ConfigError(self.path, None, "its columns are not this version's campaign "
                              "table; resume it with the hneuro that wrote it, or start anew")
        body, tail = lines[1:-1], lines[-1]
        self.dropped += bool(tail)  # no newline at the end: the last write was cut short
        for line in body:
            try:
                fields = next(csv.reader([line]))
                if len(fields) != len(header):
                    raise ValueError("wrong number of fields")
                row = dict.fromkeys(NAMES)
                row |= {n: _parse(v, TYPES[n]) for n, v in zip(header, fields, strict=True)}
                if row["status"] not in ("ok", "error"):
                    raise ValueError("bad status")
            except (ValueError, StopIteration, csv.Error):
                self.dropped += 1
                continue
            key = (row["trial"], row["variant"])
            if key in self.rows:
                self.dropped += 1
                continue
            self.rows[key] = row
        return self.rows

    def _rewrite(self, keys) -> None:
        with atomic_path(self.path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
            fh.write(",".join(NAMES) + "\n")
            for k in keys:
                fh.write(format_line(self.rows[k]))

    def open(self) -> None:
        """Start appending: the file is first rewritten to hold exactly the good rows."""
        self._rewrite(list(self.rows))
        self._fh = open(self.path, "a", encoding="utf-8")

    def append(self, row: dict) -> None:
        key = (row["trial"], row["variant"])
        if key in self.rows:
            return
        self._fh.write(format_line(row))
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.rows[key] = row

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def finalize(self, order: list[Key]) -> None:
        """Rewrite in campaign order (rows outside ``order`` are kept at the end)."""
        self.close()
        rank = {k: i for i, k in enumerate(order)}
        self._rewrite(sorted(self.rows, key=lambda k: (rank.get(k, len(rank)), k)))


def read_trials(path: str | Path) -> list[dict]:
    """The rows of a ``trials.csv`` (for reports and tests), in file order; a table of the
    version before :data:`PLANT_COLUMNS` reads with those columns None."""
    store = TrialStore(path, older_ok=True)
    if not store.path.is_file():
        raise ConfigError(path, None, "file not found")
    return list(store.load().values())
