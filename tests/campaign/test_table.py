"""The campaign table: exact round trip, torn lines dropped, one row per key."""

from __future__ import annotations

import dataclasses
import itertools
import math
import types
import typing
from types import SimpleNamespace

import pytest

from hneuro.campaign.table import (
    CORRECTION_COLUMNS,
    FROM_SUMMARY,
    GRID_COLUMNS,
    NAMES,
    OBSERVER_COLUMNS,
    PLANT_COLUMNS,
    TYPES,
    TrialStore,
    format_line,
    read_trials,
    result_row,
    setting_columns,
)
from hneuro.io.errors import ConfigError
from hneuro.io.mismatch import MISMATCH_KEYS
from hneuro.io.runfolder import RunSummary, summary_field_type, summary_value

# trials.csv's header as written before the plant could be another person (such files read)
HEADER = (
    "trial,variant,safety,fatigue_cbf,solver,status,error,attempts,subject,height_m,mass_kg,"
    "obstacle_along_swing,obstacle_below_path_m,obstacle_radius_m,obstacle_x_m,obstacle_z_m,"
    "accel_amplitude_deg_s2,activation_amplitude,frequency_hz,phase_rad,collided,"
    "min_clearance_m,reached_target,final_error_m,min_mu_pf,min_mu_df,mu0_pf,mu0_df,n_steps,"
    "slack_steps,solver_failures,omega_inf,"
    + "".join(f"{t}_bound_sq,{t}_bound_held,{t}_bound_sq_proof,{t}_bound_held_proof,"
              f"{t}_enforced,{t}_phi,{t}_min_h,{t}_conclusion_held,"
              for t in ("thm1", "thm2_pf", "thm2_df"))
    + "solve_time_median_s,solve_time_p95_s,solve_time_max_s,wall_time_s"
)


def _row(trial: int, variant: str = "robust/fcbf/rti", **kw) -> dict:
    row = {n: None for n in NAMES}
    row.update(trial=trial, variant=variant, safety="robust", fatigue_cbf=True, solver="rti",
               status="ok", error="", attempts=1, subject="example", collided=False,
               min_clearance_m=0.1 + 1e-17 * trial + 1 / 3, omega_inf=float("nan"))
    row.update(kw)
    return row


def test_rows_round_trip_exactly(tmp_path):
    store = TrialStore(tmp_path / "trials.csv")
    store.load()
    store.open()
    msg = 'ValueError: bad "thing", with commas\nand a second line'
    store.append(_row(0))
    store.append(_row(1, status="error", error=msg))
    store.close()
    rows = read_trials(tmp_path / "trials.csv")
    assert rows[0]["min_clearance_m"] == _row(0)["min_clearance_m"]  # repr round-trips
    assert math.isnan(rows[0]["omega_inf"]) and rows[0]["height_m"] is None
    # one physical line per row, whatever the message holds
    assert rows[1]["error"] == 'ValueError: bad "thing", with commas | and a second line'
    assert len((tmp_path / "trials.csv").read_text().splitlines()) == 3
    assert {k: type(v) for k, v in rows[0].items() if v is not None} == \
        {k: TYPES[k] for k, v in rows[0].items() if v is not None}


def test_torn_last_line_and_repeats_are_dropped(tmp_path):
    path = tmp_path / "trials.csv"
    good = [format_line(_row(i)) for i in range(3)]
    torn = format_line(_row(3))[:40]  # a kill in the middle of a write
    path.write_text(",".join(NAMES) + "\n" + "".join(good) + good[1] + torn)
    store = TrialStore(path)
    rows = store.load()
    assert sorted(k[0] for k in rows) == [0, 1, 2] and store.dropped == 2
    store.open()  # rewrites the file with exactly the good rows before appending
    store.append(_row(3))
    store.append(_row(3))  # a key already present is never written twice
    store.finalize([(i, "robust/fcbf/rti") for i in (3, 2, 1, 0)])
    lines = path.read_text().splitlines()
    assert len(lines) == 5 and [int(x.split(",")[0]) for x in lines[1:]] == [3, 2, 1, 0]


def test_garbled_line_in_the_middle_is_dropped(tmp_path):
    path = tmp_path / "trials.csv"
    bad = format_line(_row(1)).replace(",ok,", ",maybe,")
    path.write_text(",".join(NAMES) + "\n" + format_line(_row(0)) + bad + format_line(_row(2)))
    store = TrialStore(path)
    assert sorted(k[0] for k in store.load()) == [0, 2] and store.dropped == 1


def test_foreign_table_is_refused(tmp_path):
    path = tmp_path / "trials.csv"
    path.write_text("trial,variant,outcome\n0,a,b\n")
    with pytest.raises(ConfigError, match="columns are not this version"):
        TrialStore(path).load()


