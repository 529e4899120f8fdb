"""Discs, ellipses and absent obstacles, read one way (obstacle_shape) and drawn in every view:
the matplotlib patch, the meshcat cylinder's transform and the live view."""

from __future__ import annotations

import json
import math
import shutil
import types

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Ellipse

from hneuro.control.reference import Reference
from hneuro.io.errors import ConfigError
from hneuro.io.scenario import Scenario
from hneuro.model.obstacle import ObstacleShape
from hneuro.viz import live, plots
from hneuro.viz.obstacles import obstacle_shape
from hneuro.viz.rundata import load_run
from hneuro.viz.scene import OBSTACLE, OBSTACLE_DEPTH_M, LegScene, obstacle_transform
from tests.viz.conftest import ELLIPSE_ANGLE_RAD, ELLIPSE_AXES_M, write_synthetic_run

ELLIPSE = ObstacleShape((0.1, -0.8), (0.06, 0.025), 0.5)


@pytest.fixture(scope="module")
def ellipse_run(tmp_path_factory, viz_system):
    return load_run(write_synthetic_run(tmp_path_factory.mktemp("ellipse") / "run", viz_system,
                                        obstacle="ellipse"))


@pytest.fixture(scope="module")
def clear_run(tmp_path_factory, viz_system):
    """A swing with a null obstacle."""
    return load_run(write_synthetic_run(tmp_path_factory.mktemp("clear") / "run", viz_system,
                                        obstacle=None))


def _axes():
    fig = Figure()
    FigureCanvasAgg(fig)
    return fig.add_subplot()


# --- one reading of every form -------------------------------------------------------------

def test_every_form_reads_as_the_same_shape():
    disc = ObstacleShape.disc([0.1, -0.8], 0.04)
    assert obstacle_shape(None) is None
    assert obstacle_shape(ELLIPSE) is ELLIPSE
    assert obstacle_shape((np.array([0.1, -0.8]), 0.04)) == disc  # ClosedLoop's old tuple
    assert obstacle_shape({"center_m": [0.1, -0.8], "radius_m": 0.04}) == disc
    entry = {"center_m": [0.1, -0.8], "radius_m": math.sqrt(0.06 * 0.025),
             "semi_axes_m": [0.06, 0.025], "angle_rad": 0.5}
    assert obstacle_shape(entry) == ELLIPSE
    assert obstacle_shape({"status": "ok", "obstacle": entry}) == ELLIPSE  # a whole summary
    assert obstacle_shape({"status": "ok", "obstacle": None}) is None


@pytest.mark.parametrize("bad, problem", [
    ({"radius_m": 0.04}, "center_m"),
    ({"center_m": [0.1], "radius_m": 0.04}, "center_m"),
    ({"center_m": [0.1, -0.8], "radius_m": "big"}, "radius_m"),
    ({"center_m": [0.1, -0.8], "radius_m": 0.02, "semi_axes_m": [0.03, -0.01]}, "positive"),
    ("a disc", "not an obstacle"),
])
def test_malformed_obstacles_are_refused(bad, problem):
    with pytest.raises(ValueError, match=problem):
        obstacle_shape(bad)


def test_run_reads_the_ellipse_fully(ellipse_run):
    shape = ellipse_run.obstacle_shape
    assert not shape.is_disc
    assert shape.semi_axes == ELLIPSE_AXES_M and shape.angle_rad == ELLIPSE_ANGLE_RAD
    # the older view gives ρ = √(ab) as the radius, the same centre
    centre, rho = ellipse_run.obstacle
    assert rho == pytest.approx(math.sqrt(ELLIPSE_AXES_M[0] * ELLIPSE_AXES_M[1]))
    assert np.allclose(centre, shape.center)


