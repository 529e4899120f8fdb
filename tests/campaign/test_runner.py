"""Campaigns on Dask: determinism, a killed campaign resumed, faults survived, a remote
scheduler. Each test starts its own cluster (a few seconds each)."""

from __future__ import annotations

import gzip
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hneuro.campaign.report import write_report
from hneuro.campaign.runner import run_campaign
from hneuro.campaign.spec import load_campaign, trial_keys, variant_by_name
from hneuro.campaign.table import columns, read_trials, swept_columns
from hneuro.campaign.trial import FAULT_ENV
from hneuro.cli import main
from tests.campaign.specs import assert_same_rows, write_spec

TRIALS = 4  # × 2 variants


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory) -> Path:
    return write_spec(tmp_path_factory.mktemp("spec"), trials=TRIALS)


@pytest.fixture(scope="module")
def reference(spec_file, tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("reference")
    done = run_campaign(load_campaign(spec_file), out, workers=2, progress=False,
                        log=lambda *_: None)
    assert done.ran == 2 * TRIALS and done.errors == 0
    return {(r["trial"], r["variant"]): r for r in read_trials(out / "trials.csv")}


def _assert_matches(rows: list[dict], reference: dict) -> None:
    keys = [(r["trial"], r["variant"]) for r in rows]
    assert sorted(keys) == sorted(reference) and len(set(keys)) == len(keys)
    for r in rows:
        assert_same_rows(r, reference[(r["trial"], r["variant"])])


def _data_lines(path: Path) -> list[str]:
    return path.read_text().splitlines()[1:]


def test_two_runs_give_the_same_table(spec_file, reference, tmp_path):
    spec = load_campaign(spec_file)
    run_campaign(spec, tmp_path / "again", workers=1, progress=False, log=lambda *_: None)
    rows = read_trials(tmp_path / "again" / "trials.csv")
    assert [(r["trial"], r["variant"]) for r in rows] == trial_keys(spec)  # campaign order
    _assert_matches(rows, reference)
    assert all(r["status"] == "ok" and r["attempts"] == 1 for r in rows)


def test_a_format_2_table_and_hneuro_report_give_the_campaigns_report(tmp_path):
    """2 trials × 2 variants (RTI, N = 5): trials.csv's header is the spec's columns, each
    row's swept columns hold its variant's settings, and ``hneuro report`` makes the report
    the campaign wrote from the table alone — from trials.csv or a committed trials.csv.gz."""
    path = write_spec(tmp_path / "spec", trials=2, safety=("robust",))
    (tmp_path / "spec" / "scenario.toml").write_text("[controller]\nhorizon = 5\n")
    path.write_text(path.read_text().replace(
        '"controller.solver" = ["rti"]', '"controller.solver" = ["rti"]\n'
        '"controller.gamma_obstacle" = [300.0, 1500.0]'))
    spec = load_campaign(path)
    out = tmp_path / "round"
    done = run_campaign(spec, out, workers=1, progress=False, log=lambda *_: None)
    assert done.ran == 4 and done.errors == 0
    table = out / "trials.csv"
    assert table.read_text().splitlines()[0] == ",".join(columns(spec))
    rows = read_trials(table)
    assert [(r["trial"], r["variant"]) for r in rows] == trial_keys(spec)
    assert swept_columns(list(rows[0])) == list(spec.swept)
    variants = variant_by_name(spec)
    for r in rows:
        assert {k: r[k] for k in spec.swept} == variants[r["variant"]].settings()
    assert [r["controller.gamma_obstacle"] for r in rows] == [300.0, 1500.0] * 2
    write_report(out, rows)  # what `hneuro campaign` does when its trials are done
    written = (out / "report.md").read_bytes()
    assert b"gamma_obstacle=300" in written and b"## Grid" in written
    assert main(["report", str(out), "--out", str(tmp_path / "again.md")]) == 0
    assert (tmp_path / "again.md").read_bytes() == written
    assert main(["report", str(out)]) == 0 and (out / "report.md").read_bytes() == written
    committed = tmp_path / "committed" / out.name  # the same folder name: the same title
    committed.mkdir(parents=True)
    (committed / "trials.csv.gz").write_bytes(gzip.compress(table.read_bytes()))
    assert main(["report", str(committed)]) == 0
    assert (committed / "report.md").read_bytes() == written


def test_killed_campaign_resumes_with_every_trial_once(spec_file, reference, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "hneuro.cli", "campaign", str(spec_file), "--out", str(out),
           "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)  # its own group: the workers die with it
    table = out / "trials.csv"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if table.exists() and len(_data_lines(table)) >= 2:
                break
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    n_at_kill = len(_data_lines(table))
    assert 2 <= n_at_kill < 2 * TRIALS, "the kill must land part-way through"
    # refusing to touch a started campaign without --resume
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 2 and "--resume" in again.stderr
    assert len(_data_lines(table)) == n_at_kill

    done = run_campaign(load_campaign(spec_file), out, workers=1, resume=True, progress=False,
                        log=lambda *_: None)
    assert done.skipped >= 2 and done.skipped + done.ran == 2 * TRIALS
    lines = _data_lines(table)
    assert len(lines) == 2 * TRIALS  # no duplicate lines, none missing
    _assert_matches(read_trials(table), reference)


def test_failures_are_retried_once_then_recorded(tmp_path, monkeypatch):
    spec = load_campaign(write_spec(tmp_path, trials=4, safety=("robust",)))
    # trial 0 fails once (recovers), 1 always raises, 2 kills its worker every time, 3 is fine
    monkeypatch.setenv(FAULT_ENV, "raise-once:0;raise:1;exit:2")
    done = run_campaign(spec, tmp_path / "out", workers=2, progress=False, log=lambda *_: None)
    rows = {r["trial"]: r for r in read_trials(tmp_path / "out" / "trials.csv")}
    assert sorted(rows) == [0, 1, 2, 3] and done.errors == 2
    assert rows[0]["status"] == "ok" and rows[0]["attempts"] == 2
    assert rows[1]["status"] == "error" and rows[1]["attempts"] == 2
    assert "injected fault in trial 1 (attempt 2)" in rows[1]["error"]
    assert rows[2]["status"] == "error" and "worker process died" in rows[2]["error"]
    # the draws and the variant's settings are kept with the error
    assert rows[2]["disturbance.accel_amplitude_deg_s2"] is not None
    assert rows[2]["controller.safety"] == "robust" and rows[2]["sensing.seed"] is not None
    assert rows[3]["status"] == "ok" and rows[3]["attempts"] == 1


@pytest.fixture()
def external_scheduler(tmp_path):
    info = tmp_path / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--scheduler-file",
                               str(info), "--port", "0", "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", "--scheduler-file", str(info),
             "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        import json

        address = json.loads(info.read_text())["address"]
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(1, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_campaign_runs_on_a_separate_scheduler_process(spec_file, reference, tmp_path,
                                                       external_scheduler, capsys):
    from hneuro.cli import main

    out = tmp_path / "remote"
    assert main(["campaign", str(spec_file), "--out", str(out), "--scheduler",
                 external_scheduler]) == 0
    assert f"1 worker(s) at {external_scheduler}" in capsys.readouterr().out
    _assert_matches(read_trials(out / "trials.csv"), reference)
    assert (out / "report.md").read_text().count("robust/fcbf/rti") >= 3


def test_unreachable_scheduler_is_a_clear_error(spec_file, tmp_path, capsys):
    from hneuro.cli import main

    code = main(["campaign", str(spec_file), "--out", str(tmp_path / "out"), "--scheduler",
                 "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert code == 2 and "--scheduler: cannot reach tcp://127.0.0.1:9" in err
    assert "Traceback" not in err
