"""Trial 13 of the identify campaign, where the identified model collided: which estimate decides?

    .venv/bin/python experiments/identify_outcomes/trial13.py    # writes trial13.json beside it

The trial's identified subject (the campaign's own calibration and identification) drives the
person again, as the campaign's ``identified`` model does (same obstacle, same scenario), then
with one group of its numbers replaced by the person's: the ankle muscles' peak torques, the
segment masses, the segment lengths. Writes each run's collided flag, minimum clearance [m],
slack steps and solver failures.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from hneuro.campaign import trial as T
from hneuro.campaign.spec import load_campaign, sample_trial
from hneuro.io.mismatch import NO_MISMATCH, mismatched_subject
from hneuro.io.scenario import override
from hneuro.sim.closedloop import ClosedLoop

HERE = Path(__file__).resolve().parent
SPEC = HERE.parent / "identify" / "spec.toml"
TRIAL = 13


def main() -> None:
    spec = load_campaign(SPEC)
    variant = next(v for v in spec.variants if v.model == "identified")
    setting = sample_trial(spec, TRIAL)
    sc = T.trial_scenario(spec, variant, setting)
    nominal = T._closed_loop(setting, sc)
    nominal.configure(sc)
    ident = T._identified(setting, sc, nominal.subject)
    person = mismatched_subject(nominal.subject, sc.mismatch)
    world = override(sc, {"obstacle.center_m": [float(x) for x in nominal.obstacle.center]})
    world = dataclasses.replace(world, mismatch=NO_MISMATCH)

    ankle = {**ident.muscles, **{g: dataclasses.replace(ident.muscles[g],
                                                        tau_max_Nm=person.muscles[g].tau_max_Nm)
                                 for g in ("pf", "df")}}
    masses = {s: dataclasses.replace(v, mass_kg=person.segments[s].mass_kg)
              for s, v in ident.segments.items()}
    lengths = {s: dataclasses.replace(v, length_m=person.segments[s].length_m)
               for s, v in ident.segments.items()}
    models = {"identified": ident,
              "identified, true ankle peak torques": dataclasses.replace(ident, muscles=ankle),
              "identified, true segment masses": dataclasses.replace(ident, segments=masses),
              "identified, true segment lengths": dataclasses.replace(ident, segments=lengths)}
    out = {}
    for name, model in models.items():
        s = ClosedLoop(model, world, plant_subject=person,
                       check_swing=False).run(progress=False).summary
        out[name] = {k: s[k] for k in ("collided", "min_clearance_m", "slack_steps",
                                       "solver_failures")}
        print(name, out[name], flush=True)
    (HERE / "trial13.json").write_text(json.dumps({"trial": TRIAL, "runs": out}, indent=1) + "\n")


if __name__ == "__main__":
    main()
