"""How much of a campaign trial's outcome is the trial's, and how much is rounding's?

    .venv/bin/python experiments/scripts/replicas.py FOLDER [--replicas 8] [--relative 1e-9]
        [--near-mm 0] [--trials 59 97 …] [--variants NAME …] [--workers 2] [--out OUT.md]

For every (trial, variant) of the campaign in FOLDER (its output folder, e.g.
out/mismatch_uncertain after ``make experiments``: campaign.json, trials.csv) that collided or
cleared the disc by less than ``--near-mm`` (or, with ``--trials``, every variant of those trials),
the trial is run again ``--replicas`` times with the obstacle's radius scaled by 1 + i δ (i = 1 …
R, δ = ``--relative``, default 1e-9: 40 pm on a 4 cm disc). That changes the problem by about what
floating-point rounding changes between two machines or two builds of the same code
(``-march=native`` on another CPU, the uncompiled functions instead of the compiled ones), and
nothing a sensor or a model could resolve. A trial whose replicas disagree on "collided" has its
outcome decided at that level, not by the controller's design; its collision probability over the
replicas is what a campaign count estimates. Prints a markdown table (clearance of the campaign's
run, of each replica, and how many of the R + 1 runs collided, the campaign's included).
"""

from __future__ import annotations

import argparse
import csv
import json
from dataclasses import replace
from pathlib import Path

from hneuro.campaign.runner import dask_client
from hneuro.campaign.spec import load_campaign, sample_trial
from hneuro.campaign.trial import run_setting


def _replica(spec, variant, trial: int, i: int, relative: float) -> float:
    setting = sample_trial(spec, trial)
    key = "obstacle.radius_m"
    setting = replace(setting, values={**setting.values,
                                       key: setting.values[key] * (1.0 + i * relative)})
    return float(run_setting(spec, variant, setting)["min_clearance_m"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", type=Path, help="a campaign folder (spec.toml, trials.csv)")
    ap.add_argument("--replicas", type=int, default=8, help="perturbed reruns per run (8)")
    ap.add_argument("--relative", type=float, default=1e-9,
                    help="relative change of the radius per replica (1e-9)")
    ap.add_argument("--near-mm", type=float, default=0.0,
                    help="also runs that cleared by less than this [mm] (0: collided only)")
    ap.add_argument("--trials", type=int, nargs="+", help="these trials, every variant")
    ap.add_argument("--variants", nargs="+", help="only these variants")
    ap.add_argument("--workers", type=int, default=None, help="dask workers (CPU count)")
    ap.add_argument("--out", type=Path, help="also write the table here")
    a = ap.parse_args()
    meta = json.loads((a.folder / "campaign.json").read_text())
    spec = load_campaign(meta["spec"])
    variants = {v.name: v for v in spec.variants}
    rows = list(csv.DictReader((a.folder / "trials.csv").open()))
    runs = sorted((int(r["trial"]), r["variant"], 1e3 * float(r["min_clearance_m"]))
                  for r in rows if r["status"] == "ok"
                  and (int(r["trial"]) in a.trials if a.trials
                       else 1e3 * float(r["min_clearance_m"]) < a.near_mm)
                  and (not a.variants or r["variant"] in a.variants))
    if not runs:
        raise SystemExit("no run matches")
    R = a.replicas
    with dask_client(a.workers) as client:
        futures = {(t, name, i): client.submit(_replica, spec, variants[name], t, i, a.relative,
                                               pure=False)
                   for t, name, _ in runs for i in range(1, R + 1)}
        lines = [f"Replicas of `{a.folder.name}` (spec `{meta['spec']}`): each run again "
                 f"{R} times with the obstacle radius × (1 + i·{a.relative:g}), i = 1…{R}.", "",
                 "| trial | variant | campaign [mm] | replicas [mm] | collided |",
                 "|---|---|---|---|---|"]
        print("\n".join(lines), flush=True)
        for t, name, camp in runs:
            got = [1e3 * futures[t, name, i].result() for i in range(1, R + 1)]
            hit = sum(c < 0 for c in got) + (camp < 0)
            lines.append(f"| {t} | {name} | {camp:+.2f} | "
                         + " ".join(f"{c:+.2f}" for c in got) + f" | {hit}/{R + 1} |")
            print(lines[-1], flush=True)
    if a.out:
        a.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
