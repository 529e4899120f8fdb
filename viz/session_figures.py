"""Figures of a session folder (``hneuro walk``): fatigue over the session, clearance and effort
per swing (PNG, matplotlib object API as :mod:`hneuro.viz.plots`).

- ``session_fatigue.png``: true μ of the plantarflexors and dorsiflexors [-] (and % of fresh
  capacity) over the session's time [s] from every swing's ``trajectory.csv`` (each shifted by
  its ``start_time_s``), joined across each rest by a straight segment (the rests are not
  simulated row by row); the controller's estimates μ̂ thin; the floors μ₀ dashed; the rests
  shaded.
- ``session_clearance.png``: min clearance per swing [mm] as bars, collided swings red, a zero
  line; a swing without an obstacle (NaN) has no bar and the tick label "no obstacle".
- ``session_effort.png``: per swing, peak hip and knee flexion [deg], peak |hip| and |knee|
  motor torque [N·m] and the ankle muscles' mean activation [%], as lines with markers.

:func:`plot_session` also writes ``report.html`` (:mod:`hneuro.viz.report`). Muscles, safety
forms and solvers are named in words (:data:`~hneuro.io.names.CLINICAL_LABELS`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from hneuro.io.names import ANKLE_MUSCLES, clinical_label
from hneuro.io.sessionfolder import SessionFolder
from hneuro.viz.colours import ACTUATOR_STYLE, FLOOR_RGB, line_style
from hneuro.viz.plots import PERCENT, _figure, _save, percent_axis
from hneuro.viz.rundata import controller_words
from hneuro.viz.sessiondata import SessionSwing, session_swings

MM = 1e3  # m -> mm
MUSCLE_COLOURS = {m: ACTUATOR_STYLE[m]["color"] for m in ANKLE_MUSCLES}
TRUE_LABEL = "true μ"
ESTIMATE_LABEL = "controller's estimate μ̂"
COLLIDED_COLOUR = "tab:red"
CLEAR_COLOUR = "tab:green"
NO_OBSTACLE = "no obstacle"
REST_LABEL = "rest"
SESSION_FILES = ("session_fatigue.png", "session_clearance.png", "session_effort.png")
SESSION_CAPTIONS = {
    "session_fatigue.png": "Ankle muscle fatigue over the whole session, rests shaded, with "
                           "the floors.",
    "session_clearance.png": "How far the toe stayed from the obstacle in each swing.",
    "session_effort.png": "Per swing: peak joint flexion, peak motor torque, mean muscle "
                          "activation.",
}


def _mu0(session: SessionFolder, swings: list[SessionSwing]) -> dict[str, float]:
    mu0 = session.summary.get("mu0") or (swings[0].run.mu0 if swings else {})
    return {k: float(v) for k, v in mu0.items()}


def _joined(swings: list[SessionSwing], column: str) -> tuple[np.ndarray, np.ndarray]:
    """Session time [s] and ``column`` of every swing, one after another (NaN where a run
    lacks the column, so the line breaks there)."""
    t = np.concatenate([sw.t for sw in swings])
    y = np.concatenate([sw.run.columns.get(column, np.full(len(sw.run.t), np.nan))
                        for sw in swings])
    return t, y


def session_fatigue_figure(session: SessionFolder, swings: list[SessionSwing]) -> Figure:
    """μ_pf (top) and μ_df (bottom) over the session; see the module's docstring."""
    fig, axes = _figure(2, 1, size=(8.0, 6.0), sharex=True)
    mu0 = _mu0(session, swings)
    for ax, m in zip(axes[:, 0], ANKLE_MUSCLES, strict=True):
        colour = MUSCLE_COLOURS[m]
        ax.set_title(clinical_label(m), fontsize="medium", loc="left")
        for i, (a, b) in enumerate(zip(swings[:-1], swings[1:], strict=True)):
            if b.start_s > a.end_s:
                ax.axvspan(a.end_s, b.start_s, color="0.9", zorder=0,
                           label=REST_LABEL if i == 0 else None)
        t, mu = _joined(swings, f"mu_{m}")
        style = line_style(m, len(t), markers=4 * len(swings))
        ax.plot(t, mu, lw=1.8, label=TRUE_LABEL, **style)
        t, mu_hat = _joined(swings, f"mu_hat_{m}")
        if np.isfinite(mu_hat).any():
            ax.plot(t, mu_hat, color=colour, lw=0.7, alpha=0.8, label=ESTIMATE_LABEL)
        if m in mu0:
            ax.axhline(mu0[m], color=FLOOR_RGB, ls="--", lw=1.0,
                       label=f"floor μ₀ = {mu0[m]:g} ({mu0[m] * PERCENT:.1f} %)")
        ax.set_ylabel("fatigue μ [-] (1 = fresh)")
        percent_axis(ax)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small", loc="best")
    words = controller_words(session.summary)
    fig.suptitle(f"Ankle muscle fatigue over {len(swings)} swing(s)"
                 + (f"\n{words}" if words else ""), fontsize="medium")
    axes[-1, 0].set_xlabel("session time [s]")
    return fig


