"""The campaign's report: per-variant rates with confidence intervals, and the theorem check.

Only ``ok`` rows enter the statistics; errors are counted beside them. A statistic with no trial
behind it is printed as "—", never as a number. Rates carry exact (Clopper–Pearson) 95 %
intervals: with 0 collisions in n trials the upper end is ≈ 3.7/n, which is what "never
collided" can honestly claim.

When the plant is another person (``mismatch.*`` columns other than 1) the report adds the
collision rate and clearance against the size of the model error, ``‖ln(plant ÷ model)‖₂``
over the quantities the mismatch changes (:func:`mismatch_magnitude`; bins are its quartiles
over the trials, the same for every variant since variants are paired), the rank correlation of
each drawn factor with the clearance, and the rates by quartile of the factor that correlates
most. The fatigue table counts trials where the true μ fell below μ₀ while the controller's
estimate μ̂ did not (the fatigue ZCBFs act on μ̂, so such a trial left C unnoticed).

Variants are compared trial by trial too (:func:`paired_stats`): the trials where exactly one of
two variants collided, with the exact McNemar p-value, and the per-trial clearance difference.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hneuro.campaign.spec import MODEL_KEY, base_subject_name, key_value
from hneuro.campaign.statistics import (
    DASH,
    Rate,
    mcnemar_p,
    quartile_edges,
    spearman,
)
from hneuro.campaign.statistics import percentile as _pct
from hneuro.campaign.table import read_trials, swept_columns, trials_file
from hneuro.io.atomic import write_text_atomic
from hneuro.io.mismatch import MISMATCH_KEYS, MUSCLE_FACTORS
from hneuro.io.names import ANKLE_MUSCLES, FES_MUSCLES

MISMATCH_COLUMNS = {k: f"mismatch.{k}" for k in MISMATCH_KEYS}  # flat key → its column
ACCEL_COLUMN = "disturbance.accel_amplitude_deg_s2"


@dataclass
class VariantStats:
    variant: str
    ok: int
    errors: int
    collided: Rate
    reached: Rate
    left_C: Rate  # μ fell below μ₀ (pf or df)
    left_C_prime: Rate  # h + φ(‖ω‖∞) < 0 for pf or df
    clearance_mm: dict[str, float]  # worst, p5, median, best
    min_mu_df: float | None
    solve_ms: dict[str, float]  # of per-trial medians: p50, p95, max; and worst per-trial p95
    largest_survived_deg_s2: float | None  # largest A_q among collision-free trials
    envelope_deg_s2: float | None  # every trial with A_q ≤ this was collision-free
    smallest_collided_deg_s2: float | None
    omega_inf: dict[str, float]  # median, max
    theorem1: dict[str, int]  # hypothesis, conclusion_given_hypothesis, findings, bound_held
    theorem2: dict[str, int]
    # of the trials with an estimate μ̂ (older tables have none): the true μ fell below μ₀
    # and μ̂ did not (missed), or μ̂ did and the true μ did not (false alarm), for pf or df
    estimate_missed: Rate = Rate(0, 0)
    estimate_false_alarm: Rate = Rate(0, 0)
    min_mu_df_estimated: float | None = None


def _theorem_counts(rows: list[dict], prefixes: tuple[str, ...]) -> dict[str, int]:
    """Trials (not rows × muscles) where, for all prefixes, bound held / hypothesis held / …,
    with the paper's bound and (``*_proof``) with the bound its proof implies."""
    out: dict[str, int] = {}
    for suffix in ("", "_proof"):
        bound = hyp = concl = find = 0
        for r in rows:
            b = all(r[f"{p}_bound_held{suffix}"] for p in prefixes)
            h = b and all(r[f"{p}_enforced"] for p in prefixes)
            c = all(r[f"{p}_conclusion_held"] for p in prefixes)
            bound += b
            hyp += h
            concl += h and c
            find += h and not c
        out |= {f"bound_held{suffix}": bound, f"hypothesis_held{suffix}": hyp,
                f"conclusion_held{suffix}": concl, f"findings{suffix}": find}
    return out


