"""The bench's published figures are generated: docs/speed.md's block and experiments/bench's
report.md are regenerations of the committed bench.json, and the report's functions show what a
bench.json holds (peers included). Nothing here runs the bench."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from hneuro.cli import main
from hneuro.studies.bench import (
    COMMITTED_BENCH,
    bench_report,
    docs_speed_block,
    generated_block,
    speed_table,
    update_docs_speed,
)

ROOT = Path(__file__).resolve().parents[2]
BENCH_JSON = ROOT / COMMITTED_BENCH
DOCS = ROOT / "docs" / "speed.md"


def _committed() -> dict:
    return json.loads(BENCH_JSON.read_text())


def test_docs_speed_block_is_the_committed_bench_regenerated():
    block = generated_block(DOCS.read_text())
    assert block.startswith(f"<!-- generated: {COMMITTED_BENCH} -->")
    # on failure: hneuro bench --report-only --out experiments/bench --docs docs/speed.md
    assert block == docs_speed_block(BENCH_JSON)


def test_committed_report_is_the_committed_bench_regenerated():
    # on failure: hneuro bench --report-only --out experiments/bench
    assert (BENCH_JSON.parent / "report.md").read_text() == bench_report(_committed())


def test_committed_bench_records_machine_load_and_versions():
    m = _committed()["machine"]
    assert m["cpu_model"] and m["cpu_count"] >= 1
    assert len(m["start"]["loadavg"]) == 3 and len(m["end"]["loadavg"]) == 3
    assert m["start"]["time_utc"] <= m["end"]["time_utc"]  # ISO 8601 UTC sorts as text
    assert m["versions"]["casadi"] and m["versions"]["pinocchio"]
    assert m["git"] is None or len(m["git"]["commit"]) == 40


def test_speed_table_has_a_row_per_horizon_with_ipopt_median_and_p95():
    results = _committed()
    table = speed_table(results).splitlines()
    Ns = sorted({r["N"] for r in results["rows"]})
    assert len(table) == 2 + len(Ns)
    ipopt = next(r for r in results["rows"] if r["solver"] == "ipopt" and r["N"] == Ns[0])
    cell = table[2].split(" | ")[1]
    med, p95 = (float(x) for x in cell.removesuffix(" ms").split(" / "))
    assert med == pytest.approx(ipopt["per_step"]["median_ms"], rel=0.01)
    assert p95 == pytest.approx(ipopt["per_step"]["p95_ms"], rel=0.01)


def _with_peers(results: dict) -> dict:
    """The committed run with made-up acados rows (partial at every N, full only at the
    first) and a do-mpc entry: what a bench with the peers writes, without running them."""
    out = copy.deepcopy(results)
    Ns = sorted({r["N"] for r in out["rows"]})
    check = {"u0_max_abs_diff": 1e-4, "toe_path_gap_mm": 0.0004, "agrees": True,
             "u0_max_abs_diff_to_our_sqp": 6e-7}
    for N in Ns:
        rti = next(r for r in out["rows"] if r.get("qp") == "hpipm" and r["N"] == N)
        for cond in ("partial", "full") if N == Ns[0] else ("partial",):
            row = {k: v for k, v in rti.items() if k != "qp"}
            row |= {"solver": "acados", "condensing": cond, "solver_failures": 18 * (
                cond == "full"), "ours_rti_over_acados": 0.73, "toe_path_gap_to_rti_mm": 0.01,
                "first_step_vs_ipopt": check}
            out["rows"].append(row)
    out["peer_do_mpc_N20"] = {"per_step": {"median_ms": 41000.0, "p95_ms": 50000.0},
                              "n_steps": 10, "do_mpc_version": "4.6", "ours_over_peer": 0.004,
                              "ours_rti_over_peer": 0.0002}
    out["settings"]["peer"] = True
    return out


def test_report_with_peers_shows_their_columns_and_cross_checks():
    results = _with_peers(_committed())
    table = speed_table(results).splitlines()
    assert "acados, full condensing" in table[0] and "ours (HPIPM) ÷ acados partial" in table[0]
    assert table[2].endswith("| 0.73× |") and "18 fallbacks" in table[2]
    assert "| not run |" in table[3]  # full condensing only at the first N
    report = bench_report(results)
    assert "## Peers" in report and "do-mpc 4.6 at N = 20" in report
    assert report.count("| partial | 1.0e-04 | 0.0004 | yes |") == len(table) - 2
    assert "not run." not in report
    assert "not run." in bench_report(_committed())  # the committed run is --no-peer


def test_old_bench_json_without_machine_fields_still_reports():
    results = _committed()
    del results["machine"], results["settings"]
    report = bench_report(results)
    assert "not recorded" in report and speed_table(results) in report


def test_generated_block_wants_exactly_one():
    block = "<!-- generated: x.json -->\nT\n<!-- /generated -->"
    assert generated_block(f"intro\n{block}\nend\n") == block
    for text in ("no block", f"{block}\n{block}", "<!-- generated: x.json -->\nT"):
        with pytest.raises(ValueError, match="exactly one"):
            generated_block(text)


def test_update_docs_speed_replaces_only_the_block(tmp_path):
    docs = tmp_path / "speed.md"
    docs.write_text("# hand-written\n\n<!-- generated: old -->\nstale\n<!-- /generated -->\n"
                    "\nafter\n")
    assert update_docs_speed(docs, BENCH_JSON)
    text = docs.read_text()
    assert text.startswith("# hand-written\n\n") and text.endswith("\n\nafter\n")
    assert generated_block(text) == docs_speed_block(BENCH_JSON)
    assert not update_docs_speed(docs, BENCH_JSON)  # a second run changes nothing


def test_cli_report_only_writes_the_report_from_bench_json(tmp_path):
    (tmp_path / "bench.json").write_text(BENCH_JSON.read_text())
    docs = tmp_path / "speed.md"
    docs.write_text("<!-- generated: experiments/bench/bench.json -->\n<!-- /generated -->\n")
    assert main(["bench", "--report-only", "--out", str(tmp_path), "--docs", str(docs)]) == 0
    assert (tmp_path / "report.md").read_text() == bench_report(_committed())
    assert generated_block(docs.read_text()) == docs_speed_block(BENCH_JSON)
