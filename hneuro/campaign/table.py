"""The campaign's table: one row per (trial, variant), appended as trials finish.

``trials.csv`` is the campaign's only state. Every finished trial is one line, written, flushed
and fsynced at once, so a campaign killed at any moment keeps everything it finished; a line torn
by the kill (or any row that does not parse) is dropped when the file is read back, and the
trial it held simply runs again. Rows are keyed by (trial, variant) and kept once. When a
campaign ends the file is rewritten (atomically) in trial order.

Format 2, declared here once (:func:`columns`): ``trial``, ``variant``, one column per swept
scenario key (named by the key, ``controller.safety``, in the spec's order; ``model``, the
controller's model of the person, when the spec sweeps it), the row's
``status``, ``error``, ``attempts`` and ``subject``, the drawn subject's ``height_m`` and
``mass_kg``, one column per drawn scenario key (``obstacle.radius_m``, ``disturbance.phase_deg``,
``mismatch.muscles.df.tau_max_scale``, … in the draw order, fixed ones too) and the trial's
``sensing.seed``, then :data:`RESULT_COLUMNS` from the swing's summary. A dotted column's type is
its scenario key's; a reader needs only the header (:func:`column_type`).

Values are written exactly (``repr`` of floats round-trips). Two runs of a campaign agree on
every sampled value; their computed results may differ at rounding level (the QP solvers'
vectorized kernels sum in an order that can depend on where their memory lies), and a swing
that passes a switching point (a slack opening, a QP failing) can carry that difference further.
Timings (:data:`TIMING_COLUMNS`) differ, of course.
"""

from __future__ import annotations

import csv
import gzip
import io
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hneuro.campaign.spec import MODEL_KEY, SEED_KEY, CampaignSpec, TrialSetting, Variant
from hneuro.io.atomic import atomic_path
from hneuro.io.errors import ConfigError
from hneuro.io.names import ESTIMATED_PARAMETERS, ESTIMATED_QUANTITIES
from hneuro.io.runfolder import RunSummary, SummaryPath, summary_field_type, summary_value
from hneuro.io.settings import SCENARIO

FORMAT = 2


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
_RESULTS: tuple[tuple[str, type, SummaryPath], ...] = (
    _summary("obstacle_x_m", "obstacle", "center_m", 0),
    _summary("obstacle_z_m", "obstacle", "center_m", 1),
    _summary("collided"), _summary("min_clearance_m"), _summary("reached_target"),
    _summary("final_error_m"), _summary("min_mu_pf", "min_mu", "pf"),
    _summary("min_mu_df", "min_mu", "df"), _summary("mu0_pf", "mu0", "pf"),
    _summary("mu0_df", "mu0", "df"),
    _summary("min_mu_estimated_pf", "min_mu_estimated", "pf"),
    _summary("min_mu_estimated_df", "min_mu_estimated", "df"),
    _summary("n_steps"), _summary("slack_steps"), _summary("solver_failures"),
    _summary("max_consecutive_failures"), _summary("halved_steps"), _summary("omega_inf"),
    _summary("accel_bias_inf_rad_s2"),
    *(_summary(f"{short}_{col}", "theorems", name, key)
      for short, name in _THEOREMS for col, key in _VERDICT),
    # the EKF's (empty with the open-loop estimate)
    *(_summary(f"coverage_{q}", "estimate_coverage", q) for q in ESTIMATED_QUANTITIES),
    _summary("estimate_worst_z"),
    *(_summary(f"estimated_{p}", "parameters_estimated", p) for p in ESTIMATED_PARAMETERS),
    _summary("solve_time_median_s", "solve_time_s", "median"),
    _summary("solve_time_p95_s", "solve_time_s", "p95"),
    _summary("solve_time_max_s", "solve_time_s", "max"),
    _summary("wall_time_s"),
    # the device's timing ([controller] latency): commands after their period, the measured
    # latency (measurement → command), the whole work per period, the first plan before toe-off
    _summary("deadline_misses"),
    _summary("latency_p50_s", "latency_s", "p50"),
    _summary("latency_p99_s", "latency_s", "p99"),
    _summary("latency_max_s", "latency_s", "max"),
    _summary("cycle_p99_s", "cycle_s", "p99"),
    _summary("start_time_s"),
)
RESULT_COLUMNS: tuple[tuple[str, type], ...] = tuple((n, k) for n, k, _ in _RESULTS)
FROM_SUMMARY: dict[str, SummaryPath] = {n: p for n, _, p in _RESULTS}
_FIXED: dict[str, type] = {"trial": int, "variant": str, MODEL_KEY: str, "status": str,
                           "error": str, "attempts": int, "subject": str, "height_m": float,
                           "mass_kg": float, **dict(RESULT_COLUMNS)}
_SCENARIO_TYPES = {"number": float, "integer": int, "boolean": bool, "choice": str,
                   "string": str, "choice_or_number": str}
TIMING_COLUMNS = ("solve_time_median_s", "solve_time_p95_s", "solve_time_max_s", "wall_time_s",
                  "latency_p50_s", "latency_p99_s", "latency_max_s", "cycle_p99_s",
                  "start_time_s")
MAX_ERROR_CHARS = 400

Key = tuple[int, str]


