"""The paper experiment's figures, drawn from its run folders with the shared plotting code."""

from __future__ import annotations

from pathlib import Path

from hneuro.studies.paper import PaperResults
from hneuro.viz.plots import fatigue_figure, sweep_figure, toe_paths_figure
from hneuro.viz.rundata import load_run


def paper_figures(res: PaperResults) -> list[Path]:
    """Fig. 1, Fig. 2 (per subject), and the γ and disturbance sweeps as PNGs in ``res.out_dir``."""
    out, runs_dir = res.out_dir, res.out_dir / "runs"
    paths = []
    fig1 = {res.runs[n]["safety"]: load_run(runs_dir / n) for n in res.groups["fig1"]}
    paths.append(toe_paths_figure(fig1, out / "fig1_toe_paths.png"))
    for group, names in res.groups.items():
        if not group.startswith("fig2_"):
            continue
        runs = {("with fatigue ZCBFs" if res.runs[n]["fatigue_cbf"] else
                 "without fatigue ZCBFs"): load_run(runs_dir / n) for n in names}
        paths.append(fatigue_figure(runs, out / f"{group}_fatigue.png"))
    paths.append(sweep_figure(res.gammas, res.gamma_sweep, "γ (obstacle ZCBF) [1/s]",
                              out / "sweep_gamma.png", logx=True))
    paths.append(sweep_figure(res.scales, res.disturbance_sweep,
                              "disturbance amplitude (× paper's)", out / "sweep_disturbance.png"))
    return paths
