"""Issue 31's tail speed: where the default loop's step time goes, part by part.

    HNEURO_CODEGEN=wait .venv/bin/python experiments/tail_speed/run.py --label after \\
        --out experiments/tail_speed [--swings 5] [--gc on|freeze|off]

One :class:`~hneuro.sim.closedloop.ClosedLoop` of the default scenario (the example subject,
N = 20, RTI on HPIPM, the EKF and its margins κ = 3), ``--swings`` disturbed swings (random
phases, seeds 0, 1, …). Per control step it times, on the wall clock, each part the device
computes: the EKF's correction (``belief``), the bias observer (``observer``), the RTI feedback
(``step``, with its QP: ``qp_solve``), the margins (``adapt``, with the covariance along the
plan: ``propagate``), the EKF's prediction (``advance``) and the next preparation (``prepare``,
with the linearization ``lin`` and the QP's matrices ``qp_prepare``); *total* is the sum of the
six top-level parts. It also counts HPIPM's iterations per step and Python's garbage
collections (generation, duration) during the swings. ``--gc freeze`` runs the swings after
``gc.freeze()``, ``--gc off`` with the collector disabled. Appends one record to
``timings.json`` (``--label``, the machine's load) and rewrites ``report.md`` from it.

Run a before/after pair from two copies of the tree (``PYTHONPATH=<copy>``) alternately, as
the notes say; speed is never asserted in a test.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import time
from pathlib import Path

import numpy as np

TOP = ("belief", "observer", "step", "adapt", "advance", "prepare")
INNER = ("qp_solve", "propagate", "lin", "qp_prepare")


class _Timer:
    """Wraps methods of the loop's objects; a step begins at each ``_belief`` call."""

    def __init__(self):
        self.k = -1
        self.times: dict[str, list[float]] = {p: [] for p in TOP + INNER}
        self.cpu: dict[str, list[float]] = {p: [] for p in TOP + INNER}
        self._saved = []

    def wrap(self, obj, name, part):
        f = getattr(obj, name)
        self._saved.append((obj, name, obj.__dict__.get(name)))

        def timed(*a, **kw):
            if part == "belief":
                self.k += 1
            t0, c0 = time.perf_counter(), time.thread_time()
            out = f(*a, **kw)
            if self.k < 0:  # before the swing's first step (its start, out of the loop)
                return out
            for store, dt in ((self.times, time.perf_counter() - t0),
                              (self.cpu, time.thread_time() - c0)):
                row = store[part]
                row.extend([0.0] * (self.k + 1 - len(row)))
                row[self.k] += dt
            return out
        setattr(obj, name, timed)

    def unwrap(self):
        for obj, name, before in reversed(self._saved):
            if before is None:
                obj.__dict__.pop(name)
            else:
                setattr(obj, name, before)


def run(label: str, swings: int, gc_mode: str) -> dict:
    from threadpoolctl import threadpool_limits

    from hneuro.io.scenario import load_scenario, override
    from hneuro.io.subject import load_subject
    from hneuro.sim.closedloop import ClosedLoop
    from hneuro.solvers.codegen import waiting

    subject = load_subject("example")
    base = override(load_scenario(None), {"controller.horizon": 20, "controller.solver": "rti"})
    with waiting():
        loop = ClosedLoop(subject, base)
    ctl = loop.controller
    load0 = os.getloadavg()
    record = {"label": label, "gc": gc_mode, "swings": [], "start": time.time(),
              "loadavg_start": load0}
    for seed in range(swings):
        loop.configure(override(base, {"disturbance.seed": seed,
                                       "disturbance.random_phase": True}))
        t = _Timer()
        t.wrap(loop, "_belief", "belief")
        t.wrap(loop.observer, "update", "observer")
        t.wrap(ctl, "step", "step")
        t.wrap(loop, "_adapt", "adapt")
        t.wrap(loop.ekf, "advance", "advance")
        t.wrap(ctl, "prepare", "prepare")
        sol = ctl.solver
        t.wrap(sol, "lin", "lin")
        t.wrap(sol.qp, "prepare", "qp_prepare")
        t.wrap(sol.qp, "solve", "qp_solve")
        t.wrap(loop.margins, "propagate", "propagate")
        events: list[tuple[int, float]] = []

        def on_gc(phase, info, events=events):
            if phase == "start":
                on_gc.t0 = time.perf_counter()
            else:
                events.append((info["generation"], time.perf_counter() - on_gc.t0))
        gc.collect()
        if gc_mode == "freeze":
            gc.freeze()
        elif gc_mode == "off":
            gc.disable()
        gc.callbacks.append(on_gc)
        try:
            with threadpool_limits(limits=1, user_api="blas"):
                r = loop.run(progress=False)
        finally:
            gc.callbacks.remove(on_gc)
            gc.enable()
            gc.unfreeze()
            t.unwrap()
        n = len(r.columns["iterations"]) - 1  # control steps (the last row is the end state)
        times = {p: (v + [0.0] * (n + 1 - len(v)))[:n] for p, v in t.times.items()}
        cpu = {p: (v + [0.0] * (n + 1 - len(v)))[:n] for p, v in t.cpu.items()}
        record["swings"].append({"times_s": times, "cpu_s": cpu, "gc": events,
                                 "qp_iterations": [int(x) for x in
                                                   r.columns["iterations"][:n]]})
        print(f"{label} gc={gc_mode} seed {seed}: total median "
              f"{1e3 * np.median(sum(np.array(times[p][1:]) for p in TOP)):.2f} ms", flush=True)
    record["end"], record["loadavg_end"] = time.time(), os.getloadavg()
    return record


