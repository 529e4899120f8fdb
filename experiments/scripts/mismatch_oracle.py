"""Would a controller that knew the plant have avoided the mismatch campaign's collisions?

    .venv/bin/python experiments/scripts/mismatch_oracle.py out/mismatch_margin --out OUT.md
        [--ipopt] [--knows length strength ...]

For every trial in which some variant of the campaign in FOLDER collided, the trial is run again
(same subject, obstacle, disturbance, FES delay and sensing) for each collided variant, twice:
as the campaign ran it (the controller on the subject's model, the plant mismatched), and with
an *oracle* controller whose model is the plant itself (the mismatched subject, no mismatch
left; the same FES delay and sensing). A collision the oracle also has is not the model error's
doing: the obstacle, the disturbance and the actuators make it so. ``--ipopt`` adds a third
run: the campaign's controller (the subject's model) solved to convergence by Ipopt with the
exact Hessian instead of RTI, which separates what the model gets wrong from what RTI's one
Gauss-Newton step per control step does not reach. ``--knows GROUP …`` adds one run per group
of factors (:data:`GROUPS`): the controller's model is the subject with that group's factors of
the trial applied (it knows, say, the person's segment lengths), the plant the rest of the
mismatch on top — which knowledge alone would have avoided the collision. Prints a markdown
table. FOLDER is a campaign's output folder, e.g. ``out/mismatch_margin`` after ``make
experiments`` (``hneuro campaign experiments/mismatch_margin/spec.toml --out
out/mismatch_margin``); the notes of earlier runs are ``experiments/mismatch_oracle/``,
``experiments/mismatch_oracle_ipopt/`` and ``experiments/mismatch_knows/``.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from hneuro.campaign.spec import load_campaign, sample_trial, trial_scenario, trial_subject
from hneuro.io.errors import ConfigError
from hneuro.io.mismatch import MISMATCH_KEYS, Mismatch, mismatched_subject
from hneuro.io.scenario import load_scenario, override
from hneuro.sim.closedloop import ClosedLoop, structure_key


def _keys(*names: str) -> tuple[str, ...]:
    return tuple(k for k in MISMATCH_KEYS if k.rsplit(".", 1)[-1] in names)


#: What ``--knows`` can give the controller: groups of :meth:`Mismatch.flat` keys.
GROUPS = {
    "length": _keys("length_scale"), "mass": _keys("mass_scale"),
    "inertia": _keys("inertia_scale"), "passive": _keys("passive_scale"),
    "motor": _keys("motor_scale"), "strength": _keys("tau_max_scale"),
    "muscle_time": _keys("T_f_scale", "T_r_scale", "T_act_scale"),
}


def _plant(scenario, mismatch: Mismatch):
    """``scenario`` with the plant's factors set to ``mismatch`` (all of them)."""
    return override(scenario, {f"mismatch.{k}": v for k, v in mismatch.flat().items()})


def _knowing(subject, known: Mismatch, scenario) -> ClosedLoop | str:
    """A controller whose model is ``subject`` times ``known`` (the oracle: the whole
    mismatch), built for this trial only — or why it cannot be: a leg too weak for the
    scenario's swing fails its reference check, and the campaign's controller never met it."""
    try:
        return ClosedLoop(mismatched_subject(subject, known, name="known"), scenario,
                          compiled=False)
    except ConfigError as e:
        return f"— ({e.problem.split(' — ')[0]})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", type=Path, help="a campaign folder (spec.toml, trials.csv)")
    ap.add_argument("--out", type=Path, help="also write the table here")
    ap.add_argument("--ipopt", action="store_true",
                    help="also run the campaign's controller with Ipopt (exact Hessian)")
    ap.add_argument("--knows", nargs="+", choices=sorted(GROUPS), default=[],
                    help="also run a controller whose model knows these factors (one run each)")
    a = ap.parse_args()
    spec = load_campaign(json.loads((a.folder / "campaign.json").read_text())["spec"])
    rows = list(csv.DictReader((a.folder / "trials.csv").open()))
    variants = {v.name: v for v in spec.variants}
    collided = sorted({(int(r["trial"]), r["variant"]) for r in rows if r["collided"] == "true"})
    scenario = load_scenario(spec.scenario_file)
    runs = (["campaign"] + (["Ipopt"] if a.ipopt else []) + [f"knows {g}" for g in a.knows]
            + ["oracle"])
    lines = [f"Oracle check of `{a.folder.name}` (scenario `{scenario.file}`): each collided "
             "(trial, variant) run as the campaign ran it"
             + (", with Ipopt (exact Hessian) on the same model" if a.ipopt else "")
             + "".join(f", with a model that knows the {g} factors" for g in a.knows)
             + " and with the controller's model set to the plant.", "",
             "| trial | variant | " + " | ".join(f"{r}: clearance [mm] | slack steps | reached"
                                              for r in runs) + " |",
             "|---" * (2 + 3 * len(runs)) + "|"]
    # the controllers on the subject's model, built once per subject and structure like a
    # campaign worker's
    models: dict[tuple, ClosedLoop] = {}

    def model_loop(subject, sc) -> ClosedLoop:
        key = (subject.file, structure_key(sc))
        if key not in models:
            models[key] = ClosedLoop(subject, sc)
        return models[key]

    for trial, name in collided:
        variant = variants[name]
        setting = sample_trial(spec, trial)
        subject = trial_subject(setting)
        sc = trial_scenario(spec, variant, setting)
        mismatch = sc.mismatch
        loops = [(model_loop(subject, sc), sc)]
        if a.ipopt:
            ipopt = override(sc, {"controller.solver": "ipopt"})
            loops.append((model_loop(subject, ipopt), ipopt))
        for g in a.knows:
            known, rest = mismatch.split(GROUPS[g])
            loops.append((_knowing(subject, known, sc), _plant(sc, rest)))
        oracle = _plant(sc, Mismatch())
        loops.append((_knowing(subject, mismatch, oracle), oracle))
        out = []
        for loop, plant_sc in loops:
            if isinstance(loop, str):
                out.append(f"{loop} | | ")
                continue
            loop.configure(plant_sc)
            s = loop.run(progress=False).summary
            out.append(f"{1e3 * s['min_clearance_m']:+.2f} | {s['slack_steps']} | "
                       f"{'yes' if s['reached_target'] else 'no'}")
        lines.append(f"| {trial} | {name} | " + " | ".join(out) + " |")
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        a.out.write_text(text)


if __name__ == "__main__":
    main()
