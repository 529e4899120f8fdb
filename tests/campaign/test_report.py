"""The campaign report: rates, intervals, empty variants, the largest disturbance survived,
and findings."""

from __future__ import annotations

import pytest

from hneuro.campaign.report import Rate, findings, report_markdown, variant_stats
from hneuro.campaign.table import NAMES


def _row(trial, variant="robust/fcbf/rti", *, clearance=1e-3, amp=10.0, status="ok",
         thm1_conclusion=True, thm1_bound=True, enforced=True):
    row = dict.fromkeys(NAMES)
    row.update(trial=trial, variant=variant, status=status, error="" if status == "ok" else "x",
               attempts=1, subject="example", collided=clearance < 0, min_clearance_m=clearance,
               reached_target=True, accel_amplitude_deg_s2=amp, min_mu_pf=0.7, min_mu_df=0.7,
               mu0_pf=0.698, mu0_df=0.698, solve_time_median_s=0.004, solve_time_p95_s=0.006,
               omega_inf=0.005, thm1_bound_sq=5e-5)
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


def test_findings_need_the_whole_hypothesis():
    rows = [_row(0, clearance=-1e-4, thm1_conclusion=False),  # a finding
            _row(1, clearance=-1e-4, thm1_conclusion=False, enforced=False),  # slack: not one
            _row(2, clearance=-1e-4, thm1_conclusion=False, thm1_bound=False)]  # ω too big
    found = findings(rows)
    assert [(f["trial"], f["theorem"]) for f in found] == [(0, "Theorem 1")]
    text = report_markdown(rows, ["robust/fcbf/rti"])
    assert "| 0 | robust/fcbf/rti | Theorem 1 |" in text


def test_variant_without_ok_trials_prints_no_numbers():
    rows = [_row(0), _row(0, "nominal/fcbf/rti", status="error")]
    text = report_markdown(rows, ["robust/fcbf/rti", "nominal/fcbf/rti"])
    line = next(t for t in text.splitlines() if t.startswith("| nominal/fcbf/rti | 0 | 1 |"))
    assert "—" in line and "%" not in line and "nan" not in text.lower()
    assert "## Errors" in text


def test_by_subject_table_groups_rescaled_subjects_under_their_file():
    rows = [_row(0), _row(1), _row(2, clearance=-1e-4)]
    rows[0]["subject"], rows[1]["subject"] = "example", "example_H1.812_M77.3"
    rows[2]["subject"] = "small_H1.600_M60.0"
    text = report_markdown(rows, ["robust/fcbf/rti"])
    assert "| robust/fcbf/rti | example | 2 | 0/2" in text
    assert "| robust/fcbf/rti | small | 1 | 1/1" in text


def test_grid_table_and_pairs_stay_within_a_grid_point():
    variants = [f"{f}/fcbf/rti/N{n}" for n in (5, 10) for f in ("robust", "nominal")]
    rows = [_row(t, v, clearance=-1e-3 if v == "robust/fcbf/rti/N5" and t < 2 else 1e-3)
            for t in range(4) for v in variants]
    text = report_markdown(rows, variants)
    grid = text.split("## Grid: collisions per cell")[1].split("\n## ")[0]
    assert "| fcbf/rti/N5 | 2/4 = 50.0 %" in grid and "| fcbf/rti/N10 | 0/4 = 0.0 %" in grid
    assert "| robust | nominal |" in grid
    paired = text.split("## Paired")[1].split("\n## ")[0]
    assert "| robust/fcbf/rti/N5 | nominal/fcbf/rti/N5 | 4 | 2 | 0 |" in paired
    assert "robust/fcbf/rti/N5 | robust/fcbf/rti/N10" not in paired
    plain = ["robust/fcbf/rti", "nominal/fcbf/rti"]
    assert "## Grid" not in report_markdown([_row(0, v) for v in plain], plain)
