"""The campaign report when the plant is another person: the model error's magnitude, the
collision rate per magnitude bin, the factor that goes with the clearance, and the fatigue
estimate that missed a true μ below μ₀."""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.image import imread

from hneuro.campaign.report import (
    MISMATCH_COLUMNS,
    effective_factors,
    mismatch_magnitude,
    mismatch_stats,
    paired_stats,
    report_markdown,
    variant_stats,
    write_report,
)
from hneuro.viz.campaign_figures import campaign_figures
from tests.campaign.test_report import _row, names

VARIANTS = ["robust/fcbf/rti", "nominal/fcbf/rti"]


def _mrow(trial: int, variant: str, *, length: float, mass: float, clearance: float,
          mu_df=0.7, mu_hat_df=0.7) -> dict:
    row = _row(trial, variant, clearance=clearance)
    row.update({c: 1.0 for c in MISMATCH_COLUMNS.values()})
    row.update({"mismatch.length_scale": length, "mismatch.mass_scale": mass,
                "min_mu_df": mu_df, "min_mu_estimated_pf": 0.7,
                "min_mu_estimated_df": mu_hat_df})
    return row


def _campaign() -> list[dict]:
    """40 paired trials: longer plant legs, less clearance (collisions above 1.01); the mass
    factor is drawn too but unrelated."""
    rng = np.random.default_rng(0)
    rows = []
    for i in range(40):
        length, mass = rng.uniform(0.97, 1.03), rng.uniform(0.8, 1.2)
        for v in VARIANTS:
            rows.append(_mrow(i, v, length=length, mass=mass,
                              clearance=(1.01 - length) * 0.5 + (1e-4 if v == VARIANTS[0] else 0)))
    return rows


def test_effective_factors_multiply_the_table_wide_and_the_muscle_factor():
    row = _mrow(0, VARIANTS[0], length=1.0, mass=1.0, clearance=1e-3)
    row.update({"mismatch.tau_max_scale": 0.8, "mismatch.muscles.df.tau_max_scale": 0.5})
    f = effective_factors(row)
    assert len(f) == 5 + 16 and f["df.tau_max_scale"] == pytest.approx(0.4)
    assert f["pf.tau_max_scale"] == pytest.approx(0.8) and f["df.T_f_scale"] == 1.0
    assert mismatch_magnitude(row) == pytest.approx(np.sqrt(3 * np.log(0.8) ** 2
                                                            + np.log(0.4) ** 2))
    assert mismatch_magnitude(_mrow(0, VARIANTS[0], length=1.0, mass=1.0,
                                    clearance=0.0)) == 0.0
    assert MISMATCH_COLUMNS["muscles.df.tau_max_scale"] == "mismatch.muscles.df.tau_max_scale"


def test_bins_are_quartiles_of_the_trials_and_the_strongest_factor_is_found():
    rows = _campaign()
    m = mismatch_stats(rows, VARIANTS)
    assert m is not None and m.strongest == "length_scale"
    assert set(m.rho) == {"length_scale", "mass_scale"}  # only the drawn factors
    assert m.rho["length_scale"][VARIANTS[0]] == pytest.approx(-1.0)
    for v in VARIANTS:
        bins = m.by_magnitude[v]
        assert len(bins) == 4 and sum(b.collided.n for b in bins) == 40
        assert [b.collided.n for b in bins] == [10, 10, 10, 10]
        s_bins = m.by_strongest[v]
        # the longest quarter of the legs collided every time, the shortest never
        assert s_bins[-1].collided.k == 10 and s_bins[0].collided.k == 0
        assert s_bins[0].high <= s_bins[1].low + 1e-12
    text = report_markdown(rows)
    assert "## Model mismatch" in text and "quartile of length_scale" in text
    assert "| robust/fcbf/rti | [" in text and "10/10 = 100.0 % [69.2, 100.0]" in text


def test_no_mismatch_no_section():
    rows = [_mrow(i, VARIANTS[0], length=1.0, mass=1.0, clearance=1e-3) for i in range(5)]
    assert mismatch_stats(rows, VARIANTS[:1]) is None
    assert "Model mismatch" not in report_markdown(rows)


def test_a_true_mu_below_mu0_that_the_estimate_missed_is_counted():
    v = VARIANTS[0]
    rows = [_mrow(0, v, length=1, mass=1, clearance=1e-3, mu_df=0.697, mu_hat_df=0.699),  # missed
            _mrow(1, v, length=1, mass=1, clearance=1e-3, mu_df=0.697, mu_hat_df=0.6975),  # seen
            _mrow(2, v, length=1, mass=1, clearance=1e-3, mu_df=0.699, mu_hat_df=0.697),  # alarm
            _mrow(3, v, length=1, mass=1, clearance=1e-3)]
    s = variant_stats(v, rows)
    assert (s.left_C.k, s.estimate_missed.k, s.estimate_false_alarm.k) == (2, 1, 1)
    assert s.estimate_missed.n == 4 and s.min_mu_df_estimated == 0.697
    assert variant_stats(v, [_row(0)]).estimate_missed.n == 0  # a row without an estimate


def test_report_json(tmp_path):
    rows = _campaign()
    write_report(tmp_path, rows)
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["mismatch"]["strongest"] == "length_scale"
    last = data["mismatch"]["by_strongest"][VARIANTS[0]][-1]["collided"]
    assert (last["k"], last["n"]) == (10, 10) and last["ci95"][0] == pytest.approx(0.6915, 1e-3)
    assert list(data["variants"]) == VARIANTS
    assert (tmp_path / "report.md").read_text() == report_markdown(
        rows, title=f"Campaign {tmp_path.name}")


def test_the_mismatch_figure(tmp_path):
    rows = _campaign()
    paths = campaign_figures(rows, VARIANTS, tmp_path)
    assert paths[-1].name == "clearance_vs_mismatch.png"
    img = imread(paths[-1])
    assert img.shape[1] > 1000 and img[..., :3].std() > 0.05
    assert "clearance_vs_mismatch.png" not in {
        p.name for p in campaign_figures([_row(i) for i in range(3)], VARIANTS[:1], tmp_path)}
    assert set(names()) >= set(rows[0])


def test_paired_comparison_counts_the_discordant_trials():
    a, b = VARIANTS
    clear = {a: [-1e-3, -1e-3, -1e-3, 2e-3, 1e-3], b: [1e-3, 1e-3, 1e-3, -1e-3, -1e-3]}
    rows = [_row(i, v, clearance=clear[v][i]) for v in VARIANTS for i in range(5)]
    rows.append(_row(5, a, clearance=-1e-3))  # no partner: not a paired trial
    (p,) = paired_stats(rows, VARIANTS)
    assert (p.a, p.b, p.trials, p.only_a, p.only_b) == (a, b, 5, 3, 2)
    assert p.p_value == pytest.approx(1.0)  # 3 against 2 of 5: no evidence either way
    assert p.clearance_diff_mm["median"] == pytest.approx(-2.0)
    text = report_markdown(rows)
    assert f"| {a} | {b} | 5 | 3 | 2 | 1 |" in text
