"""The campaign report: rates, intervals, empty variants, the largest disturbance survived,
findings, and the grid of the swept keys — a function of the table's rows alone."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from hneuro.campaign.report import (
    ACCEL_COLUMN,
    MISMATCH_COLUMNS,
    Rate,
    findings,
    grid_points,
    report_markdown,
    variant_stats,
    variants_of,
)
from hneuro.campaign.spec import Draw, Range
from hneuro.campaign.table import columns

SWEPT = ("controller.safety", "controller.fatigue_cbf", "controller.solver")


def names(*more_swept: str) -> tuple[str, ...]:
    """trials.csv's columns of a spec sweeping the form (and ``more_swept``), drawing the
    disturbance amplitude and every mismatch factor."""
    keys = (ACCEL_COLUMN, *MISMATCH_COLUMNS.values())
    spec = SimpleNamespace(swept=(*SWEPT, *more_swept),
                           draws=tuple(Draw(k, Range(1.0, 1.0)) for k in keys))
    return columns(spec)


def _row(trial, variant="robust/fcbf/rti", *, clearance=1e-3, amp=10.0, status="ok",
         thm1_conclusion=True, thm1_bound=True, enforced=True, header=None, **settings):
    row = dict.fromkeys(header or names())  # in the table's column order
    row.update({"controller.safety": variant.split("/")[0], "controller.fatigue_cbf": True,
                "controller.solver": "rti", **settings})
    row.update(trial=trial, variant=variant, status=status, error="" if status == "ok" else "x",
               attempts=1, subject="example", collided=clearance < 0, min_clearance_m=clearance,
               reached_target=True, min_mu_pf=0.7, min_mu_df=0.7, mu0_pf=0.698, mu0_df=0.698,
               solve_time_median_s=0.004, solve_time_p95_s=0.006, omega_inf=0.005,
               thm1_bound_sq=5e-5)
    row.update({ACCEL_COLUMN: amp, **{c: 1.0 for c in MISMATCH_COLUMNS.values()}})
    for p in ("thm1", "thm2_pf", "thm2_df"):
        row.update({f"{p}_bound_held": thm1_bound if p == "thm1" else True,
                    f"{p}_bound_held_proof": True,
                    f"{p}_enforced": enforced, f"{p}_phi": 1e-6, f"{p}_min_h": 1e-5,
                    f"{p}_conclusion_held": thm1_conclusion if p == "thm1" else True,
                    f"{p}_bound_sq": 5e-5})
    return row


def test_rate_interval_is_clopper_pearson():
    lo, hi = Rate(0, 200).interval()
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 200), rel=1e-6)  # ≈ 3.7/n
    assert Rate(0, 0).text() == "—" and Rate(0, 0).value is None


def test_largest_disturbance_survived_and_envelope():
    rows = [_row(0, amp=5.0), _row(1, amp=20.0, clearance=-1e-4), _row(2, amp=30.0),
            _row(3, amp=12.0)]
    s = variant_stats("robust/fcbf/rti", rows)
    assert s.collided.k == 1 and s.collided.n == 4
    assert s.largest_survived_deg_s2 == 30.0
    assert s.smallest_collided_deg_s2 == 20.0 and s.envelope_deg_s2 == 12.0
    assert "| robust/fcbf/rti | 30.0 | 12.0 | 20.0 |" in report_markdown(rows)


def test_findings_need_the_whole_hypothesis():
    rows = [_row(0, clearance=-1e-4, thm1_conclusion=False),  # a finding
            _row(1, clearance=-1e-4, thm1_conclusion=False, enforced=False),  # slack: not one
            _row(2, clearance=-1e-4, thm1_conclusion=False, thm1_bound=False)]  # ω too big
    found = findings(rows)
    assert [(f["trial"], f["theorem"]) for f in found] == [(0, "Theorem 1")]
    text = report_markdown(rows)
    assert "| 0 | robust/fcbf/rti | Theorem 1 |" in text


def test_variant_without_ok_trials_prints_no_numbers():
    rows = [_row(0), _row(0, "nominal/fcbf/rti", status="error")]
    text = report_markdown(rows)
    line = next(t for t in text.splitlines() if t.startswith("| nominal/fcbf/rti | 0 | 1 |"))
    assert "—" in line and "%" not in line and "nan" not in text.lower()
    assert "## Errors" in text


def test_variants_come_in_the_tables_order_and_the_title_is_given():
    rows = [_row(t, v) for t in range(2) for v in ("nominal/fcbf/rti", "robust/fcbf/rti")]
    assert variants_of(rows) == ["nominal/fcbf/rti", "robust/fcbf/rti"]
    text = report_markdown(rows, title="Campaign forms")
    assert text.startswith("# Campaign forms\n")
    outcomes = text.split("## Safety outcomes")[1].split("\n## ")[0]
    assert outcomes.index("| nominal/fcbf/rti |") < outcomes.index("| robust/fcbf/rti |")
    assert report_markdown(rows[::-1]) != report_markdown(rows)  # the order is the table's
    assert report_markdown(list(rows)) == report_markdown(rows)  # and nothing else's


def test_by_subject_table_groups_rescaled_subjects_under_their_file():
    rows = [_row(0), _row(1), _row(2, clearance=-1e-4)]
    rows[0]["subject"], rows[1]["subject"] = "example", "example_H1.812_M77.3"
    rows[2]["subject"] = "small_H1.600_M60.0"
    text = report_markdown(rows)
    assert "| robust/fcbf/rti | example | 2 | 0/2" in text
    assert "| robust/fcbf/rti | small | 1 | 1/1" in text


def test_grid_cells_come_from_the_swept_columns():
    header = names("controller.horizon", "controller.gamma_obstacle")
    rows = [_row(0, f"{f}/fcbf/rti/horizon={n}/gamma_obstacle=30", header=header,
                 **{"controller.safety": f, "controller.horizon": n,
                    "controller.gamma_obstacle": 30.0})
            for n in (5, 10) for f in ("robust", "nominal")]
    # a key swept over one value (fatigue_cbf, solver, gamma_obstacle here) splits no cells
    assert grid_points(rows) == {f"{f}/fcbf/rti/horizon={n}/gamma_obstacle=30": f"horizon={n}"
                                 for n in (5, 10) for f in ("robust", "nominal")}
    assert grid_points([_row(0), _row(0, "nominal/fcbf/rti")]) == {
        "robust/fcbf/rti": "", "nominal/fcbf/rti": ""}
    both = [_row(0, f"robust/{c}/rti", **{"controller.fatigue_cbf": c == "fcbf"})
            for c in ("fcbf", "no-fcbf")]
    assert list(grid_points(both).values()) == ["fatigue_cbf=True", "fatigue_cbf=False"]


def test_grid_table_and_pairs_stay_within_a_grid_point():
    variants = [f"{f}/fcbf/rti/horizon={n}" for n in (5, 10) for f in ("robust", "nominal")]
    header = names("controller.horizon")
    rows = [_row(t, v, header=header,
                 clearance=-1e-3 if v == "robust/fcbf/rti/horizon=5" and t < 2 else 1e-3,
                 **{"controller.horizon": int(v.rpartition("=")[2])})
            for t in range(4) for v in variants]
    text = report_markdown(rows)
    grid = text.split("## Grid: collisions per cell")[1].split("\n## ")[0]
    assert "| horizon=5 | 2/4 = 50.0 %" in grid and "| horizon=10 | 0/4 = 0.0 %" in grid
    assert "| robust | nominal |" in grid
    paired = text.split("## Paired")[1].split("\n## ")[0]
    assert "| robust/fcbf/rti/horizon=5 | nominal/fcbf/rti/horizon=5 | 4 | 2 | 0 |" in paired
    assert "robust/fcbf/rti/horizon=5 | robust/fcbf/rti/horizon=10" not in paired
    plain = ["robust/fcbf/rti", "nominal/fcbf/rti"]
    assert "## Grid" not in report_markdown([_row(0, v) for v in plain])
