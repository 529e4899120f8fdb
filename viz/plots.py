"""Static figures of runs (PNG, matplotlib Agg): one run's diagnostics and the paper figures.

Figures are built with the object API (``Figure`` + ``FigureCanvasAgg``), never pyplot, so no
global state leaks between calls and nothing needs a display. Data are SI; the figures speak a
clinician's units and words: toe positions in cm, clearances in mm, angles in degrees, motor
torque in N·m (the normalised input u ∈ [−1, 1] times the motor's peak torque κ), stimulation
in % of the maximum set for the muscle (100·u), fatigue μ beside % of fresh capacity (100·μ),
time in s, and every actuator, joint, safety form and solver by its
:data:`~hneuro.io.names.CLINICAL_LABELS` name, never its code.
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
from hneuro.io.names import ANKLE_MUSCLES, clinical_label
from hneuro.viz.colours import COMMAND_RGB, FLOOR_RGB, line_style
from hneuro.viz.obstacles import obstacle_shape
from hneuro.viz.rundata import FES_MUSCLES, JOINTS, MOTORS, RunData

CM = 100.0  # m -> cm for toe-position axes
MM = 1000.0  # m -> mm for clearances and distances a clinician compares with a ruler
PERCENT = 100.0  # a fraction (u, a, μ) -> %
DPI = 120
OBSTACLE_LABEL = "obstacle"
DESIRED_LABEL = "desired toe path"
ACTUAL_LABEL = "actual toe path"
LANDING_LABEL = "landing point"
# the closed loop's stopping rule ‖z − landing‖² ≤ 1e-4 m² (hneuro.sim.closedloop, which the
# figures do not import: it loads the whole controller); a test holds the two equal
REACH_TOLERANCE_M = 0.01
FES_BOUNDS_PERCENT = (0.0, 100.0)
KNEE_MUSCLES = tuple(m for m in FES_MUSCLES if m not in ANKLE_MUSCLES)
# the positive sense of each joint angle (hneuro.io.runfolder's columns)
JOINT_SENSE = {"hip": "hip flexion", "knee": "knee flexion", "ankle": "ankle plantarflexion"}
JOINT_STYLE = {"hip": {"color": "tab:purple", "ls": "-"},
               "knee": {"color": "tab:green", "ls": "--"},
               "ankle": {"color": "tab:blue", "ls": "-."}}
# the panels of the actuation figure: a row per pair that acts on the same joint(s)
ACTUATION_GRID = (("hm", "km"), ("kf", "ke"), ("pf", "df"))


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


def percent_axis(ax: Axes, label: str = "% of fresh capacity") -> Axes:
    """A right-hand axis beside a μ axis, the same values in % (100·μ)."""
    right = ax.secondary_yaxis("right", functions=(lambda mu: mu * PERCENT,
                                                   lambda p: p / PERCENT))
    right.set_ylabel(label)
    return right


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
    ax.set_xlabel("toe position forward of the hip [cm]")
    ax.set_ylabel("toe height relative to the hip [cm]")
    ax.grid(True, alpha=0.3)


def _draw_landing(ax: Axes, run: RunData) -> None:
    lp = run.summary.get("landing_point_m")
    if lp is not None:
        ax.plot(lp[0] * CM, lp[1] * CM, marker="x", color="k", ms=8, ls="none",
                label=LANDING_LABEL)
        ax.add_patch(Circle((lp[0] * CM, lp[1] * CM), REACH_TOLERANCE_M * CM, fill=False,
                            ls=":", color="k", lw=1,
                            label=f"reached within {REACH_TOLERANCE_M * MM:.0f} mm"))


def clearance_text(run: RunData) -> str:
    """The obstacle's outcome in words: "cleared the obstacle by 0.7 mm", "collided: 2.1 mm
    into the obstacle", "no obstacle" for a swing without one, or "" if the summary does not
    say."""
    if run.obstacle_shape is None:
        return "no obstacle"
    c = run.summary.get("min_clearance_m")
    if c is None or not math.isfinite(c):
        return ""
    if c < 0.0:
        return f"collided: {-c * MM:.1f} mm into the obstacle"
    return f"cleared the obstacle by {c * MM:.1f} mm"


def _title(ax: Axes, what: str, run: RunData) -> None:
    ax.set_title(f"{what}\n{run.label}", fontsize="medium")


def toe_path_figure(run: RunData, path: str | Path) -> Path:
    """Toe path (actual, desired) with the obstacle (disc or ellipse), its closest approach,
    the landing point and its reach tolerance; equal aspect, cm."""
    fig, ax = _figure(size=(6.8, 5.2))
    ax = ax[0, 0]
    draw_obstacle(ax, run)
    zd = run.toe_desired
    ax.plot(zd[:, 0] * CM, zd[:, 1] * CM, "--", color="0.4", label=DESIRED_LABEL)
    z = _toe_xy(run)
    ax.plot(z[:, 0] * CM, z[:, 1] * CM, color="tab:blue", lw=1.8, label=ACTUAL_LABEL)
    shape = run.obstacle_shape
    if shape is not None and len(z):
        gap = shape.clearance(z)
        if np.isfinite(gap).any():
            i = int(np.nanargmin(gap))
            ax.plot(z[i, 0] * CM, z[i, 1] * CM, marker="o", ms=6, mfc="none", color="k",
                    ls="none", label=f"closest to the obstacle ({gap[i] * MM:+.1f} mm)")
    _draw_landing(ax, run)
    _toe_axes(ax)
    text = clearance_text(run)
    _title(ax, f"Toe path: {text}" if text else "Toe path", run)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def joints_figure(run: RunData, path: str | Path) -> Path:
    """Joint angles [deg] over time, and the toe's forward position and height against the
    desired ones [cm]."""
    fig, axes = _figure(2, 1, size=(6.4, 6.6), sharex=True)
    t = run.t
    ax = axes[0, 0]
    for i, j in enumerate(JOINTS):
        ax.plot(t, np.degrees(run.q[:, i]), label=JOINT_SENSE[j], **JOINT_STYLE[j])
    ax.set_ylabel("joint angle [deg]")
    ax.legend(fontsize="small")
    ax.grid(True, alpha=0.3)
    _title(ax, "Joint angles and toe position over the swing", run)
    ax = axes[1, 0]
    for i, (name, colour) in enumerate((("forward", "tab:blue"), ("height", "tab:orange"))):
        ax.plot(t, run.toe[:, i] * CM, color=colour, label=f"toe {name}")
        ax.plot(t, run.toe_desired[:, i] * CM, "--", color=colour, label=f"desired {name}")
    ax.set_ylabel("toe position relative to the hip [cm]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize="small", ncols=2)
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def _motor_panel(ax: Axes, run: RunData, name: str) -> None:
    """Commanded torque κ·u (held over each step) and the motor's torque κ·a [N·m]."""
    kappa = run.motor_peak_Nm[name]
    ax.axhspan(-kappa, kappa, color="0.93", zorder=0)
    for b in (-kappa, kappa):
        ax.axhline(b, color="k", lw=0.8, ls=":")
    # u is held over each step (zero-order hold); the final row has no input (NaN)
    ax.step(run.t, kappa * run[f"u_{name}"], where="post", color=COMMAND_RGB, lw=1.0,
            label="commanded torque")
    # the plant's motor may be stronger or weaker than the controller's model ([mismatch])
    ax.plot(run.t, kappa * run.plant_motor_scale * run[f"a_{name}"], lw=1.8,
            label="motor torque", **line_style(name, len(run.t)))
    ax.set_ylabel("torque [N·m]")
    ax.set_ylim(-1.1 * kappa, 1.1 * kappa)


