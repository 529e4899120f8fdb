"""Session folders (hneuro walk): the three session figures, the replay of every swing on one
clock, and ``hneuro plot`` / ``hneuro view`` on a session folder."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from matplotlib.patches import Rectangle

from hneuro.cli import main
from hneuro.io.sessionfolder import read_session, step_dir
from hneuro.viz import scene as scene_module
from hneuro.viz import session_figures as sf
from hneuro.viz.scene import (
    DESIRED,
    LEG,
    OBSTACLE,
    PREDICTION,
    LegScene,
    build_session_animation,
    frame_rate,
    obstacle_transform,
    step_node,
)
from hneuro.viz.sessiondata import session_swings
from tests.viz.conftest import SESSION_OBSTACLES


@pytest.fixture(scope="module")
def session(synthetic_session_dir):
    return read_session(synthetic_session_dir)


@pytest.fixture(scope="module")
def swings(session):
    return session_swings(session)


def test_swings_sit_on_the_session_clock(session, swings):
    assert [sw.step for sw in swings] == [1, 2, 3]
    starts = session.steps["start_time_s"]
    assert [sw.start_s for sw in swings] == pytest.approx(starts)
    assert swings[1].t[0] == pytest.approx(starts[1]) and swings[1].t[0] > swings[0].end_s
    assert [sw.run.obstacle_shape is None for sw in swings] == [k is None for k in
                                                                 SESSION_OBSTACLES]


def test_plot_session_writes_the_three_figures(session, tmp_path):
    paths = sf.plot_session(session, tmp_path / "figs")
    assert [p.name for p in paths] == [*sf.SESSION_FILES, "report.html"]
    for p in paths[:-1]:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


def test_fatigue_spans_the_whole_session(session, swings):
    fig = sf.session_fatigue_figure(session, swings)
    end = session.steps["start_time_s"][-1] + swings[-1].run.t[-1]
    assert end > 3.0  # three swings and two rests
    for ax, m in zip(fig.axes, ("pf", "df"), strict=True):
        lo, hi = ax.get_xlim()
        assert lo <= 0.0 and hi >= end
        assert ax.get_title(loc="left") == {"pf": "plantarflexors (FES)",
                                            "df": "dorsiflexors (FES)"}[m]
        true = next(line for line in ax.lines if line.get_label() == sf.TRUE_LABEL)
        t, mu = true.get_data()
        assert t[0] == pytest.approx(0.0) and t[-1] == pytest.approx(end)
        # every swing's μ, shifted by its start; the rest is the segment between two of them
        assert np.allclose(mu, np.concatenate([sw.run[f"mu_{m}"] for sw in swings]))
        assert np.all(np.diff(t) > 0)
        estimate = next(line for line in ax.lines if line.get_label() == sf.ESTIMATE_LABEL)
        assert estimate.get_linewidth() < true.get_linewidth()
        floor = [line for line in ax.lines if line.get_label().startswith("floor μ₀")]
        assert floor and floor[0].get_linestyle() == "--"
        assert floor[0].get_ydata()[0] == pytest.approx(session.summary["mu0"][m])


def test_clearance_has_a_bar_per_step_with_an_obstacle(session):
    fig = sf.session_clearance_figure(session)
    ax = fig.axes[0]
    bars = [p for p in ax.patches if isinstance(p, Rectangle)]
    clearance = session.steps["min_clearance_m"]
    with_obstacle = np.isfinite(clearance)
    assert len(bars) == with_obstacle.sum() == 2
    assert [b.get_height() for b in bars] == pytest.approx(clearance[with_obstacle] * 1000)
    collided = session.steps["collided"][with_obstacle] > 0.5
    assert collided.any() and not collided.all()  # the fixture has both kinds
    red = np.array([b.get_facecolor()[0] > 0.7 and b.get_facecolor()[1] < 0.3 for b in bars])
    assert (red == collided).all()
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert len(labels) == 3 and "no obstacle" in labels[2] and "no obstacle" not in labels[0]
    assert any(line.get_ydata()[0] == 0.0 for line in ax.lines)  # the zero line


def test_effort_has_three_panels_of_per_step_lines(session):
    fig = sf.session_effort_figure(session)
    assert len(fig.axes) == 3
    flexion, torque, activation = fig.axes
    assert "[deg]" in flexion.get_ylabel() and "[N·m]" in torque.get_ylabel()
    assert "[%]" in activation.get_ylabel()
    for ax, columns, scale in zip(fig.axes, [("peak_hip_flexion_deg", "peak_knee_flexion_deg"),
                                             ("peak_hip_torque_Nm", "peak_knee_torque_Nm"),
                                             ("mean_a_pf", "mean_a_df")], (1, 1, 100),
                                  strict=True):
        assert len(ax.lines) == 2
        for line, column in zip(ax.lines, columns, strict=True):
            x, y = line.get_data()
            assert list(x) == [1, 2, 3] and line.get_marker() in ("o", "s")
            assert np.allclose(y, scale * session.steps[column])
        # the two lines of a panel differ in colour, dash and marker
        a, b = ax.lines
        assert a.get_color() != b.get_color() and a.get_linestyle() != b.get_linestyle()
        assert a.get_marker() != b.get_marker()
    legend = [t.get_text() for t in activation.get_legend().get_texts()]
    assert legend == ["plantarflexors (FES)", "dorsiflexors (FES)"]


def test_session_animation_shows_each_obstacle_during_its_swing(session, swings,
                                                                recording_vis):
    first = swings[0].run
    scene = LegScene(recording_vis, first.urdf, None, first.toe_desired,
                     {"pf": 0.7, "df": 0.7}, first.mu0, desired_line=False)
    anim = build_session_animation(scene, swings)
    fps = frame_rate(first)
    clips = {path.lower(): clip for path, clip in anim.clips.items()}
    spans = []
    for sw in swings:
        a = int(round(sw.start_s * fps))
        spans.append((a, a + int(round(sw.run.t[-1] * fps))))
    end = spans[-1][1]
    for sw, (a, b) in zip(swings, spans, strict=True):
        track = clips[f"/meshcat/{step_node(sw.step)}"].tracks["visible"]
        shown = {f: v for f, v in zip(track.frames, track.values, strict=True)}
        expected = {0: False, a: True} | ({} if b == end else {b + 1: False})
        assert shown == expected, sw.step
    # the leg has a keyframe at every frame, rests included, and stops at the last swing's end
    thigh = next(p for p in clips if p.startswith(f"/meshcat/{LEG}/thigh/"))
    frames = clips[thigh].tracks["position"].frames
    assert frames == list(range(end + 1))
    # the predicted markers are hidden during the rests
    track = clips[f"/meshcat/{PREDICTION}"].tracks["visible"]
    assert track.frames == [0, spans[0][1] + 1, spans[1][0], spans[1][1] + 1, spans[2][0]]
    assert track.values == [True, False, True, False, True]


def test_replay_session_gives_each_swing_its_own_obstacle(session, swings, monkeypatch,
                                                          recording_vis):
    monkeypatch.setattr(scene_module.meshcat, "Visualizer", lambda **kw: recording_vis)
    shown = scene_module.replay_session(session, open_server=False)
    assert shown.url is None and shown.html_path is None
    window = recording_vis.window
    for sw in swings:
        node = step_node(sw.step)
        sent = window.last("set_transform", f"{node}/{OBSTACLE}")
        if sw.run.obstacle_shape is None:
            assert sent is None and window.last("set_object", f"{node}/{OBSTACLE}") is None
        else:
            T = np.array(sent["matrix"]).reshape(4, 4).T
            assert np.allclose(T, obstacle_transform(sw.run.obstacle_shape))
        assert window.last("set_object", f"{node}/actual") is not None
        assert window.last("set_property", node)["value"] is (sw.step == 1)  # before playing
    assert window.last("set_object", DESIRED) is None  # each swing has its own
    assert [c["type"] for c in window.commands].count("set_animation") == 1


def test_hneuro_plot_on_a_session(synthetic_session_dir, tmp_path, capsys):
    out = tmp_path / "png"
    assert main(["plot", str(synthetic_session_dir), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.glob("*.png")) == sorted(sf.SESSION_FILES)
    printed = capsys.readouterr().out.splitlines()
    assert printed == [f"wrote {out / name}" for name in (*sf.SESSION_FILES, "report.html")]


def test_hneuro_view_exports_a_session(synthetic_session_dir, tmp_path, capsys):
    html = tmp_path / "session.html"
    assert main(["view", str(synthetic_session_dir), "--html", str(html)]) == 0
    text = html.read_text()
    assert "<script" in text and "https://" not in text and len(text) > 100_000
    assert f"wrote {html}" in capsys.readouterr().out


@pytest.mark.parametrize("command", ["plot", "view"])
def test_a_missing_step_folder_is_one_line_and_status_2(synthetic_session_dir, tmp_path,
                                                        capsys, command):
    broken = shutil.copytree(synthetic_session_dir, tmp_path / "walk")
    shutil.rmtree(step_dir(broken, 2))
    args = [command, str(broken)] + (["--html", str(tmp_path / "x.html")]
                                     if command == "view" else [])
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(step_dir(broken, 2)) in err
    assert not (tmp_path / "x.html").exists() and not list(broken.glob("*.png"))


def test_a_broken_step_run_names_its_file(synthetic_session_dir, tmp_path, capsys):
    broken = shutil.copytree(synthetic_session_dir, tmp_path / "walk")
    (step_dir(broken, 3) / "trajectory.csv").unlink()
    assert main(["plot", str(broken)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(step_dir(broken, 3) / "trajectory.csv") in err
