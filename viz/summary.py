"""The one-screen summary a clinician reads after a swing or a walking session (plain text).

:func:`run_summary_text` reads a run folder's ``summary.json`` (as a dict), and
:func:`session_summary_text` a session folder's ``session.json`` with, when given, its
``steps.csv`` columns. Each says, in at most :data:`MAX_LINES` lines: the obstacle cleared by
how much or collided by how much [mm]; the landing point reached, or missed by how much [mm]
and why; the fatigue left in each ankle muscle [% of fresh capacity] against its floor; the
solver's failures and median solve time [ms]. Actuators, safety forms and solvers are named in
words (:data:`~hneuro.io.names.CLINICAL_LABELS`). Old folders lacking a key get a shorter line,
never an error.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hneuro.io.names import ANKLE_MUSCLES, clinical_label
from hneuro.viz.plots import MM, PERCENT, REACH_TOLERANCE_M
from hneuro.viz.rundata import controller_words

MAX_LINES = 15
MS = 1000.0  # s -> ms for solve times


def _number(value: Any) -> float | None:
    """A finite float, or None for a missing, null or non-finite entry."""
    if value is None or isinstance(value, bool):
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _swings(steps: Sequence[int]) -> str:
    """"swing 4" or "swings 4, 7, 9" (the first five, then "…")."""
    k = [str(int(s)) for s in steps]
    more = ", …" if len(k) > 5 else ""
    return f"swing{'s' if len(k) > 1 else ''} {', '.join(k[:5])}{more}"


def _who(summary: Mapping[str, Any]) -> str:
    subject = summary.get("subject", "?")
    plant = summary.get("plant_subject")
    on = "" if plant in (None, subject) else f", simulated on {plant}'s leg"
    words = controller_words(dict(summary))
    return f"{subject}{on}" + (f"; controller: {words}" if words else "")


def _fatigue_lines(lowest: Mapping[str, Any], floors: Mapping[str, Any], when: str,
                   below_from: Mapping[str, Any] | None = None,
                   end: Mapping[str, float] | None = None) -> list[str]:
    """A heading and one line per ankle muscle: its lowest μ as % of fresh capacity against
    its floor."""
    lines = [f"Fatigue left, lowest {when} (% of fresh capacity; the controller's floor μ₀):"]
    width = max(len(clinical_label(m)) for m in ANKLE_MUSCLES) + 1
    for m in ANKLE_MUSCLES:
        mu, floor = _number(lowest.get(m)), _number(floors.get(m))
        name = f"{clinical_label(m)}:".ljust(width)
        if mu is None:
            lines.append(f"  {name} not recorded")
            continue
        text = f"  {name} {mu * PERCENT:5.1f} %"
        if end is not None and m in end:
            text += f", {end[m] * PERCENT:.1f} % at the end"
        if floor is not None:
            gap = (mu - floor) * PERCENT
            text += f" (floor {floor * PERCENT:.1f} %): "
            if gap >= 0.0:
                text += f"{gap:.1f} points above it"
            else:
                text += f"BELOW it by {-gap:.1f} points"
                first = None if below_from is None else below_from.get(m)
                if first is not None:
                    text += f", from swing {int(first)} on"
        lines.append(text)
    return lines


def _stats_ms(stats: Any) -> str:
    if not isinstance(stats, Mapping):
        return "solve time not recorded"
    median, p95 = _number(stats.get("median")), _number(stats.get("p95"))
    if median is None:
        return "no solve times (no control step)"
    text = f"median solve time {median * MS:.1f} ms"
    return text + (f" (95th percentile {p95 * MS:.1f} ms)" if p95 is not None else "")


# ------------------------------------------------------------------------------ one swing
def obstacle_line(summary: Mapping[str, Any]) -> str:
    """"Obstacle: cleared by 0.7 mm …", "Obstacle: COLLIDED …", or "none in this swing"."""
    if summary.get("obstacle") is None and "obstacle" in summary:
        return "Obstacle: none in this swing."
    c = _number(summary.get("min_clearance_m"))
    if summary.get("collided") or (c is not None and c < 0.0):
        depth = "" if c is None else f": the toe went {-c * MM:.1f} mm into it"
        return f"Obstacle: COLLIDED{depth}."
    if c is None:
        return "Obstacle: clearance not recorded."
    return f"Obstacle: cleared by {c * MM:.1f} mm at the toe's closest point."


def landing_line(summary: Mapping[str, Any]) -> str:
    """Whether the toe reached its landing point, by how much it missed and why."""
    err = _number(summary.get("final_error_m"))
    within = f"within {REACH_TOLERANCE_M * MM:.0f} mm"
    by = "" if err is None else f" by {err * MM:.1f} mm"
    if summary.get("reached_target"):
        at = "" if err is None else f", the toe {err * MM:.1f} mm from it at the end"
        return f"Landing point: reached{at} ({within} counts)."
    if summary.get("status", "ok") != "ok":
        return f"Landing point: MISSED{by}: the simulation stopped early (see Status)."
    t = _number(summary.get("simulated_time_s"))
    # the loop ends a swing on reaching, on divergence or at its time limit: nothing else
    when = "" if t is None else f", {t:.2f} s"
    return (f"Landing point: MISSED{by}: the swing ran out of time (its limit{when}) before "
            f"the toe came {within} of it.")


def run_summary_text(summary: Mapping[str, Any], folder: str | Path | None = None) -> str:
    """The summary of one swing (``summary.json`` as a dict) in ≤ :data:`MAX_LINES` lines;
    ``folder``: the run folder, named on the last line."""
    lines = [f"Swing of {_who(summary)}"]
    if summary.get("status", "ok") != "ok":
        lines.append(f"Status: STOPPED, {summary.get('status')}: {summary.get('error')}")
    lines += [obstacle_line(summary), landing_line(summary)]
    lines += _fatigue_lines(summary.get("min_mu") or {}, summary.get("mu0") or {},
                            "during the swing")
    fails, steps = summary.get("solver_failures"), summary.get("n_steps")
    solver = "Solver: " + ("failures not recorded" if fails is None else
                           f"{fails} failure{'s' if fails != 1 else ''}")
    if steps is not None:
        solver += f" in {steps} control steps"
    solver += f"; {_stats_ms(summary.get('solve_time_s'))}."
    lines.append(solver)
    extra = []
    if (summary.get("max_consecutive_failures") or 0) > 1:
        extra.append(f"at most {summary['max_consecutive_failures']} failures in a row")
    if summary.get("slack_steps"):
        extra.append(f"safety constraints relaxed (slack) at {summary['slack_steps']} steps")
    if extra:
        lines.append("        " + "; ".join(extra) + ".")
    lines += _timing_lines(summary)
    return _closing(lines, summary, folder, "{:.2f} s of swing")


def _timing_lines(summary: Mapping[str, Any]) -> list[str]:
    """The device's timing, two lines (none in folders written before it was recorded)."""
    lat, mode = summary.get("latency_s"), summary.get("latency_mode")
    if not lat or mode is None:
        return []
    felt = {"none": "applied at once (latency none)",
            "measured": "applied when computed (latency measured)"}.get(mode)
    if felt is None:
        applied = _number((summary.get("applied_latency_s") or {}).get("max"))
        felt = (f"applied {1e3 * applied:g} ms into the period" if applied is not None
                else "applied after a fixed latency")
    misses = summary.get("deadline_misses") or 0
    second = f"        {felt}; {misses} deadline miss{'es' if misses != 1 else ''}"
    start = _number(summary.get("start_time_s"))
    if start:
        second += f"; first plan {1e3 * start:.0f} ms before toe-off"
    return [f"Timing: measurement to command {1e3 * lat['p50']:.1f} ms median, "
            f"{1e3 * lat['p99']:.1f} ms p99, {1e3 * lat['max']:.1f} ms max;", second + "."]


