"""Issue 12's check of the robust forms: every γ × disturbance scale, both bundled scenarios.

    .venv/bin/python experiments/scripts/robust_forms_check.py --solver rti \
        --out experiments/forms_check_rti/report.md
    .venv/bin/python experiments/scripts/robust_forms_check.py --solver ipopt \
        --out experiments/forms_check_ipopt/report.md

One disturbed swing (the paper's phase) per cell, on the default subject and on the small one,
for the forms given (default: robust-relaxed and robust-tunable); prints a markdown table and
the cells that break "collide in no run, at most one fallback per run". ``make experiments``
runs both with every form; the notes of earlier runs are ``experiments/forms_check_rti/`` and
``experiments/forms_check_ipopt/``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tqdm import tqdm

from hneuro.io.bundled import subject_path
from hneuro.io.names import SAFETY_FORMS, SOLVERS
from hneuro.io.scenario import load_scenario
from hneuro.io.subject import load_subject
from hneuro.sim.closedloop import ClosedLoop

GAMMAS = (30.0, 100.0, 300.0, 1000.0, 1500.0, 3000.0)
SCALES = (1.0, 4.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--solver", choices=SOLVERS, default="rti")
    ap.add_argument("--forms", nargs="+", choices=SAFETY_FORMS,
                    default=["robust-relaxed", "robust-tunable"])
    ap.add_argument("--subjects", nargs="+", default=["example", "small"])
    ap.add_argument("--scenario", default=None,
                    help="scenario file or bundled name (default: the paper's)")
    ap.add_argument("--out", type=Path, help="also write the table here")
    a = ap.parse_args()
    scenario = load_scenario(a.scenario)
    lines = [f"Solver {a.solver} (Hessian {scenario.controller.hessian}); one swing per cell at "
             "the paper's phase.", "",
             "| subject | form | γ | disturbance × | clearance [mm] | fallbacks | longest run "
             "| slack steps | reached | solve median [ms] |", "|---" * 10 + "|"]
    broken = []
    cells = [(s, f, g, x) for s in a.subjects for f in a.forms for g in GAMMAS for x in SCALES]
    loops: dict[str, ClosedLoop] = {}
    for subj, form, gamma, scale in tqdm(cells, desc=f"forms check ({a.solver})"):
        if subj not in loops:
            loops[subj] = ClosedLoop(load_subject(subject_path(subj)), scenario,
                                     solver=a.solver)
        s = loops[subj].run(safety=form, gamma_obstacle=gamma, accel_scale=scale,
                            progress=False).summary
        lines.append(f"| {subj} | {form} | {gamma:g} | {scale:g} | "
                     f"{1e3 * s['min_clearance_m']:+.2f} | {s['solver_failures']} | "
                     f"{s['max_consecutive_failures']} | {s['slack_steps']} | "
                     f"{'yes' if s['reached_target'] else 'no'} | "
                     f"{1e3 * s['solve_time_s']['median']:.1f} |")
        if s["collided"] or s["solver_failures"] > 1 or not s["reached_target"]:
            broken.append(lines[-1])
    lines += ["", f"{len(broken)} of {len(cells)} cells collided, used more than one fallback "
              "or missed the target" + (":" if broken else ".")] + broken
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)


if __name__ == "__main__":
    main()
