"""Issue 30's tables from the committed campaign tables: safety, fatigue, reach, coverage, speed.

    .venv/bin/python experiments/adaptive_outcomes/compare.py    # writes report.md beside it

Reads only committed tables: ``experiments/adaptive/trials.csv.gz`` (campaigns/adaptive.toml:
3000 people, today's best against the EKF with margins), ``experiments/adaptive_ablation``
(300 of them: the estimator alone, margins from a fixed prior, both, the oracle),
``experiments/adaptive_kappa`` (60: κ = 1, 2, 3) and ``experiments/adaptive_corners`` (the 16
corner people). A table not committed yet is said to be missing, not guessed.

*Fatigue missed* is issue 29's and 30's count: the true μ of pf or df fell below μ₀ while the
controller's estimate did not; *deeper than 0.2 pp* counts those whose true μ went more than 0.2
percentage points of fresh capacity below μ₀. *Coverage* is, per quantity, the fraction of
control steps whose ±2σ band held the truth, pooled over the trials (each trial's steps weigh
as many as it has: a trial's coverage × its steps).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
EXPERIMENTS = HERE.parent
TABLES = {"adaptive": "campaigns/adaptive.toml (the must-hold campaign)",
          "adaptive_ablation": "the ablation, 300 people",
          "adaptive_kappa": "choosing κ, 60 people",
          "adaptive_corners": "the corner people"}
ANKLE = ("pf", "df")
QUANTITIES = ("mu_pf", "mu_df", "tau_max_kf", "tau_max_ke", "tau_max_pf", "tau_max_df", "mass",
              "passive", "T_f_pf", "T_f_df", "T_r_pf", "T_r_df")
DEEP_PP = 0.2


def _rows(name: str) -> list[dict] | None:
    from hneuro.campaign.table import read_trials

    path = EXPERIMENTS / name / "trials.csv.gz"
    return read_trials(path) if path.is_file() else None


def _by_variant(rows: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for r in rows:
        if r["status"] == "ok":
            out.setdefault(r["variant"], []).append(r)
    return out


def _missed(r: dict) -> tuple[bool, bool, float]:
    """(true μ below μ₀, … with the estimate not, depth [pp]) over pf and df."""
    below = missed = False
    depth = 0.0
    for m in ANKLE:
        if r[f"min_mu_{m}"] < r[f"mu0_{m}"]:
            below = True
            depth = max(depth, 100.0 * (r[f"mu0_{m}"] - r[f"min_mu_{m}"]))
            missed |= not r[f"min_mu_estimated_{m}"] < r[f"mu0_{m}"]
    return below, missed, depth


def _outcomes(groups: dict[str, list[dict]], oracle: str | None) -> list[str]:
    from hneuro.campaign.statistics import Rate

    lines = ["| variant | people | collided [95 % interval] | worst clearance [mm] | reached | "
             "reached − oracle [pp] | true μ < μ₀ | missed (μ̂ not) | missed deeper than "
             f"{DEEP_PP:g} pp |", "|---|---|---|---|---|---|---|---|---|"]
    ref = None
    if oracle is not None:
        o = groups[oracle]
        ref = 100.0 * sum(r["reached_target"] for r in o) / len(o)
    for name, rs in groups.items():
        n = len(rs)
        col = Rate(sum(r["collided"] for r in rs), n)
        worst = 1e3 * min(r["min_clearance_m"] for r in rs)
        reached = sum(r["reached_target"] for r in rs)
        fat = [_missed(r) for r in rs]
        below = sum(f[0] for f in fat)
        missed = Rate(sum(f[1] for f in fat), n)
        deep = sum(f[1] and f[2] > DEEP_PP for f in fat)
        diff = "—" if ref is None else f"{100.0 * reached / n - ref:+.1f}"
        lines.append(f"| {name} | {n} | {col.text()} | {worst:+.1f} | {reached}/{n} | {diff} | "
                     f"{below}/{n} | {missed.text()} | {deep}/{n} |")
    return lines


def _paired(groups: dict[str, list[dict]], a: str, b: str) -> str:
    from hneuro.campaign.statistics import mcnemar_p

    ra = {r["trial"]: r for r in groups[a]}
    rb = {r["trial"]: r for r in groups[b]}
    both = sorted(set(ra) & set(rb))
    only_a = sum(ra[t]["collided"] and not rb[t]["collided"] for t in both)
    only_b = sum(rb[t]["collided"] and not ra[t]["collided"] for t in both)
    p = mcnemar_p(only_a, only_b)
    fa = sum(_missed(ra[t])[1] and not _missed(rb[t])[1] for t in both)
    fb = sum(_missed(rb[t])[1] and not _missed(ra[t])[1] for t in both)
    pf = mcnemar_p(fa, fb)
    d = np.array([ra[t]["min_clearance_m"] - rb[t]["min_clearance_m"] for t in both]) * 1e3
    return (f"| {a} | {b} | {len(both)} | {only_a} / {only_b} (p = {fmt(p)}) | {fa} / {fb} "
            f"(p = {fmt(pf)}) | {np.median(d):+.1f} |")


def fmt(x: float | None) -> str:
    return "—" if x is None else f"{x:.3g}"


def _coverage(groups: dict[str, list[dict]]) -> list[str]:
    names = [n for n, rs in groups.items() if rs[0].get("coverage_mu_pf") is not None]
    if not names:
        return []
    lines = ["| quantity | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for q in QUANTITIES + ("worst |error|/σ (median over people)",):
        cells = []
        for n in names:
            rs = groups[n]
            if q.startswith("worst"):
                cells.append(f"{np.median([r['estimate_worst_z'] for r in rs]):.2f}")
                continue
            w = np.array([r["n_steps"] + 1 for r in rs], float)
            c = np.array([r[f"coverage_{q}"] for r in rs])
            cells.append(f"{np.sum(w * c) / np.sum(w):.3f}")
        lines.append(f"| {q} | " + " | ".join(cells) + " |")
    return lines


def _speed(groups: dict[str, list[dict]]) -> list[str]:
    lines = ["| variant | solve per step, median of trials' medians [ms] | median of trials' "
             "p95 [ms] | largest step [ms] | wall per swing, median [s] |",
             "|---|---|---|---|---|"]
    for n, rs in groups.items():
        med = 1e3 * np.median([r["solve_time_median_s"] for r in rs])
        p95 = 1e3 * np.median([r["solve_time_p95_s"] for r in rs])
        mx = 1e3 * max(r["solve_time_max_s"] for r in rs)
        wall = np.median([r["wall_time_s"] for r in rs])
        lines.append(f"| {n} | {med:.1f} | {p95:.1f} | {mx:.1f} | {wall:.2f} |")
    return lines


def _collided(groups: dict[str, list[dict]]) -> list[str]:
    """Every trial where a variant collided, with every variant's clearance and the person."""
    names = list(groups)
    by = {n: {r["trial"]: r for r in rs} for n, rs in groups.items()}
    trials = sorted({r["trial"] for rs in groups.values() for r in rs if r["collided"]})
    if not trials:
        return []
    lines = ["| trial | " + " | ".join(f"{n} [mm]" for n in names)
             + " | FES delay [ms] | τ_max pf, df | T_act pf, df | mass | slack steps (last) |",
             "|---|" + "---|" * len(names) + "---|---|---|---|---|"]
    for t in trials:
        r = next(by[n][t] for n in names if t in by[n])
        cells = [f"{1e3 * by[n][t]['min_clearance_m']:+.1f}" if t in by[n] else "—"
                 for n in names]
        def factor(muscle: str, name: str, r: dict = r) -> str:
            return f"×{r[f'mismatch.muscles.{muscle}.{name}']:.2f}"
        last = by[names[-1]]
        slack = last[t]["slack_steps"] if t in last else "—"
        lines.append(
            f"| {t} | " + " | ".join(cells) + f" | {1e3 * r['plant.fes_delay_s']:.0f} | "
            f"{factor('pf', 'tau_max_scale')}, {factor('df', 'tau_max_scale')} | "
            f"{factor('pf', 'T_act_scale')}, {factor('df', 'T_act_scale')} | "
            f"×{r['mismatch.mass_scale']:.2f} | {slack} |")
    return lines