def _parts(rec: dict, key: str = "times_s") -> dict[str, np.ndarray]:
    """Each part's per-step times over a record's swings (``key``: ``times_s`` on the wall
    clock, ``cpu_s`` this thread's CPU time), each swing's first step left out (RTI's starting
    SQP iterations, which issue 31 moves out of the loop)."""
    out = {p: np.concatenate([np.array(s[key][p][1:]) for s in rec["swings"]])
           for p in TOP + INNER}
    out["total"] = sum(out[p] for p in TOP)
    return out


def _cell(v: np.ndarray) -> str:
    return f"{1e3 * np.median(v):.2f} / {1e3 * np.percentile(v, 99):.2f} / {1e3 * v.max():.2f}"


def report(path: Path) -> str:
    recs = json.loads(path.read_text())
    cols = ("total", *TOP, *INNER)
    lines = ["# Tail speed: the default loop's step, part by part", "",
             "Generated by experiments/tail_speed/run.py from timings.json (notes.md says what "
             "was run and what it means). The example subject, N = 20, RTI on HPIPM, the EKF "
             "and its margins κ = 3, disturbed swings; per control step, each swing's first "
             "step left out: median / p99 / max [ms]. *total* = belief + observer + step + "
             "adapt + advance + prepare; qp_solve is inside step, propagate inside adapt, lin "
             "and qp_prepare inside prepare. One row per run, in the order run; *load* is the "
             "1-minute load average at its start (2 cores).", ""]
    for key, title in (("times_s", "Wall clock (what a device waits for)"),
                       ("cpu_s", "This thread's CPU time (the work, without the time other "
                                 "processes held the core)")):
        lines += [f"{title}:", ""] + _table(recs, cols, key) + [""]
    return "\n".join(lines)


def _table(recs: list[dict], cols: tuple[str, ...], key: str) -> list[str]:
    lines = ["| run | gc | steps | load | " + " | ".join(cols) + " | HPIPM iterations "
             "(median / p99 / max) | gc collections (max ms) |",
             "|" + "---|" * (len(cols) + 6)]
    for rec in recs:
        if key not in rec["swings"][0]:
            continue
        p = _parts(rec, key)
        it = np.concatenate([np.array(s["qp_iterations"][1:]) for s in rec["swings"]])
        ev = [e for s in rec["swings"] for e in s["gc"]]
        gcs = f"{len(ev)} ({1e3 * max((e[1] for e in ev), default=0.0):.2f})"
        lines.append(f"| {rec['label']} | {rec['gc']} | {len(p['total'])} | "
                     f"{rec['loadavg_start'][0]:.2f} | " + " | ".join(_cell(p[c]) for c in cols)
                     + f" | {np.median(it):g} / {np.percentile(it, 99):g} / {it.max()} | {gcs} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--label", default="run")
    ap.add_argument("--swings", type=int, default=5)
    ap.add_argument("--gc", choices=("on", "freeze", "off"), default="on")
    ap.add_argument("--report-only", action="store_true")
    a = ap.parse_args()
    path = a.out / "timings.json"
    if not a.report_only:
        rec = run(a.label, a.swings, a.gc)
        recs = json.loads(path.read_text()) if path.is_file() else []
        a.out.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(recs + [rec]) + "\n")
    (a.out / "report.md").write_text(report(path))


if __name__ == "__main__":
    main()
