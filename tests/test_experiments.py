"""Every committed report regenerates byte-identically from its committed table.

Each ``experiments/*/report.md`` is generated: from ``trials.csv.gz`` (a campaign, ``hneuro
report``), ``results.json`` (the paper's experiment), ``bench.json`` (the bench),
``walk_steps.csv.gz`` + ``walk_summary.json`` (the walking session), ``timings.json`` (the first
result's times, its ``run.py``), ``estimates.csv.gz`` (the identification errors, its
``run.py``), ``cells.csv`` (the forms' γ × disturbance check) or a folder's
``compare.py`` (a comparison of committed tables). A
report with none of these beside it has no committed source and fails here; prose belongs in
``notes.md``. Nothing here runs a swing.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from hneuro.campaign.report import report_markdown, report_title
from hneuro.campaign.table import read_trials
from hneuro.studies.bench import bench_report
from hneuro.studies.paper import load_results, results_markdown

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "experiments"
REPORTS = sorted(EXPERIMENTS.glob("*/report.md"))


def _script(path: Path):
    """A script of experiments/ as a module (experiments/ is not a package)."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def regenerated(folder: Path) -> str:
    """The report of ``folder`` from its committed table alone."""
    if (folder / "trials.csv.gz").is_file():
        return report_markdown(read_trials(folder / "trials.csv.gz"), title=report_title(folder))
    if (folder / "results.json").is_file():
        return results_markdown(load_results(folder / "results.json"))
    if (folder / "bench.json").is_file():
        return bench_report(json.loads((folder / "bench.json").read_text()))
    if (folder / "walk_steps.csv.gz").is_file():
        walk = _script(folder / "run.py")
        return walk.walk_report(folder / "walk_steps.csv.gz", folder / "walk_summary.json")
    if (folder / "estimates.csv.gz").is_file():  # the identification-error table
        return _script(folder / "run.py").report(folder / "estimates.csv.gz")
    if (folder / "timings.json").is_file():
        return _script(folder / "run.py").report(folder / "timings.json")
    if (folder / "compare.py").is_file():  # a comparison of committed tables
        return _script(folder / "compare.py").report()
    if (folder / "cells.csv").is_file():
        check = _script(EXPERIMENTS / "scripts" / "robust_forms_check.py")
        return check.report(folder / "cells.csv")
    raise AssertionError(f"{folder / 'report.md'} has no committed table beside it")


def test_there_are_generated_reports():
    assert REPORTS, "no experiments/*/report.md"


@pytest.mark.parametrize("report", REPORTS, ids=[p.parent.name for p in REPORTS])
def test_committed_report_is_its_table_regenerated(report):
    # on failure: hneuro report experiments/<name> (or the experiment's own script)
    assert report.read_text() == regenerated(report.parent)


def test_a_report_without_a_table_fails(tmp_path):
    (tmp_path / "report.md").write_text("# typed by hand\n")
    with pytest.raises(AssertionError, match="no committed table"):
        regenerated(tmp_path)


def test_a_changed_table_changes_the_report(tmp_path):
    """The check can fail: one flipped outcome in a committed table shows in its report."""
    import gzip

    tables = sorted(EXPERIMENTS.glob("*/trials.csv.gz"))
    if not tables:
        pytest.skip("no committed campaign table yet")
    folder = tmp_path / tables[0].parent.name
    folder.mkdir()
    lines = gzip.open(tables[0], "rt").read().split("\n")
    header = lines[0].split(",")
    col = header.index("collided")
    first = lines[1].split(",")
    first[col] = "false" if first[col] == "true" else "true"
    lines[1] = ",".join(first)
    with gzip.open(folder / "trials.csv.gz", "wt") as fh:
        fh.write("\n".join(lines))
    assert regenerated(folder) != regenerated(tables[0].parent)
