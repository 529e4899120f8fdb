"""The campaign table: exact round trip, torn lines dropped, one row per key."""

from __future__ import annotations

import math

import pytest

from hneuro.campaign.table import NAMES, TYPES, TrialStore, format_line, read_trials
from hneuro.io.errors import ConfigError


def _row(trial: int, variant: str = "robust/fcbf/rti", **kw) -> dict:
    row = {n: None for n in NAMES}
    row.update(trial=trial, variant=variant, safety="robust", fatigue_cbf=True, solver="rti",
               status="ok", error="", attempts=1, subject="example", collided=False,
               min_clearance_m=0.1 + 1e-17 * trial + 1 / 3, omega_inf=float("nan"))
    row.update(kw)
    return row


def test_rows_round_trip_exactly(tmp_path):
    store = TrialStore(tmp_path / "trials.csv")
    store.load()
    store.open()
    msg = 'ValueError: bad "thing", with commas\nand a second line'
    store.append(_row(0))
    store.append(_row(1, status="error", error=msg))
    store.close()
    rows = read_trials(tmp_path / "trials.csv")
    assert rows[0]["min_clearance_m"] == _row(0)["min_clearance_m"]  # repr round-trips
    assert math.isnan(rows[0]["omega_inf"]) and rows[0]["height_m"] is None
    # one physical line per row, whatever the message holds
    assert rows[1]["error"] == 'ValueError: bad "thing", with commas | and a second line'
    assert len((tmp_path / "trials.csv").read_text().splitlines()) == 3
    assert {k: type(v) for k, v in rows[0].items() if v is not None} == \
        {k: TYPES[k] for k, v in rows[0].items() if v is not None}


def test_torn_last_line_and_repeats_are_dropped(tmp_path):
    path = tmp_path / "trials.csv"
    good = [format_line(_row(i)) for i in range(3)]
    torn = format_line(_row(3))[:40]  # a kill in the middle of a write
    path.write_text(",".join(NAMES) + "\n" + "".join(good) + good[1] + torn)
    store = TrialStore(path)
    rows = store.load()
    assert sorted(k[0] for k in rows) == [0, 1, 2] and store.dropped == 2
    store.open()  # rewrites the file with exactly the good rows before appending
    store.append(_row(3))
    store.append(_row(3))  # a key already present is never written twice
    store.finalize([(i, "robust/fcbf/rti") for i in (3, 2, 1, 0)])
    lines = path.read_text().splitlines()
    assert len(lines) == 5 and [int(x.split(",")[0]) for x in lines[1:]] == [3, 2, 1, 0]


def test_garbled_line_in_the_middle_is_dropped(tmp_path):
    path = tmp_path / "trials.csv"
    bad = format_line(_row(1)).replace(",ok,", ",maybe,")
    path.write_text(",".join(NAMES) + "\n" + format_line(_row(0)) + bad + format_line(_row(2)))
    store = TrialStore(path)
    assert sorted(k[0] for k in store.load()) == [0, 2] and store.dropped == 1


def test_foreign_table_is_refused(tmp_path):
    path = tmp_path / "trials.csv"
    path.write_text("trial,variant,outcome\n0,a,b\n")
    with pytest.raises(ConfigError, match="columns are not this version"):
        TrialStore(path).load()