def _estimate_counts(ok: list[dict]) -> tuple[Rate, Rate, float | None]:
    """(missed, false alarm, worst μ̂_df) over the rows that carry the estimate."""
    est = [r for r in ok if r.get("min_mu_estimated_df") is not None]
    missed = alarm = 0
    for r in est:
        true_below = [r[f"min_mu_{m}"] < r[f"mu0_{m}"] for m in ANKLE_MUSCLES]
        est_below = [r[f"min_mu_estimated_{m}"] < r[f"mu0_{m}"] for m in ANKLE_MUSCLES]
        missed += any(t and not e for t, e in zip(true_below, est_below, strict=True))
        alarm += any(e and not t for t, e in zip(true_below, est_below, strict=True))
    worst = min((r["min_mu_estimated_df"] for r in est), default=None)
    return Rate(missed, len(est)), Rate(alarm, len(est)), worst


def variant_stats(name: str, rows: list[dict]) -> VariantStats:
    ok = [r for r in rows if r["status"] == "ok"]
    n = len(ok)
    clear = np.array([r["min_clearance_m"] for r in ok]) * 1e3
    amp = np.array([r.get(ACCEL_COLUMN, np.nan) for r in ok], float)
    hit = np.array([r["collided"] for r in ok], bool)
    med = np.array([r["solve_time_median_s"] for r in ok]) * 1e3
    p95 = np.array([r["solve_time_p95_s"] for r in ok]) * 1e3
    omega = np.array([r["omega_inf"] for r in ok])
    left_c = sum(min(r["min_mu_pf"] - r["mu0_pf"], r["min_mu_df"] - r["mu0_df"]) < 0
                 for r in ok)
    left_cp = sum(not (r["thm2_pf_conclusion_held"] and r["thm2_df_conclusion_held"])
                  for r in ok)
    smallest_hit = float(amp[hit].min()) if hit.any() else None
    safe_amp = amp[~hit]
    if n and smallest_hit is None:
        envelope = float(amp.max())
    elif n:
        below = amp[amp < smallest_hit]
        envelope = float(below.max()) if below.size else None
    else:
        envelope = None
    return VariantStats(
        variant=name, ok=n, errors=len(rows) - n,
        collided=Rate(int(hit.sum()), n),
        reached=Rate(sum(bool(r["reached_target"]) for r in ok), n),
        left_C=Rate(int(left_c), n), left_C_prime=Rate(int(left_cp), n),
        clearance_mm=({"worst": float(clear.min()), "p5": _pct(clear, 5),
                       "median": _pct(clear, 50), "best": float(clear.max())} if n else {}),
        min_mu_df=float(min(r["min_mu_df"] for r in ok)) if n else None,
        solve_ms=({"p50": _pct(med, 50), "p95": _pct(med, 95), "max": float(med.max()),
                   "worst_p95": float(p95.max())} if n else {}),
        largest_survived_deg_s2=float(safe_amp.max()) if safe_amp.size else None,
        envelope_deg_s2=envelope, smallest_collided_deg_s2=smallest_hit,
        omega_inf=({"median": _pct(omega, 50), "max": float(omega.max())} if n else {}),
        theorem1=_theorem_counts(ok, ("thm1",)),
        theorem2=_theorem_counts(ok, ("thm2_pf", "thm2_df")),
        **dict(zip(("estimate_missed", "estimate_false_alarm", "min_mu_df_estimated"),
                   _estimate_counts(ok), strict=True)),
    )


# ----------------------------------------------------------------------------- mismatch
_BODY_FACTORS = ("mass_scale", "inertia_scale", "length_scale", "passive_scale", "motor_scale")


def effective_factors(row: dict) -> dict[str, float] | None:
    """Plant ÷ model of every quantity a mismatch changes, as :func:`mismatched_subject`
    applies them: the body and device factors, and each muscle's factor times the table-wide
    one (``df.tau_max_scale``, …); None for a row without every factor."""
    if any(row.get(c) is None for c in MISMATCH_COLUMNS.values()):
        return None
    out = {k: row[MISMATCH_COLUMNS[k]] for k in _BODY_FACTORS}
    for name in MUSCLE_FACTORS:
        for g in FES_MUSCLES:
            out[f"{g}.{name}"] = (row[MISMATCH_COLUMNS[name]]
                                  * row[MISMATCH_COLUMNS[f"muscles.{g}.{name}"]])
    return out


