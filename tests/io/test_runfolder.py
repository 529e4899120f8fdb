"""The run-folder schema: columns in order, write → read round trip, old folders, clear errors."""

from __future__ import annotations

import csv
import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from hneuro.io.errors import ConfigError
from hneuro.io.names import ACTUATORS, ANKLE_MUSCLES, ESTIMATED_PARAMETERS, FES_MUSCLES, JOINTS
from hneuro.io.runfolder import (
    PREDICTION,
    REQUIRED_COLUMNS,
    TOE_SAMPLES,
    TRAJECTORY,
    TRAJECTORY_COLUMNS,
    RunFolder,
    RunSummary,
    Stats,
    TrajectoryStep,
    load_summary,
    read_run,
    summary_field_type,
    trajectory_columns,
    write_run,
)

# summary.json of `hneuro run urdf/subjects/example.toml --solver rti`, written by the closed
# loop before the schema module existed (it built the summary as a dict inline).
OLD_SUMMARY_JSON = """{
  "status": "ok",
  "error": null,
  "subject": "example",
  "safety": "robust",
  "fatigue_cbf": true,
  "solver": "rti",
  "collided": false,
  "min_clearance_m": 0.0005016821724025469,
  "reached_target": true,
  "final_error_m": 0.007090653929748879,
  "min_mu": {
    "pf": 0.7,
    "df": 0.7
  },
  "mu0": {
    "pf": 0.698,
    "df": 0.698
  },
  "u_within_bounds": true,
  "solve_time_s": {
    "median": 0.012862716500023907,
    "p95": 0.031982693600059516,
    "max": 0.29263750400002664
  },
  "iterations": {
    "median": 3.5,
    "p95": 7.0,
    "max": 8.0
  },
  "n_steps": 30,
  "slack_steps": 0,
  "solver_failures": 0,
  "gamma": {
    "obstacle": 1500.0,
    "fatigue": 1500.0
  },
  "obstacle": {
    "center_m": [
      0.16034410374388716,
      -0.9430180215447068
    ],
    "radius_m": 0.04
  },
  "sampling_margin_m": 0.0006840386735651836,
  "landing_point_m": [
    0.4765501897042297,
    -0.8235686550393954
  ],
  "disturbance": true,
  "disturbance_scale": 1.0,
  "seed": null,
  "dt_s": 0.02,
  "horizon": 20,
  "simulated_time_s": 0.6,
  "wall_time_s": 1.2168990889999804,
  "omega_inf": 0.006133635966575961,
  "omega_parts_inf": {
    "epsilon": 5.404086189768296e-05,
    "delta": 0.0060645166180663705,
    "chi": 0.0010051216284012773,
    "epsilon_mu": 0.0001290860584258294
  },
  "theorems": {
    "theorem1": {
      "zeta": 76.5,
      "omega_inf_sq": 3.762149017047422e-05,
      "enforced": true,
      "phi": 1.9186959986941855e-06,
      "min_h": 4.0386258794310095e-05,
      "conclusion_held": true,
      "omega_bound_sq": 5.0196078431372554e-05,
      "bound_held": true,
      "hypothesis_held": true,
      "finding": false,
      "omega_bound_sq_proof": 0.03137254901960784,
      "bound_held_proof": true,
      "hypothesis_held_proof": true,
      "finding_proof": false
    },
    "theorem2_pf": {
      "zeta": 0.009194029850746268,
      "omega_inf_sq": 3.762149017047422e-05,
      "enforced": true,
      "phi": 2.3059540243793155e-10,
      "min_h": 0.0020000000000000018,
      "conclusion_held": true,
      "omega_bound_sq": 113878.24675324676,
      "bound_held": true,
      "hypothesis_held": true,
      "finding": false,
      "omega_bound_sq_proof": 81248.37662337662,
      "bound_held_proof": true,
      "hypothesis_held_proof": true,
      "finding_proof": false
    },
    "theorem2_df": {
      "zeta": 0.01114060489060489,
      "omega_inf_sq": 3.762149017047422e-05,
      "enforced": true,
      "phi": 2.7941743825668597e-10,
      "min_h": 0.0020000000000000018,
      "conclusion_held": true,
      "omega_bound_sq": 93980.53429602888,
      "bound_held": true,
      "hypothesis_held": true,
      "finding": false,
      "omega_bound_sq_proof": 67052.01444043321,
      "bound_held_proof": true,
      "hypothesis_held_proof": true,
      "finding_proof": false
    }
  },
  "preparation_time_s": {
    "median": 0.009490572999993674,
    "p95": 0.027580500500062038,
    "max": 0.2818042650000052
  },
  "feedback_time_s": {
    "median": 0.003134999999986121,
    "p95": 0.010984908650016223,
    "max": 0.011473779999960243
  }
}
"""

