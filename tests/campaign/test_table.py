"""The campaign table (format 2): its columns from the spec, exact round trip, torn lines
dropped, one row per key."""

from __future__ import annotations

import dataclasses
import gzip
import itertools
import math
import types
import typing
from pathlib import Path

import pytest

from hneuro.campaign.spec import TrialSetting, Variant, load_campaign
from hneuro.campaign.table import (
    FROM_SUMMARY,
    RESULT_COLUMNS,
    TrialStore,
    column_type,
    columns,
    format_line,
    read_trials,
    result_row,
    setting_columns,
    swept_columns,
    trials_file,
)
from hneuro.io.errors import ConfigError
from hneuro.io.runfolder import RunSummary, summary_field_type, summary_value
from tests.campaign.specs import write_spec

# trials.csv's header before format 2 (the variant's settings and the draws by short names):
# such a table is refused, not misread
FORMAT_1_HEADER = (
    "trial,variant,safety,fatigue_cbf,solver,status,error,attempts,subject,height_m,mass_kg,"
    "obstacle_along_swing,obstacle_below_path_m,obstacle_radius_m,obstacle_x_m,obstacle_z_m,"
    "accel_amplitude_deg_s2,activation_amplitude,frequency_hz,phase_rad,collided,"
    "min_clearance_m,reached_target,final_error_m,min_mu_pf,min_mu_df,mu0_pf,mu0_df,n_steps,"
    "slack_steps,solver_failures,omega_inf"
)
VARIANT = "robust/fcbf/rti"


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    return load_campaign(write_spec(tmp_path_factory.mktemp("spec")))


@pytest.fixture(scope="module")
def names(spec) -> tuple[str, ...]:
    return columns(spec)


def _row(names, trial: int, variant: str = VARIANT, **kw) -> dict:
    row = dict.fromkeys(names)
    row.update({"trial": trial, "variant": variant, "controller.safety": "robust",
                "controller.fatigue_cbf": True, "controller.solver": "rti", "status": "ok",
                "error": "", "attempts": 1, "subject": "example", "collided": False,
                "min_clearance_m": 0.1 + 1e-17 * trial + 1 / 3, "omega_inf": float("nan"),
                "disturbance.phase_deg": 123.456789012345, "sensing.seed": 2**40 + trial})
    row.update(kw)
    return row


def test_the_columns_are_the_specs_swept_and_drawn_keys(spec, names):
    draws = [d.key for d in spec.draws]
    assert names == ("trial", "variant", "controller.safety", "controller.fatigue_cbf",
                     "controller.solver", "status", "error", "attempts", "subject", "height_m",
                     "mass_kg", *draws, "sensing.seed", *(n for n, _ in RESULT_COLUMNS))
    assert draws[:3] == ["obstacle.along_swing", "obstacle.below_path_m", "obstacle.radius_m"]
    assert {"disturbance.phase_deg", "mismatch.muscles.df.tau_max_scale",
            "plant.fes_delay_s", "sensing.delay_s"} <= set(draws)
    assert len(set(names)) == len(names)
    assert swept_columns(names) == list(spec.swept)
    # format 1's short names are gone
    assert not {"safety", "full_state", "phase_rad", "obstacle_radius_m",
                "mismatch_muscles_df_tau_max_scale", "sensing_seed", "corrected_steps"} & set(names)


def test_a_columns_type_is_its_scenario_keys():
    assert [column_type(n) for n in ("controller.safety", "controller.fatigue_cbf",
                                     "controller.horizon", "obstacle.radius_m", "sensing.seed",
                                     "trial", "halved_steps", "min_clearance_m")] == \
        [str, bool, int, float, int, int, int, float]
    for unknown in ("safety", "obstacle.keyframes_deg", "controller.nothing"):
        with pytest.raises(KeyError):
            column_type(unknown)


def test_rows_round_trip_exactly(tmp_path, names):
    store = TrialStore(tmp_path / "trials.csv", names)
    store.load()
    store.open()
    msg = 'ValueError: bad "thing", with commas\nand a second line'
    store.append(_row(names, 0))
    store.append(_row(names, 1, status="error", error=msg, **{"controller.fatigue_cbf": False}))
    store.close()
    rows = read_trials(tmp_path / "trials.csv")
    assert rows[0]["min_clearance_m"] == _row(names, 0)["min_clearance_m"]  # repr round-trips
    assert rows[0]["disturbance.phase_deg"] == 123.456789012345
    assert rows[0]["sensing.seed"] == 2**40 and rows[1]["controller.fatigue_cbf"] is False
    assert math.isnan(rows[0]["omega_inf"]) and rows[0]["height_m"] is None
    # one physical line per row, whatever the message holds
    assert rows[1]["error"] == 'ValueError: bad "thing", with commas | and a second line'
    assert len((tmp_path / "trials.csv").read_text().splitlines()) == 3
    assert list(rows[0]) == list(names)
    assert {k: type(v) for k, v in rows[0].items() if v is not None} == \
        {k: column_type(k) for k, v in rows[0].items() if v is not None}