def mismatch_magnitude(row: dict) -> float | None:
    """The size of the model error, ‖ln(plant ÷ model)‖₂ over :func:`effective_factors`
    (dimensionless; 0: the plant is the model; 0.1 ≈ one factor 10 % off)."""
    f = effective_factors(row)
    return None if f is None else float(np.linalg.norm(np.log(list(f.values()))))


@dataclass
class BinStats:
    """One variant's trials whose scalar lies in [low, high] (high inclusive for the last)."""

    low: float
    high: float
    collided: Rate
    clearance_mm: dict[str, float]  # worst, median


@dataclass
class MismatchStats:
    """Collision and clearance against the model error (see the module text)."""

    by_magnitude: dict[str, list[BinStats]]  # variant → quartile bins of mismatch_magnitude
    rho: dict[str, dict[str, float | None]]  # drawn factor → variant → Spearman ρ(ln f, clearance)
    strongest: str | None  # the factor of largest mean |ρ| over the variants
    by_strongest: dict[str, list[BinStats]]  # variant → quartile bins of that factor


def _binned(ok: list[dict], key, edges: list[float]) -> list[BinStats]:
    out = []
    pairs = [(edges[0], edges[0])] if len(edges) == 1 else list(itertools.pairwise(edges))
    for i, (lo, hi) in enumerate(pairs):
        last = i == len(pairs) - 1
        sel = [r for r in ok if lo <= key(r) and (key(r) <= hi if last else key(r) < hi)]
        c = np.array([r["min_clearance_m"] for r in sel]) * 1e3
        out.append(BinStats(lo, hi, Rate(sum(bool(r["collided"]) for r in sel), len(sel)),
                            {"worst": float(c.min()), "median": _pct(c, 50)} if c.size else {}))
    return out


def mismatch_stats(rows: list[dict], variants: list[str]) -> MismatchStats | None:
    """None when no ok row's plant differs from the model (nothing to report)."""
    ok = [r for r in rows if r["status"] == "ok" and effective_factors(r) is not None]
    if not ok or max(mismatch_magnitude(r) for r in ok) == 0.0:
        return None
    by = {v: [r for r in ok if r["variant"] == v] for v in variants}
    # one value per trial: paired variants share their draws
    per_trial = {r["trial"]: r for r in ok}
    mags = [mismatch_magnitude(r) for r in per_trial.values()]
    edges = quartile_edges(mags)
    factors = {k: [effective_factors(r)[k] for r in per_trial.values()]
               for k in effective_factors(ok[0])}
    drawn = [k for k, vals in factors.items() if np.ptp(vals) > 0]
    rho: dict[str, dict[str, float | None]] = {}
    for k in drawn:
        rho[k] = {}
        for v in variants:
            x = [np.log(effective_factors(r)[k]) for r in by[v]]
            y = [r["min_clearance_m"] for r in by[v]]
            rho[k][v] = spearman(x, y)
    strongest = max(drawn, default=None, key=lambda k: np.mean(
        [abs(x) for x in rho[k].values() if x is not None] or [0.0]))
    by_strongest: dict[str, list[BinStats]] = {}
    if strongest is not None:
        s_edges = quartile_edges(factors[strongest])
        by_strongest = {v: _binned(by[v], lambda r: effective_factors(r)[strongest], s_edges)
                        for v in variants}
    return MismatchStats(
        by_magnitude={v: _binned(by[v], mismatch_magnitude, edges) for v in variants},
        rho=dict(sorted(rho.items(), key=lambda kv: -np.mean(
            [abs(x) for x in kv[1].values() if x is not None] or [0.0]))),
        strongest=strongest, by_strongest=by_strongest)


