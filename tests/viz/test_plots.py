"""plot_run and the paper figures write real PNGs with the expected content: clinical words
instead of codes, physical units, and lines that do not hide one another."""

from __future__ import annotations

import math

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from hneuro.io.names import ACTUATORS, CLINICAL_LABELS, SAFETY_FORMS, SOLVERS
from hneuro.viz import plots
from hneuro.viz.report import REPORT_FILE
from hneuro.viz.rundata import load_run
from tests.viz.conftest import CODE


@pytest.fixture(scope="module")
def run(synthetic_run_dir):
    return load_run(synthetic_run_dir)


def _is_picture(path) -> bool:
    img = mpimg.imread(path)
    return path.stat().st_size > 10_000 and img.shape[0] > 300 and float(img.std()) > 0.02


def test_plot_run_writes_all_pngs(run, tmp_path):
    paths = plots.plot_run(run, tmp_path / "plots")
    assert [p.name for p in paths] == [*plots.PLOT_FILES, REPORT_FILE]
    for p in paths[:-1]:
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
    assert plots.DESIRED_LABEL in labels and plots.ACTUAL_LABEL in labels
    assert "[cm]" in ax.get_xlabel() and "[cm]" in ax.get_ylabel()
    assert ax.get_aspect() == 1.0
    # the synthetic toe enters the disc: the title says by how much, in mm, and who controlled
    c = run.summary["min_clearance_m"]
    assert c < 0 and f"collided: {-c * 1000:.1f} mm into the obstacle" in ax.get_title()
    assert "robust ZCBF, Ipopt" in ax.get_title() and "robust/ipopt" not in ax.get_title()
    closest = next(line for line in ax.lines if line.get_label().startswith("closest"))
    x, z = closest.get_data()
    gap = run.obstacle_shape.clearance(np.array([[x[0], z[0]]]) / 100)[0]
    assert gap == pytest.approx(run.obstacle_shape.clearance(run.toe_samples[:, 1:3]).min())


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


# --- words, units, styles -----------------------------------------------------------------

@pytest.fixture(scope="module")
def figures(run, tmp_path_factory):
    """Every figure of plot_run, by file name, caught on its way to the file."""
    caught = {}
    real = plots._save

    def keep(fig, path):
        caught[path.name] = fig
        return real(fig, path)

    out = tmp_path_factory.mktemp("figs")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plots, "_save", keep)
        for name, make in plots.PLOT_FILES.items():
            make(run, out / name)
    assert set(caught) == set(plots.PLOT_FILES)
    return caught


def _texts(fig) -> list[str]:
    """Every text a reader sees: titles, axis labels, legend entries, the suptitle."""
    out = [fig._suptitle.get_text()] if fig._suptitle is not None else []
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_title("left"), ax.get_xlabel(), ax.get_ylabel()]
        legend = ax.get_legend()
        if legend is not None:
            out += [t.get_text() for t in legend.get_texts()]
    return [t for t in out if t]


def test_no_figure_shows_a_bare_code(figures):
    for name, fig in figures.items():
        for text in _texts(fig):
            assert not CODE.search(text), f"{name}: {text!r}"


def test_the_pattern_would_catch_a_code():
    assert CODE.search("u_kf (FES)") is None  # in a column-like word: not shown as such
    assert CODE.search("kf (FES)") and CODE.search("robust/rti") and CODE.search("μ₀ df")
    assert not CODE.search("knee flexors (FES)") and not CODE.search("plantarflexors (FES)")


def test_actuation_names_every_actuator_in_words_with_units(figures, run):
    fig = figures["actuation.png"]
    titles = {ax.get_title() for ax in fig.axes}
    assert {CLINICAL_LABELS[n] for n in ACTUATORS} <= titles
    assert "knee flexors (FES)" in titles
    by_title = {ax.get_title(): ax for ax in fig.axes}
    for n in ACTUATORS:
        ax = by_title[CLINICAL_LABELS[n]]
        unit = "[N·m]" if n in plots.MOTORS else "[% of max. stimulation]"
        assert unit in ax.get_ylabel(), (n, ax.get_ylabel())
    assert "% of the maximum set for each muscle" in fig._suptitle.get_text()