def test_the_header_only_grew_at_its_end():
    newer = (len(PLANT_COLUMNS) + len(GRID_COLUMNS) + len(OBSERVER_COLUMNS)
             + len(CORRECTION_COLUMNS))
    assert ",".join(NAMES[:len(NAMES) - newer]) == HEADER
    assert GRID_COLUMNS == ("horizon", "gamma_obstacle", "max_consecutive_failures")
    assert OBSERVER_COLUMNS == ("observer_time_constant_s", "accel_bias_inf_rad_s2")
    assert CORRECTION_COLUMNS == ("corrected_steps",)
    assert PLANT_COLUMNS[:6] == ("full_state", "fes_delay_s", "sensing_delay_s", "q_noise_rad",
                                 "dq_noise_rad_s", "sensing_seed")
    assert "mismatch_muscles_df_tau_max_scale" in PLANT_COLUMNS
    assert PLANT_COLUMNS[-2:] == ("min_mu_estimated_pf", "min_mu_estimated_df")


@pytest.mark.parametrize("missing", ["plant", "grid", "observer", "corrections"])
def test_an_older_table_reads_but_does_not_resume(tmp_path, missing):
    path = tmp_path / "trials.csv"
    order = ("corrections", "observer", "grid", "plant")  # newest first
    groups = dict(zip(order, (CORRECTION_COLUMNS, OBSERVER_COLUMNS, GRID_COLUMNS, PLANT_COLUMNS),
                      strict=True))
    absent = sum((groups[g] for g in order[:order.index(missing) + 1]), ())
    old = [n for n in NAMES if n not in absent]
    line = format_line(_row(0))
    fields = line.rstrip("\n").split(",")[:len(old)]
    path.write_text(",".join(old) + "\n" + ",".join(fields) + "\n")
    (row,) = read_trials(path)
    assert row["min_clearance_m"] == _row(0)["min_clearance_m"] and set(row) == set(NAMES)
    assert all(row[c] is None for c in absent)
    with pytest.raises(ConfigError, match="columns are not this version"):
        TrialStore(path).load()  # what a resumed campaign reads: two loops in one table, no
    # a header cut anywhere else is no older version
    path.write_text(",".join(old[:-1]) + "\n")
    with pytest.raises(ConfigError, match="columns are not this version"):
        read_trials(path)


def _distinct(tp, counter, meta=None):
    """A value of type ``tp`` unlike every other one drawn from ``counter``."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):  # X | None
        (tp,) = [a for a in args if a is not type(None)]
        return _distinct(tp, counter, meta)
    if dataclasses.is_dataclass(tp):
        hints = typing.get_type_hints(tp)
        return tp(**{f.name: _distinct(hints[f.name], counter, f.metadata)
                     for f in dataclasses.fields(tp)})
    if origin is tuple:
        return tuple(_distinct(a, counter) for a in args)
    if origin is dict:
        return {k: _distinct(args[1], counter) for k in (meta or {}).get("keys", ("a", "b"))}
    n = next(counter)
    return {bool: n % 2 == 0, int: n, float: n + 0.25, str: f"s{n}"}[tp]


def test_every_summary_column_is_a_declared_summary_field():
    """Each summary-derived column names a field of the typed summary, has its type and
    carries that field's value; every other column is set by the campaign."""
    summary = _distinct(RunSummary, itertools.count())
    variant = SimpleNamespace(name="robust/fcbf/rti", safety="robust", fatigue_cbf=True,
                              solver="rti", full_state=False)
    setting = SimpleNamespace(index=3, subject_file="subjects/tall.toml", height_m=1.9,
                              mass_kg=80.0, along_swing=0.5, below_path_m=0.02, radius_m=0.04,
                              accel_amplitude_deg_s2=100.0, activation_amplitude=0.1,
                              frequency_hz=2.0, phase_rad=0.3, fes_delay_s=0.01,
                              sensing_delay_s=0.0, q_noise_rad=1e-3, dq_noise_rad_s=0.0,
                              sensing_seed=7, mismatch=dict.fromkeys(MISMATCH_KEYS, 1.1))
    assert len(FROM_SUMMARY) == 51 and set(FROM_SUMMARY) < set(NAMES)
    for json_form in (False, True):
        row = result_row(variant, setting, summary.to_dict() if json_form else summary, 1)
        assert set(row) == set(NAMES)
        for name, path in FROM_SUMMARY.items():
            assert summary_field_type(path) is TYPES[name], name
            assert row[name] == summary_value(summary, path) and type(row[name]) is TYPES[name]
        campaign = set(NAMES) - set(FROM_SUMMARY)
        assert campaign == (set(setting_columns(variant, setting, 1)) - {"subject"}) | {
            "status", "error"}
    # spot checks against the summary's attributes: the paths point where the names say
    assert row["obstacle_z_m"] == summary.obstacle.center_m[1]
    assert row["min_mu_df"] == summary.min_mu["df"]
    assert row["min_mu_estimated_pf"] == summary.min_mu_estimated["pf"]
    assert row["mismatch_muscles_pf_T_r_scale"] == 1.1
    assert row["thm2_pf_bound_sq_proof"] == summary.theorems.theorem2_pf.omega_bound_sq_proof
    assert row["thm1_conclusion_held"] == summary.theorems.theorem1.conclusion_held
    assert row["solve_time_p95_s"] == summary.solve_time_s.p95
    assert row["subject"] == summary.subject != setting_columns(variant, setting, 1)["subject"]
    with pytest.raises(KeyError):
        summary_field_type(("theorems", "theorem1", "bound_sq"))  # a column name, no field