def _bin_lines(title: str, what: str, fmt: str, bins: dict[str, list[BinStats]]) -> list[str]:
    L = ["", title, "", f"| variant | {what} | collided | worst [mm] | median [mm] |",
         "|---|---|---|---|---|"]
    for v, bs in bins.items():
        for b in bs:
            c = b.clearance_mm
            L.append(f"| {v} | [{b.low:{fmt}}, {b.high:{fmt}}] | {b.collided.text()} | "
                     f"{_f(c.get('worst'), '+.2f')} | {_f(c.get('median'), '+.2f')} |")
    return L


def _mismatch_lines(m: MismatchStats, variants: list[str]) -> list[str]:
    L = ["", "## Model mismatch: the plant is another person", "",
         "Magnitude = ‖ln(plant ÷ model)‖₂ over the body and device factors and each "
         "muscle's τ_max, T_f, T_r, T_act factor (0: the plant is the model). Bins are its "
         "quartiles over the trials (the same trials for every variant)."]
    L += _bin_lines("### Collision rate by mismatch magnitude", "magnitude", ".3f",
                    m.by_magnitude)
    L += ["", "### Which drawn factor goes with the clearance", "",
          "Spearman rank correlation of ln(factor) with the min clearance (> 0: a larger "
          "factor, more clearance), per variant; muscle factors are the muscle's own times "
          "the table-wide one.", "",
          "| factor | " + " | ".join(variants) + " |", "|---" * (len(variants) + 1) + "|"]
    for k, per in m.rho.items():
        L.append(f"| {k} | " + " | ".join(_f(per[v], '+.2f') for v in variants) + " |")
    if m.strongest is not None:
        L += _bin_lines(f"### Collision rate by quartile of {m.strongest} (the factor of "
                        "largest mean |ρ|)", m.strongest, ".3f", m.by_strongest)
    return L


def findings(rows: list[dict]) -> list[dict]:
    """Rows where a theorem's whole hypothesis held and its conclusion did not."""
    out = []
    for r in rows:
        if r["status"] != "ok":
            continue
        for p, name in (("thm1", "Theorem 1"), ("thm2_pf", "Theorem 2 (pf)"),
                        ("thm2_df", "Theorem 2 (df)")):
            if r[f"{p}_bound_held"] and r[f"{p}_enforced"] and not r[f"{p}_conclusion_held"]:
                out.append({"trial": r["trial"], "variant": r["variant"], "theorem": name,
                            "omega_inf": r["omega_inf"], "bound_sq": r[f"{p}_bound_sq"],
                            "min_h": r[f"{p}_min_h"], "phi": r[f"{p}_phi"],
                            "min_clearance_m": r["min_clearance_m"]})
    return out


@dataclass
class PairedStats:
    """Two variants on the same trials: where their collision outcomes differ."""

    a: str
    b: str
    trials: int  # ok in both
    only_a: int  # a collided, b did not
    only_b: int
    p_value: float | None  # exact two-sided McNemar (binomial on the discordant trials)
    clearance_diff_mm: dict[str, float]  # a − b: median, p5, p95


FORM_KEY = "controller.safety"
# Variants differing only in these are paired: the safety form, and the controller's model of
# the person (nominal, identified, oracle).
PAIRED_KEYS = (FORM_KEY, MODEL_KEY)


def grid_points(rows: list[dict]) -> dict[str, str]:
    """Each variant's grid cell: its swept settings but :data:`PAIRED_KEYS`, as ``key=value``
    joined by ``/`` ("" when the spec sweeps nothing else; a key swept over one value, as
    ``"controller.solver" = ["rti"]``, splits no cells)."""
    swept = [k for k in swept_columns(list(rows[0])) if k not in PAIRED_KEYS
             and len({r[k] for r in rows}) > 1] if rows else []
    cells = {}
    for r in rows:
        if r["variant"] not in cells:
            cells[r["variant"]] = "/".join(key_value(k, r[k]) for k in swept)
    return cells