def _corners(groups: dict[str, list[dict]]) -> list[str]:
    lines = ["| corner (τ_max, T_f, FES delay, mass) | trials | collided | worst clearance "
             "[mm] | reached | true μ < μ₀ |", "|---|---|---|---|---|---|"]
    for rs in groups.values():
        r0 = rs[0]
        label = (f"×{r0['mismatch.tau_max_scale']:g}, ×{r0['mismatch.T_f_scale']:g}, "
                 f"{1e3 * r0['plant.fes_delay_s']:g} ms, ×{r0['mismatch.mass_scale']:g}")
        lines.append(f"| {label} | {len(rs)} | {sum(r['collided'] for r in rs)} | "
                     f"{1e3 * min(r['min_clearance_m'] for r in rs):+.1f} | "
                     f"{sum(r['reached_target'] for r in rs)}/{len(rs)} | "
                     f"{sum(_missed(r)[0] for r in rs)}/{len(rs)} |")
    return lines


def report() -> str:
    out = ["# Issue 30: the estimator in the loop and its margins", "",
           "Generated by experiments/adaptive_outcomes/compare.py from the committed tables "
           "named below; do not edit (prose goes in notes.md). Rates are k/n with exact 95 % "
           "intervals.", ""]
    for name, what in TABLES.items():
        rows = _rows(name)
        out += [f"## {name}: {what}", ""]
        if rows is None:
            out += [f"experiments/{name}/trials.csv.gz is not committed: no numbers.", ""]
            continue
        groups = _by_variant(rows)
        if name == "adaptive_corners":
            out += _corners(groups) + [""]
            continue
        oracle = next((n for n in groups if n.endswith("/oracle")), None)
        out += _outcomes(groups, oracle) + [""]
        names = list(groups)
        if len(names) >= 2:
            out += ["Paired on the same people against the first variant: collisions only a / "
                    "only b, fatigue missed only a / only b (exact McNemar), median clearance "
                    "a − b.", "",
                    "| a | b | people | collided | fatigue missed | clearance a − b [mm] |",
                    "|---|---|---|---|---|---|"]
            out += [_paired(groups, n, names[0]) for n in names[1:]] + [""]
        collided = _collided(groups)
        if collided and name == "adaptive":
            out += ["The trials where either collided (minimum clearance; the person):", ""]
            out += collided + [""]
        cov = _coverage(groups)
        if cov:
            out += ["Coverage of the EKF's ±2σ band (fraction of control steps):", ""] + cov + [""]
        out += _speed(groups) + [""]
    return "\n".join(out)


if __name__ == "__main__":
    text = report()
    (HERE / "report.md").write_text(text)
    sys.stdout.write(text)