def _fes_panel(ax: Axes, run: RunData, name: str) -> None:
    """Stimulation 100·u and the muscle's activation 100·a [% of the maximum stimulation]."""
    lo, hi = FES_BOUNDS_PERCENT
    ax.axhspan(lo, hi, color="0.93", zorder=0)
    for b in (lo, hi):
        ax.axhline(b, color="k", lw=0.8, ls=":")
    ax.step(run.t, PERCENT * run[f"u_{name}"], where="post", color=COMMAND_RGB, lw=1.0,
            label="stimulation")
    ax.plot(run.t, PERCENT * run[f"a_{name}"], lw=1.8, label="muscle activation",
            **line_style(name, len(run.t)))
    ax.set_ylabel("[% of max. stimulation]")
    ax.set_ylim(lo - 10.0, hi + 10.0)


def actuation_figure(run: RunData, path: str | Path) -> Path:
    """Each actuator's command and response: the motors' commanded and delivered torque
    [N·m] within ±κ, the muscles' stimulation and activation [% of the maximum stimulation set
    for the muscle]; a row per joint pair (motors, knee muscles, ankle muscles)."""
    fig, axes = _figure(len(ACTUATION_GRID), 2, size=(8.4, 7.6), sharex=True)
    for row, names in enumerate(ACTUATION_GRID):
        for col, name in enumerate(names):
            ax = axes[row, col]
            (_motor_panel if name in MOTORS else _fes_panel)(ax, run, name)
            ax.set_title(clinical_label(name), fontsize="medium")
            ax.grid(True, alpha=0.3)
        axes[row, 0].legend(fontsize="x-small", loc="upper left")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle("Actuation over the swing: motor torque [N·m]; stimulation in % of the "
                 f"maximum set for each muscle\n{run.label}", fontsize="medium")
    return _save(fig, path)


