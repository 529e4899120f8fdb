"""Issue 13's experiment: a long session of the default subject with and without the fatigue ZCBFs.

    .venv/bin/python experiments/walk/run.py --out out/walk     # also: make walk

Runs the bundled ``fatigue`` session (``--steps`` swings over the paper's obstacle, 0.6 s rests)
on the ``walking`` scenario (fresh ankle muscles, session floor μ₀ = 0.95), RTI, each swing's
disturbance with its own random phases (``--seed``), once without and once with the fatigue
ZCBFs; then the ellipse's cost: ``--ellipse-steps`` swings over a disc against the same swings
over an ellipse of equal area. Writes into ``--out``

- the four session folders ``no_fcbf``, ``fcbf``, ``shape_disc``, ``shape_ellipse`` with their
  figures (:mod:`hneuro.io.sessionfolder`; not committed);
- ``walk_steps.csv.gz``: every session's ``steps.csv`` rows, verbatim, under a first column
  ``session`` (the folder's name) — the raw per-swing table every figure of the report is
  computed from;
- ``walk_summary.json``: the settings, the machine and its load, and each session's
  ``session.json`` (the scalars the per-swing table lacks: the true μ minima over every plant
  sample, wall and simulated time);
- ``report.md`` = :func:`walk_report` of those two files, which runs nothing.

The committed copies are ``experiments/walk/{walk_steps.csv.gz, walk_summary.json, report.md}``;
``--report-only --out experiments/walk`` regenerates the report from them, and
tests/sim/test_walk_report.py checks that the committed report is that regeneration.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

TABLE_FILE = "walk_steps.csv.gz"
SUMMARY_FILE = "walk_summary.json"
REPORT_FILE = "report.md"
#: written by the run phase, read when the table and summary are built (so that rebuilding
#: them from the session folders, ``--from-folders``, keeps the run's own machine and load)
RUN_INFO_FILE = "run_info.json"

#: The sessions, in report order: (folder name = the table's ``session`` value, fatigue ZCBFs).
FATIGUE_SESSIONS = (("no_fcbf", False), ("fcbf", True))
SHAPE_SESSIONS = ("shape_disc", "shape_ellipse")
#: The ellipse cost's obstacles: a disc of radius 4 cm and an ellipse of the same area
#: (0.064 × 0.025 m: ρ² = ab = 0.04²), each centred half its height below mid-swing's path.
DISC = {"shape": "disc", "along_swing": 0.5, "below_path_m": 0.02, "semi_axes_m": (0.04, 0.04)}
ELLIPSE = {"shape": "ellipse", "along_swing": 0.5, "below_path_m": 0.0125,
           "semi_axes_m": (0.064, 0.025), "angle_rad": 0.0}

PER_STEP = ("peak_hip_flexion_deg", "peak_knee_flexion_deg", "peak_hip_torque_Nm",
            "peak_knee_torque_Nm", "mean_a_df", "mean_a_pf", "min_clearance_m")
WINDOW = 10  # swings averaged at the start and at the end of the session
LATE = 20  # the last swings whose peak hip flexion range shows the alternation


# ---------------------------------------------------------------------------------------------
# running (imports the simulator lazily: walk_report needs numpy and the standard library only)

def make_walk(subject, scenario, session, *, fatigue_cbf: bool):
    """The one place a session's :class:`~hneuro.sim.walk.Walk` is built: RTI, the scenario's
    safety form, fatigue ZCBFs on or off (both set as the scenario's keys, the one way a
    setting varies)."""
    from hneuro.io.scenario import override
    from hneuro.sim.walk import Walk

    # latency none: the loop of its committed run (before issue 31 made 10 ms the default)
    sc = override(scenario, {"controller.solver": "rti", "controller.fatigue_cbf": fatigue_cbf,
                             "controller.latency": "none"})
    return Walk(subject, sc, session)


def _run_session(walk, out: Path, seed: int) -> float:
    """Run, save and plot one session into ``out``; returns its wall time [s]."""
    from hneuro.io.sessionfolder import read_session
    from hneuro.viz.session_figures import plot_session

    result = walk.run(seed=seed)
    result.save(out)
    plot_session(read_session(out), out)
    return result.summary.wall_time_s


def run_sessions(out: Path, steps: int | None, ellipse_steps: int, seed: int) -> dict:
    """Run the four sessions into ``out``'s folders and write ``run_info.json`` (settings,
    machine, the load before and after); returns that dict."""
    from hneuro.io.scenario import load_scenario
    from hneuro.io.session import Session, SessionObstacle, load_session
    from hneuro.io.subject import load_subject
    from hneuro.studies.bench import machine_info, moment

    start, t0 = moment(), time.perf_counter()
    subject, scenario = load_subject("example"), load_scenario("walking")
    session = load_session("fatigue", steps=steps)
    for name, fcbf in FATIGUE_SESSIONS:
        wall = _run_session(make_walk(subject, scenario, session, fatigue_cbf=fcbf), out / name,
                            seed)
        print(f"{name}: {wall:.1f} s wall", flush=True)
    for name, ob in zip(SHAPE_SESSIONS, (DISC, ELLIPSE), strict=True):
        sess = Session(steps=ellipse_steps, rest_s=0.6,
                       obstacles=(SessionObstacle(steps=None, **ob),))
        wall = _run_session(make_walk(subject, scenario, sess, fatigue_cbf=False), out / name,
                            seed)
        print(f"{name}: {wall:.1f} s wall", flush=True)
    info = {"settings": {"subject": "example", "scenario": "walking", "session": "fatigue",
                         "steps": session.steps, "ellipse_steps": ellipse_steps, "seed": seed,
                         "disc": DISC, "ellipse": ELLIPSE},
            "machine": machine_info() | {"start": start, "end": moment(),
                                         "wall_time_s": round(time.perf_counter() - t0, 1)}}
    (out / RUN_INFO_FILE).write_text(json.dumps(info, indent=2) + "\n")
    return info


def _sessions() -> tuple[str, ...]:
    return tuple(n for n, _ in FATIGUE_SESSIONS) + SHAPE_SESSIONS


def write_table(out: Path) -> Path:
    """``walk_steps.csv.gz`` from the session folders' ``steps.csv``: their rows as written
    (the folders' own 10-digit values, not reparsed), each led by its session's name. gzip's
    timestamp is 0, so equal tables are equal files."""
    from hneuro.io.sessionfolder import STEPS_FILE

    lines: list[str] = []
    header = None
    for name in _sessions():
        rows = (out / name / STEPS_FILE).read_text().splitlines()
        if header is None:
            header = rows[0]
            lines.append("session," + header)
        elif rows[0] != header:
            raise ValueError(f"{out / name / STEPS_FILE}: columns differ from the first "
                             "session's")
        lines += [f"{name},{r}" for r in rows[1:]]
    path = out / TABLE_FILE
    path.write_bytes(gzip.compress(("\n".join(lines) + "\n").encode(), mtime=0))
    return path


def write_summary(out: Path) -> Path:
    """``walk_summary.json``: ``run_info.json`` and each session's ``session.json``."""
    from hneuro.io.sessionfolder import SESSION_FILE

    info = json.loads((out / RUN_INFO_FILE).read_text())
    info["sessions"] = {n: json.loads((out / n / SESSION_FILE).read_text()) for n in _sessions()}
    path = out / SUMMARY_FILE
    path.write_text(json.dumps(info, indent=2) + "\n")
    return path


# ---------------------------------------------------------------------------------------------
# the report: a pure function of the two committed files

def read_table(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """``walk_steps.csv.gz`` as {session: {column: float array in step order}}."""
    with gzip.open(path, "rt", newline="") as fh:
        reader = csv.reader(io.StringIO(fh.read()))
        header = next(reader)
        rows = list(reader)
    out: dict[str, dict[str, np.ndarray]] = {}
    for name in dict.fromkeys(r[0] for r in rows):  # first-seen order
        data = np.array([[float(v) for v in r[1:]] for r in rows if r[0] == name])
        out[name] = {h: data[:, i] for i, h in enumerate(header[1:])}
    return out


def _early_late(col: np.ndarray) -> tuple[float, float]:
    return float(np.mean(col[:WINDOW])), float(np.mean(col[-WINDOW:]))


def _swings(mask: np.ndarray, steps: np.ndarray) -> str:
    return ", ".join(str(int(k)) for k in steps[mask]) or "none"


def _machine_line(info: dict[str, Any]) -> str:
    m = info["machine"]
    git = m.get("git")
    commit = "no git checkout" if not git else (
        f"hneuro commit `{git['commit'][:12]}`"
        + (" with uncommitted changes to tracked files" if git["dirty"] else ""))
    v = m["versions"]
    load = " / ".join(f"{x:.2f}" for x in m["start"]["loadavg"])
    load_end = " / ".join(f"{x:.2f}" for x in m["end"]["loadavg"])
    return (f"Ran {m['start']['time_utc']} to {m['end']['time_utc']} ({m['wall_time_s']:.0f} s "
            f"for the four sessions) on {m['cpu_model']} "
            f"({m['cpu_count']} CPUs), casadi {v['casadi']}, pinocchio {v['pinocchio']}, "
            f"{commit}; load average (1 / 5 / 15 min) {load} before, {load_end} after. The "
            "sessions run on one core and add ~1 to the load after: a 1-minute load above "
            f"{m['cpu_count'] - 1} before or {m['cpu_count']} after means other processes "
            "competed for the cores, which inflates wall and solve times but not the "
            "closed-loop numbers (RTI has no time limit).")


def walk_report(table_path: str | Path, summary_path: str | Path) -> str:
    """The session experiment's report (markdown, ends in a newline) from the per-swing table
    ``walk_steps.csv.gz`` and ``walk_summary.json`` alone; runs nothing. Per-swing columns are
    those of :data:`hneuro.io.sessionfolder.STEPS` (SI units, flexion in degrees); the report
    shows clearances in mm and solve times in ms."""
    steps = read_table(table_path)
    info = json.loads(Path(summary_path).read_text())
    st, sessions = info["settings"], info["sessions"]
    no, yes = (n for n, _ in FATIGUE_SESSIONS)
    safety = sessions[no]["safety"]
    mu0 = sessions[no]["mu0"]
    lines = [f"# Walking: {st['steps']} swings of the default subject", "",
             f"Generated from `{TABLE_FILE}` and `{SUMMARY_FILE}` by `walk_report` "
             "(experiments/walk/run.py); do not edit (prose goes in notes.md).", "",
             f"Scenario `{st['scenario']}` (μ(t₀) = 1, μ₀ = {mu0['df']:g}), session "
             f"`{st['session']}`, RTI, {safety}, random disturbance phases per swing from seed "
             f"{st['seed']}.", "", _machine_line(info), "",
             "| | without fatigue ZCBFs | with fatigue ZCBFs |", "|---|---|---|"]

    def row(label, f):
        lines.append(f"| {label} | {f(sessions[no], steps[no])} | {f(sessions[yes], steps[yes])} |")

    row("first swing with μ_df < μ₀", lambda s, _: s["first_step_below_mu0"]["df"] or "never")
    row("first swing with μ_pf < μ₀", lambda s, _: s["first_step_below_mu0"]["pf"] or "never")
    row("first swing ending with μ̂_df < μ₀ (estimated)",
        lambda s, t: next((int(k) for k, m in zip(t["step"], t["mu_hat_df_end"], strict=True)
                           if m < mu0["df"]), "never"))
    row("min μ_df (true)", lambda s, _: f"{s['min_mu']['df']:.4f}")
    row("min μ_pf (true)", lambda s, _: f"{s['min_mu']['pf']:.4f}")
    row("μ̂_df at the end (estimated)", lambda s, t: f"{t['mu_hat_df_end'][-1]:.4f}")
    row("μ̂_df − μ_df at the swings' ends: min … max",
        lambda s, t: "{:+.4f} … {:+.4f}".format(*(f(t["mu_hat_df_end"] - t["mu_df_end"])
                                                  for f in (np.min, np.max))))
    row("collisions", lambda s, _: s["collisions"])
    row("reached", lambda s, _: f"{s['reached']}/{s['steps_walked']}")
    row("swings that missed the landing point",
        lambda s, t: _swings(t["reached_target"] == 0, t["step"]))
    row("solver failures, slack steps", lambda s, t: f"{int(t['solver_failures'].sum())}, "
        f"{int(t['slack_steps'].sum())}")
    for c in PER_STEP:
        scale = 1000.0 if c == "min_clearance_m" else 1.0
        unit = c.replace("min_clearance_m", "min clearance [mm]")
        row(f"{unit}: first {WINDOW} → last {WINDOW} swings",
            lambda s, t, c=c, k=scale: "{:.3f} → {:.3f}".format(
                *(k * v for v in _early_late(t[c]))))
    row(f"peak_hip_flexion_deg over the last {LATE} swings: min … max",
        lambda s, t: "{:.1f} … {:.1f}".format(np.min(t["peak_hip_flexion_deg"][-LATE:]),
                                              np.max(t["peak_hip_flexion_deg"][-LATE:])))
    row("simulated / wall time [s]", lambda s, _: f"{s['simulated_time_s']:.1f} / "
        f"{s['wall_time_s']:.1f} ({s['simulated_time_s'] / s['wall_time_s']:.2f}× real time)")
    row("solve median per step [ms]",
        lambda s, t: f"{1e3 * np.median(t['solve_time_median_s']):.1f}")

    disc, ell = st["disc"], st["ellipse"]
    a, b = ell["semi_axes_m"]
    lines += ["", f"Ellipse cost: {st['ellipse_steps']} swings, no fatigue ZCBFs, same seeds; the "
              f"ellipse ({a:g} × {b:g} m) has the disc's area (ρ = {100 * disc['semi_axes_m'][0]:g}"
              " cm).", "",
              "| obstacle | solve median [ms] | p95 of the per-swing medians [ms] | "
              "collisions | min clearance [mm] |", "|---|---|---|---|---|"]
    for name in SHAPE_SESSIONS:
        med = steps[name]["solve_time_median_s"]
        lines.append(f"| {name.removeprefix('shape_')} | {1e3 * np.median(med):.2f} | "
                     f"{1e3 * np.percentile(med, 95):.2f} | {sessions[name]['collisions']} | "
                     f"{1e3 * np.nanmin(steps[name]['min_clearance_m']):+.2f} |")
    return "\n".join(lines) + "\n"


def write_report(out: Path) -> Path:
    path = out / REPORT_FILE
    path.write_text(walk_report(out / TABLE_FILE, out / SUMMARY_FILE))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=None, help="swings (default: the session's)")
    ap.add_argument("--ellipse-steps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("out/walk"))
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--from-folders", action="store_true",
                      help="run nothing: rebuild the table, summary and report from OUT's "
                      "session folders and run_info.json")
    mode.add_argument("--report-only", action="store_true",
                      help=f"run nothing: regenerate OUT/{REPORT_FILE} from OUT/{TABLE_FILE} and "
                      f"OUT/{SUMMARY_FILE}")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    if not (a.report_only or a.from_folders):
        run_sessions(a.out, a.steps, a.ellipse_steps, a.seed)
    if not a.report_only:
        print(f"wrote {write_table(a.out)} and {write_summary(a.out)}")
    report = write_report(a.out)
    print(report.read_text(), end="")
    print(f"wrote {report}")


if __name__ == "__main__":
    main()
