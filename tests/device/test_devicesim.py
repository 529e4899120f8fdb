"""Over loopback, in wall-clock time: ``hneuro serve`` plus ``hneuro device-sim`` fly the paper's
disturbed swing as the in-process loop does, and a server killed mid-swing trips the watchdog."""

from __future__ import annotations

import csv
import json
import os
import signal
import time

import numpy as np
import pytest

from hneuro.device.devicesim import DEVICE_COLUMNS, WATCHDOG_PERIODS, damped_hold
from hneuro.io.names import FES_MUSCLES
from hneuro.io.runfolder import read_run
from hneuro.io.scenario import load_scenario, override
from hneuro.sim.closedloop import ClosedLoop
from tests.device.conftest import Server, device_sim

SCENARIO = override(load_scenario("paper"), {  # conftest.SETTINGS
    "controller.horizon": 10, "controller.dt_s": 0.04, "controller.solver": "rti",
    "controller.latency": 0.02})
DT = SCENARIO.controller.dt_s
FES = [f"u_{m}" for m in FES_MUSCLES]


def _rows(folder):
    with open(folder / "device.csv", newline="") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def test_a_loopback_swing_is_the_in_process_swing(server, example_subject, tmp_path):
    out = tmp_path / "swing"
    proc = device_sim(server.endpoint, out)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    device = json.loads((out / "device.json").read_text())
    assert device["deadline_misses"] == 0 and device["refused"] == 0
    assert device["watchdog"] == {"tripped": False}
    assert device["commands"] == device["periods"]
    run = read_run(out)  # a normal run folder
    assert run.summary["status"] == "ok" and run.summary["deadline_misses"] == 0
    rows = _rows(out)
    assert list(rows[0]) == [c[0] for c in DEVICE_COLUMNS] and len(rows) == device["periods"]
    assert all(r["fresh"] == 1 and r["watchdog"] == 0 for r in rows)

    here = ClosedLoop(example_subject, SCENARIO).run(progress=False)
    toe = np.loadtxt(out / "toe_samples.csv", delimiter=",", skiprows=1)[:, 1:]
    assert toe.shape == here.samples_toe.shape
    gap = float(np.max(np.linalg.norm(toe - here.samples_toe, axis=1)))
    print(f"loopback: latency {device['latency_s']}, toe-path gap {gap:.3g} m")
    assert gap <= 1e-3


def test_killing_the_server_trips_the_watchdog(tmp_path):
    victim = Server(tmp_path / "serve.log")
    try:
        out = tmp_path / "killed"
        proc = device_sim(victim.endpoint, out)
        for line in proc.stdout:
            if line.strip() == "toe-off":
                break
        time.sleep(6 * DT)  # mid-swing (18 periods)
        killed_at = time.time()
        os.kill(victim.proc.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        victim.stop()
    assert proc.returncode == 1 and "watchdog" in stderr
    dog = json.loads((out / "device.json").read_text())["watchdog"]
    assert dog["tripped"]
    # within 1.5 periods of the last command, which left the server before it was killed
    assert dog["after_last_command_s"] == pytest.approx(WATCHDOG_PERIODS * DT)
    print(f"watchdog: tripped {1e3 * (dog['wall_s'] - killed_at):.1f} ms after SIGKILL")
    assert dog["wall_s"] - killed_at <= WATCHDOG_PERIODS * DT + 0.005  # a command in flight
    run = read_run(out)
    assert run.summary["status"] == "watchdog" and "watchdog" in run.summary["error"]
    rows = _rows(out)
    tripped = [i for i, r in enumerate(rows) if r["watchdog"] == 1]
    assert tripped and tripped == list(range(tripped[0], len(rows)))  # latched
    assert 3 <= tripped[0] < len(rows) - 1
    for r in rows[tripped[0]:]:  # stimulation off from then on, the motors damping
        assert all(r[u] == 0.0 for u in FES) and r["fresh"] == 0
        assert abs(r["u_hm"]) <= 0.3 and abs(r["u_km"]) <= 0.3


def test_the_damped_hold_opposes_the_joint_rates():
    u = damped_hold(np.array([2.0, -1.0, 5.0]), np.array([-1, 0, 0, -1, 0, 0.0]), np.ones(6))
    assert u[0] < 0 < u[3] and np.all(u[[1, 2, 4, 5]] == 0.0)
    fast = damped_hold(np.array([100.0, -100.0, 0.0]), -np.ones(6), np.ones(6))
    assert fast[0] == -0.3 and fast[3] == 0.3
