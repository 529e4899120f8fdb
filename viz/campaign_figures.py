"""Figures of a campaign's ``trials.csv``: clearance distributions, clearance against the
disturbance amplitude, solve times, the measured ‖ω‖∞ against Theorem 1's bound, and — when the
plant is another person — clearance against the size of the model error and against the factor
that goes with it most (:func:`hneuro.campaign.report.mismatch_stats`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hneuro.campaign.report import (
    ACCEL_COLUMN,
    effective_factors,
    mismatch_magnitude,
    mismatch_stats,
)
from hneuro.viz.plots import _figure, _save

MM = 1e3


def _ok(rows: list[dict], variant: str) -> list[dict]:
    return [r for r in rows if r["variant"] == variant and r["status"] == "ok"]


def campaign_figures(rows: list[dict], variants: list[str], out_dir: str | Path) -> list[Path]:
    """Write the campaign PNGs into ``out_dir``; variants without ok trials are left out."""
    out = Path(out_dir)
    shown = [v for v in variants if _ok(rows, v)]
    paths: list[Path] = []
    if not shown:
        return paths

    fig, ax = _figure(size=(6.4, 4.2))
    a = ax[0, 0]
    for v in shown:
        c = np.sort([r["min_clearance_m"] * MM for r in _ok(rows, v)])
        a.step(c, np.arange(1, c.size + 1) / c.size, where="post", label=f"{v} (n={c.size})")
    a.axvline(0.0, color="k", lw=0.8)
    a.set_xscale("symlog", linthresh=1.0)  # see the scatter below
    a.set(xlabel="min clearance [mm] (< 0: collision; symlog)", ylabel="fraction of trials",
          title="Distribution of min clearance")
    a.legend(fontsize=8)
    paths.append(_save(fig, out / "clearance_cdf.png"))

    fig, ax = _figure(size=(6.4, 4.2))
    a = ax[0, 0]
    for v in shown:
        ok = _ok(rows, v)
        a.scatter([r[ACCEL_COLUMN] for r in ok],
                  [r["min_clearance_m"] * MM for r in ok], s=10, alpha=0.7, label=v)
    a.axhline(0.0, color="k", lw=0.8)
    # Linear within ±1 mm, where nearly every trial lies; logarithmic for the few whose toe
    # swerved far around the obstacle.
    a.set_yscale("symlog", linthresh=1.0)
    a.set(xlabel="disturbance amplitude A_q [°/s²]", ylabel="min clearance [mm] (symlog)",
          title="Clearance against disturbance")
    a.legend(fontsize=8)
    paths.append(_save(fig, out / "clearance_vs_disturbance.png"))

    fig, ax = _figure(size=(6.4, 4.2))
    a = ax[0, 0]
    data = [[r["solve_time_median_s"] * MM for r in _ok(rows, v)] for v in shown]
    a.boxplot(data, tick_labels=shown, showfliers=True)
    a.set(ylabel="per-trial median solve time [ms]", title="Solve time per control step")
    a.tick_params(axis="x", labelsize=7)
    paths.append(_save(fig, out / "solve_time.png"))

    fig, ax = _figure(size=(6.4, 4.2))
    a = ax[0, 0]
    for v in shown:
        ok = _ok(rows, v)
        a.scatter([np.sqrt(r["thm1_bound_sq"]) for r in ok], [r["omega_inf"] for r in ok], s=10,
                  alpha=0.7, label=v)
    lim = a.get_xlim()
    a.plot(lim, lim, "k--", lw=0.8, label="‖ω‖∞ = bound")
    a.set(xlabel="Theorem 1 bound √(b²γ₁/ζ)", ylabel="measured ‖ω‖∞",
          title="‖ω‖∞ against Theorem 1's bound (below the line: held)")
    a.legend(fontsize=8)
    paths.append(_save(fig, out / "omega_vs_bound.png"))

    mismatch = mismatch_stats(rows, shown)
    if mismatch is not None:
        strongest = mismatch.strongest
        fig, ax = _figure(1, 2 if strongest else 1, size=(11.0, 4.2), sharey=True)
        for v in shown:
            ok = _ok(rows, v)
            c = [r["min_clearance_m"] * MM for r in ok]
            ax[0, 0].scatter([mismatch_magnitude(r) for r in ok], c, s=10, alpha=0.6, label=v)
            if strongest:
                ax[0, 1].scatter([effective_factors(r)[strongest] for r in ok], c, s=10,
                                 alpha=0.6, label=v)
        ax[0, 0].set(xlabel="mismatch magnitude ‖ln(plant ÷ model)‖₂",
                     ylabel="min clearance [mm] (symlog)",
                     title="Clearance against the model error")
        if strongest:
            ax[0, 1].set(xlabel=f"{strongest} (plant ÷ model)",
                         title=f"… against {strongest}, the factor of largest |ρ|")
        for a in ax[0]:
            a.axhline(0.0, color="k", lw=0.8)
            a.set_yscale("symlog", linthresh=1.0)  # as clearance_vs_disturbance
            a.legend(fontsize=8)
        paths.append(_save(fig, out / "clearance_vs_mismatch.png"))
    return paths