def test_a_malformed_ellipse_names_the_summary(ellipse_run, tmp_path):
    run_dir = shutil.copytree(ellipse_run.path, tmp_path / "run")
    summary = json.loads((run_dir / "summary.json").read_text())
    summary["obstacle"]["semi_axes_m"] = [0.05, 0.0]
    (run_dir / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(ConfigError, match="summary.json: obstacle: .*positive semi-axes"):
        _ = load_run(run_dir).obstacle_shape


# --- matplotlib -----------------------------------------------------------------------------

def test_an_ellipse_run_draws_an_ellipse_patch(ellipse_run):
    ax = _axes()
    patch = plots.draw_obstacle(ax, ellipse_run)
    assert isinstance(patch, Ellipse) and not isinstance(patch, Circle)
    assert patch in ax.patches and patch.get_label() == plots.OBSTACLE_LABEL
    a, b = ELLIPSE_AXES_M
    assert patch.width == pytest.approx(2 * a * 100) and patch.height == pytest.approx(2 * b * 100)
    assert patch.angle == pytest.approx(math.degrees(ELLIPSE_ANGLE_RAD))
    assert patch.center == pytest.approx(tuple(c * 100 for c in ellipse_run.obstacle_shape.center))


def test_the_drawn_ellipse_is_the_obstacle(ellipse_run):
    """The patch's outline (in cm) is the boundary ObstacleShape measures its clearance to."""
    patch = plots.draw_obstacle(_axes(), ellipse_run)
    outline = patch.get_patch_transform().transform(
        np.column_stack([np.cos(np.linspace(0, 6, 40)), np.sin(np.linspace(0, 6, 40))]))
    assert np.abs(ellipse_run.obstacle_shape.clearance(outline / 100)).max() < 1e-9


def test_a_disc_is_still_a_circle(synthetic_run_dir):
    patch = plots.draw_obstacle(_axes(), (np.array([0.1, -0.8]), 0.04))
    assert isinstance(patch, Circle) and patch.radius == pytest.approx(4.0)


def test_no_obstacle_draws_nothing(clear_run, tmp_path, monkeypatch):
    ax = _axes()
    assert clear_run.obstacle_shape is None
    assert plots.draw_obstacle(ax, clear_run) is None and not ax.patches
    figures = []
    real_save = plots._save
    monkeypatch.setattr(plots, "_save", lambda fig, path: figures.append(fig) or
                        real_save(fig, path))
    paths = plots.plot_run(clear_run, tmp_path)  # NaN clearance and h1 plot as gaps
    assert all(p.stat().st_size > 5000 for p in paths)
    toe_ax = figures[0].axes[0]
    assert not [p for p in toe_ax.patches if p.get_label() == plots.OBSTACLE_LABEL]
    assert "no obstacle" in toe_ax.get_title()


# --- meshcat --------------------------------------------------------------------------------

def test_the_cylinder_transform_lays_the_ellipse_in_the_sagittal_plane():
    T = obstacle_transform(ELLIPSE)
    rho = ELLIPSE.radius
    th = np.linspace(0.0, 2 * np.pi, 50, endpoint=False)
    for y in (-OBSTACLE_DEPTH_M / 2, OBSTACLE_DEPTH_M / 2):
        # the cylinder's rim: radius ρ around its local y axis, at either end
        rim = np.column_stack([rho * np.cos(th), np.full_like(th, y), rho * np.sin(th),
                               np.ones_like(th)])
        world = rim @ T.T
        assert np.allclose(world[:, 1], y)  # the axis stays world y: depth, out of the plane
        assert np.abs(ELLIPSE.clearance(world[:, [0, 2]])).max() < 1e-9  # (x, z): the ellipse
    assert np.linalg.det(T[:3, :3]) > 0  # turned, not mirrored
    # the semi-axis a (local x) points at θ counter-clockwise from forward, towards up
    tip = T @ [rho, 0.0, 0.0, 1.0]
    assert math.atan2(tip[2] - ELLIPSE.center[1], tip[0] - ELLIPSE.center[0]) == pytest.approx(
        ELLIPSE.angle_rad)


def test_a_disc_is_only_translated():
    T = obstacle_transform(ObstacleShape.disc([0.1, -0.8], 0.04))
    assert np.allclose(T[:3, :3], np.eye(3)) and np.allclose(T[:3, 3], [0.1, 0.0, -0.8])


def _scene(vis, run, obstacle):
    return LegScene(vis, run.urdf, obstacle, run.toe_desired, {"pf": 0.7, "df": 0.7},
                    run.mu0)


def test_scene_sends_the_ellipse_transform(ellipse_run, recording_vis):
    _scene(recording_vis, ellipse_run, ellipse_run.obstacle_shape)
    window = recording_vis.window
    obj = window.last("set_object", OBSTACLE)
    geometry = obj["object"]["geometries"][0]
    assert geometry["type"] == "CylinderGeometry"
    assert geometry["radiusTop"] == pytest.approx(ellipse_run.obstacle_shape.radius)
    sent = np.array(window.last("set_transform", OBSTACLE)["matrix"]).reshape(4, 4).T
    assert np.allclose(sent, obstacle_transform(ellipse_run.obstacle_shape))
    assert not np.allclose(sent[:3, :3], np.eye(3))


def test_scene_without_obstacle_has_none(clear_run, recording_vis):
    _scene(recording_vis, clear_run, clear_run.obstacle_shape)
    window = recording_vis.window
    assert window.last("set_object", OBSTACLE) is None
    assert window.last("set_object", "paths/desired") is not None


@pytest.fixture
def recording_live(monkeypatch, recording_vis):
    monkeypatch.setattr(live, "start_visualizer", lambda port=None: (recording_vis, ""))
    return recording_vis


@pytest.mark.parametrize("obstacle", [ELLIPSE, None, (np.array([0.1, -0.8]), 0.04)],
                         ids=["ellipse", "none", "old-tuple"])
def test_live_view_takes_every_obstacle_form(viz_system, recording_live, obstacle):
    smp = Reference(viz_system).sample(np.arange(0.0, 0.7, 0.02))
    loop = types.SimpleNamespace(
        system=viz_system, obstacle=obstacle, scenario=Scenario(),
        controller=types.SimpleNamespace(grid=types.SimpleNamespace(z=smp.z)),
        initial_state=lambda: np.r_[smp.q[0], smp.dq[0], smp.a[0], 1.0, 1.0, 0.7, 0.7])
    view = live.LiveView(loop)
    window = recording_live.window
    shape = obstacle_shape(obstacle)
    sent = window.last("set_transform", OBSTACLE)
    if shape is None:
        assert sent is None
    else:
        assert np.allclose(np.array(sent["matrix"]).reshape(4, 4).T, obstacle_transform(shape))
    view.update(0, loop.initial_state(), None, smp.z[:7])
    view.set_obstacle(ELLIPSE)  # the next swing's obstacle
    assert window.commands[-3]["type"] == "delete"
    assert np.allclose(np.array(window.last("set_transform", OBSTACLE)["matrix"]).reshape(4, 4).T,
                       obstacle_transform(ELLIPSE))
    view.close()
