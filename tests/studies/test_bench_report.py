"""The bench's published figures are generated: docs/speed.md's block and experiments/bench's
report.md are regenerations of the committed bench.json, and the report's functions show what a
bench.json holds (peers included). Nothing here runs the bench."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from hneuro.cli import main
from hneuro.studies.bench import (
    COMMITTED_BENCH,
    _stats_ms,
    acados_own_times,
    acados_time_table,
    bench_report,
    device_row,
    device_table,
    docs_speed_block,
    generated_block,
    speed_table,
    update_docs_speed,
)

ROOT = Path(__file__).resolve().parents[2]
BENCH_JSON = ROOT / COMMITTED_BENCH
DOCS = ROOT / "docs" / "speed.md"
OLD_BENCH_JSON = Path(__file__).with_name("bench_before_issue31.json")


def _committed() -> dict:
    return json.loads(BENCH_JSON.read_text())


def _old() -> dict:
    """A bench.json of before issue 31 (no p99, max, device rows or peers; the committed run
    of 2026-12-22 07:29): what the format-dependent tests below start from."""
    return json.loads(OLD_BENCH_JSON.read_text())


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


def _numbers(cell: str) -> list[float]:
    """The times of a 'a / b / c ms' cell (what follows ' ms' ignored)."""
    return [float(x) for x in cell.split(" ms")[0].split(" / ")]


def _shown(values: list[float]):
    """``values`` as a table shows them: three significant figures, integers from 100 on."""
    return pytest.approx(values, rel=0.005, abs=0.05)


def _spread_keys(st: dict) -> tuple[str, ...]:
    """What a cell shows of a per-step record: median / p99 / max, or median / p95 for a
    bench.json from before p99 and max were recorded."""
    return ("median_ms", "p99_ms", "max_ms") if "p99_ms" in st else ("median_ms", "p95_ms")


def _check_speed_table(results: dict) -> None:
    table = speed_table(results).splitlines()
    Ns = sorted({r["N"] for r in results["rows"]})
    assert len(table) == 2 + len(Ns)
    for line, N in zip(table[2:], Ns, strict=True):
        cells = line.strip("| ").split(" | ")
        assert cells[0] == str(N)
        for col, (solver, variant) in enumerate((("ipopt", None), ("rti", "hpipm"),
                                                 ("rti", "condensed")), start=1):
            row = next(r for r in results["rows"] if r["solver"] == solver and r["N"] == N
                       and r.get("qp") == variant)
            st = row["per_step"]
            assert _numbers(cells[col]) == _shown([st[k] for k in _spread_keys(st)])


def test_speed_table_has_a_row_per_horizon_with_each_solvers_times():
    _check_speed_table(_old())


def _new_format(results: dict) -> dict:
    """The committed run as a bench of today writes it, without running one: p99 and max in
    every per-step record (made up: p99 between p95 and max) and a device row per N."""
    out = copy.deepcopy(results)
    for i, r in enumerate(out["rows"]):
        for key in ("per_step", "feedback", "preparation"):
            st = r[key]
            st.setdefault("p99_ms", st["p95_ms"] * 1.25 + i)
            st.setdefault("max_ms", st["p95_ms"] * 2.5 + 3 * i)
    dev = []
    for j, N in enumerate(sorted({r["N"] for r in out["rows"]})):
        def st(m, k=j):
            return {"median_ms": m + k, "p95_ms": 1.5 * m + k, "p99_ms": 2 * m + k,
                    "max_ms": 30 * m + k}
        dev.append({"N": N, "steps": 35, "per_step": st(11.0), "cycle": st(11.0),
                    "latency": st(3.1), "solve": st(8.2), "preparation": st(2.4),
                    "feedback": st(5.6), "cycle_over_period": 2 + j, "cycle_over_half_period": 9,
                    "first_step": {"cycle_ms": 23.0 + j, "latency_ms": 18.0},
                    "start_ms": 205.0 + j, "deadline_misses": 1,
                    "real_time_factor": 0.55, "collided": j == 1, "min_clearance_mm": 0.7,
                    "reached_target": True, "solver_failures": j, "iterations_median": 14.0})
    out["device_rows"] = dev
    out["settings"]["device"] = {
        "scenario": "default", "solver": "rti", "qp": "hpipm", "safety": "discrete",
        "estimator": "ekf", "margin_kappa": 3.0, "disturbed": True,
        "sensing": {"q_noise_rad": 0.005, "dq_noise_rad_s": 0.03, "delay_s": 0.003}}
    return out


def test_stats_are_median_p95_p99_and_max_in_ms():
    st = _stats_ms(np.arange(1, 101) * 1e-3)  # 1 … 100 ms
    assert st == pytest.approx({"median_ms": 50.5, "p95_ms": 95.05, "p99_ms": 99.01,
                                "max_ms": 100.0})
    one_slow = _stats_ms([0.005] * 34 + [0.2])  # a swing's steps, its first one slow
    assert one_slow["median_ms"] == pytest.approx(5.0) and one_slow["max_ms"] == 200.0
    assert one_slow["p95_ms"] == pytest.approx(5.0)
    assert 5.0 < one_slow["p99_ms"] < 200.0
    assert all(np.isnan(v) for v in _stats_ms([]).values())


def test_new_records_show_median_p99_and_max():
    results = _new_format(_old())
    _check_speed_table(results)
    assert "times are median / p99 / max controller time" in bench_report(results)
    assert "p95" not in speed_table(results)
    assert "this bench.json has no p99" in bench_report(_old())


def test_device_table_shows_cycle_latency_and_the_solver():
    results = _new_format(_old())
    table = device_table(results).splitlines()
    dev = results["device_rows"]
    assert len(table) == 2 + len(dev)
    assert "cycles > 20 ms" in table[0] and "cycles > 10 ms" in table[0]
    for line, r in zip(table[2:], dev, strict=True):
        cells = line.strip("| ").split(" | ")
        assert cells[0] == str(r["N"])
        for col, key in ((1, "cycle"), (2, "latency"), (3, "solve")):
            assert _numbers(cells[col]) == _shown([r[key][k] for k in ("median_ms", "p99_ms",
                                                                      "max_ms")])
        assert cells[3].endswith(f"({r['preparation']['median_ms']:.1f} + "
                                 f"{r['feedback']['median_ms']:.1f})")
        assert cells[4] == f"{r['cycle_over_period']} of 35"
        assert cells[6] == f"{r['first_step']['cycle_ms']:.1f} ms"
        assert cells[7] == f"{r['start_ms']:.0f} ms"
        assert cells[8] == ("yes" if r["collided"] else "no")
    report = bench_report(results)
    assert "## The device's loop" in report and device_table(results) in report
    assert "estimator `ekf`, margins κ = 3" in report
    assert device_table(_old()) == "" and "device's loop" not in bench_report(_old())


def test_docs_block_carries_the_device_rows_and_acados_times_when_the_json_has_them(tmp_path):
    path = tmp_path / "bench.json"
    path.write_text(json.dumps(_with_peers(_new_format(_old()))))
    block = docs_speed_block(path)
    results = json.loads(path.read_text())
    assert device_table(results) in block and acados_time_table(results) in block
    assert speed_table(results) in block
    assert "device" not in docs_speed_block(OLD_BENCH_JSON)  # a run without device rows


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
            row = copy.deepcopy({k: v for k, v in rti.items() if k != "qp"})
            row |= {"solver": "acados", "condensing": cond, "solver_failures": 18 * (
                cond == "full"), "ours_rti_over_acados": 0.73, "toe_path_gap_to_rti_mm": 0.01,
                "first_step_vs_ipopt": check, "qp_tol": 1e-8, "qp_iter_max": 150,
                "qp_iter_cap_reached": 3 * (cond == "full"),
                "own_time_tot": {key: {k: 0.6 * v for k, v in row[key].items()}
                                 for key in ("per_step", "preparation", "feedback")}}
            row["own_time_tot"]["per_step"]["median_ms"] = 4.25 + N
            out["rows"].append(row)
    out["peer_do_mpc_N20"] = {"per_step": {"median_ms": 41000.0, "p95_ms": 50000.0},
                              "n_steps": 10, "do_mpc_version": "4.6", "ours_over_peer": 0.004,
                              "ours_rti_over_peer": 0.0002}
    out["settings"]["peer"] = True
    return out


def test_report_with_peers_shows_their_columns_and_cross_checks():
    results = _with_peers(_old())
    table = speed_table(results).splitlines()
    assert "acados, full condensing" in table[0] and "ours (HPIPM) ÷ acados partial" in table[0]
    assert table[2].endswith("| 0.73× |") and "18 fallbacks" in table[2]
    assert "| not run |" in table[3]  # full condensing only at the first N
    report = bench_report(results)
    assert "## Peers" in report and "do-mpc 4.6 at N = 20" in report
    assert report.count("| partial | 1.0e-04 | 0.0004 | yes |") == len(table) - 2
    assert "not run." not in report
    assert "not run." in bench_report(_old())  # the committed run is --no-peer


def test_acados_time_table_gives_the_wrapper_time_and_time_tot_per_row():
    results = _with_peers(_new_format(_old()))
    acados = sorted((r for r in results["rows"] if r["solver"] == "acados"),
                    key=lambda r: (r["N"], r["condensing"]))
    table = acados_time_table(results).splitlines()
    assert len(table) == 2 + len(acados)
    assert "Python wrapper" in table[0] and "time_tot" in table[0]
    for line, r in zip(table[2:], acados, strict=True):
        cells = line.strip("| ").split(" | ")
        assert cells[:2] == [str(r["N"]), r["condensing"]]
        for col, st in ((2, r["per_step"]), (3, r["own_time_tot"]["per_step"])):
            assert _numbers(cells[col]) == _shown([st[k] for k in ("median_ms", "p99_ms",
                                                                  "max_ms")])
        # two times, not one twice
        assert _numbers(cells[3])[0] != pytest.approx(_numbers(cells[2])[0], abs=0.05)
        assert cells[4] == "1e-08, 150" and cells[5] == str(r["qp_iter_cap_reached"])
    assert acados_time_table(results) in bench_report(results)
    assert acados_time_table(_old()) == ""


def test_acados_own_times_are_per_step_and_count_the_capped_qps():
    log = [{"time_tot_s": 0.004 + 0.001 * k, "time_tot_preparation_s": 0.003,
            "time_tot_feedback_s": 0.001 + 0.001 * k, "qp_iter": 150.0 if k == 2 else 12.0}
           for k in range(5)]
    out = acados_own_times(log, 5, 150)
    assert out["qp_iter_cap_reached"] == 1
    assert out["own_time_tot"]["per_step"]["median_ms"] == pytest.approx(6.0)
    assert out["own_time_tot"]["per_step"]["max_ms"] == pytest.approx(8.0)
    assert out["own_time_tot"]["preparation"]["max_ms"] == pytest.approx(3.0)
    assert out["own_time_tot"]["feedback"]["median_ms"] == pytest.approx(3.0)
    with pytest.raises(ValueError, match="4 solves for 5 control steps"):
        acados_own_times(log[:4], 5, 150)


def test_device_row_times_the_cycle_and_latency_columns_without_the_final_row():
    """The device row from a swing's columns (a stand-in for a RunResult): the final state's
    row (NaN, no step) is left out, the first step counted as any other and shown apart."""
    cycle = np.array([0.25, 0.011, 0.012, 0.009, 0.021, 0.013, np.nan])
    latency = np.array([0.2, 0.003, 0.004, 0.003, 0.008, 0.004, np.nan])
    cols = {"cycle_s": cycle, "latency_s": latency, "solve_time_s": 0.8 * cycle,
            "preparation_time_s": 0.3 * cycle, "feedback_time_s": 0.5 * cycle}
    summary = {"collided": False, "min_clearance_m": 7e-4, "reached_target": True,
               "solver_failures": 0, "iterations": {"median": 14.0}, "start_time_s": 0.21,
               "deadline_misses": 1, "latency_mode": "measured", "wall_time_s": 3.0}
    fake = type("FakeResult", (), {"__getitem__": lambda self, k: cols[k],
                                   "summary": summary})()
    row = device_row(20, 0.02, fake)
    assert row["steps"] == 6
    assert row["cycle"]["max_ms"] == pytest.approx(250.0)
    assert row["cycle"]["median_ms"] == pytest.approx(12.5)
    assert row["latency"]["median_ms"] == pytest.approx(4.0)
    assert row["per_step"] == row["cycle"]
    assert row["cycle_over_period"] == 2 and row["cycle_over_half_period"] == 5
    assert row["first_step"] == {"cycle_ms": pytest.approx(250.0),
                                 "latency_ms": pytest.approx(200.0)}
    assert row["min_clearance_mm"] == pytest.approx(0.7)
    assert row["solve"]["max_ms"] == pytest.approx(200.0)
    assert row["start_ms"] == pytest.approx(210.0) and row["deadline_misses"] == 1
    assert row["latency_mode"] == "measured" and "wall_time_s" not in row
    json.dumps(row)  # bench.json takes it as it is
    del summary["start_time_s"], summary["deadline_misses"], summary["latency_mode"]
    row = device_row(20, 0.02, fake)  # a run that reports no start: none in the row
    assert "start_ms" not in row and "deadline_misses" not in row
    del cols["cycle_s"]
    with pytest.raises(RuntimeError, match="'cycle_s' column"):
        device_row(20, 0.02, fake)


def test_old_bench_json_without_machine_fields_still_reports():
    results = _old()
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
