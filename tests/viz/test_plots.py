"""plot_run and the paper figures write real PNGs with the expected content."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from hneuro.viz import plots
from hneuro.viz.rundata import load_run


@pytest.fixture(scope="module")
def run(synthetic_run_dir):
    return load_run(synthetic_run_dir)


def _is_picture(path) -> bool:
    img = mpimg.imread(path)
    return path.stat().st_size > 10_000 and img.shape[0] > 300 and float(img.std()) > 0.02


def test_plot_run_writes_all_pngs(run, tmp_path):
    paths = plots.plot_run(run, tmp_path / "plots")
    assert [p.name for p in paths] == list(plots.PLOT_FILES)
    for p in paths:
        assert p.is_file() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert _is_picture(p), p


def test_toe_axes_hold_the_obstacle_disc(run):
    fig = Figure()
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    disc = plots.draw_obstacle(ax, run)
    assert isinstance(disc, Circle) and disc in ax.patches
    (cx, cz), r = run.obstacle
    # drawn in cm
    assert disc.center == pytest.approx((cx * 100, cz * 100))
    assert disc.radius == pytest.approx(r * 100)


def test_toe_path_figure_shows_obstacle_and_paths(run, tmp_path, monkeypatch):
    seen = {}
    real_save = plots._save

    def spy(fig, path):
        seen["fig"] = fig
        return real_save(fig, path)

    monkeypatch.setattr(plots, "_save", spy)
    plots.toe_path_figure(run, tmp_path / "toe.png")
    ax = seen["fig"].axes[0]
    assert any(p.get_label() == plots.OBSTACLE_LABEL for p in ax.patches)
    labels = [line.get_label() for line in ax.lines]
    assert "desired" in labels and "actual" in labels
    assert "[cm]" in ax.get_xlabel() and "[cm]" in ax.get_ylabel()
    assert ax.get_aspect() == 1.0


def test_paper_figures(run, tmp_path):
    runs = {"robust": run, "nominal": run}
    for p in (plots.toe_paths_figure(runs, tmp_path / "fig1.png"),
              plots.fatigue_figure(runs, tmp_path / "fig2.png"),
              plots.sweep_figure([1, 10, 100], {"robust": [0.01, 0.004, 0.001],
                                                "nominal": [0.0, -0.01, -0.02]},
                                 "γ [1/s]", tmp_path / "fig3.png", logx=True)):
        assert _is_picture(p), p


def test_sweep_rejects_mismatched_series(tmp_path):
    with pytest.raises(ValueError, match="2 values for 3"):
        plots.sweep_figure([1, 2, 3], {"robust": [0.1, 0.2]}, "x", tmp_path / "s.png")


def test_no_pyplot_state_leaks(run, tmp_path):
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    plots.plot_run(run, tmp_path)
    assert plt.get_fignums() == before
    assert np.isfinite(run["mu_pf"]).all()