def _closing(lines: list[str], summary: Mapping[str, Any], folder: str | Path | None,
             simulated: str) -> str:
    """The summary's last lines (simulated against computer time, the folder), all capped at
    MAX_LINES."""
    sim, wall = _number(summary.get("simulated_time_s")), _number(summary.get("wall_time_s"))
    if sim is not None:
        lines.append("Simulated " + simulated.format(sim) +
                     (f" in {wall:.1f} s of computer time." if wall is not None else "."))
    if folder is not None:
        lines.append(f"Folder: {folder} (figures and report.html)")
    return "\n".join(lines[:MAX_LINES])


# ------------------------------------------------------------------------- a walking session
def _column(steps: Mapping[str, Any] | None, name: str) -> np.ndarray | None:
    if steps is None or name not in steps:
        return None
    return np.asarray(steps[name], float)


def session_summary_text(summary: Mapping[str, Any], steps: Mapping[str, Any] | None = None,
                         folder: str | Path | None = None) -> str:
    """The summary of a walking session (``session.json`` as a dict) in ≤ :data:`MAX_LINES`
    lines; ``steps``: its ``steps.csv`` columns (name → values), for the clearances, misses and
    solve times of each swing; ``folder``: the session folder, named on the last line."""
    n, walked = summary.get("steps", "?"), summary.get("steps_walked", "?")
    rest = _number(summary.get("rest_s"))
    head = f"Walking session of {_who(summary)}"
    lines = [head, f"Swings: {walked} of {n} walked" +
             (f", {rest:.1f} s of rest between two." if rest is not None else ".")]
    if walked != n:
        lines.append(f"Status: STOPPED after swing {walked}: its simulation diverged (see its "
                     "run folder's summary).")
    step = _column(steps, "step")
    clearance = _column(steps, "min_clearance_m")
    collided = _column(steps, "collided")
    if step is not None and clearance is not None and collided is not None:
        hit = step[collided > 0.5]
        has = np.isfinite(clearance)
        none = int((~has).sum())
        free = "" if has.all() else f" ({none} swing{'s' if none > 1 else ''} had none)"
        if not has.any():
            lines.append("Obstacle: none in any swing.")
        elif hit.size:
            i = int(np.nanargmin(clearance))
            lines.append(f"Obstacle: COLLIDED in {hit.size} of {int(has.sum())} swings "
                         f"({_swings(hit)}); deepest {-clearance[i] * MM:.1f} mm into it "
                         f"(swing {int(step[i])}){free}.")
        else:
            i = int(np.nanargmin(clearance))
            lines.append(f"Obstacle: cleared in all {int(has.sum())} swings with one; closest "
                         f"{clearance[i] * MM:.1f} mm (swing {int(step[i])}){free}.")
    elif "collisions" in summary:
        lines.append(f"Obstacle: {summary['collisions']} of {walked} swings collided.")
    reached = _column(steps, "reached_target")
    error = _column(steps, "final_error_m")
    if step is not None and reached is not None and error is not None:
        missed = reached < 0.5
        if not missed.any():
            lines.append(f"Landing point: reached in all {step.size} swings (within "
                         f"{REACH_TOLERANCE_M * MM:.0f} mm).")
        else:
            i = int(np.argmax(np.where(missed, error, -np.inf)))
            lines.append(f"Landing point: MISSED in {int(missed.sum())} of {step.size} swings "
                         f"({_swings(step[missed])}), worst by {error[i] * MM:.1f} mm (swing "
                         f"{int(step[i])}): out of time before the toe came within "
                         f"{REACH_TOLERANCE_M * MM:.0f} mm.")
    elif "reached" in summary:
        lines.append(f"Landing point: reached in {summary['reached']} of {walked} swings.")
    end = None
    if steps is not None and all(f"mu_{m}_end" in steps for m in ANKLE_MUSCLES):
        last = {m: _column(steps, f"mu_{m}_end") for m in ANKLE_MUSCLES}
        end = {m: float(v[-1]) for m, v in last.items() if v is not None and v.size}
    lines += _fatigue_lines(summary.get("min_mu") or {}, summary.get("mu0") or {},
                            "over the session", summary.get("first_step_below_mu0") or {},
                            end)
    fails, solve = _column(steps, "solver_failures"), _column(steps, "solve_time_median_s")
    if fails is not None and solve is not None and solve.size:
        worst = ""
        if fails.any() and step is not None:
            worst = f", most in swing {int(step[np.argmax(fails)])}"
        finite = solve[np.isfinite(solve)]
        median = (f"median solve time {float(np.median(finite)) * MS:.1f} ms (median of the "
                  "swings' medians)" if finite.size else "no solve times")
        lines.append(f"Solver: {int(fails.sum())} failures in all swings{worst}; {median}.")
    return _closing(lines, summary, folder, "{:.1f} s (swings and rests)")
