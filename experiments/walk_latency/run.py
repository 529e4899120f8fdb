"""Issue 31's walking session with the device's own latency: 100 swings, ``latency = "measured"``.

    .venv/bin/python experiments/walk_latency/run.py --out experiments/walk_latency

The default subject walks the bundled ``fatigue`` session (``--steps`` swings over a 4 cm disc at
mid-swing, 0.6 s rests) in the default scenario — the device's loop: noisy, late joint
measurements, the EKF and its margins, RTI on HPIPM at N = 20 — with the walking scenario's
fatigue (fresh ankle muscles, session floor μ₀ = 0.95) and ``[controller] latency =
"measured"``: each command reaches the plant after the time the controller took to compute it
(the filter's update and the solver's feedback), and a step whose command comes after its 20 ms
period is a deadline miss (the plant gets the last plan's next input). The first plan of each
swing is prepared in the rest before it (its time is ``start_time_s``, not a step's).

Writes ``steps.csv.gz`` (every control step of every swing: swing, step, measured latency,
whole work of the period, the latency the plant felt, deadline miss, the solver's preparation
and feedback), ``timings.json`` (per swing: collided, clearance, reached, start time; the
settings and the machine) and ``report.md`` = :func:`report` of the two (tests/test_experiments.py
regenerates it). What must hold (issue 31): 0 deadline misses in the session. Wall-clock times:
run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import json
import time
from pathlib import Path

import numpy as np

TABLE_FILE = "steps.csv.gz"
SUMMARY_FILE = "timings.json"
COLUMNS = ("latency_s", "cycle_s", "applied_latency_s", "deadline_miss", "preparation_time_s",
           "feedback_time_s")
SETTINGS = {"controller.latency": "measured", "controller.fatigue_cbf": True}


def run(out: Path, steps: int, seed: int) -> None:
    from hneuro.io.scenario import Scenario, load_scenario, override
    from hneuro.io.session import load_session
    from hneuro.io.subject import load_subject
    from hneuro.sim.walk import Walk
    from hneuro.studies.bench import machine_info, moment

    walking = load_scenario("walking")
    fatigue = {f"fatigue.{k}.{m}": v for k in ("mu_initial", "mu0")
               for m, v in getattr(walking.fatigue, k).items()}
    sc = override(Scenario(), {**fatigue, **SETTINGS})
    w = Walk(load_subject("example"), sc, load_session("fatigue", steps=steps))
    out.mkdir(parents=True, exist_ok=True)
    start, t0 = moment(), time.perf_counter()
    result = w.run(seed=seed, progress=True)
    wall = time.perf_counter() - t0
    buf = io.StringIO()
    wr = csv.writer(buf, lineterminator="\n")
    wr.writerow(["swing", "step", *COLUMNS])
    swings = []
    for i, r in enumerate(result.runs, start=1):
        n = len(r["t"]) - 1  # the last row is the state after the last step
        for k in range(n):
            wr.writerow([i, k, *(repr(float(r[c][k])) for c in COLUMNS)])
        s = r.summary
        swings.append({"swing": i, "collided": s["collided"],
                       "min_clearance_m": s["min_clearance_m"],
                       "reached_target": s["reached_target"], "n_steps": s["n_steps"],
                       "start_time_s": s["start_time_s"],
                       "deadline_misses": s["deadline_misses"]})
    (out / TABLE_FILE).write_bytes(gzip.compress(buf.getvalue().encode(), mtime=0))
    info = {"settings": {"subject": "example", "scenario": "default", "session": "fatigue",
                         "steps": steps, "seed": seed, "fatigue": "walking scenario's",
                         "overrides": SETTINGS},
            "swings": swings,
            "machine": machine_info() | {"start": start, "end": moment(),
                                         "wall_time_s": round(wall, 1)}}
    (out / SUMMARY_FILE).write_text(json.dumps(info, indent=1) + "\n")
    (out / "report.md").write_text(report(out / SUMMARY_FILE))


def _ms(x: np.ndarray) -> str:
    return (f"{1e3 * np.median(x):.2f} | {1e3 * np.percentile(x, 99):.2f} | "
            f"{1e3 * np.max(x):.2f}")


def report(summary_path: str | Path) -> str:
    """The report from the committed tables alone (numpy and the standard library)."""
    summary_path = Path(summary_path)
    table = summary_path.parent / TABLE_FILE
    rows = list(csv.DictReader(io.StringIO(gzip.decompress(table.read_bytes()).decode())))
    info = json.loads(summary_path.read_text())
    col = {c: np.array([float(r[c]) for r in rows]) for c in COLUMNS}
    first = np.array([int(r["step"]) == 0 for r in rows])
    swings = info["swings"]
    st = info["settings"]
    misses = int(col["deadline_miss"].sum())
    lines = ["# A walking session with the device's own latency", "",
             f"The default subject, {st['steps']} swings of the `{st['session']}` session in the "
             "default scenario (the device's loop: noisy, late measurements, the EKF and its "
             "margins, RTI on HPIPM, N = 20, Δt = 20 ms), the walking scenario's fatigue, "
             "`controller.latency = \"measured\"`: each command reaches the plant after the "
             "time the controller took to compute it. Generated by "
             "experiments/walk_latency/run.py from steps.csv.gz and timings.json.", "",
             f"Control steps: {len(rows)}; deadline misses (a command after its 20 ms "
             f"period): **{misses}**; swings with a miss: "
             f"{sum(s['deadline_misses'] > 0 for s in swings)}/{len(swings)}.", "",
             "| per step [ms] | median | p99 | max |", "|---|---|---|---|",
             f"| latency (measurement → command) | {_ms(col['latency_s'])} |",
             f"| latency, first steps of the swings | {_ms(col['latency_s'][first])} |",
             f"| latency, later steps | {_ms(col['latency_s'][~first])} |",
             f"| the latency the plant felt | {_ms(col['applied_latency_s'])} |",
             f"| whole work of the period | {_ms(col['cycle_s'])} |",
             f"| solver feedback | {_ms(col['feedback_time_s'])} |",
             f"| solver preparation | {_ms(col['preparation_time_s'])} |",
             f"| first plan, before toe-off (per swing) | "
             f"{_ms(np.array([s['start_time_s'] for s in swings]))} |", "",
             f"Collisions {sum(s['collided'] for s in swings)}/{len(swings)}, reached "
             f"{sum(s['reached_target'] for s in swings)}/{len(swings)}, smallest clearance "
             f"{1e3 * min(s['min_clearance_m'] for s in swings):.1f} mm."]
    m = info["machine"]
    lines += ["", f"Run {m['start']['time_utc']} – {m['end']['time_utc']} "
              f"({m['wall_time_s']} s wall, load {m['start']['loadavg'][0]:g} at the start, "
              f"{m['end']['loadavg'][0]:g} at the end)."]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--report-only", action="store_true")
    a = ap.parse_args()
    if a.report_only:
        (a.out / "report.md").write_text(report(a.out / SUMMARY_FILE))
        return
    run(a.out, a.steps, a.seed)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