# trajectory.csv's header as the closed loop declared it before (TRAJECTORY_COLUMNS there).
OLD_TRAJECTORY_COLUMNS = (
    "t,q_hip,q_knee,q_ankle,dq_hip,dq_knee,dq_ankle,x_toe,z_toe,x_d,z_d,mu_kf,mu_ke,mu_pf,mu_df,"
    "a_hm,a_kf,a_ke,a_km,a_pf,a_df,u_hm,u_kf,u_ke,u_km,u_pf,u_df,h1,h2,h3,clearance_m,"
    "solve_time_s,preparation_time_s,feedback_time_s,iterations,fallback,slack_active"
).split(",")
DECISION_COLUMNS = ("solve_time_s", "preparation_time_s", "feedback_time_s", "iterations",
                    "fallback", "slack_active")
URDF = '<?xml version="1.0"?>\n<robot name="leg"><link name="thigh"/></robot>\n'
# %.10g keeps ten significant digits: a value comes back within half a unit of the tenth,
# 5e-10 relative (1e-10 absolute only below 0.2). The summary's JSON round-trips exactly.
CSV_RTOL = 5e-10


def _old_save(out: Path, summary: dict, columns: dict, samples_t, samples_toe, predicted,
              urdf: str) -> Path:
    """The body of ``RunResult.save`` before the schema module (plain writes suffice here)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    names = list(columns)
    rows = np.column_stack([np.asarray(columns[n], float) for n in names])
    with open(out / "trajectory.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in rows:
            w.writerow([f"{v:.10g}" for v in row])
    np.savetxt(out / "toe_samples.csv", np.column_stack([samples_t, samples_toe]), delimiter=",",
               header="t,x_toe,z_toe", comments="", fmt="%.10g")
    pred = [np.column_stack([np.full(len(z), k), np.arange(len(z)), z])
            for k, z in enumerate(predicted) if z is not None]
    if pred:
        np.savetxt(out / "prediction.csv", np.vstack(pred), delimiter=",",
                   header="step,node,x_toe,z_toe", comments="", fmt="%.10g")
    (out / "leg.urdf").write_text(urdf)
    return out


@pytest.fixture(scope="module")
def record() -> dict:
    """A RunResult-like record: 12 control steps + the final state, plant samples, plans."""
    rng = np.random.default_rng(7)
    n = 13
    cols = {name: rng.normal(scale=10.0 ** rng.integers(-9, 2), size=n)
            for name in TRAJECTORY_COLUMNS}
    cols["t"] = 0.02 * np.arange(n)
    for name in [f"u_{a}" for a in ACTUATORS] + list(DECISION_COLUMNS):
        cols[name][-1] = np.nan  # the final state: nothing was decided
    samples_t = np.arange(0.0, 0.24 + 1e-12, 0.001)
    predicted = [rng.normal(size=(7, 2)) for _ in range(n - 1)]
    predicted[4] = None  # a step whose solver gave no plan
    return {"summary": json.loads(OLD_SUMMARY_JSON), "columns": cols, "samples_t": samples_t,
            "samples_toe": rng.normal(size=(len(samples_t), 2)), "predicted": predicted,
            "urdf": URDF}


def _write_new(out: Path, rec: dict) -> Path:
    return write_run(out, summary=RunSummary.from_dict(rec["summary"]), columns=rec["columns"],
                     samples_t=rec["samples_t"], samples_toe=rec["samples_toe"],
                     predicted_toe=rec["predicted"], urdf=rec["urdf"])


def _assert_read_back(run: RunFolder, rec: dict) -> None:
    assert list(run.columns) == list(rec["columns"])
    for name, v in rec["columns"].items():
        np.testing.assert_allclose(run[name], v, rtol=CSV_RTOL, atol=0, equal_nan=True,
                                   err_msg=name)
    np.testing.assert_allclose(run.toe_samples, np.column_stack(
        [rec["samples_t"], rec["samples_toe"]]), rtol=CSV_RTOL, atol=0)
    plans = {k: z for k, z in enumerate(rec["predicted"]) if z is not None}
    assert sorted(run.predictions) == sorted(plans)
    for k, z in plans.items():
        np.testing.assert_allclose(run.predictions[k], z, rtol=CSV_RTOL, atol=0)
    assert run.summary == rec["summary"] and run.urdf == rec["urdf"]


def test_trajectory_columns_are_the_schema_in_order():
    """The declared columns are the former header followed by what the controller believed,
    built from the name tuples, each explained."""
    n_old = len(OLD_TRAJECTORY_COLUMNS)
    assert list(TRAJECTORY_COLUMNS[:n_old]) == OLD_TRAJECTORY_COLUMNS
    assert list(TRAJECTORY_COLUMNS[n_old:]) == ["x_toe_model", "z_toe_model"] + [
        f"mu_hat_{m}" for m in FES_MUSCLES] + [f"a_hat_{a}" for a in ACTUATORS] + [
        f"mu_std_{m}" for m in FES_MUSCLES] + [f"theta_hat_{p}" for p in ESTIMATED_PARAMETERS] + [
        f"theta_std_{p}" for p in ESTIMATED_PARAMETERS] + [
        "latency_s", "cycle_s", "applied_latency_s", "deadline_miss"]
    assert not set(TRAJECTORY_COLUMNS[n_old:]) & set(REQUIRED_COLUMNS)  # old folders read
    assert [c for c in TRAJECTORY_COLUMNS if c.startswith("q_")] == [f"q_{j}" for j in JOINTS]
    assert [c for c in TRAJECTORY_COLUMNS if c.startswith("mu_") and "hat" not in c
            and "std" not in c] == \
        [f"mu_{m}" for m in FES_MUSCLES]
    assert [c for c in TRAJECTORY_COLUMNS if c.startswith("u_")] == [f"u_{a}" for a in ACTUATORS]
    assert len(TRAJECTORY_COLUMNS) == len(set(TRAJECTORY_COLUMNS))
    assert all(c.unit and c.meaning and "\n" not in c.meaning
               for c in TRAJECTORY + TOE_SAMPLES + PREDICTION)
    units = {c.name: c.unit for c in TRAJECTORY}
    assert (units["t"], units["q_knee"], units["dq_hip"], units["h1"], units["x_d"]) == \
        ("s", "rad", "rad/s", "m²", "m")
    # what the plots and the replay need; the rest may be absent from older folders
    assert set(REQUIRED_COLUMNS) < set(TRAJECTORY_COLUMNS)
    assert not set(REQUIRED_COLUMNS) & set(DECISION_COLUMNS) and "u_df" in REQUIRED_COLUMNS


def test_a_step_fills_its_columns():
    i = TRAJECTORY_COLUMNS.index
    step = TrajectoryStep(
        t=0.5, q=[1.0, 2.0, 3.0], dq=[4.0, 5.0, 6.0], toe=[7.0, 8.0], toe_desired=[9.0, 10.0],
        mu=[0.1, 0.2, 0.3, 0.4], a=np.arange(6) / 10, u=np.arange(6) / 100, h=[-1.0, -2.0, -3.0],
        clearance_m=0.01, solve_time_s=0.02, preparation_time_s=0.015, feedback_time_s=0.005,
        iterations=3, fallback=0.0, slack_active=1.0, toe_model=[7.5, 8.5],
        mu_hat=[0.15, 0.25, 0.35, 0.45], a_hat=np.arange(6) / 20)
    v = step.values()
    assert len(v) == len(TRAJECTORY_COLUMNS) and all(type(x) is float for x in v)
    assert (v[i("t")], v[i("q_ankle")], v[i("dq_hip")], v[i("z_toe")], v[i("x_d")]) == \
        (0.5, 3.0, 4.0, 8.0, 9.0)
    assert (v[i("mu_pf")], v[i("a_km")], v[i("u_df")], v[i("h3")], v[i("iterations")]) == \
        (0.3, 0.3, 0.05, -3.0, 3.0)
    assert (v[i("z_toe_model")], v[i("mu_hat_pf")], v[i("a_hat_km")]) == (8.5, 0.35, 0.15)
    final = dataclasses.replace(step, u=None, solve_time_s=None, iterations=None)
    w = final.values()
    assert np.isnan(w[i("u_hm")]) and np.isnan(w[i("iterations")]) and w[i("a_hm")] == 0.0
    cols = trajectory_columns([v, w])
    assert list(cols) == list(TRAJECTORY_COLUMNS)
    assert cols["t"].tolist() == [0.5, 0.5] and np.isnan(cols["solve_time_s"][1])
    with pytest.raises(ValueError, match="TrajectoryStep.mu: 3 values for 4 columns"):
        dataclasses.replace(step, mu=[1.0, 1.0, 1.0]).values()


def test_write_read_round_trip(tmp_path, record):
    out = _write_new(tmp_path / "run", record)
    assert (out / "trajectory.csv").read_text().splitlines()[0].split(",") == \
        list(TRAJECTORY_COLUMNS)
    assert (out / "summary.json").read_text() == OLD_SUMMARY_JSON  # same keys, order, digits
    _assert_read_back(read_run(out), record)
    assert load_summary(out) == RunSummary.from_json(OLD_SUMMARY_JSON)
    assert not (tmp_path / "run" / "subject.toml").exists()  # no source given, none copied


def test_the_format_is_the_old_one_byte_for_byte(tmp_path, record):
    old = _old_save(tmp_path / "old", record["summary"], record["columns"],
                    record["samples_t"], record["samples_toe"], record["predicted"], URDF)
    new = _write_new(tmp_path / "new", record)
    for name in ("summary.json", "trajectory.csv", "toe_samples.csv", "prediction.csv",
                 "leg.urdf"):
        assert (old / name).read_bytes() == (new / name).read_bytes(), name


def test_a_folder_written_before_the_schema_reads(tmp_path, record):
    former = {n: record["columns"][n] for n in OLD_TRAJECTORY_COLUMNS}  # no belief columns
    old = _old_save(tmp_path / "old", record["summary"], former,
                    record["samples_t"], record["samples_toe"], record["predicted"], URDF)
    run = read_run(old)
    assert list(run.columns) == list(OLD_TRAJECTORY_COLUMNS)
    _assert_read_back(run, {**record, "columns": former})
    s = load_summary(old)
    assert s.theorems.theorem2_df.omega_bound_sq_proof == pytest.approx(67052.01444043321)
    assert s.preparation_time_s.p95 == record["summary"]["preparation_time_s"]["p95"]
    assert s.obstacle.center_m == tuple(record["summary"]["obstacle"]["center_m"])


def test_an_older_folder_without_the_optional_columns_reads(tmp_path, record):
    """Only REQUIRED_COLUMNS are needed (folders from before dq, timings and clearance)."""
    cols = {n: v for n, v in record["columns"].items() if n in REQUIRED_COLUMNS}
    old = _old_save(tmp_path / "old", {"safety": "robust"}, cols, record["samples_t"],
                    record["samples_toe"], [], URDF)
    run = read_run(old)
    assert list(run.columns) == list(REQUIRED_COLUMNS) and run.predictions == {}
    assert run.obstacle is None and run.mu0 == {}


def test_summary_keys_and_types_are_checked():
    data = json.loads(OLD_SUMMARY_JSON)
    s = RunSummary.from_dict(data)
    assert s.to_dict() == data and list(s.to_dict()) == list(data)
    ipopt = dataclasses.replace(s, solver="ipopt", preparation_time_s=None, feedback_time_s=None)
    assert "preparation_time_s" not in ipopt.to_dict() and "seed" in ipopt.to_dict()
    assert RunSummary.from_dict(ipopt.to_dict()) == ipopt
    for broken, key, problem in [
        ({k: v for k, v in data.items() if k != "collided"}, "collided", "missing"),
        (data | {"n_steps": "30"}, "n_steps", "must be an int"),
        (data | {"collided": 0}, "collided", "must be a bool"),
        (data | {"min_mu": {"pf": 0.7}}, "min_mu", "keys pf, df"),
        (data | {"obstacle": {"center_m": [0.1], "radius_m": 0.04}}, "obstacle.center_m",
         "list of 2"),
        (data | {"obstacle": {"center_m": [0.1, 0.2], "radius_m": -1.0}}, "obstacle",
         "radius_m > 0"),
        (data | {"theorems": data["theorems"] | {"theorem1": {
            k: v for k, v in data["theorems"]["theorem1"].items() if k != "finding_proof"}}},
         "theorems.theorem1.finding_proof", "missing"),
    ]:
        with pytest.raises(ConfigError, match=problem) as err:
            RunSummary.from_dict(broken, file="run/summary.json")
        assert err.value.key == key and err.value.file == "run/summary.json"
    with pytest.raises(ConfigError, match="unknown keys: colided"):
        RunSummary.from_dict(data | {"colided": True})


def test_empty_stats_are_nan_and_survive_json():
    s = dataclasses.replace(RunSummary.from_json(OLD_SUMMARY_JSON), solve_time_s=Stats.of([]))
    back = RunSummary.from_json(s.to_json())
    assert np.isnan(back.solve_time_s.median) and np.isnan(back.solve_time_s.max)
    assert Stats.of([1.0, 2.0, 3.0, 10.0]) == Stats(2.5, pytest.approx(8.95), 10.0)


def test_summary_paths_resolve_to_declared_fields():
    assert summary_field_type(("theorems", "theorem1", "finding_proof")) is bool
    assert summary_field_type(("obstacle", "center_m", 1)) is float
    assert summary_field_type(("min_mu", ANKLE_MUSCLES[0])) is float
    assert summary_field_type(("preparation_time_s", "p95")) is float
    assert summary_field_type(("seed",)) is int
    for bad in [("colided",), ("min_mu", "kf"), ("obstacle", "center_m", 2),
                ("theorems", "theorem3")]:
        with pytest.raises(KeyError):
            summary_field_type(bad)
    with pytest.raises(TypeError, match="not a single value"):
        summary_field_type(("solve_time_s",))


def test_writer_refuses_columns_outside_the_schema(tmp_path, record):
    cols = dict(record["columns"]) | {"extra": record["columns"]["t"]}
    with pytest.raises(ValueError, match="extra \\['extra'\\]"):
        write_run(tmp_path / "run", summary=RunSummary.from_json(OLD_SUMMARY_JSON),
                  columns=cols, samples_t=record["samples_t"],
                  samples_toe=record["samples_toe"])


@pytest.fixture
def folder(tmp_path, record) -> Path:
    return _write_new(tmp_path / "run", record)


def _garble(folder: Path, name: str, line: int) -> None:
    f = folder / name
    lines = f.read_text().splitlines()
    cells = lines[line].split(",")
    cells[1] = "x1.5"
    lines[line] = ",".join(cells)
    f.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("name", ["summary.json", "trajectory.csv", "leg.urdf"])
def test_a_missing_file_is_named(folder, name):
    (folder / name).unlink()
    with pytest.raises(ConfigError, match="missing") as err:
        read_run(folder)
    assert err.value.file == str(folder / name)


@pytest.mark.parametrize("name", ["trajectory.csv", "toe_samples.csv", "prediction.csv"])
def test_a_garbled_csv_is_named_with_its_line(folder, name):
    _garble(folder, name, 3)
    with pytest.raises(ConfigError, match="'x1.5' is not a number") as err:
        read_run(folder)
    assert err.value.file == str(folder / name) and err.value.key == "line 4"


def test_a_garbled_summary_is_named(folder):
    (folder / "summary.json").write_text('{"status": "ok",')
    for reader in (read_run, load_summary):
        with pytest.raises(ConfigError, match="not valid JSON") as err:
            reader(folder)
        assert err.value.file == str(folder / "summary.json")
    (folder / "summary.json").write_text('{"status": "ok"}')
    read_run(folder)  # the reader takes any summary object: the figures need only some keys
    with pytest.raises(ConfigError, match="missing") as err:
        load_summary(folder)  # the typed summary needs every key
    assert err.value.key == "error"


def test_a_ragged_trajectory_is_named(folder):
    f = folder / "trajectory.csv"
    text = f.read_text()
    f.write_text(text[: len(text) - 30])  # the last row cut, like a killed writer
    with pytest.raises(ConfigError, match="truncated") as err:
        read_run(folder)
    assert err.value.file == str(f)


def test_read_into_a_subclass(folder, tmp_path):
    class Labelled(RunFolder):
        pass

    run = read_run(shutil.copytree(folder, tmp_path / "copy"), Labelled)
    assert type(run) is Labelled and run.q.shape == (13, 3) and run.toe_desired.shape == (13, 2)
    assert run.obstacle[1] == pytest.approx(0.04) and run.mu0 == {"pf": 0.698, "df": 0.698}