def paired_stats(rows: list[dict], variants: list[str]) -> list[PairedStats]:
    """Every pair of variants in the same grid cell (:func:`grid_points`), compared trial by
    trial (the variants of a trial share every draw, so a difference is the controller's)."""
    ok = {(r["trial"], r["variant"]): r for r in rows if r["status"] == "ok"}
    cell = grid_points(rows)
    out = []
    for a, b in itertools.combinations(variants, 2):
        if cell.get(a) != cell.get(b):
            continue
        both = sorted(t for t, v in ok if v == a and (t, b) in ok)
        ra, rb = [ok[(t, a)] for t in both], [ok[(t, b)] for t in both]
        only_a = sum(x["collided"] and not y["collided"] for x, y in zip(ra, rb, strict=True))
        only_b = sum(y["collided"] and not x["collided"] for x, y in zip(ra, rb, strict=True))
        d = 1e3 * np.array([x["min_clearance_m"] - y["min_clearance_m"]
                            for x, y in zip(ra, rb, strict=True)])
        p = mcnemar_p(only_a, only_b)
        out.append(PairedStats(a, b, len(both), only_a, only_b, p,
                               {"median": _pct(d, 50), "p5": _pct(d, 5), "p95": _pct(d, 95)}
                               if d.size else {}))
    return out


def _f(x, fmt: str) -> str:
    return DASH if x is None else format(x, fmt)


def _of(k: int, n: int) -> str:
    return f"{k}/{n}" if n else DASH


def _grid_lines(stats: list[VariantStats], rows: list[dict]) -> list[str]:
    """One table over the grid cells, a column per safety form: collided k/n [exact 95 %
    interval] and the worst clearance (none when the spec sweeps nothing but the form)."""
    rest = grid_points(rows)
    if set(rest.values()) <= {""}:
        return []
    form = {r["variant"]: r.get(FORM_KEY, "scenario's") for r in rows}
    forms = list(dict.fromkeys(form[s.variant] for s in stats))
    cells = {(form[s.variant], rest[s.variant]): s for s in stats}
    L = ["", "## Grid: collisions per cell", "",
         "Collided k/n [exact 95 % interval], worst clearance [mm]; a column per safety form, "
         "the same trials in every cell.", "",
         "| cell | " + " | ".join(forms) + " |", "|---" * (len(forms) + 1) + "|"]
    for cell in dict.fromkeys(rest.values()):
        row = []
        for f in forms:
            s = cells.get((f, cell))
            row.append(DASH if s is None else
                       f"{s.collided.text()}, {_f(s.clearance_mm.get('worst'), '+.1f')}")
        L.append(f"| {cell} | " + " | ".join(row) + " |")
    return L


def variants_of(rows: list[dict]) -> list[str]:
    """The variant names in the table's order (trial-major, the spec's variant order)."""
    return list(dict.fromkeys(r["variant"] for r in rows))


def report_markdown(rows: list[dict], *, title: str = "Campaign",
                    stats: list[VariantStats] | None = None) -> str:
    """The report's text, a function of the table's rows alone; ``stats`` (in the table's
    variant order) when already computed."""
    variants = variants_of(rows)
    by = {v: [r for r in rows if r["variant"] == v] for v in variants}
    stats = stats or [variant_stats(v, by[v]) for v in variants]
    trials = sorted({r["trial"] for r in rows})
    L = [f"# {title}", "",
         "Generated by `hneuro report` from this folder's trials table; do not edit (prose "
         "goes in notes.md).", ""]
    L.append(f"{len(trials)} trial(s) × {len(variants)} variant(s) = {len(rows)} swing(s) in "
             "the table. Every variant of a trial faces the same subject, obstacle and "
             "disturbance. Rates are k/n with exact 95 % intervals; \"—\" means no trial "
             "behind the number.")
    L += ["", "## Safety outcomes", "",
          "| variant | ok | errors | collided | reached target | worst clearance [mm] | "
          "p5 [mm] | median [mm] |", "|---|---|---|---|---|---|---|---|"]
    for s in stats:
        c = s.clearance_mm
        L.append(f"| {s.variant} | {s.ok} | {s.errors} | {s.collided.text()} | "
                 f"{s.reached.text()} | {_f(c.get('worst'), '+.2f')} | {_f(c.get('p5'), '+.2f')}"
                 f" | {_f(c.get('median'), '+.2f')} |")
    L += ["", "Clearance is the minimum over 1 ms plant samples of ‖z_toe − z_c‖ − R."]
    L += _grid_lines(stats, rows)
    for section in (_paired_lines, _disturbance_lines, _fatigue_lines, _mismatch_section,
                    _subject_lines, _time_lines, _theorem_lines, _error_lines):
        L += section(rows, variants, stats)
    return "\n".join(L) + "\n"


