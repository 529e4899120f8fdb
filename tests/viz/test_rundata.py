"""load_run: a valid folder loads; broken folders raise ConfigError naming the file."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from hneuro.io import runfolder
from hneuro.io.errors import ConfigError
from hneuro.viz.rundata import REQUIRED_COLUMNS, RunData, load_run


@pytest.fixture
def run_copy(tmp_path, synthetic_run_dir) -> Path:
    return Path(shutil.copytree(synthetic_run_dir, tmp_path / "run"))


def test_loads_synthetic_run(synthetic_run_dir):
    run = load_run(synthetic_run_dir)
    n = len(run.t)
    assert n > 10
    assert set(REQUIRED_COLUMNS) <= set(run.columns)
    assert run.q.shape == (n, 3) and run.toe.shape == (n, 2)
    assert np.isnan(run["u_hm"][-1]) and np.isfinite(run["u_hm"][:-1]).all()
    assert run.toe_samples.shape[1] == 3 and len(run.toe_samples) > n
    assert run.predictions[0].shape == (7, 2)
    assert run.obstacle[1] == pytest.approx(0.04)
    assert run.mu0 == {"pf": 0.698, "df": 0.698}
    assert "<robot" in run.urdf


def test_reads_through_the_schema(synthetic_run_dir):
    """viz keeps no column list of its own: the schema's reader, plus a legend label."""
    run = load_run(synthetic_run_dir)
    assert isinstance(run, RunData) and isinstance(run, runfolder.RunFolder)
    assert REQUIRED_COLUMNS is runfolder.REQUIRED_COLUMNS
    assert run.label == "robust ZCBF, Ipopt"  # the summary's codes, in words
    assert list(run.columns) == [c for c in runfolder.TRAJECTORY_COLUMNS if c in run.columns]


def test_not_a_run_folder(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(ConfigError) as err:
        load_run(tmp_path)
    assert err.value.file.endswith("summary.json")
    assert "not a run folder" in err.value.problem


def test_missing_directory(tmp_path):
    with pytest.raises(ConfigError, match="not a directory"):
        load_run(tmp_path / "nope")


def test_truncated_trajectory(run_copy):
    f = run_copy / "trajectory.csv"
    text = f.read_text()
    f.write_text(text[: len(text) - 40])  # cut the last row mid-way, like a killed writer
    with pytest.raises(ConfigError) as err:
        load_run(run_copy)
    assert err.value.file.endswith("trajectory.csv")
    assert "truncated" in err.value.problem


def test_missing_column(run_copy):
    f = run_copy / "trajectory.csv"
    lines = f.read_text().splitlines()
    lines[0] = lines[0].replace("mu_pf", "mu_xx")
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError, match="missing columns: mu_pf") as err:
        load_run(run_copy)
    assert err.value.file.endswith("trajectory.csv")


def test_non_numeric_cell(run_copy):
    f = run_copy / "trajectory.csv"
    lines = f.read_text().splitlines()
    cells = lines[3].split(",")
    cells[1] = "oops"
    lines[3] = ",".join(cells)
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError, match="'oops' is not a number") as err:
        load_run(run_copy)
    assert err.value.key == "line 4"


def test_header_only(run_copy):
    f = run_copy / "trajectory.csv"
    f.write_text(f.read_text().splitlines()[0] + "\n")
    with pytest.raises(ConfigError, match="at least 1 data row"):
        load_run(run_copy)


def test_missing_urdf(run_copy):
    (run_copy / "leg.urdf").unlink()
    with pytest.raises(ConfigError) as err:
        load_run(run_copy)
    assert err.value.file.endswith("leg.urdf")
    assert "missing" in err.value.problem


def test_bad_summary_json(run_copy):
    (run_copy / "summary.json").write_text("{not json")
    with pytest.raises(ConfigError, match="not valid JSON") as err:
        load_run(run_copy)
    assert err.value.file.endswith("summary.json")