def _step_numbers(session: SessionFolder) -> np.ndarray:
    return session.steps["step"].astype(int)


def session_clearance_figure(session: SessionFolder) -> Figure:
    """Min clearance [mm] per swing as bars (none where NaN: no obstacle), collided red."""
    fig, ax = _figure(size=(max(6.4, 0.35 * len(session.step_dirs)), 4.2))
    ax = ax[0, 0]
    steps = _step_numbers(session)
    clearance = session.steps["min_clearance_m"] * MM
    collided = session.steps["collided"] > 0.5
    shown = np.isfinite(clearance)
    ax.bar(steps[shown], clearance[shown], width=0.7,
           color=[COLLIDED_COLOUR if c else CLEAR_COLOUR for c in collided[shown]])
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(steps, [str(k) if ok else f"{k}\n{NO_OBSTACLE}"
                          for k, ok in zip(steps, shown, strict=True)], fontsize="small")
    ax.set_xlim(steps.min() - 0.6, steps.max() + 0.6)
    ax.set(xlabel="swing", ylabel="smallest toe clearance [mm] (< 0: collision)",
           title="Toe clearance from the obstacle in each swing")
    ax.legend(handles=[Patch(color=CLEAR_COLOUR, label="clear"),
                       Patch(color=COLLIDED_COLOUR, label="collided")], fontsize="small")
    ax.grid(True, axis="y", alpha=0.3)
    return fig


EFFORT_PANELS = (
    ("peak flexion [deg]", (("peak_hip_flexion_deg", "hip"), ("peak_knee_flexion_deg", "knee"))),
    ("peak |motor torque| [N·m]", (("peak_hip_torque_Nm", "hip motor"),
                                   ("peak_knee_torque_Nm", "knee motor"))),
    ("mean activation [%]", tuple((f"mean_a_{m}", m) for m in ANKLE_MUSCLES)),
)
# the steps.csv columns in a fraction, shown in %
PERCENT_COLUMNS = {f"mean_a_{m}" for m in ANKLE_MUSCLES}
SERIES_STYLE = {"hip": {"color": "tab:purple", "ls": "-", "marker": "o"},
                "knee": {"color": "tab:green", "ls": "--", "marker": "s"},
                "hip motor": {"color": ACTUATOR_STYLE["hm"]["color"], "ls": "-", "marker": "o"},
                "knee motor": {"color": ACTUATOR_STYLE["km"]["color"], "ls": "--",
                               "marker": "s"},
                **{m: {"color": ACTUATOR_STYLE[m]["color"], "ls": ACTUATOR_STYLE[m]["ls"],
                       "marker": ACTUATOR_STYLE[m]["marker"]} for m in ANKLE_MUSCLES}}


def session_effort_figure(session: SessionFolder) -> Figure:
    """Peak flexion, peak motor torque and mean ankle activation per swing (three panels)."""
    fig, axes = _figure(len(EFFORT_PANELS), 1, size=(6.4, 7.0), sharex=True)
    steps = _step_numbers(session)
    for ax, (ylabel, series) in zip(axes[:, 0], EFFORT_PANELS, strict=True):
        for column, key in series:
            scale = PERCENT if column in PERCENT_COLUMNS else 1.0
            ax.plot(steps, scale * session.steps[column], ms=4, label=clinical_label(key),
                    **SERIES_STYLE[key])
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    axes[-1, 0].set_xlabel("swing")
    axes[-1, 0].xaxis.set_major_locator(MaxNLocator(integer=True))
    axes[0, 0].set_title("Effort per swing: joint flexion, motor torque, muscle activation")
    return fig


def plot_session(session: SessionFolder, out_dir: str | Path) -> list[Path]:
    """Write :data:`SESSION_FILES` and ``report.html`` (the printed summary and the figures)
    into ``out_dir``; returns the PNGs' paths, then the report's. Every swing's run folder is
    read first (a bad one raises :class:`ConfigError` before anything is written)."""
    from hneuro.viz.report import write_session_report  # the report builds on the figures

    swings = session_swings(session)
    out = Path(out_dir)
    figures = (session_fatigue_figure(session, swings), session_clearance_figure(session),
               session_effort_figure(session))
    pngs = [_save(fig, out / name) for fig, name in zip(figures, SESSION_FILES, strict=True)]
    return [*pngs, write_session_report(session, pngs, SESSION_CAPTIONS, out)]