def test_torn_last_line_and_repeats_are_dropped(tmp_path, names):
    path = tmp_path / "trials.csv"
    good = [format_line(_row(names, i), names) for i in range(3)]
    torn = format_line(_row(names, 3), names)[:40]  # a kill in the middle of a write
    path.write_text(",".join(names) + "\n" + "".join(good) + good[1] + torn)
    store = TrialStore(path, names)
    rows = store.load()
    assert sorted(k[0] for k in rows) == [0, 1, 2] and store.dropped == 2
    store.open()  # rewrites the file with exactly the good rows before appending
    store.append(_row(names, 3))
    store.append(_row(names, 3))  # a key already present is never written twice
    store.finalize([(i, VARIANT) for i in (3, 2, 1, 0)])
    lines = path.read_text().splitlines()
    assert len(lines) == 5 and [int(x.split(",")[0]) for x in lines[1:]] == [3, 2, 1, 0]


def test_garbled_line_in_the_middle_is_dropped(tmp_path, names):
    path = tmp_path / "trials.csv"
    bad = format_line(_row(names, 1), names).replace(",ok,", ",maybe,")
    wrong_type = format_line(_row(names, 2), names).replace(",true,", ",yes,")
    path.write_text(",".join(names) + "\n" + format_line(_row(names, 0), names) + bad
                    + wrong_type + format_line(_row(names, 3), names))
    store = TrialStore(path, names)
    assert sorted(k[0] for k in store.load()) == [0, 3] and store.dropped == 2


def test_a_foreign_or_format_1_table_is_refused(tmp_path, names):
    path = tmp_path / "trials.csv"
    for header in ("trial,variant,outcome", FORMAT_1_HEADER):
        path.write_text(header + "\n0,a,b\n")
        with pytest.raises(ConfigError, match="not a format-2 campaign table"):
            read_trials(path)
    # another spec's table (its swept keys differ) is not resumed
    other = [n for n in names if n != "controller.fatigue_cbf"]
    path.write_text(",".join(other) + "\n")
    assert read_trials(path) == []  # a report may read it
    with pytest.raises(ConfigError, match="columns are not this campaign's"):
        TrialStore(path, names).load()


def test_a_committed_gzipped_table_reads_and_the_plain_one_comes_first(tmp_path, names):
    text = ",".join(names) + "\n" + format_line(_row(names, 0), names)
    with gzip.open(tmp_path / "trials.csv.gz", "wt", encoding="utf-8") as fh:
        fh.write(text)
    assert trials_file(tmp_path) == tmp_path / "trials.csv.gz"
    (row,) = read_trials(trials_file(tmp_path))
    assert row["min_clearance_m"] == _row(names, 0)["min_clearance_m"]
    (tmp_path / "trials.csv").write_text(text)
    assert trials_file(tmp_path) == tmp_path / "trials.csv"
    assert trials_file(tmp_path / "empty") == tmp_path / "empty" / "trials.csv"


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
    return {bool: n % 2 == 0, int: n, float: n + 0.25, str: f"s{n}", typing.Any: n}[tp]


def test_every_summary_column_is_a_declared_summary_field(spec, names):
    """Each summary-derived column names a field of the typed summary, has its type and
    carries that field's value; every other column is set by the campaign: the variant's
    settings and the trial's draws."""
    summary = _distinct(RunSummary, itertools.count())
    variant = Variant((("controller.safety", "robust"), ("controller.fatigue_cbf", True),
                       ("controller.solver", "rti")))
    values = {d.key: 1.0 + 0.01 * i for i, d in enumerate(spec.draws)}
    setting = TrialSetting(index=3, subject_file=Path("subjects/tall.toml"), height_m=1.9,
                           mass_kg=80.0, values=values, sensing_seed=7)
    assert len(FROM_SUMMARY) == 76 and names[-len(FROM_SUMMARY):] == tuple(FROM_SUMMARY)
    for json_form in (False, True):
        row = result_row(spec, variant, setting, summary.to_dict() if json_form else summary,
                         1)
        assert set(row) == set(names)
        for name, path in FROM_SUMMARY.items():
            assert summary_field_type(path) is column_type(name), name
            assert row[name] == summary_value(summary, path)
            assert type(row[name]) is column_type(name)
        campaign = set(names) - set(FROM_SUMMARY)
        assert campaign == set(setting_columns(variant, setting, 1)) | {"status", "error"}
    # spot checks: the paths point where the names say, the draws and settings where theirs do
    assert row["obstacle_z_m"] == summary.obstacle.center_m[1]
    assert row["min_mu_df"] == summary.min_mu["df"]
    assert row["min_mu_estimated_pf"] == summary.min_mu_estimated["pf"]
    assert row["halved_steps"] == summary.halved_steps
    assert row["thm2_pf_bound_sq_proof"] == summary.theorems.theorem2_pf.omega_bound_sq_proof
    assert row["thm1_conclusion_held"] == summary.theorems.theorem1.conclusion_held
    assert row["solve_time_p95_s"] == summary.solve_time_s.p95
    assert row["mismatch.muscles.pf.T_r_scale"] == values["mismatch.muscles.pf.T_r_scale"]
    assert row["controller.safety"] == "robust" and row["sensing.seed"] == 7
    assert (row["trial"], row["variant"], row["height_m"]) == (3, VARIANT, 1.9)
    assert row["subject"] == summary.subject != setting_columns(variant, setting, 1)["subject"]
    with pytest.raises(KeyError):
        summary_field_type(("theorems", "theorem1", "bound_sq"))  # a column name, no field
