"""The paper experiment's report: results.md rows and the figures, from (synthetic) run folders."""

from __future__ import annotations

import json
import shutil

from hneuro.studies.paper import PaperResults, results_markdown
from hneuro.viz.paper_figures import paper_figures


def _results(tmp_path, synthetic_run_dir) -> PaperResults:
    res = PaperResults(tmp_path, gammas=(100.0, 1500.0), scales=(1.0, 4.0))
    base = json.loads((synthetic_run_dir / "summary.json").read_text())
    for name, safety, fatigue in (("fig1_robust", "robust", True),
                                  ("fig1_nominal", "nominal", True),
                                  ("fig2_x_no_fatigue_cbf", "robust", False)):
        shutil.copytree(synthetic_run_dir, tmp_path / "runs" / name)
        summary = {**base, "safety": safety, "fatigue_cbf": fatigue, "collided": safety != "robust",
                   "iterations": {"median": 7.0}, "solver": "ipopt",
                   "gamma": {"obstacle": 1500.0, "fatigue": 1500.0}}
        (tmp_path / "runs" / name / "summary.json").write_text(json.dumps(summary))
        res.runs[name] = summary
    res.groups = {"fig1": ["fig1_robust", "fig1_nominal"],
                  "fig2_x": ["fig1_robust", "fig2_x_no_fatigue_cbf"]}
    res.gamma_sweep = {"robust": [-0.02, 0.0005], "nominal": [0.005, 0.0004]}
    res.disturbance_sweep = {"robust": [0.0005, -0.002], "nominal": [0.0004, -0.0002]}
    return res


def test_results_table_has_a_row_per_run(tmp_path, synthetic_run_dir):
    md = results_markdown(_results(tmp_path, synthetic_run_dir))
    rows = [line for line in md.splitlines() if line.startswith("| fig")]
    assert len(rows) == 4  # fig1_robust appears in both groups
    nominal = next(r for r in rows if r.startswith("| fig1_nominal"))
    assert "**yes**" in nominal and "| nominal |" in nominal
    assert "| off |" in next(r for r in rows if "no_fatigue_cbf" in r)
    assert "Solver ipopt, N = " in md and "γ = 1500" in md


def test_paper_figures_are_written(tmp_path, synthetic_run_dir):
    paths = paper_figures(_results(tmp_path, synthetic_run_dir))
    names = {p.name for p in paths}
    assert names == {"fig1_toe_paths.png", "fig2_x_fatigue.png", "sweep_gamma.png",
                     "sweep_disturbance.png"}
    assert all(p.stat().st_size > 10_000 for p in paths)
