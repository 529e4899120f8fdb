"""Static figures of runs (PNG, matplotlib Agg): one run's diagnostics and the paper figures.

Figures are built with the object API (``Figure`` + ``FigureCanvasAgg``), never pyplot, so no
global state leaks between calls and nothing needs a display. Data are SI; the plots show toe
positions in cm, angles in degrees, time in s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Ellipse

from hneuro.io.atomic import atomic_path
from hneuro.viz.obstacles import obstacle_shape
from hneuro.viz.rundata import ACTUATORS, FES_MUSCLES, JOINTS, MOTORS, RunData

CM = 100.0  # m -> cm for toe-position axes
DPI = 120
OBSTACLE_LABEL = "obstacle"
MOTOR_BOUNDS = (-1.0, 1.0)
FES_BOUNDS = (0.0, 1.0)


def _figure(nrows: int = 1, ncols: int = 1, size=(6.4, 4.8), **kw) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:  # a killed run leaves the old figure or the new one
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png")
    return path


def draw_obstacle(ax: Axes, obstacle: Any) -> Ellipse | None:
    """The obstacle (cm) on ``ax``: a :class:`Circle` for a disc, an :class:`Ellipse` (width
    2a, height 2b, angle θ in degrees counter-clockwise) for an ellipse, nothing (None) for no
    obstacle. ``obstacle``: a :class:`RunData` or any form :func:`obstacle_shape` reads.
    Labelled :data:`OBSTACLE_LABEL` so tests and legends can find it."""
    shape = obstacle.obstacle_shape if isinstance(obstacle, RunData) else obstacle_shape(obstacle)
    if shape is None:
        return None
    style = dict(facecolor="tab:red", alpha=0.35, edgecolor="tab:red", lw=1.5,
                 label=OBSTACLE_LABEL, zorder=1)
    centre = (shape.center[0] * CM, shape.center[1] * CM)
    if shape.is_disc:
        patch: Ellipse = Circle(centre, shape.radius * CM, **style)
    else:
        a, b = shape.semi_axes
        patch = Ellipse(centre, 2.0 * a * CM, 2.0 * b * CM, angle=math.degrees(shape.angle_rad),
                        **style)
    ax.add_patch(patch)
    return patch


def _toe_xy(run: RunData) -> np.ndarray:
    """The true toe path: the 1 ms plant samples if present, else the control steps [m]."""
    if len(run.toe_samples):
        return run.toe_samples[:, 1:3]
    return run.toe


def _toe_axes(ax: Axes) -> None:
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("toe x, forward [cm]")
    ax.set_ylabel("toe z, up [cm]")
    ax.grid(True, alpha=0.3)


def _draw_landing(ax: Axes, run: RunData) -> None:
    lp = run.summary.get("landing_point_m")
    if lp is not None:
        ax.plot(lp[0] * CM, lp[1] * CM, marker="x", color="k", ms=8, ls="none",
                label="landing point")


def clearance_text(run: RunData) -> str:
    """The run's min clearance as "min clearance +x.x mm", "no obstacle" for a swing without
    one, or "" if the summary does not say."""
    if run.obstacle_shape is None:
        return "no obstacle"
    c = run.summary.get("min_clearance_m")
    if c is None or not math.isfinite(c):
        return ""
    return f"min clearance {c * 1000:+.1f} mm"


def toe_path_figure(run: RunData, path: str | Path) -> Path:
    """Toe path (actual, desired) with the obstacle (disc or ellipse), equal aspect, cm."""
    fig, ax = _figure()
    ax = ax[0, 0]
    draw_obstacle(ax, run)
    zd = run.toe_desired
    ax.plot(zd[:, 0] * CM, zd[:, 1] * CM, "--", color="0.4", label="desired")
    z = _toe_xy(run)
    ax.plot(z[:, 0] * CM, z[:, 1] * CM, color="tab:blue", label="actual")
    _draw_landing(ax, run)
    _toe_axes(ax)
    text = clearance_text(run)
    ax.set_title(f"{run.label}: {text}" if text else run.label)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def joints_figure(run: RunData, path: str | Path) -> Path:
    """Joint angles [deg] over time, and the toe x, z against desired [cm]."""
    fig, axes = _figure(2, 1, size=(6.4, 6.4), sharex=True)
    t = run.t
    ax = axes[0, 0]
    for i, j in enumerate(JOINTS):
        ax.plot(t, np.degrees(run.q[:, i]), label=j)
    ax.set_ylabel("joint angle [deg]")
    ax.legend(fontsize="small")
    ax.grid(True, alpha=0.3)
    ax = axes[1, 0]
    for i, (name, colour) in enumerate((("x", "tab:blue"), ("z", "tab:orange"))):
        ax.plot(t, run.toe[:, i] * CM, color=colour, label=f"toe {name}")
        ax.plot(t, run.toe_desired[:, i] * CM, "--", color=colour, label=f"desired {name}")
    ax.set_ylabel("toe position [cm]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize="small", ncols=2)
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def actuation_figure(run: RunData, path: str | Path) -> Path:
    """Activations a (solid) and inputs u (steps) of all six actuators, with their bounds."""
    fig, axes = _figure(3, 2, size=(8.0, 7.0), sharex=True)
    t = run.t
    for k, name in enumerate(ACTUATORS):
        ax = axes[k // 2, k % 2]
        lo, hi = MOTOR_BOUNDS if name in MOTORS else FES_BOUNDS
        ax.axhspan(lo, hi, color="0.92", zorder=0)
        for b in (lo, hi):
            ax.axhline(b, color="k", lw=0.8, ls=":")
        # u is held over each step (zero-order hold); the final row has no input (NaN)
        ax.step(t, run[f"u_{name}"], where="post", color="tab:orange", label="u (input)")
        ax.plot(t, run[f"a_{name}"], color="tab:blue", label="a (activation)")
        kind = "motor" if name in MOTORS else "FES"
        ax.set_title(f"{name} ({kind})", fontsize="medium")
        ax.set_ylabel("[-]")
        ax.set_ylim(lo - 0.1, hi + 0.1)
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize="small")
    return _save(fig, path)


def fatigue_run_figure(run: RunData, path: str | Path) -> Path:
    """μ of all four FES muscles with the floors μ₀ of pf and df."""
    fig, ax = _figure()
    ax = ax[0, 0]
    t = run.t
    colours = dict(zip(FES_MUSCLES, ("tab:green", "tab:purple", "tab:blue", "tab:orange"),
                       strict=True))
    for m in FES_MUSCLES:
        ax.plot(t, run[f"mu_{m}"], color=colours[m], label=f"μ_{m}")
    for m, v in run.mu0.items():
        ax.axhline(v, color=colours.get(m, "k"), ls="--", lw=1, label=f"μ₀ {m}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("fatigue μ [-] (1 = fresh)")
    ax.legend(fontsize="small", ncols=2)
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def barriers_figure(run: RunData, path: str | Path) -> Path:
    """The barrier values h1 (obstacle), h2, h3 (fatigue) over time, with the zero line."""
    fig, axes = _figure(3, 1, size=(6.4, 6.4), sharex=True)
    units = {"h1": "h1 obstacle [m²]", "h2": "h2 fatigue pf [-]", "h3": "h3 fatigue df [-]"}
    for ax, (name, label) in zip(axes[:, 0], units.items(), strict=True):
        ax.axhline(0.0, color="tab:red", lw=1)
        ax.plot(run.t, run[name], color="tab:blue")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title("barriers (safe where h ≥ 0)")
    return _save(fig, path)


PLOT_FILES = {
    "toe_path.png": toe_path_figure,
    "joints.png": joints_figure,
    "actuation.png": actuation_figure,
    "fatigue.png": fatigue_run_figure,
    "barriers.png": barriers_figure,
}


def plot_run(run: RunData, out_dir: str | Path) -> list[Path]:
    """Write the diagnostic PNGs of one run into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    return [make(run, out / name) for name, make in PLOT_FILES.items()]