def _fatigue_panel(ax: Axes, run: RunData, muscles: Sequence[str]) -> None:
    t = run.t
    values = []
    for m in muscles:
        mu = run[f"mu_{m}"]
        values.append(mu)
        ax.plot(t, mu, lw=1.6, label=clinical_label(m), **line_style(m, len(t)))
    floors = {m: v for m, v in run.mu0.items() if m in muscles}
    if floors and len(set(floors.values())) == 1:  # one line, named for both muscles
        v = next(iter(floors.values()))
        ax.axhline(v, color=FLOOR_RGB, lw=1.2, ls=":",
                   label=f"floor μ₀ = {v:g} ({v * PERCENT:.1f} %), both")
    else:
        for m, v in floors.items():
            style = line_style(m, len(t))
            ax.axhline(v, color=style["color"], lw=1.2, ls=":",
                       label=f"floor μ₀ of {clinical_label(m)} = {v:g}")
    values += [np.array(list(floors.values()))]
    finite = np.concatenate([v[np.isfinite(v)] for v in values])
    if finite.size:
        lo, hi = float(finite.min()), float(finite.max())
        pad = max(0.1 * (hi - lo), 0.002)  # a flat μ still shows as a line, not an edge
        # μ ≤ 1: no room above fresh, where the % axis would read more than fresh capacity
        ax.set_ylim(lo - pad, min(hi + pad, 1.0 + 0.1 * pad))
    ax.set_ylabel("fatigue μ [-] (1 = fresh)")
    percent_axis(ax)
    ax.legend(fontsize="small", loc="best")
    ax.grid(True, alpha=0.3)


def fatigue_run_figure(run: RunData, path: str | Path) -> Path:
    """Fatigue μ of the ankle muscles with their floors μ₀ (top; what the fatigue ZCBFs
    guard) and of the knee muscles (bottom), each beside % of fresh capacity."""
    fig, axes = _figure(2, 1, size=(6.8, 6.6), sharex=True)
    _fatigue_panel(axes[0, 0], run, ANKLE_MUSCLES)
    _title(axes[0, 0], "Muscle fatigue over the swing: ankle muscles (guarded by a floor)", run)
    _fatigue_panel(axes[1, 0], run, KNEE_MUSCLES)
    axes[1, 0].set_title("knee muscles", fontsize="medium")
    axes[-1, 0].set_xlabel("time [s]")
    return _save(fig, path)