def _paired_lines(rows: list[dict], variants: list[str],
                  stats: list[VariantStats]) -> list[str]:
    """Variant against variant on the same trials."""
    L: list[str] = []
    pairs = paired_stats(rows, variants)
    if pairs:
        L += ["", "## Paired: variant against variant on the same trials", "",
              "Trials where exactly one of the two collided, the exact two-sided McNemar "
              "p-value on them, and the clearance difference a − b per trial.", "",
              "| a | b | trials | only a collided | only b collided | p | clearance a − b: "
              "median / p5 / p95 [mm] |", "|---|---|---|---|---|---|---|"]
        for ps in pairs:
            c = ps.clearance_diff_mm
            L.append(f"| {ps.a} | {ps.b} | {ps.trials} | {ps.only_a} | {ps.only_b} | "
                     f"{_f(ps.p_value, '.2g')} | {_f(c.get('median'), '+.2f')} / "
                     f"{_f(c.get('p5'), '+.2f')} / {_f(c.get('p95'), '+.2f')} |")
    return L


def _disturbance_lines(rows: list[dict], variants: list[str],
                  stats: list[VariantStats]) -> list[str]:
    """The largest disturbance each variant survived."""
    L: list[str] = []
    L += ["",
          "## Largest disturbance survived", "",
          "A_q is the sampled joint-acceleration amplitude. *Envelope*: every trial at or below "
          "it was collision-free.", "",
          "| variant | largest A_q without collision [°/s²] | envelope [°/s²] | "
          "smallest A_q that collided [°/s²] |", "|---|---|---|---|"]
    for s in stats:
        L.append(f"| {s.variant} | {_f(s.largest_survived_deg_s2, '.1f')} | "
                 f"{_f(s.envelope_deg_s2, '.1f')} | {_f(s.smallest_collided_deg_s2, '.1f')} |")
    return L


def _fatigue_lines(rows: list[dict], variants: list[str],
                  stats: list[VariantStats]) -> list[str]:
    """The fatigue states against their floor, true and estimated."""
    L: list[str] = []
    L += ["", "## Fatigue", "",
          "C: μ ≥ μ₀ for pf and df at every plant sample (the true μ). C′: h + φ(‖ω‖∞) ≥ 0 "
          "with φ = ζ‖ω‖²/γ (Theorem 2). μ̂ is the controller's estimate (its own model of (2) "
          "run on the inputs it sent; measured in a full-state loop), on which its fatigue "
          "ZCBFs act: *missed* counts trials where the true μ fell below μ₀ and μ̂ did not "
          "(for pf or df), *false alarm* the reverse.", "",
          "| variant | worst min μ_df | worst min μ̂_df | left C (true μ < μ₀) | … and μ̂ not "
          "(missed) | μ̂ < μ₀, true not | left C′ |", "|---|---|---|---|---|---|---|"]
    for s in stats:
        missed = s.estimate_missed.text()
        if s.estimate_missed.n == s.left_C.n > 0:  # every row has an estimate
            missed += f"; {s.estimate_missed.k} of the {s.left_C.k} below"
        L.append(f"| {s.variant} | {_f(s.min_mu_df, '.5f')} | "
                 f"{_f(s.min_mu_df_estimated, '.5f')} | {s.left_C.text()} | {missed} | "
                 f"{s.estimate_false_alarm.text()} | {s.left_C_prime.text()} |")
    return L