# ---------------------------------------------------------------------------- paper figures
def toe_paths_figure(runs: dict[str, RunData], path: str | Path) -> Path:
    """Fig. 1: several runs' toe paths against the obstacle and the desired path.

    The obstacle and desired path are drawn from the first run (the runs of one figure share
    the scenario)."""
    if not runs:
        raise ValueError("toe_paths_figure needs at least one run")
    fig, ax = _figure()
    ax = ax[0, 0]
    first = next(iter(runs.values()))
    draw_obstacle(ax, first)
    zd = first.toe_desired
    ax.plot(zd[:, 0] * CM, zd[:, 1] * CM, "--", color="0.3", label="desired")
    for label, run in runs.items():
        z = _toe_xy(run)
        ax.plot(z[:, 0] * CM, z[:, 1] * CM, label=label)
    _draw_landing(ax, first)
    _toe_axes(ax)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def fatigue_figure(runs: dict[str, RunData], path: str | Path) -> Path:
    """Fig. 2: μ_pf (top) and μ_df (bottom) over time for several runs, μ₀ dashed."""
    if not runs:
        raise ValueError("fatigue_figure needs at least one run")
    fig, axes = _figure(2, 1, size=(6.4, 6.0), sharex=True)
    for ax, m in zip(axes[:, 0], ("pf", "df"), strict=True):
        floors = set()
        for label, run in runs.items():
            ax.plot(run.t, run[f"mu_{m}"], label=label)
            if m in run.mu0:
                floors.add(run.mu0[m])
        for v in sorted(floors):
            ax.axhline(v, color="tab:red", ls="--", lw=1, label=f"μ₀ = {v:g}")
        ax.set_ylabel(f"μ_{m} [-]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    axes[-1, 0].set_xlabel("time [s]")
    return _save(fig, path)


def sweep_figure(x: Sequence[float], series: dict[str, list[float]], xlabel: str,
                 path: str | Path, logx: bool = False) -> Path:
    """Min clearance [mm] against a swept parameter, one line per safety form; zero line red.

    ``series`` values are min clearances in metres, one per entry of ``x``."""
    x = np.asarray(x, float)
    fig, ax = _figure()
    ax = ax[0, 0]
    ax.axhline(0.0, color="tab:red", lw=1, label="contact")
    for label, ys in series.items():
        ys = np.asarray(ys, float)
        if ys.shape != x.shape:
            raise ValueError(f"series {label!r} has {ys.size} values for {x.size} x values")
        ax.plot(x, ys * 1000.0, marker="o", label=label)
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("min clearance [mm]")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize="small")
    return _save(fig, path)
