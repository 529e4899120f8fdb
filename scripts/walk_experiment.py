"""Issue 13's experiment: a long session of the default subject with and without the fatigue ZCBFs.

    .venv/bin/python scripts/walk_experiment.py --out out/walk     # also: make walk

Runs the bundled ``fatigue`` session (``--steps`` swings over the paper's obstacle, 0.6 s rests)
on the ``walking`` scenario (fresh ankle muscles, session floor μ₀ = 0.95), RTI, each swing's
disturbance with its own random phases (``--seed``), once without and once with the fatigue
ZCBFs; then the ellipse's cost: ``--ellipse-steps`` swings over a disc against the same swings
over an ellipse of equal area. Writes both session folders with their figures and
``report.md`` (the numbers of the README's Walking section).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hneuro.io.scenario import load_scenario
from hneuro.io.session import Session, SessionObstacle, load_session
from hneuro.io.sessionfolder import read_session
from hneuro.io.subject import load_subject
from hneuro.sim.walk import Walk
from hneuro.viz.session_figures import plot_session

PER_STEP = ("peak_hip_flexion_deg", "peak_knee_flexion_deg", "peak_hip_torque_Nm",
            "peak_knee_torque_Nm", "mean_a_df", "mean_a_pf", "min_clearance_m")
WINDOW = 10  # swings averaged at the start and at the end of the session


def _session(walk: Walk, out: Path, seed: int) -> tuple[dict, dict]:
    result = walk.run(seed=seed)
    result.save(out)
    plot_session(read_session(out), out)
    return result.summary.to_dict(), read_session(out).steps


def _early_late(steps: dict) -> dict[str, tuple[float, float]]:
    return {c: (float(np.mean(steps[c][:WINDOW])), float(np.mean(steps[c][-WINDOW:])))
            for c in PER_STEP}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=None, help="swings (default: the session's)")
    ap.add_argument("--ellipse-steps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("out/walk"))
    a = ap.parse_args()
    subject, scenario = load_subject("example"), load_scenario("walking")
    session = load_session("fatigue", steps=a.steps)
    lines = [f"# Walking: {session.steps} swings of the default subject", "",
             "Scenario `walking` (μ(t₀) = 1, μ₀ = 0.95), session `fatigue`, RTI, "
             f"{scenario.controller.safety}, random disturbance phases per swing from seed "
             f"{a.seed}.", ""]
    runs = {}
    for label, fcbf in (("without fatigue ZCBFs", False), ("with fatigue ZCBFs", True)):
        walk = Walk(subject, scenario, session, solver="rti", fatigue_cbf=fcbf)
        name = "fcbf" if fcbf else "no_fcbf"
        runs[label] = _session(walk, a.out / name, a.seed)
        print(f"{label}: {runs[label][0]['wall_time_s']:.1f} s wall", flush=True)
    lines += ["| | without fatigue ZCBFs | with fatigue ZCBFs |", "|---|---|---|"]
    s_no, s_yes = (runs[k][0] for k in runs)

    def row(name, f):
        lines.append(f"| {name} | {f(s_no, runs['without fatigue ZCBFs'][1])} | "
                     f"{f(s_yes, runs['with fatigue ZCBFs'][1])} |")

    row("first swing with μ_df < μ₀", lambda s, _: s["first_step_below_mu0"]["df"] or "never")
    row("first swing with μ_pf < μ₀", lambda s, _: s["first_step_below_mu0"]["pf"] or "never")
    row("min μ_df (true)", lambda s, _: f"{s['min_mu']['df']:.4f}")
    row("min μ_pf (true)", lambda s, _: f"{s['min_mu']['pf']:.4f}")
    row("μ̂_df at the end (estimated)", lambda s, t: f"{t['mu_hat_df_end'][-1]:.4f}")
    row("collisions", lambda s, _: s["collisions"])
    row("reached", lambda s, _: f"{s['reached']}/{s['steps_walked']}")
    row("solver failures, slack steps", lambda s, t: f"{int(t['solver_failures'].sum())}, "
        f"{int(t['slack_steps'].sum())}")
    for c in PER_STEP:
        scale = 1000.0 if c == "min_clearance_m" else 1.0
        unit = c.replace("min_clearance_m", "min clearance [mm]")
        row(f"{unit}: first {WINDOW} → last {WINDOW} swings",
            lambda s, t, c=c, k=scale: "{:.3f} → {:.3f}".format(
                *(k * v for v in _early_late(t)[c])))
    row("simulated / wall time [s]", lambda s, _: f"{s['simulated_time_s']:.1f} / "
        f"{s['wall_time_s']:.1f} ({s['simulated_time_s'] / s['wall_time_s']:.2f}× real time)")
    row("solve median per step [ms]",
        lambda s, t: f"{1e3 * np.median(t['solve_time_median_s']):.1f}")

    # The ellipse's cost: the same swings over a disc and over an ellipse of equal area.
    n = a.ellipse_steps
    disc = SessionObstacle(None, "disc", 0.5, 0.02, (0.04, 0.04))
    ell = SessionObstacle(None, "ellipse", 0.5, 0.0125, (0.064, 0.025), 0.0)
    lines += ["", f"Ellipse cost: {n} swings, no fatigue ZCBFs, same seeds; the ellipse "
              "(0.064 × 0.025 m) has the disc's area (ρ = 4 cm).", "",
              "| obstacle | solve median [ms] | p95 of the per-swing medians [ms] | "
              "collisions | min clearance [mm] |", "|---|---|---|---|---|"]
    for label, ob in (("disc", disc), ("ellipse", ell)):
        walk = Walk(subject, scenario, Session(steps=n, rest_s=0.6, obstacles=(ob,)),
                    solver="rti", fatigue_cbf=False)
        summary, steps = _session(walk, a.out / f"shape_{label}", a.seed)
        med = steps["solve_time_median_s"]
        lines.append(f"| {label} | {1e3 * np.median(med):.2f} | "
                     f"{1e3 * np.percentile(med, 95):.2f} | {summary['collisions']} | "
                     f"{1e3 * np.nanmin(steps['min_clearance_m']):+.2f} |")
    report = a.out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {report}")


if __name__ == "__main__":
    main()
