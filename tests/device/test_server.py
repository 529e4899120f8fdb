"""The server's side without a socket: the handshake, a swing's start, commands, and the
refusals (malformed, stale, out of order) after which it keeps serving."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest

from hneuro.device import protocol as P
from hneuro.device.server import ControllerServer
from hneuro.io.errors import ConfigError
from hneuro.io.scenario import load_scenario, override
from hneuro.sim.closedloop import ClosedLoop

PAPER = override(load_scenario("paper"), {"controller.horizon": 10, "controller.solver": "rti"})


class Clock:
    def __init__(self):
        self.now = 1.7e9

    def __call__(self):
        return self.now


@pytest.fixture(scope="module")
def loop(example_subject):
    return ClosedLoop(example_subject, PAPER)


def _ask(server, msg):
    reply, after = server.handle(P.encode(msg) if isinstance(msg, dict) else msg)
    if after is not None:
        after()
    return P.decode(P.encode(reply), P.SERVER_MESSAGES)  # every answer follows the schema


def _measurement(loop, seq, k, sent):
    s0 = loop.initial_state()
    return {"type": "measurement", "seq": seq, "t_s": k * loop.controller.dt,
            "sent_wall_s": sent, "q": s0[:3], "dq": s0[3:6]}


def test_handshake_start_command_and_refusals(loop, caplog):
    clock = Clock()
    server = ControllerServer(loop, clock)
    # before the handshake, and a handshake for another subject or version
    assert _ask(server, {"type": "start"})["reason"] == "no handshake: send hello first"
    wrong = _ask(server, {"type": "hello", "protocol": P.PROTOCOL_VERSION, "subject": "small"})
    assert wrong["type"] == "refused" and "for 'example'" in wrong["reason"]
    old = _ask(server, {"type": "hello", "protocol": 0, "subject": "example"})
    assert "protocol version 0" in old["reason"]
    ready = _ask(server, {"type": "hello", "protocol": P.PROTOCOL_VERSION, "subject": "example"})
    assert ready["type"] == "ready" and ready["dt_s"] == loop.controller.dt
    assert ready["actuators"] == ["hm", "kf", "ke", "km", "pf", "df"]
    early = _ask(server, _measurement(loop, 1, 0, clock.now))
    assert early["reason"] == "no swing started: send start first"
    assert _ask(server, {"type": "start"})["type"] == "started"

    first = _ask(server, _measurement(loop, 1, 0, clock.now))
    assert first["type"] == "command" and first["seq"] == 1 and first["plan_age"] == 0
    assert len(first["u"]) == 6 and len(first["toe_path"]) == loop.controller.N + 1

    refusals = {
        "malformed": b"\x93garbage",
        "nan": _measurement(loop, 2, 1, clock.now) | {"q": [0.1, math.nan, 0.2]},
        "length": _measurement(loop, 2, 1, clock.now) | {"dq": [0.0, 0.0]},
        "stale": _measurement(loop, 2, 1, clock.now - 1.5 * loop.controller.dt),
        "out of order": _measurement(loop, 1, 1, clock.now),  # seq 1 again
        "step again": _measurement(loop, 2, 0, clock.now),  # t_s of step 0 again
    }
    for what, msg in refusals.items():
        reply = _ask(server, msg)
        assert reply["type"] == "refused", what
    assert [r for r in caplog.messages if r.startswith("refused")][-6:]  # each one logged
    assert "stale" in _ask(server, refusals["stale"])["reason"]
    assert "out of order: seq 1 after 1" in _ask(server, refusals["out of order"])["reason"]
    # and it keeps serving: the next measurement in order gets its command
    second = _ask(server, _measurement(loop, 2, 1, clock.now))
    assert second["type"] == "command" and second["seq"] == 2
    ended = _ask(server, {"type": "end", "seq": 3, "q": [0.0] * 3, "dq": [0.0] * 3})
    assert ended["type"] == "ended" and len(ended["s_ctl"]) == 16
    assert server.refusals == 12


def test_the_commands_are_the_in_process_loops(loop):
    """decide → send → after_command over the protocol gives ClosedLoop's decisions."""
    clock = Clock()
    server = ControllerServer(loop, clock)
    _ask(server, {"type": "hello", "protocol": P.PROTOCOL_VERSION, "subject": "example"})
    _ask(server, {"type": "start"})
    got = [_ask(server, _measurement(loop, k + 1, k, clock.now))["u"] for k in range(3)]
    loop.begin_controller()
    s0 = loop.initial_state()
    want = []
    for k in range(3):
        s_ctl, d = loop.decide(k, s0[:3], s0[3:6])
        want.append(d.u)
        loop.after_command(k, s_ctl, d)
    np.testing.assert_array_equal(np.array(got), np.array(want))


def test_a_full_state_scenario_is_not_served(example_subject):
    sc = override(PAPER, {"sensing.full_state": True})
    with pytest.raises(ConfigError, match="measures q and q̇ only"):
        ControllerServer(ClosedLoop(example_subject, sc))


def test_a_controller_error_is_a_refusal(loop, monkeypatch):
    clock = Clock()
    server = ControllerServer(loop, clock)
    _ask(server, {"type": "hello", "protocol": P.PROTOCOL_VERSION, "subject": "example"})
    _ask(server, {"type": "start"})

    def broken(*args):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(loop, "decide", broken)
    reply = _ask(server, _measurement(loop, 1, 0, clock.now))
    assert reply["type"] == "refused" and "solver exploded" in reply["reason"]
    assert msgpack.unpackb(P.encode(reply))["seq"] is None


def test_the_latency_the_device_felt_is_what_a_measured_loop_compensates(example_subject):
    loop = ClosedLoop(example_subject, override(PAPER, {"controller.latency": "measured"}))
    server = ControllerServer(loop, Clock())
    _ask(server, {"type": "hello", "protocol": P.PROTOCOL_VERSION, "subject": "example"})
    _ask(server, {"type": "start"})
    assert loop.expected_latency() == 0.0  # nothing felt yet
    for k, felt in enumerate((0.004, 0.006, 0.005)):
        reply = _ask(server, _measurement(loop, k + 1, k, server.clock())
                     | {"felt_latency_s": felt})
        assert reply["type"] == "command"
    assert loop.expected_latency() == pytest.approx(0.005)  # their median
