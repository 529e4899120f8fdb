"""The message schema: what it accepts and refuses, its frames, and the guide's copy of it."""

from __future__ import annotations

import math
import re
from pathlib import Path

import msgpack
import numpy as np
import pytest

from hneuro.device import protocol as P

DOCS = Path(__file__).resolve().parents[2] / "docs" / "device.md"


def _measurement(**change):
    msg = {"type": "measurement", "seq": 3, "t_s": 0.04, "sent_wall_s": 1.7e9,
           "q": [0.1, 0.2, 0.3], "dq": [0.0, 0.0, 0.0]}
    return msg | change


def test_a_measurement_round_trips_with_numpy_arrays():
    frame = P.encode(_measurement(q=np.array([0.1, 0.2, 0.3]), seq=np.int64(3)))
    assert P.decode(frame) == _measurement()


@pytest.mark.parametrize("change,reason", [
    ({"q": [0.1, 0.2]}, "measurement.q must hold 3 numbers, got 2"),
    ({"dq": [0.0, math.nan, 0.0]}, "measurement.dq must hold finite numbers"),
    ({"seq": 1.5}, "measurement.seq must be an integer"),
    ({"seq": True}, "measurement.seq must be an integer"),
    ({"t_s": "0.04"}, "measurement.t_s must be a finite number"),
    ({"sent_wall_s": math.inf}, "measurement.sent_wall_s must be a finite number"),
    ({"q": None}, "measurement.q is nil"),
    ({"tau": [1.0, 2.0, 3.0]}, "measurement.tau must hold 2 numbers"),
    ({"type": "teleport"}, "unknown message type 'teleport'"),
])
def test_malformed_entries_are_named(change, reason):
    with pytest.raises(P.ProtocolError, match=re.escape(reason)):
        P.check(_measurement(**change))


def test_missing_entries_frames_and_directions():
    msg = _measurement()
    del msg["dq"]
    with pytest.raises(P.ProtocolError, match="measurement lacks 'dq'") as err:
        P.check(msg)
    assert err.value.seq == 3  # the refusal can still name the message
    with pytest.raises(P.ProtocolError, match="not a msgpack message"):
        P.decode(b"\xc1 not msgpack")
    with pytest.raises(P.ProtocolError, match="a message is a msgpack map"):
        P.decode(msgpack.packb([1, 2, 3]))
    with pytest.raises(P.ProtocolError, match="not expected here"):
        P.decode(P.encode({"type": "refused", "reason": "x", "seq": None}), P.DEVICE_MESSAGES)
    assert P.check(_measurement(tau=[1.0, -2.0]))["tau"] == [1.0, -2.0]  # optional, checked


def test_every_message_type_has_one_sender():
    assert set(P.DEVICE_MESSAGES) == {"hello", "start", "measurement", "end"}
    assert set(P.SERVER_MESSAGES) == {"ready", "started", "command", "ended", "refused"}


def test_the_guide_shows_the_declared_schema():
    text = DOCS.read_text(encoding="utf-8")
    m = re.search(r"<!-- protocol -->\n(?P<block>.*?)\n<!-- /protocol -->", text, re.S)
    assert m, "docs/device.md has no <!-- protocol --> … <!-- /protocol --> block"
    assert m["block"] == P.schema_markdown(), (
        "docs/device.md's message tables are stale: paste "
        "python -c 'from hneuro.device.protocol import schema_markdown as s; print(s())'")


def test_the_guide_lists_device_csv_and_its_client_runs(capsys):
    """docs/device.md's columns of device.csv, and its minimal client against a real server
    (tests/test_docs.py checks its output too)."""
    from hneuro.device.devicesim import DEVICE_COLUMNS
    from tests.docs_blocks import file_blocks

    text = DOCS.read_text(encoding="utf-8")
    for name, unit, meaning in DEVICE_COLUMNS:
        assert f"| `{name}` | {unit} | {meaning} |" in text
    client = [b for b in file_blocks(DOCS, DOCS.parents[1]) if b.lang == "python"]
    assert len(client) == 1
    exec(compile(client[0].code, client[0].where, "exec"), {"__name__": "__docs__"})
    printed = capsys.readouterr().out.splitlines()
    assert printed[:2] == ["ready", "started"] and printed[-1] == "out of order: seq 3 after 3"
    assert [line.split()[:2] for line in printed[2:5]] == [["command", str(k)] for k in (1, 2, 3)]
