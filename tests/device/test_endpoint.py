"""Loopback unless asked otherwise; a broken endpoint or subject is one line and exit 2."""

from __future__ import annotations

import pytest

from hneuro.cli import main
from hneuro.device.endpoint import check_endpoint
from hneuro.io.errors import ConfigError


@pytest.mark.parametrize("endpoint", ["tcp://127.0.0.1:5555", "tcp://localhost:1",
                                      "tcp://[::1]:5555", "tcp://127.0.0.1:*", "ipc:///tmp/h"])
def test_loopback_endpoints_need_no_flag(endpoint):
    assert check_endpoint(endpoint, option="--bind", allow_remote=False) == endpoint


@pytest.mark.parametrize("endpoint", ["tcp://0.0.0.0:5555", "tcp://*:5555",
                                      "tcp://10.0.0.5:5555"])
def test_other_hosts_need_allow_remote(endpoint):
    with pytest.raises(ConfigError, match="not loopback.*--allow-remote"):
        check_endpoint(endpoint, option="--bind", allow_remote=False)
    assert check_endpoint(endpoint, option="--bind", allow_remote=True) == endpoint


@pytest.mark.parametrize("endpoint,problem", [("127.0.0.1:5555", "is not an endpoint"),
                                              ("tcp://127.0.0.1:0x", "is not an endpoint"),
                                              ("tcp://127.0.0.1:70000", "out of range"),
                                              ("ipc://", "is not an endpoint")])
def test_broken_endpoints_are_named(endpoint, problem):
    with pytest.raises(ConfigError, match=problem):
        check_endpoint(endpoint, option="--connect", allow_remote=True)


@pytest.mark.parametrize("argv,said", [
    (["serve", "example", "--bind", "tcp://0.0.0.0:5555"], "--bind: tcp://0.0.0.0:5555 is not "
                                                          "loopback"),
    (["serve", "no_such_subject"], "no_such_subject: file not found"),
    (["device-sim", "example", "--connect", "nowhere", "--out", "OUT"], "--connect: 'nowhere' "
                                                                      "is not an endpoint"),
    (["device-sim", "no_such_subject", "--out", "OUT"], "no_such_subject: file not found"),
    (["serve", "example", "--set", "controller.latency=late"], "none, measured or a number"),
])
def test_bad_input_is_one_line_and_exit_2(argv, said, tmp_path, capsys):
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert said in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
