"""Issue 12's check of the robust forms: every γ × disturbance scale, both bundled scenarios.

    .venv/bin/python experiments/scripts/robust_forms_check.py --solver rti \
        --out experiments/forms_check_rti
    .venv/bin/python experiments/scripts/robust_forms_check.py --solver ipopt \
        --out experiments/forms_check_ipopt

One disturbed swing (the paper's phase) per cell, on the default subject and on the small one,
for the forms given (default: robust-relaxed and robust-tunable); prints a markdown table and
the cells that break "collide in no run, at most one fallback per run". Writes the table
``cells.csv`` and ``report.md``, generated from it by :func:`report`. ``make experiments``
runs both with every form; the notes of earlier runs are ``experiments/forms_check_rti/`` and
``experiments/forms_check_ipopt/``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from tqdm import tqdm

from hneuro.io.bundled import subject_path
from hneuro.io.names import SAFETY_FORMS, SOLVERS
from hneuro.io.scenario import load_scenario, override
from hneuro.io.subject import load_subject
from hneuro.sim.closedloop import ClosedLoop

GAMMAS = (30.0, 100.0, 300.0, 1000.0, 1500.0, 3000.0)
SCALES = (1.0, 4.0)


COLUMNS = ("solver", "hessian", "subject", "form", "gamma", "scale", "min_clearance_m", "collided",
           "solver_failures", "max_consecutive_failures", "slack_steps", "reached_target",
           "solve_time_median_s")


def report(table: Path) -> str:
    """The report of a check's table (``cells.csv``), from the table alone."""
    with table.open() as fh:
        rows = list(csv.DictReader(fh))
    solver, hessian = (rows[0]["solver"], rows[0]["hessian"]) if rows else ("—", "—")
    lines = [f"Solver {solver} (Hessian {hessian}); one swing per cell at the paper's phase. "
             "Generated from cells.csv by experiments/scripts/robust_forms_check.py; do not "
             "edit.", "",
             "| subject | form | γ | disturbance × | clearance [mm] | fallbacks | longest run "
             "| slack steps | reached | solve median [ms] |", "|---" * 10 + "|"]
    broken = []
    for r in rows:
        lines.append(f"| {r['subject']} | {r['form']} | {float(r['gamma']):g} | "
                     f"{float(r['scale']):g} | {1e3 * float(r['min_clearance_m']):+.2f} | "
                     f"{r['solver_failures']} | {r['max_consecutive_failures']} | "
                     f"{r['slack_steps']} | {'yes' if r['reached_target'] == 'True' else 'no'} "
                     f"| {1e3 * float(r['solve_time_median_s']):.1f} |")
        if (r["collided"] == "True" or int(r["solver_failures"]) > 1
                or r["reached_target"] != "True"):
            broken.append(lines[-1])
    lines += ["", f"{len(broken)} of {len(rows)} cells collided, used more than one fallback "
              "or missed the target" + (":" if broken else ".")] + broken
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--solver", choices=SOLVERS, default="rti")
    ap.add_argument("--forms", nargs="+", choices=SAFETY_FORMS,
                    default=["robust-relaxed", "robust-tunable"])
    ap.add_argument("--subjects", nargs="+", default=["example", "small"])
    ap.add_argument("--scenario", default=None,
                    help="scenario file or bundled name (default: the paper's)")
    ap.add_argument("--out", type=Path, required=True,
                    help="folder for cells.csv (the table) and report.md")
    a = ap.parse_args()
    scenario = override(load_scenario(a.scenario), {"controller.solver": a.solver})
    cells = [(s, f, g, x) for s in a.subjects for f in a.forms for g in GAMMAS for x in SCALES]
    loops: dict[str, ClosedLoop] = {}
    a.out.mkdir(parents=True, exist_ok=True)
    table = a.out / "cells.csv"
    with table.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for subj, form, gamma, scale in tqdm(cells, desc=f"forms check ({a.solver})"):
            if subj not in loops:
                loops[subj] = ClosedLoop(load_subject(subject_path(subj)), scenario)
            loops[subj].configure(override(scenario, {
                "controller.safety": form, "controller.gamma_obstacle": gamma,
                "disturbance.scale": scale}))
            s = loops[subj].run(progress=False).summary
            w.writerow([a.solver, scenario.controller.hessian, subj, form, gamma, scale,
                        repr(s["min_clearance_m"]), s["collided"],
                        s["solver_failures"], s["max_consecutive_failures"], s["slack_steps"],
                        s["reached_target"], repr(s["solve_time_s"]["median"])])
    text = report(table)
    print(text)
    (a.out / "report.md").write_text(text)


if __name__ == "__main__":
    main()
