"""Issue 30's walking sessions on mismatched people: does the estimator learn the person?

    .venv/bin/python experiments/walk_mismatched/run.py --out experiments/walk_mismatched

Twenty people, the first ``--people`` trials of ``campaigns/adaptive.toml`` (the mismatch
ranges: masses ±20 %, each muscle's strength ±50 %, T_act ×0.5–2, T_f ×0.33–3, T_r ×0.5–2, FES
delay 0–50 ms, the device's noise and delay), each walks the bundled ``fatigue`` session
(``--steps`` swings over a 4 cm disc at mid-swing, 0.6 s rests) with the ``walking`` scenario's
fatigue (fresh ankle muscles, session floor μ₀ = 0.95) and the fatigue ZCBFs on, once per
controller of :data:`CONTROLLERS` (the default: the EKF with its margins). Each
swing's disturbance has its own random phases (seed = the trial's).

Writes ``walk_steps.csv.gz`` (every swing's ``steps.csv`` row under ``person`` and
``controller``), ``walk_summary.json`` (the people's factors, each session's ``session.json``,
the machine) and ``report.md`` = :func:`walk_report` of the two (tests/test_experiments.py
regenerates it). What must hold (issue 30): with the EKF, the true μ_df never below μ₀ and
|μ̂_df − μ_df| ≤ 0.01 from swing 20 on.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "campaigns" / "adaptive.toml"
TABLE_FILE = "walk_steps.csv.gz"
SUMMARY_FILE = "walk_summary.json"
#: (name, scenario overrides) of each controller, on top of the person's trial scenario: the
#: default (the EKF with margins); today's open-loop estimate walked the same people in the
#: campaign's single swings (experiments/adaptive), not here (the machine's time went there)
CONTROLLERS = (("ekf-margins", {"estimator.kind": "ekf", "controller.margin_kappa": 3.0}),)
FROM_SWING = 20  # the estimate must have learnt by then
TOLERANCE = 0.01  # |μ̂_df − μ_df| at a swing's end, from FROM_SWING on


def _person(index: int):
    """(the trial's scenario with the walking session's fatigue, its factors) of person
    ``index`` of the adaptive campaign."""
    from hneuro.campaign.spec import load_campaign, sample_trial, trial_scenario
    from hneuro.io.scenario import load_scenario, override

    spec = load_campaign(SPEC)
    setting = sample_trial(spec, index)
    sc = trial_scenario(spec, spec.variants[0], setting, spec.scenario())
    walking = load_scenario("walking")
    fatigue = {f"fatigue.{k}.{m}": v for k in ("mu_initial", "mu0")
               for m, v in getattr(walking.fatigue, k).items()}
    sc = override(sc, {**fatigue, "controller.fatigue_cbf": True, "controller.solver": "rti"})
    return sc, setting.overrides()


def _walk(args: tuple[int, str, int]) -> tuple[int, str, list[dict], dict, float]:
    """One session: (person, controller, rows, session summary, wall time [s])."""
    index, name, steps = args
    from hneuro.io.scenario import override
    from hneuro.io.session import load_session
    from hneuro.io.subject import load_subject
    from hneuro.sim.walk import Walk

    sc, _ = _person(index)
    sc = override(sc, dict(CONTROLLERS)[name])
    w = Walk(load_subject("example"), sc, load_session("fatigue", steps=steps))
    t0 = time.perf_counter()
    result = w.run(seed=index, progress=False)
    return index, name, result.rows, result.summary.to_dict(), time.perf_counter() - t0


def run(out: Path, people: int, steps: int, workers: int) -> None:
    from hneuro.studies.bench import machine_info, moment

    out.mkdir(parents=True, exist_ok=True)
    start, t0 = moment(), time.perf_counter()
    jobs = [(i, name, steps) for i in range(people) for name, _ in CONTROLLERS]
    results = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for i, name, rows, summary, wall in pool.map(_walk, jobs):
            results.append((i, name, rows, summary))
            print(f"person {i} {name}: {len(rows)} swings, {summary['collisions']} "
                  f"collisions, min μ_df {summary['min_mu']['df']:.4f}, {wall:.0f} s",
                  flush=True)
    header = ["person", "controller", *results[0][2][0].keys()]
    buf = io.StringIO()
    wr = csv.writer(buf, lineterminator="\n")
    wr.writerow(header)
    for i, name, rows, _ in results:
        for r in rows:
            wr.writerow([i, name, *(repr(float(r[k])) for k in header[2:])])
    (out / TABLE_FILE).write_bytes(gzip.compress(buf.getvalue().encode(), mtime=0))
    info = {"settings": {"spec": "campaigns/adaptive.toml", "people": people, "steps": steps,
                         "session": "fatigue", "fatigue": "walking scenario's",
                         "controllers": {n: o for n, o in CONTROLLERS}},
            "people": {str(i): _person(i)[1] for i in range(people)},
            "sessions": {f"{i}/{name}": s for i, name, _, s in results},
            "machine": machine_info() | {"start": start, "end": moment(),
                                         "wall_time_s": round(time.perf_counter() - t0, 1)}}
    (out / SUMMARY_FILE).write_text(json.dumps(info, indent=1) + "\n")
    (out / "report.md").write_text(walk_report(out / TABLE_FILE, out / SUMMARY_FILE))


def walk_report(table_path: str | Path, summary_path: str | Path) -> str:
    """The report from the committed table and summary alone (numpy and the standard library)."""
    rows = list(csv.DictReader(io.StringIO(gzip.decompress(Path(table_path).read_bytes())
                                           .decode())))
    info = json.loads(Path(summary_path).read_text())
    sessions = info["sessions"]
    s0 = next(iter(sessions.values()))
    mu0 = s0["mu0"]["df"]
    names = list(info["settings"]["controllers"])
    people = sorted({int(r["person"]) for r in rows})
    lines = ["# Walking sessions on mismatched people", "",
             f"{len(people)} people of campaigns/adaptive.toml (the mismatch ranges, the "
             f"device's noise and delay), {info['settings']['steps']} swings each of the "
             "`fatigue` session (0.6 s rests), fresh ankle muscles at the start, floor "
             f"μ₀ = {mu0:g}, the fatigue ZCBFs on, RTI. Generated by "
             "experiments/walk_mismatched/run.py from walk_steps.csv.gz and "
             "walk_summary.json.", "",
             "| controller | people with true μ_df < μ₀ | swings with true μ_df < μ₀ | "
             f"max \\|μ̂_df − μ_df\\| from swing {FROM_SWING} | people within "
             f"{TOLERANCE:g} | collisions | reached |",
             "|---|---|---|---|---|---|---|"]
    for name in names:
        mine = [r for r in rows if r["controller"] == name]
        below_people = sum(sessions[f"{i}/{name}"]["min_mu"]["df"] < mu0 for i in people)
        below_swings = sum(float(r["min_mu_df"]) < mu0 for r in mine)
        late = [r for r in mine if int(float(r["step"])) >= FROM_SWING]
        err = {i: max((abs(float(r["mu_hat_df_end"]) - float(r["mu_df_end"]))
                       for r in late if int(r["person"]) == i), default=0.0) for i in people}
        worst = max(err.values())
        within = sum(e <= TOLERANCE for e in err.values())
        col = sum(float(r["collided"]) for r in mine)
        reached = sum(float(r["reached_target"]) for r in mine)
        lines.append(f"| {name} | {below_people}/{len(people)} | {below_swings}/{len(mine)} | "
                     f"{worst:.4f} | {within}/{len(people)} | {col:.0f}/{len(mine)} | "
                     f"{reached:.0f}/{len(mine)} |")
    lines += ["", "The first swing of a session apart from the later ones (collisions, true "
              "μ_df below μ₀ during the swing, reached; and μ̂_df − μ_df at the swing's end, "
              "median and largest: > 0 is an estimate above the truth):", "",
              "| controller | swings | collided | true μ_df < μ₀ | reached | μ̂_df − μ_df median / "
              "max |", "|---|---|---|---|---|---|"]
    for name in names:
        mine = [r for r in rows if r["controller"] == name]
        for label, part in (("first", [r for r in mine if int(float(r["step"])) == 1]),
                            ("later", [r for r in mine if int(float(r["step"])) > 1])):
            err = np.array([float(r["mu_hat_df_end"]) - float(r["mu_df_end"]) for r in part])
            lines.append(
                f"| {name}: {label} | {len(part)} | "
                f"{sum(float(r['collided']) for r in part):.0f} | "
                f"{sum(float(r['min_mu_df']) < mu0 for r in part)} | "
                f"{sum(float(r['reached_target']) for r in part):.0f} | "
                f"{np.median(err):+.4f} / {err.max():+.4f} |")
    lines += ["", "Per person (true min μ_df over the session; max |μ̂_df − μ_df| at swing "
              f"ends from swing {FROM_SWING}):", "",
              "| person | " + " | ".join(f"{n}: min μ_df | {n}: max error" for n in names)
              + " |", "|---|" + "---|---|" * len(names)]
    for i in people:
        cells = []
        for name in names:
            late = [r for r in rows if r["controller"] == name and int(r["person"]) == i
                    and int(float(r["step"])) >= FROM_SWING]
            e = max((abs(float(r["mu_hat_df_end"]) - float(r["mu_df_end"])) for r in late),
                    default=float("nan"))
            cells += [f"{sessions[f'{i}/{name}']['min_mu']['df']:.4f}", f"{e:.4f}"]
        lines.append(f"| {i} | " + " | ".join(cells) + " |")
    m = info["machine"]
    lines += ["", f"Run {m['start']['time_utc']} – {m['end']['time_utc']} "
              f"({m['wall_time_s']} s wall, load {m['start']['loadavg'][0]:g} at the start)."]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--people", type=int, default=20)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--report-only", action="store_true")
    a = ap.parse_args()
    if a.report_only:
        (a.out / "report.md").write_text(walk_report(a.out / TABLE_FILE,
                                                     a.out / SUMMARY_FILE))
        return
    run(a.out, a.people, a.steps, a.workers)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