def barriers_figure(run: RunData, path: str | Path) -> Path:
    """The safety margins the barriers h1 (obstacle), h2, h3 (fatigue) keep ≥ 0: the toe's
    clearance [mm] (h1 [cm²] for a folder without the clearance column) and each ankle
    muscle's μ − μ₀ [percentage points of fresh capacity], with the zero line."""
    fig, axes = _figure(3, 1, size=(6.4, 6.8), sharex=True)
    clearance = run.columns.get("clearance_m")
    if clearance is not None:
        first = ("obstacle: toe clearance [mm]", clearance * MM)
    else:
        first = ("obstacle barrier h1 [cm²]", run["h1"] * CM**2)
    panels = [first] + [(f"{clinical_label(m)}:\nμ − μ₀ [% points]", run[h] * PERCENT)
                        for m, h in zip(ANKLE_MUSCLES, ("h2", "h3"), strict=True)]
    for ax, (label, y) in zip(axes[:, 0], panels, strict=True):
        ax.axhline(0.0, color="tab:red", lw=1)
        ax.plot(run.t, y, color="tab:blue")
        ax.set_ylabel(label, fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    _title(axes[0, 0], "Safety margins (barrier functions): safe where ≥ 0", run)
    return _save(fig, path)


PLOT_FILES = {
    "toe_path.png": toe_path_figure,
    "joints.png": joints_figure,
    "actuation.png": actuation_figure,
    "fatigue.png": fatigue_run_figure,
    "barriers.png": barriers_figure,
}
# what each figure shows, for the report's captions
PLOT_CAPTIONS = {
    "toe_path.png": "The toe's path beside the obstacle and the desired path, to the landing "
                    "point.",
    "joints.png": "Joint angles and the toe's position against the desired one.",
    "actuation.png": "What each motor and muscle was asked for and what it delivered.",
    "fatigue.png": "Muscle fatigue: μ (1 = fresh) and % of fresh capacity, with the floors.",
    "barriers.png": "Safety margins the controller keeps at or above zero.",
}


def plot_run(run: RunData, out_dir: str | Path) -> list[Path]:
    """Write the diagnostic PNGs of one run and ``report.html`` (the printed summary and every
    figure, one offline file) into ``out_dir``; returns the PNGs' paths, then the report's."""
    from hneuro.viz.report import write_run_report  # report builds on this module

    out = Path(out_dir)
    pngs = [make(run, out / name) for name, make in PLOT_FILES.items()]
    return [*pngs, write_run_report(run, pngs, out)]


# ---------------------------------------------------------------------------- paper figures
def toe_paths_figure(runs: dict[str, RunData], path: str | Path) -> Path:
    """Fig. 1: several runs' toe paths against the obstacle and the desired path.

    The obstacle and desired path are drawn from the first run (the runs of one figure share
    the scenario). A label that is a code (a safety form, say) is shown in words."""
    if not runs:
        raise ValueError("toe_paths_figure needs at least one run")
    fig, ax = _figure()
    ax = ax[0, 0]
    first = next(iter(runs.values()))
    draw_obstacle(ax, first)
    zd = first.toe_desired
    ax.plot(zd[:, 0] * CM, zd[:, 1] * CM, "--", color="0.3", label=DESIRED_LABEL)
    for label, run in runs.items():
        z = _toe_xy(run)
        ax.plot(z[:, 0] * CM, z[:, 1] * CM, label=clinical_label(label))
    _draw_landing(ax, first)
    _toe_axes(ax)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def fatigue_figure(runs: dict[str, RunData], path: str | Path) -> Path:
    """Fig. 2: μ of the plantarflexors (top) and dorsiflexors (bottom) over time for several
    runs, μ₀ dashed, % of fresh capacity on the right."""
    if not runs:
        raise ValueError("fatigue_figure needs at least one run")
    fig, axes = _figure(2, 1, size=(6.4, 6.0), sharex=True)
    for ax, m in zip(axes[:, 0], ANKLE_MUSCLES, strict=True):
        floors = set()
        for label, run in runs.items():
            ax.plot(run.t, run[f"mu_{m}"], label=clinical_label(label))
            if m in run.mu0:
                floors.add(run.mu0[m])
        for v in sorted(floors):
            ax.axhline(v, color=FLOOR_RGB, ls="--", lw=1, label=f"floor μ₀ = {v:g}")
        ax.set_ylabel("fatigue μ [-] (1 = fresh)")
        ax.set_title(clinical_label(m), fontsize="medium")
        percent_axis(ax)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    axes[-1, 0].set_xlabel("time [s]")
    return _save(fig, path)


def sweep_figure(x: Sequence[float], series: dict[str, list[float]], xlabel: str,
                 path: str | Path, logx: bool = False) -> Path:
    """Min clearance [mm] against a swept parameter, one line per safety form (in words); zero
    line red.

    ``series`` values are min clearances in metres, one per entry of ``x``."""
    x = np.asarray(x, float)
    fig, ax = _figure()
    ax = ax[0, 0]
    ax.axhline(0.0, color="tab:red", lw=1, label="contact")
    for label, ys in series.items():
        ys = np.asarray(ys, float)
        if ys.shape != x.shape:
            raise ValueError(f"series {label!r} has {ys.size} values for {x.size} x values")
        ax.plot(x, ys * MM, marker="o", label=clinical_label(label))
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("min clearance [mm]")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize="small")
    return _save(fig, path)