def column_type(name: str) -> type:
    """The type of a trials.csv column: a fixed column's, or a dotted scenario key's."""
    if name in _FIXED:
        return _FIXED[name]
    if name in SCENARIO and SCENARIO[name].kind in _SCENARIO_TYPES:
        return _SCENARIO_TYPES[SCENARIO[name].kind]
    raise KeyError(name)


def columns(spec: CampaignSpec) -> tuple[str, ...]:
    """The columns of ``spec``'s trials.csv, in file order."""
    return ("trial", "variant", *spec.swept, "status", "error", "attempts", "subject",
            "height_m", "mass_kg", *(d.key for d in spec.draws), SEED_KEY,
            *(n for n, _ in RESULT_COLUMNS))


def swept_columns(header: tuple[str, ...] | list[str]) -> list[str]:
    """The swept scenario keys of a table, from its header alone (between variant and
    status)."""
    header = list(header)
    return header[header.index("variant") + 1:header.index("status")]


def setting_columns(variant: Variant, setting: TrialSetting, attempts: int) -> dict:
    """The columns known before the swing runs (a recorded error keeps them too)."""
    return {"trial": setting.index, "variant": variant.name, **variant.columns(),
            "attempts": attempts, "subject": Path(setting.subject_file).stem,
            "height_m": setting.height_m, "mass_kg": setting.mass_kg, **setting.overrides()}


def result_row(spec: CampaignSpec, variant: Variant, setting: TrialSetting,
               s: RunSummary | Mapping[str, Any], attempts: int) -> dict:
    """A finished swing's row from its summary (``RunResult.run_summary``, or its JSON form
    ``RunResult.summary``): the setting columns and every :data:`FROM_SUMMARY` column."""
    row = setting_columns(variant, setting, attempts)
    row.update({"status": "ok", "error": ""})
    summary = s.to_dict() if isinstance(s, RunSummary) else s
    row["subject"] = summary["subject"]
    row.update({name: summary_value(summary, path) for name, path in FROM_SUMMARY.items()})
    return row


def error_row(spec: CampaignSpec, variant: Variant, setting: TrialSetting, message: str,
              attempts: int) -> dict:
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


def format_line(row: dict, names: tuple[str, ...]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(
        [_format(row.get(n), column_type(n)) for n in names])
    return buf.getvalue()


class TrialStore:
    """``trials.csv`` of one campaign folder: read back (tolerantly), appended to, finalized.
    ``names``: the campaign's columns (:func:`columns`); None reads whatever format-2 table the
    file holds (for reports), which then cannot be appended to."""

    def __init__(self, path: str | Path, names: tuple[str, ...] | None = None):
        self.path = Path(path)
        self.names = names
        self.rows: dict[Key, dict] = {}
        self.dropped = 0  # lines that did not parse (torn by a kill) or repeated a key
        self._fh = None

    def _header(self, line: str) -> tuple[str, ...]:
        header = tuple(next(csv.reader([line])))
        if self.names is not None and header != self.names:
            raise ConfigError(self.path, None, "its columns are not this campaign's (another "
                              "spec, or a table of another hneuro); resume it with the spec and "
                              "the hneuro that wrote it, or start anew")
        try:
            for n in header:
                column_type(n)
            swept_columns(header)
        except (KeyError, ValueError):
            raise ConfigError(self.path, None, f"not a format-{FORMAT} campaign table (unknown "
                              "or missing columns); rerun its campaign with this hneuro") from None
        return header

    def load(self) -> dict[Key, dict]:
        """Read the rows already on disk; a missing file is an empty campaign."""
        self.rows, self.dropped = {}, 0
        if not self.path.exists():
            return self.rows
        opener = gzip.open if self.path.suffix == ".gz" else open
        with opener(self.path, "rt", encoding="utf-8") as fh:
            lines = fh.read().split("\n")
        if not lines or not lines[0]:
            return self.rows
        header = self._header(lines[0])
        if self.names is None:
            self.names = header
        types = [column_type(n) for n in header]
        body, tail = lines[1:-1], lines[-1]
        self.dropped += bool(tail)  # no newline at the end: the last write was cut short
        for line in body:
            try:
                fields = next(csv.reader([line]))
                if len(fields) != len(header):
                    raise ValueError("wrong number of fields")
                row = {n: _parse(v, t) for n, v, t in zip(header, fields, types, strict=True)}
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
            fh.write(",".join(self.names) + "\n")
            for k in keys:
                fh.write(format_line(self.rows[k], self.names))

    def open(self) -> None:
        """Start appending: the file is first rewritten to hold exactly the good rows."""
        self._rewrite(list(self.rows))
        self._fh = open(self.path, "a", encoding="utf-8")

    def append(self, row: dict) -> None:
        key = (row["trial"], row["variant"])
        if key in self.rows:
            return
        self._fh.write(format_line(row, self.names))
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
    """The rows of a ``trials.csv`` or ``trials.csv.gz`` (for reports and tests), in file
    order."""
    store = TrialStore(path)
    if not store.path.is_file():
        raise ConfigError(path, None, "file not found")
    return list(store.load().values())


def trials_file(folder: str | Path) -> Path:
    """A campaign folder's table: ``trials.csv``, or the committed ``trials.csv.gz``."""
    folder = Path(folder)
    plain = folder / "trials.csv"
    return plain if plain.exists() or not (folder / "trials.csv.gz").exists() else \
        folder / "trials.csv.gz"