def _mismatch_section(rows: list[dict], variants: list[str],
                  stats: list[VariantStats]) -> list[str]:
    """Collisions against the model error (none when the plant is the model)."""
    L: list[str] = []
    mismatch = mismatch_stats(rows, variants)
    if mismatch is not None:
        L += _mismatch_lines(mismatch, variants)
    return L


def _subject_lines(rows: list[dict], variants: list[str],
                  stats: list[VariantStats]) -> list[str]:
    """Per subject, when the trials drew more than one."""
    L: list[str] = []
    subjects = sorted({base_subject_name(r["subject"]) for r in rows if r["status"] == "ok"})
    if len(subjects) > 1:
        L += ["", "## By subject", "", "| variant | subject | ok | collided | worst clearance "
              "[mm] | left C | worst min μ_df |", "|---|---|---|---|---|---|---|"]
        for v in variants:
            for subj in subjects:
                s = variant_stats(v, [r for r in rows if r["variant"] == v
                                      and base_subject_name(r["subject"]) == subj])
                L.append(f"| {v} | {subj} | {s.ok} | {s.collided.text()} | "
                         f"{_f(s.clearance_mm.get('worst'), '+.2f')} | {s.left_C.text()} | "
                         f"{_f(s.min_mu_df, '.5f')} |")
    return L


def _time_lines(rows: list[dict], variants: list[str],
                  stats: list[VariantStats]) -> list[str]:
    """Solve time per control step."""
    L: list[str] = []
    L += ["", "## Solve time per control step", "",
          "Of each trial's median step time: the median, p95 and max over trials; and the "
          "largest per-trial p95.", "",
          "| variant | p50 [ms] | p95 [ms] | max [ms] | worst trial p95 [ms] |",
          "|---|---|---|---|---|"]
    for s in stats:
        t = s.solve_ms
        L.append(f"| {s.variant} | {_f(t.get('p50'), '.2f')} | {_f(t.get('p95'), '.2f')} | "
                 f"{_f(t.get('max'), '.2f')} | {_f(t.get('worst_p95'), '.2f')} |")
    return L


