"""A server process for the device tests: ``hneuro serve`` on a free loopback port."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

# the paper's idealized loop on RTI, disturbed, with a fixed latency of half the period. At the
# paper's 20 ms period (N = 10, 15 ms latency) the loopback round trip on this shared 2-core
# machine (median 6-9 ms, max 13-17 ms under a load of 8) overran the fixed latency on a few
# steps, and those commands took effect late (toe-path gap 3.6 mm): the test runs a 40 ms period
# (N = 10, 0.4 s, as the default's 20 × 20 ms) with 20 ms latency instead, so that the device
# applies each command when the in-process run does. (This swing grazes the obstacle, 0.5 mm,
# in process as over the socket.)
SETTINGS = ["--scenario", "paper", "--set", "controller.horizon=10", "--set",
            "controller.dt_s=0.04", "--set", "controller.solver=rti", "--set",
            "controller.latency=0.02"]
BUILD_TIMEOUT_S = 120.0


class Server:
    """``hneuro serve example`` in a subprocess; ``endpoint`` once it serves."""

    def __init__(self, log: Path):
        self.log = log
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "hneuro.cli", "serve", "example", *SETTINGS, "--bind",
             "tcp://127.0.0.1:*"], stdout=subprocess.PIPE, stderr=open(log, "w"), text=True,
            env=os.environ.copy())
        deadline = time.monotonic() + BUILD_TIMEOUT_S
        self.endpoint = ""
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            m = re.search(r"serving example on (tcp://\S+)", line)
            if m:
                self.endpoint = m[1]
                break
        if not self.endpoint:
            self.stop()
            raise RuntimeError(f"hneuro serve did not start: {log.read_text()}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("serve") / "serve.log")
    yield s
    s.stop()


def device_sim(endpoint: str, out: Path) -> subprocess.Popen:
    """``hneuro device-sim`` against ``endpoint`` into ``out``, its stdout a pipe."""
    return subprocess.Popen([sys.executable, "-m", "hneuro.cli", "device-sim", "example",
                             *SETTINGS, "--connect", endpoint, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
