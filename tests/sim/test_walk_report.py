"""The walking experiment's published figures are generated: experiments/walk/report.md is
``walk_report`` of the committed per-swing table and summary, and that function reads nothing
else. Nothing here runs a session."""

from __future__ import annotations

import csv
import gzip
import importlib.util
import io
import json
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
WALK = ROOT / "experiments" / "walk"


def _load_run():
    """experiments/walk/run.py as a module (experiments/ is not a package)."""
    spec = importlib.util.spec_from_file_location("walk_run", WALK / "run.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


run = _load_run()
TABLE, SUMMARY = WALK / run.TABLE_FILE, WALK / run.SUMMARY_FILE


def _rows() -> tuple[list[str], list[list[str]]]:
    with gzip.open(TABLE, "rt", newline="") as fh:
        reader = csv.reader(io.StringIO(fh.read()))
        return next(reader), list(reader)


def test_committed_report_is_the_committed_table_regenerated():
    # on failure: .venv/bin/python experiments/walk/run.py --report-only --out experiments/walk
    assert (WALK / run.REPORT_FILE).read_text() == run.walk_report(TABLE, SUMMARY)


def test_report_reads_only_the_table_and_the_summary(tmp_path):
    shutil.copy(TABLE, tmp_path / "t.csv.gz")
    shutil.copy(SUMMARY, tmp_path / "s.json")
    assert run.walk_report(tmp_path / "t.csv.gz", tmp_path / "s.json") == run.walk_report(
        TABLE, SUMMARY)


def test_table_holds_every_session_and_agrees_with_the_summary():
    header, rows = _rows()
    assert header[:2] == ["session", "step"]
    needed = {*run.PER_STEP, "mu_hat_df_end", "mu_df_end", "reached_target", "solver_failures",
              "slack_steps", "solve_time_median_s"}
    assert needed <= set(header)
    sessions = json.loads(SUMMARY.read_text())["sessions"]
    assert list(dict.fromkeys(r[0] for r in rows)) == list(sessions) == [
        "no_fcbf", "fcbf", "shape_disc", "shape_ellipse"]
    col = {h: i for i, h in enumerate(header)}
    for name, s in sessions.items():
        mine = [r for r in rows if r[0] == name]
        assert [int(float(r[col["step"]])) for r in mine] == list(range(1, s["steps_walked"] + 1))
        assert sum(float(r[col["collided"]]) for r in mine) == s["collisions"]
        assert sum(float(r[col["reached_target"]]) for r in mine) == s["reached"]
    assert [sessions[n]["fatigue_cbf"] for n in sessions] == [False, True, False, False]


def test_report_follows_the_table(tmp_path):
    header, rows = _rows()
    i = header.index("peak_hip_flexion_deg")
    for r in rows:
        if r[0] == "fcbf":
            r[i] = "90"  # every swing: both 10-swing means become 90.000
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows([header, *rows])
    table = tmp_path / run.TABLE_FILE
    table.write_bytes(gzip.compress(buf.getvalue().encode(), mtime=0))
    report = run.walk_report(table, SUMMARY)
    assert report != run.walk_report(TABLE, SUMMARY)
    line = next(ln for ln in report.splitlines() if ln.startswith("| peak_hip_flexion_deg: first"))
    assert line.endswith("| 90.000 → 90.000 |")


def test_write_table_is_the_session_folders_rows_verbatim(tmp_path):
    """Split the committed table back into session folders' steps.csv: write_table rebuilds it
    to the byte, and twice the same gzip bytes (timestamp 0)."""
    header, rows = _rows()
    with gzip.open(TABLE, "rt", newline="") as fh:
        committed = fh.read()
    for name in dict.fromkeys(r[0] for r in rows):
        folder = tmp_path / name
        folder.mkdir()
        lines = [",".join(header[1:])] + [",".join(r[1:]) for r in rows if r[0] == name]
        (folder / "steps.csv").write_text("\n".join(lines) + "\n")
    first = run.write_table(tmp_path).read_bytes()
    assert gzip.decompress(first).decode() == committed
    assert run.write_table(tmp_path).read_bytes() == first
