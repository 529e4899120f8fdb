"""Would a controller that knew the plant have avoided the mismatch campaign's collisions?

    .venv/bin/python scripts/mismatch_oracle.py out/mismatch_margin --out OUT.md [--ipopt]

For every trial in which some variant of the campaign in FOLDER collided, the trial is run again
(same subject, obstacle, disturbance, FES delay and sensing) for each collided variant, twice:
as the campaign ran it (the controller on the subject's model, the plant mismatched), and with
an *oracle* controller whose model is the plant itself (the mismatched subject, no mismatch
left; the same FES delay and sensing). A collision the oracle also has is not the model error's
doing: the obstacle, the disturbance and the actuators make it so. ``--ipopt`` adds a third
run: the campaign's controller (the subject's model) solved to convergence by Ipopt with the
exact Hessian instead of RTI, which separates what the model gets wrong from what RTI's one
Gauss-Newton step per control step does not reach. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from hneuro.campaign.spec import load_campaign, sample_trial
from hneuro.control.controller import path_point
from hneuro.io.mismatch import Mismatch, mismatched_subject
from hneuro.io.scenario import load_scenario
from hneuro.io.subject import load_subject
from hneuro.model.obstacle import ObstacleShape
from hneuro.sim.closedloop import ClosedLoop


def _run(loop: ClosedLoop, setting, variant_safety: str, center) -> dict:
    loop.set_obstacle(ObstacleShape.disc(center, setting.radius_m))
    return loop.run(safety=variant_safety, disturbance=setting.disturbance(),
                    progress=False).summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", type=Path, help="a campaign folder (spec.toml, trials.csv)")
    ap.add_argument("--out", type=Path, help="also write the table here")
    ap.add_argument("--ipopt", action="store_true",
                    help="also run the campaign's controller with Ipopt (exact Hessian)")
    a = ap.parse_args()
    spec = load_campaign(json.loads((a.folder / "campaign.json").read_text())["spec"])
    rows = list(csv.DictReader((a.folder / "trials.csv").open()))
    collided = sorted({(int(r["trial"]), r["safety"], r["full_state"] == "true") for r in rows
                       if r["collided"] == "true"})
    scenario = load_scenario(spec.scenario_file)
    runs = ["campaign"] + (["Ipopt"] if a.ipopt else []) + ["oracle"]
    lines = [f"Oracle check of `{a.folder.name}` (scenario `{scenario.file}`): each collided "
             "(trial, form) run as the campaign ran it"
             + (", with Ipopt (exact Hessian) on the same model" if a.ipopt else "")
             + " and with the controller's model set to the plant.", "",
             "| trial | form | " + " | ".join(f"{r}: clearance [mm] | slack steps | reached"
                                              for r in runs) + " |",
             "|---" * (2 + 3 * len(runs)) + "|"]
    # the controllers on the subject's model, built once per subject like a campaign worker's:
    # RTI on the campaign's QP solver (so the first run is the campaign's swing), and Ipopt
    models: dict[tuple, ClosedLoop] = {}

    def model_loop(subject, solver: str) -> ClosedLoop:
        key = (subject.file, solver)
        if key not in models:
            models[key] = (ClosedLoop(subject, scenario, solver="rti", rti_backend="condensed")
                           if solver == "rti" else ClosedLoop(subject, scenario, solver=solver))
        return models[key]

    for trial, safety, full_state in collided:
        setting = sample_trial(spec, trial)
        subject = load_subject(setting.subject_file)
        mismatch = setting.plant_mismatch()
        sensing = setting.sensing(full_state)
        out = []
        model = model_loop(subject, "rti")
        center = path_point(model.reference, setting.along_swing, setting.below_path_m)
        oracle = ClosedLoop(mismatched_subject(subject, mismatch), scenario, solver="rti",
                            rti_backend="condensed", compiled=False)
        loops = [(model, mismatch)] + ([(model_loop(subject, "ipopt"), mismatch)] if a.ipopt
                                       else [])
        for loop, mm in loops + [(oracle, Mismatch())]:
            loop.set_plant(mm, fes_delay_s=setting.fes_delay_s, sensing=sensing)
            s = _run(loop, setting, safety, center)
            out.append(f"{1e3 * s['min_clearance_m']:+.2f} | {s['slack_steps']} | "
                       f"{'yes' if s['reached_target'] else 'no'}")
        lines.append(f"| {trial} | {safety} | " + " | ".join(out) + " |")
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        a.out.write_text(text)


if __name__ == "__main__":
    main()
