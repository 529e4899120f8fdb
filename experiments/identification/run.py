"""Issue 29's identification-error table: calibrate and identify people of known truth.

    python experiments/identification/run.py --out experiments/identification [--people 100]

The people are the first ``--people`` trials of ``campaigns/identify.toml`` (the mismatch
ranges: masses ±20 %, each muscle's strength ±50 %, T_act ×0.5–2, T_f ×0.33–3, T_r ×0.5–2, FES
delay 0–50 ms, the device's noise and delay): each is calibrated with the bundled protocol
through the device's loop, with the trial's seed, exactly as that campaign's ``identified``
model is, and identified from the recording and the subject file alone. Every estimate is
compared with the person's own value. Writes ``estimates.csv.gz`` (one row per person and
parameter: truth, prior, estimate, standard error, identifiable), ``people.json`` (timings and
the protocol) and ``report.md``; ``report(path)`` regenerates the report from the table
(tests/test_experiments.py does).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "campaigns" / "identify.toml"
TABLE = "estimates.csv.gz"
PEOPLE = "people.json"
COLUMNS = ("trial", "key", "unit", "truth", "prior", "estimate", "std_error", "identifiable")
# What must hold (issue 29): |estimate − truth| within these, relative or absolute [s].
TOLERANCE = {"links.": ("rel", 0.10), "tau_max_Nm": ("rel", 0.10), "T_act_s": ("rel", 0.25),
             "T_f_s": ("rel", 0.25), "T_r_s": ("rel", 0.25), "fes_delay_s": ("abs", 0.010),
             "segments.": ("rel", 0.10), "passive.scale": ("rel", 0.10)}


def tolerance(key: str) -> tuple[str, float] | None:
    for part, tol in TOLERANCE.items():
        if part in key:
            return tol
    return None


def truth_of(person, key: str, fes_delay_s: float) -> float | None:
    """The person's own value of an estimate's key (None: not a number the person has)."""
    parts = key.split(".")
    if key == "fes_delay_s":
        return fes_delay_s
    if parts[0] == "segments" and parts[2] == "inertia_kgm2":  # the body's, about its COM
        from hneuro.identification.rigid import segment_inertia

        return segment_inertia(person, parts[1])
    if parts[0] == "segments":
        return person.segments[parts[1]].mass_kg
    if parts[0] == "links":  # the body segment plus the device's part on it
        return person.segments[parts[1]].mass_kg + person.exoskeleton.mass_of(parts[1])
    if parts[0] == "muscles":
        return float(getattr(person.muscles[parts[1]], parts[2]))
    if parts[0] == "passive":
        return float(getattr(person.passive, parts[1]))
    if parts[0] == "exoskeleton":
        return float(getattr(person.exoskeleton, parts[1]))
    return None


def one_person(index: int) -> tuple[list[dict], dict]:
    from hneuro.campaign.spec import load_campaign, sample_trial, trial_scenario, trial_subject
    from hneuro.identification import identify
    from hneuro.io.errors import ConfigError
    from hneuro.io.mismatch import mismatched_subject
    from hneuro.sim.calibration import calibrate

    spec = load_campaign(SPEC)
    setting = sample_trial(spec, index)
    scenario = trial_scenario(spec, spec.variants[0], setting)
    subject = trial_subject(setting)
    person = mismatched_subject(subject, scenario.mismatch)
    t0 = time.perf_counter()
    recording = calibrate(subject, scenario=scenario, seed=setting.sensing_seed, progress=False)
    t1 = time.perf_counter()
    try:
        ident = identify(subject, recording, progress=False)
    except ConfigError as exc:  # a refusal is a finding: counted in the report
        return [], {"trial": index, "calibrate_s": t1 - t0, "identify_s": None,
                    "duration_s": recording.duration_s, "error": str(exc)}
    t2 = time.perf_counter()
    rows = []
    for e in ident.estimates:
        truth = truth_of(person, e.key, scenario.fes_delay_s)
        if truth is None:
            continue
        rows.append({"trial": index, "key": e.key, "unit": e.unit, "truth": truth,
                     "prior": e.prior, "estimate": e.estimate,
                     "std_error": e.std_error, "identifiable": bool(e.identifiable)})
    return rows, {"trial": index, "calibrate_s": t1 - t0, "identify_s": t2 - t1,
                  "duration_s": recording.duration_s}


def _write_table(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in sorted(rows, key=lambda r: (r["trial"], r["key"])):
        w.writerow({k: (repr(float(r[k])) if isinstance(r[k], float) else
                        ("true" if r[k] is True else "false" if r[k] is False else
                         "" if r[k] is None else r[k])) for k in COLUMNS})
    with open(path, "wb") as fh, gzip.GzipFile(fileobj=fh, mode="wb", mtime=0) as gz:
        gz.write(buf.getvalue().encode())


def read_table(path: Path) -> list[dict]:
    with gzip.open(path, "rt") as fh:
        out = []
        for r in csv.DictReader(fh):
            out.append({"trial": int(r["trial"]), "key": r["key"], "unit": r["unit"],
                        **{k: (float(r[k]) if r[k] != "" else None)
                           for k in ("truth", "prior", "estimate", "std_error")},
                        "identifiable": r["identifiable"] == "true"})
    return out


def _error(r: dict, kind: str) -> float:
    d = r["estimate"] - r["truth"]
    return abs(d) / abs(r["truth"]) if kind == "rel" else abs(d)


def report(path: Path) -> str:
    """report.md from ``estimates.csv.gz`` (and ``people.json`` beside it) alone."""
    path = Path(path)
    rows = read_table(path)
    meta = json.loads((path.parent / PEOPLE).read_text())
    people = sorted({r["trial"] for r in rows})
    keys = list(dict.fromkeys(r["key"] for r in sorted(rows, key=lambda r: r["key"])))
    L = ["# Identification error on people of known truth", "",
         f"{len(people)} people: the first trials of `campaigns/identify.toml` (seed "
         f"{meta['seed']}), each calibrated with the bundled protocol `{meta['protocol']}` "
         f"({meta['protocol_duration_s']:g} s) through the device's loop and identified from "
         "the recording and the subject file alone (`run.py`). Error: |estimate − truth|, "
         "relative for masses, torques, time constants and the passive scale, absolute for "
         "the FES delay. Coverage: the truth within estimate ± 2 standard errors. Only "
         "identifiable estimates count in the error and coverage columns; *kept prior* is how "
         "many people's estimate of it was not identifiable (prior kept).", "",
         "| parameter | tolerance | identified | median error | worst error | within "
         "tolerance | ±2 SE covers | kept prior |", "|---|---|---|---|---|---|---|---|"]
    for key in keys:
        rs = [r for r in rows if r["key"] == key]
        ok = [r for r in rs if r["identifiable"]]
        tol = tolerance(key)
        kind, limit = tol if tol else ("rel", float("nan"))
        errs = np.array([_error(r, kind) for r in ok])
        cover = [abs(r["estimate"] - r["truth"]) <= 2 * r["std_error"] for r in ok
                 if r["std_error"] is not None]

        def fmt(x: float, kind: str = kind) -> str:
            return f"{1e3 * x:.1f} ms" if kind == "abs" else f"{100 * x:.1f} %"

        within = f"{int(np.sum(errs <= limit))} of {len(ok)}" if tol and ok else "—"
        L.append(f"| `{key}` | {fmt(limit) if tol else '—'} | {len(ok)} of {len(rs)} | "
                 f"{fmt(float(np.median(errs))) if ok else '—'} | "
                 f"{fmt(float(errs.max())) if ok else '—'} | {within} | "
                 f"{f'{sum(cover)} of {len(cover)}' if cover else '—'} | "
                 f"{len(rs) - len(ok)} |")
    cal = np.array([p["calibrate_s"] for p in meta["people"]])
    ide = np.array([p["identify_s"] for p in meta["people"] if p["identify_s"] is not None])
    refused = [p for p in meta["people"] if p.get("error")]
    if refused:
        L += ["", f"Identification refused the recording of {len(refused)} of "
              f"{len(meta['people'])} people (those are not in the table above):", ""]
        L += [f"- trial {p['trial']}: {p['error']}" for p in refused]
    L += ["", f"Time per person on this machine ({meta['workers']} worker processes on "
          f"{meta['cpus']} cores): calibrate (simulating the protocol) median "
          f"{np.median(cal):.1f} s, max {cal.max():.1f} s; identify median {np.median(ide):.1f} "
          f"s, max {ide.max():.1f} s.", ""]
    return "\n".join(L)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--people", type=int, default=100)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args(argv)
    from tqdm import tqdm

    from hneuro.campaign.spec import load_campaign
    from hneuro.io.protocol import load_protocol
    from hneuro.solvers.codegen import waiting

    spec = load_campaign(SPEC)
    protocol = load_protocol("default")
    rows, people = [], []
    with waiting(), ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(one_person, i) for i in range(args.people)]
        for f in tqdm(as_completed(futures), total=len(futures), desc="people",
                      disable=not sys.stderr.isatty()):
            r, p = f.result()
            rows += r
            people.append(p)
    args.out.mkdir(parents=True, exist_ok=True)
    _write_table(args.out / TABLE, rows)
    meta = {"seed": spec.seed, "protocol": protocol.name,
            "protocol_duration_s": protocol.duration_s, "workers": args.workers,
            "cpus": os.cpu_count(), "people": sorted(people, key=lambda p: p["trial"])}
    (args.out / PEOPLE).write_text(json.dumps(meta, indent=1) + "\n")
    (args.out / "report.md").write_text(report(args.out / TABLE))
    print(f"wrote {args.out / TABLE}, {args.out / PEOPLE}, {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
