"""The device protocol: the messages between a device's loop and ``hneuro serve``, declared once.

Every message is one ZeroMQ frame holding one msgpack map with a ``"type"`` entry; its other
entries are declared in :data:`MESSAGES` (name, kind, length, unit, meaning), which both sides
check with :func:`check` and which ``docs/device.md`` shows (:func:`schema_markdown`). A version
that changes a message's entries changes :data:`PROTOCOL_VERSION`; the handshake (``hello`` →
``ready``) refuses a peer of another version or another subject.

The server refuses — answers ``{"type": "refused", "reason": …, "seq": …}`` and logs it, never
a command — every message it cannot take: malformed (not msgpack, not a map, an unknown type, a
missing entry, a wrong type or length, a non-finite number), stale (``sent_wall_s`` older than
one control period on the server's clock; on loopback both share it) or out of order (``seq``
not above the last one taken, or ``t_s`` not after the last step's).

SI units throughout; vectors are msgpack arrays of floats in the orders of
:mod:`hneuro.io.names` (joints hip, knee, ankle; actuators hm, kf, ke, km, pf, df).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import msgpack

from hneuro.io.names import ACTUATORS, FES_MUSCLES, JOINTS, MOTORS

PROTOCOL_VERSION = 1
DEFAULT_PORT = 5555
DEFAULT_ENDPOINT = f"tcp://127.0.0.1:{DEFAULT_PORT}"
N_STATE = 16  # the controller's state: q, q̇ (3 + 3), activations (6), fatigue (4)


class ProtocolError(ValueError):
    """A message that does not follow :data:`MESSAGES`; ``seq``: its sequence number when it
    could be read (None otherwise)."""

    def __init__(self, reason: str, seq: int | None = None):
        self.reason, self.seq = reason, seq
        super().__init__(reason)


@dataclass(frozen=True)
class Entry:
    """One entry of a message. ``kind``: int, float (finite), str, bool, strs (a list of
    strings), vector (a list of finite floats: ``length`` of them, or any number when None),
    path (a list of [x, z] pairs of finite floats). ``optional``: may be absent;
    ``nullable``: may be nil."""

    name: str
    kind: str
    unit: str
    meaning: str
    length: int | None = None
    optional: bool = False
    nullable: bool = False


@dataclass(frozen=True)
class Message:
    """One message type: who sends it (``device`` or ``server``), what it is for, its entries
    (``type`` excluded)."""

    type: str
    sender: str
    meaning: str
    entries: tuple[Entry, ...]


_SEQ = Entry("seq", "int", "1", "the device's sequence number: strictly increasing over a "
             "connection")
_Q = Entry("q", "vector", "rad", "measured joint angles (hip, knee, ankle)", len(JOINTS))
_DQ = Entry("dq", "vector", "rad/s", "measured joint rates (hip, knee, ankle)", len(JOINTS))
_S_CTL = Entry("s_ctl", "vector", "SI", "the state the controller worked from: q, q̇, "
               "activations (actuator order), fatigue μ (kf, ke, pf, df)", N_STATE)
_OBSERVER = Entry("accel_bias_inf", "float", "rad/s²", "the bias observer's largest estimate "
                  "so far (0 without observer)")
_HALVED = Entry("halved_steps", "int", "1", "the solver's halved steps since the swing began")

MESSAGES: dict[str, Message] = {m.type: m for m in (
    Message("hello", "device", "first message of a connection: who the device is", (
        Entry("protocol", "int", "1", f"the protocol version the device speaks "
              f"({PROTOCOL_VERSION})"),
        Entry("subject", "str", "", "the subject the device expects the controller to be for "
              "(its name, as in the subject file)"),
        Entry("client", "str", "", "free text naming the device's software", optional=True),
    )),
    Message("ready", "server", "answers hello when both sides name the same subject and "
            "protocol version (else refused)", (
        Entry("protocol", "int", "1", "the server's protocol version"),
        Entry("subject", "str", "", "the controller's subject"),
        Entry("dt_s", "float", "s", "the control period: one measurement per period"),
        Entry("horizon", "int", "1", "the MPC's horizon N (control steps)"),
        Entry("actuators", "strs", "", "the order of u: motors hm, km (fraction of peak "
              "torque, −1…1) and stimulation kf, ke, pf, df (fraction of the maximum, 0…1)"),
        Entry("time_limit_s", "float", "s", "the swing's longest duration (steps past it are "
              "refused)"),
    )),
    Message("start", "device", "a swing begins (before toe-off): the server resets the "
            "controller and prepares its first plan", ()),
    Message("started", "server", "answers start: the first plan is ready, toe-off may come", (
        Entry("start_time_s", "float", "s", "the first plan's preparation time"),
    )),
    Message("measurement", "device", "one control period's measurement, sent at the period's "
            "start", (
        _SEQ,
        Entry("t_s", "float", "s", "device time since toe-off (the control step is "
              "round(t_s / dt_s))"),
        Entry("sent_wall_s", "float", "s", "wall-clock time of sending (Unix epoch): the "
              "server refuses one older than one period"),
        _Q, _DQ,
        Entry("felt_latency_s", "float", "s", "how far into the previous period its command "
              "took effect (the device's clock): with latency = \"measured\" the server's "
              "latency compensation expects the median of the last ones", optional=True),
        Entry("tau", "vector", "N·m", "measured motor torques (hm, km), when the device "
              "measures them (checked, not used by this controller)", len(MOTORS),
              optional=True),
    )),
    Message("command", "server", "answers a measurement: the input for the rest of its "
            "period, and what the device needs to record the step", (
        Entry("seq", "int", "1", "the measurement answered"),
        Entry("u", "vector", "1", "the input, actuator order (hm, kf, ke, km, pf, df), within "
              "bounds", len(ACTUATORS)),
        Entry("u_next", "vector", "1", "the plan's next input: what to apply for the next "
              "period if its command misses it", len(ACTUATORS), nullable=True),
        Entry("plan_age", "int", "steps", "how old the plan u comes from is: 0 a fresh solve, "
              "n after n failed solves (the previous plan's next inputs)"),
        Entry("received_wall_s", "float", "s", "wall-clock time the measurement was taken in"),
        Entry("sent_wall_s", "float", "s", "wall-clock time of sending this command"),
        Entry("decide_s", "float", "s", "the server's measurement-to-command time"),
        _S_CTL,
        Entry("solve_time_s", "float", "s", "the solver's work for this step (preparation + "
              "feedback)"),
        Entry("preparation_time_s", "float", "s", "its part without the measurement"),
        Entry("feedback_time_s", "float", "s", "its part after the measurement"),
        Entry("iterations", "int", "1", "the solver's iterations"),
        Entry("status", "str", "", "the solver's status"),
        Entry("fallback", "bool", "", "the solve failed: u is the previous plan's next input"),
        Entry("slack_active", "bool", "", "a barrier's slack was used"),
        Entry("toe_path", "path", "m", "the predicted toe path, N + 1 points [x, z]",
              nullable=True),
        Entry("model_row", "vector", "1", "the parameter row the controller's model predicted "
              "this step from (the device's ω meter uses it)"),
        _OBSERVER, _HALVED,
        Entry("mu_std", "vector", "1", "the EKF's σ of μ (kf, ke, pf, df), with [estimator] "
              "kind = ekf", len(FES_MUSCLES), optional=True),
        Entry("log_theta", "vector", "1", "the EKF's estimated log-ratios of the person's "
              "numbers (hneuro.io.names.ESTIMATED_PARAMETERS)", optional=True),
        Entry("log_theta_std", "vector", "1", "their σ", optional=True),
    )),
    Message("end", "device", "the swing ended (landing or time limit): the last measurement", (
        _SEQ, _Q, _DQ,
    )),
    Message("ended", "server", "answers end: the controller's belief at the swing's end", (
        Entry("seq", "int", "1", "the end message answered"),
        _S_CTL, _OBSERVER, _HALVED,
    )),
    Message("refused", "server", "answers any message the server does not take (logged); no "
            "command follows", (
        Entry("reason", "str", "", "why: malformed, stale, out of order, wrong subject or "
              "version, no swing started, …"),
        Entry("seq", "int", "1", "the refused message's seq when it could be read",
              nullable=True),
    )),
)}
DEVICE_MESSAGES = tuple(t for t, m in MESSAGES.items() if m.sender == "device")
SERVER_MESSAGES = tuple(t for t, m in MESSAGES.items() if m.sender == "server")


def encode(message: dict[str, Any]) -> bytes:
    """One message as its msgpack frame (numpy arrays and scalars as plain lists and
    numbers)."""
    return msgpack.packb({k: _plain(v) for k, v in message.items()}, use_bin_type=True)


def _plain(v: Any) -> Any:
    if hasattr(v, "tolist"):  # numpy arrays and scalars
        return v.tolist()
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    return v


def decode(frame: bytes, expect: tuple[str, ...] | None = None) -> dict[str, Any]:
    """The message in ``frame``, checked (:func:`check`); ``expect``: the types accepted
    (default: any declared). Raises :class:`ProtocolError`."""
    try:
        msg = msgpack.unpackb(frame, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several types for broken input
        raise ProtocolError(f"malformed: not a msgpack message ({type(exc).__name__})") from None
    return check(msg, expect)


def check(msg: Any, expect: tuple[str, ...] | None = None) -> dict[str, Any]:
    """``msg`` if it is a declared message of one of the ``expect`` types with every entry
    present (unless optional), of its kind and length, finite; else :class:`ProtocolError`
    (reason ``malformed: …``). Unknown extra entries are allowed (a newer minor field)."""
    if not isinstance(msg, dict):
        raise ProtocolError("malformed: a message is a msgpack map")
    seq = msg.get("seq")
    seq = seq if isinstance(seq, int) and not isinstance(seq, bool) else None
    kind = msg.get("type")
    if not isinstance(kind, str) or kind not in MESSAGES:
        raise ProtocolError(f"malformed: unknown message type {kind!r}", seq)
    if expect is not None and kind not in expect:
        raise ProtocolError(f"malformed: a {kind!r} message is not expected here (expected "
                            f"{', '.join(expect)})", seq)
    for e in MESSAGES[kind].entries:
        if e.name not in msg:
            if e.optional:
                continue
            raise ProtocolError(f"malformed: {kind} lacks {e.name!r}", seq)
        problem = _problem(e, msg[e.name])
        if problem:
            raise ProtocolError(f"malformed: {kind}.{e.name} {problem}", seq)
    return msg


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _problem(e: Entry, v: Any) -> str | None:
    """What is wrong with value ``v`` of entry ``e`` (None: nothing)."""
    if v is None:
        return None if e.nullable else "is nil"
    if e.kind == "int":
        return None if isinstance(v, int) and not isinstance(v, bool) else "must be an integer"
    if e.kind == "float":
        return None if _number(v) else "must be a finite number"
    if e.kind == "str":
        return None if isinstance(v, str) else "must be a string"
    if e.kind == "bool":
        return None if isinstance(v, bool) else "must be true or false"
    if not isinstance(v, list):
        return "must be an array"
    if e.kind == "strs":
        return None if all(isinstance(x, str) for x in v) else "must hold strings"
    if e.kind == "vector":
        if e.length is not None and len(v) != e.length:
            return f"must hold {e.length} numbers, got {len(v)}"
        return None if all(_number(x) for x in v) else "must hold finite numbers"
    if e.kind == "path":
        ok = all(isinstance(p, list) and len(p) == 2 and all(_number(x) for x in p) for p in v)
        return None if ok else "must hold [x, z] pairs of finite numbers"
    raise AssertionError(f"unknown kind {e.kind!r}")  # a declaration's own mistake


def schema_markdown() -> str:
    """The messages as markdown tables (docs/device.md's generated block)."""
    lines = [f"Protocol version {PROTOCOL_VERSION}. Every message has `type`; its other entries:"]
    for m in MESSAGES.values():
        to = "server" if m.sender == "device" else "device"
        lines += ["", f"**`{m.type}`** ({m.sender} → {to}): {m.meaning}.", ""]
        if not m.entries:
            lines.append("No other entries.")
            continue
        lines += ["| entry | kind | unit | meaning |", "|---|---|---|---|"]
        for e in m.entries:
            kind = e.kind + (f" ({e.length})" if e.length is not None else "")
            flags = ", ".join(f for f, on in (("optional", e.optional), ("or nil", e.nullable))
                              if on)
            kind += f", {flags}" if flags else ""
            lines.append(f"| `{e.name}` | {kind} | {e.unit or '—'} | {e.meaning} |")
    return "\n".join(lines)