def _theorem_lines(rows: list[dict], variants: list[str],
                  stats: list[VariantStats]) -> list[str]:
    """The theorems' hypotheses and conclusions, and the findings."""
    L: list[str] = []
    L += ["", "## Theorem check", "",
          "‖ω‖∞ is measured per trial (nominal model from each measured state against the "
          "plant, at every 5 ms sub-step). Hypothesis = the paper's bound on ‖ω̄‖² held "
          "*and* the theorem's ZCBF condition was imposed exactly (robust form, no active "
          "slack, no solver fallback). Theorem 2 counts a trial when it holds for pf and df. "
          "The proof's columns use the bound the comparison lemma needs, ‖ω̄‖² < bγ/ζ with "
          "b = −inf h from (17) (R² and μ₀ − μ_min), where the paper prints b²γ₁/ζ₁ and "
          "γμ₀/ζ; the findings below use the paper's.",
          "", "| variant | ‖ω‖∞ median | ‖ω‖∞ max | Thm 1 bound held | Thm 1 hypothesis | "
          "Thm 1 conclusion (given hyp.) | Thm 1 hyp. (proof's bound) | Thm 2 hypothesis | "
          "Thm 2 conclusion (given hyp.) | Thm 2 hyp. (proof's bound) | findings | "
          "findings (proof's bound) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in stats:
        o, t1, t2 = s.omega_inf, s.theorem1, s.theorem2
        L.append(f"| {s.variant} | {_f(o.get('median'), '.2e')} | {_f(o.get('max'), '.2e')} | "
                 f"{_of(t1['bound_held'], s.ok)} | {_of(t1['hypothesis_held'], s.ok)} | "
                 f"{_of(t1['conclusion_held'], t1['hypothesis_held'])} | "
                 f"{_of(t1['hypothesis_held_proof'], s.ok)} | "
                 f"{_of(t2['hypothesis_held'], s.ok)} | "
                 f"{_of(t2['conclusion_held'], t2['hypothesis_held'])} | "
                 f"{_of(t2['hypothesis_held_proof'], s.ok)} | "
                 f"{t1['findings'] + t2['findings']} | "
                 f"{t1['findings_proof'] + t2['findings_proof']} |")
    bounds = [r["thm1_bound_sq"] for r in rows if r["status"] == "ok"]
    if bounds:
        L += ["", f"Theorem 1 requires ‖ω̄‖ < √(b²γ₁/ζ) = {np.sqrt(min(bounds)):.2e} … "
              f"{np.sqrt(max(bounds)):.2e} over the sampled radii (b = R²)."]
    found = findings(rows)
    L += ["", "### Findings: hypothesis held, conclusion failed", ""]
    if found:
        L += ["| trial | variant | theorem | ‖ω‖∞ | bound ‖ω̄‖² | min h | φ | min clearance [mm] |",
              "|---|---|---|---|---|---|---|---|"]
        for f in found:
            L.append(f"| {f['trial']} | {f['variant']} | {f['theorem']} | "
                     f"{f['omega_inf']:.3e} | {f['bound_sq']:.3e} | {f['min_h']:.3e} | "
                     f"{f['phi']:.3e} | {1e3 * f['min_clearance_m']:+.3f} |")
    elif any(s.theorem1["hypothesis_held"] + s.theorem2["hypothesis_held"] for s in stats):
        L.append("None: wherever a hypothesis held, its conclusion held too.")
    else:
        L.append("No trial met a theorem's hypothesis, so the table says nothing either way.")
    return L


def _error_lines(rows: list[dict], variants: list[str],
                  stats: list[VariantStats]) -> list[str]:
    """The errors recorded, the first 50."""
    L: list[str] = []
    errors = [r for r in rows if r["status"] == "error"]
    if errors:
        L += ["", "## Errors", "", "| trial | variant | attempts | message |", "|---|---|---|---|"]
        for r in errors[:50]:
            msg = r["error"].replace("|", "\\|")
            L.append(f"| {r['trial']} | {r['variant']} | {r['attempts']} | {msg} |")
        if len(errors) > 50:
            L.append(f"| … | {len(errors) - 50} more in trials.csv | | |")
    return L


def _rate_json(d: dict) -> dict:
    return Rate(**d).to_json()


def report_title(folder: str | Path) -> str:
    return f"Campaign {Path(folder).resolve().name}"


def regenerate(folder: str | Path, out: str | Path | None = None) -> Path:
    """``hneuro report``: a campaign folder's ``report.md`` (or ``out``) from its trials table
    (``trials.csv`` or the committed ``trials.csv.gz``) alone."""
    rows = read_trials(trials_file(folder))
    target = Path(out) if out is not None else Path(folder) / "report.md"
    return write_text_atomic(target, report_markdown(rows, title=report_title(folder)))


def write_report(out_dir: str | Path, rows: list[dict]) -> Path:
    """``report.md`` and ``report.json`` (the per-variant statistics and the findings)."""
    out = Path(out_dir)
    variants = variants_of(rows)
    per_variant = [variant_stats(v, [r for r in rows if r["variant"] == v]) for v in variants]
    path = write_text_atomic(out / "report.md",
                             report_markdown(rows, title=report_title(out), stats=per_variant))
    stats = {s.variant: asdict(s) for s in per_variant}
    for s in stats.values():
        for key in ("collided", "reached", "left_C", "left_C_prime", "estimate_missed",
                    "estimate_false_alarm"):
            s[key] = _rate_json(s[key])
    mismatch = mismatch_stats(rows, variants)
    mjson = None
    if mismatch is not None:
        mjson = asdict(mismatch)
        for group in ("by_magnitude", "by_strongest"):
            for bins in mjson[group].values():
                for b in bins:
                    b["collided"] = _rate_json(b["collided"])
    write_text_atomic(out / "report.json", json.dumps(
        {"variants": stats, "findings": findings(rows), "mismatch": mjson,
         "paired": [asdict(p) for p in paired_stats(rows, variants)]}, indent=2) + "\n")
    return path