def test_motor_torque_is_kappa_times_u_and_stimulation_is_percent(figures, run):
    kappa = run.motor_peak_Nm
    assert kappa == {"hm": 40.0, "km": 40.0}  # the example subject's motors
    by_title = {ax.get_title(): ax for ax in figures["actuation.png"].axes}
    hip = by_title["hip motor"]
    commanded = next(line for line in hip.lines if line.get_label() == "commanded torque")
    u = run["u_hm"]
    y = commanded.get_ydata()
    assert np.allclose(y[np.isfinite(y)], 40.0 * u[np.isfinite(u)])
    assert hip.get_ylim()[1] == pytest.approx(44.0)  # ±κ and a margin: N·m, not [-1, 1]
    df = by_title["dorsiflexors (FES)"]
    stim = next(line for line in df.lines if line.get_label() == "stimulation")
    y, u = stim.get_ydata(), run["u_df"]
    assert np.allclose(y[np.isfinite(y)], 100.0 * u[np.isfinite(u)])


def test_pf_and_df_differ_in_colour_dash_and_marker(figures):
    ax = figures["fatigue.png"].axes[0]  # the ankle panel
    lines = {line.get_label(): line for line in ax.lines}
    pf, df = lines["plantarflexors (FES)"], lines["dorsiflexors (FES)"]
    assert pf.get_color() != df.get_color()
    assert pf.get_linestyle() != df.get_linestyle()
    assert pf.get_marker() != df.get_marker()
    # where the two coincide the markers fall on different samples, so both stay visible
    assert pf.get_markevery() != df.get_markevery()


def test_fatigue_shows_percent_of_fresh_and_the_floor(figures, run):
    fig = figures["fatigue.png"]
    ankle = fig.axes[0]
    assert "μ" in ankle.get_ylabel()
    right = [a for ax in fig.axes for a in ax.child_axes
             if a.get_ylabel() == "% of fresh capacity"]
    assert len(right) == 2  # one beside each μ axis
    floor = next(line for line in ankle.lines if line.get_label().startswith("floor μ₀"))
    assert floor.get_ydata()[0] == pytest.approx(run.mu0["pf"])
    assert "69.8 %" in floor.get_label()
    lo, hi = ankle.get_ylim()
    assert lo < run.mu0["pf"] < hi
    assert math.isclose(right[0]._functions[0](0.7), 70.0)  # 100·μ


def test_joint_angles_in_degrees_and_named_by_their_sense(figures, run):
    ax = figures["joints.png"].axes[0]
    assert "[deg]" in ax.get_ylabel()
    hip = next(line for line in ax.lines if line.get_label() == "hip flexion")
    assert np.allclose(hip.get_ydata(), np.degrees(run["q_hip"]))
    assert "[cm]" in figures["joints.png"].axes[1].get_ylabel()


def test_barriers_in_mm_and_percent_points(figures, run):
    axes = figures["barriers.png"].axes
    assert "[mm]" in axes[0].get_ylabel() and "plantarflexors (FES)" in axes[1].get_ylabel()
    y = axes[0].lines[-1].get_ydata()
    assert np.allclose(y, run["clearance_m"] * 1000, equal_nan=True)


def test_every_form_and_solver_has_words():
    for code in SAFETY_FORMS + SOLVERS:
        assert CLINICAL_LABELS[code] != code and not CODE.search(CLINICAL_LABELS[code])


def test_reach_tolerance_is_the_loops_stopping_rule():
    from hneuro.sim.closedloop import STOP_TOLERANCE_M2

    assert plots.REACH_TOLERANCE_M == pytest.approx(math.sqrt(STOP_TOLERANCE_M2))


def test_motor_peaks_come_from_the_run_folders_subject(synthetic_run_dir, tmp_path):
    import shutil

    run_dir = shutil.copytree(synthetic_run_dir, tmp_path / "run")
    text = (tmp_path / "run" / "summary.json").read_text()
    assert load_run(run_dir).exoskeleton_source == "bundled subject example"
    from hneuro.io.bundled import subject_path

    toml = subject_path("example").read_text()
    assert "hip_motor_Nm = 40.0" in toml
    (run_dir / "subject.toml").write_text(toml.replace("hip_motor_Nm = 40.0",
                                                       "hip_motor_Nm = 55.0"))
    run = load_run(run_dir)
    assert run.exoskeleton_source == "subject.toml"
    assert run.motor_peak_Nm["hm"] == 55.0
    (run_dir / "subject.toml").unlink()
    (run_dir / "summary.json").write_text(text.replace('"example"', '"nobody-by-this-name"'))
    assert load_run(run_dir).exoskeleton_source == "default exoskeleton"
