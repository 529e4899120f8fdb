"""Campaign figures from a table: one PNG each, variants without ok trials left out."""

from __future__ import annotations

from matplotlib.image import imread

from hneuro.campaign.report import ACCEL_COLUMN
from hneuro.viz.campaign_figures import campaign_figures
from tests.campaign.test_report import names


def _row(trial, variant, clearance, status="ok"):
    row = dict.fromkeys(names())  # a format-2 table's columns
    row.update({"trial": trial, "variant": variant, "status": status,
                "min_clearance_m": clearance, ACCEL_COLUMN: 10.0 * trial,
                "solve_time_median_s": 0.004 + 1e-4 * trial, "omega_inf": 1e-3 * (trial + 1),
                "thm1_bound_sq": 5e-5})
    return row


def test_campaign_figures_are_written_and_not_blank(tmp_path):
    rows = [_row(i, v, (-1) ** i * 1e-4 * i) for i in range(6) for v in ("robust", "nominal")]
    rows.append(_row(0, "euclidean", None, status="error"))
    paths = campaign_figures(rows, ["robust", "nominal", "euclidean"], tmp_path)
    assert [p.name for p in paths] == ["clearance_cdf.png", "clearance_vs_disturbance.png",
                                       "solve_time.png", "omega_vs_bound.png"]
    for p in paths:
        img = imread(p)
        assert img.shape[0] > 300 and img[..., :3].std() > 0.05  # something was drawn


def test_no_ok_trials_no_figures(tmp_path):
    assert campaign_figures([_row(0, "robust", None, status="error")], ["robust"],
                            tmp_path) == []
