"""``hneuro serve``: the controller behind a ZeroMQ socket, answering a device's measurements.

One :class:`~hneuro.sim.closedloop.ClosedLoop` is built once for the controller's side; the
device's loop (``hneuro device-sim``, or a lab's own) talks to it in the messages of
:mod:`hneuro.device.protocol` over a ROUTER socket (a peer may be DEALER or REQ). Per
measurement the server does the device's work of :class:`ClosedLoop` in its order:
:meth:`~ClosedLoop.decide`, send the command, then :meth:`~ClosedLoop.after_command` (the
estimator's prediction and the next RTI preparation) while the device applies it. A ``start``
message begins a swing: :meth:`~ClosedLoop.begin_controller` resets the controller and prepares
its first plan before toe-off.

What the server cannot take it refuses and logs (:meth:`ControllerServer.handle`), never
crashing, never commanding: a malformed message, a measurement older than one period
(``sent_wall_s`` against this machine's clock), one out of order, one before ``start``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hneuro.device import protocol as P
from hneuro.io.errors import ConfigError
from hneuro.io.names import ACTUATORS
from hneuro.model.layout import pack_state
from hneuro.sim.closedloop import ClosedLoop

LOG = logging.getLogger("hneuro.device.server")
POLL_MS = 100  # how often the loop looks up from an idle socket (a stop request, a signal)

Reply = dict[str, Any]


class ControllerServer:
    """The protocol's server side over one built ``loop`` (its scenario configured), without
    the socket: :meth:`handle` takes one frame and returns the answer and the work to do once
    the answer has left. ``clock``: the wall clock stale measurements are judged by."""

    def __init__(self, loop: ClosedLoop, clock: Callable[[], float] = time.time):
        if loop.scenario.sensing.full_state:
            raise ConfigError(loop.file, "sensing.full_state", "a device measures q and q̇ "
                              "only: serve a scenario without full_state")
        self.loop, self.clock = loop, clock
        ctl = loop.controller
        self.dt, self.subject = ctl.dt, loop.subject.name
        self.n_max = int(math.ceil(loop.scenario.time_limit / ctl.dt))
        self.refusals = 0
        self.swings = 0
        self._greeted = False
        self._started = False
        self._last_seq: int | None = None
        self._last_k = -1
        self._plan_age = 0
        self._halved0 = 0

    # ------------------------------------------------------------ one message
    def handle(self, frame: bytes) -> tuple[Reply, Callable[[], None] | None]:
        """The answer to one frame, and the work to run after sending it (None: none). Every
        problem is a ``refused`` answer, logged; nothing raises."""
        received = self.clock()
        try:
            msg = P.decode(frame, P.DEVICE_MESSAGES)
            return getattr(self, f"_on_{msg['type']}")(msg, received)
        except P.ProtocolError as exc:
            return self._refuse(exc.reason, exc.seq), None
        except Exception as exc:  # the controller's own failure: refuse, keep serving
            LOG.exception("controller error")
            return self._refuse(f"controller error: {type(exc).__name__}: {exc}", None), None

    def _refuse(self, reason: str, seq: int | None) -> Reply:
        self.refusals += 1
        LOG.warning("refused (seq %s): %s", seq, reason)
        return {"type": "refused", "reason": reason, "seq": seq}

    def _on_hello(self, msg: dict, received: float) -> tuple[Reply, None]:
        if msg["protocol"] != P.PROTOCOL_VERSION:
            raise P.ProtocolError(f"protocol version {msg['protocol']}: this server speaks "
                                  f"version {P.PROTOCOL_VERSION}")
        if msg["subject"] != self.subject:
            raise P.ProtocolError(f"subject {msg['subject']!r}: this server's controller is "
                                  f"for {self.subject!r}")
        self._greeted, self._started = True, False
        self._last_seq = None
        LOG.info("hello from %s", msg.get("client", "a device"))
        ctl = self.loop.controller
        return {"type": "ready", "protocol": P.PROTOCOL_VERSION, "subject": self.subject,
                "dt_s": ctl.dt, "horizon": ctl.N, "actuators": list(ACTUATORS),
                "time_limit_s": float(self.loop.scenario.time_limit)}, None

    def _need(self, greeted: bool = True, started: bool = False) -> None:
        if greeted and not self._greeted:
            raise P.ProtocolError("no handshake: send hello first")
        if started and not self._started:
            raise P.ProtocolError("no swing started: send start first")

    def _on_start(self, msg: dict, received: float) -> tuple[Reply, None]:
        self._need()
        start_time = self.loop.begin_controller()
        self._started, self._last_k, self._plan_age = True, -1, 0
        self._halved0 = self.loop.controller.solver.counters()["halved_steps"]
        self.swings += 1
        LOG.info("swing %d: first plan in %.1f ms", self.swings, 1e3 * start_time)
        return {"type": "started", "start_time_s": float(start_time)}, None

    def _in_order(self, msg: dict, received: float) -> None:
        seq = msg["seq"]
        if self._last_seq is not None and seq <= self._last_seq:
            raise P.ProtocolError(f"out of order: seq {seq} after {self._last_seq}", seq)
        if "sent_wall_s" in msg:
            age = received - msg["sent_wall_s"]
            if abs(age) > self.dt:
                what = "stale" if age > 0 else "from the future"
                raise P.ProtocolError(f"{what}: sent {1e3 * age:.1f} ms before it was "
                                      f"received, more than one period ({1e3 * self.dt:g} ms)",
                                      seq)
        self._last_seq = seq

    def _on_measurement(self, msg: dict, received: float
                        ) -> tuple[Reply, Callable[[], None] | None]:
        self._need(started=True)
        seq = msg["seq"]
        k = int(round(msg["t_s"] / self.dt))
        if k <= self._last_k:
            raise P.ProtocolError(f"out of order: t_s = {msg['t_s']:g} s is step {k}, not after "
                                  f"step {self._last_k}", seq)
        if not 0 <= k < self.n_max:
            raise P.ProtocolError(f"t_s = {msg['t_s']:g} s is outside the swing (0 … "
                                  f"{self.n_max * self.dt:g} s)", seq)
        self._in_order(msg, received)
        loop, ctl = self.loop, self.loop.controller
        q, dq = np.asarray(msg["q"], float), np.asarray(msg["dq"], float)
        if "felt_latency_s" in msg:  # what the last command's latency was, at the device
            loop.note_latency(float(msg["felt_latency_s"]))
        s_ctl, d = loop.decide(k, q, dq)
        self._last_k = k
        self._plan_age = 0 if not d.fallback else self._plan_age + 1
        toe = loop.predicted_toe(d)
        held = ctl.held_input()
        reply: Reply = {
            "type": "command", "seq": seq, "u": d.u, "u_next": held,
            "plan_age": self._plan_age, "received_wall_s": received,
            "decide_s": self.clock() - received, "s_ctl": s_ctl,
            "solve_time_s": float(d.solve_time_s),
            "preparation_time_s": float(d.preparation_time_s),
            "feedback_time_s": float(d.feedback_time_s), "iterations": int(d.iterations),
            "status": str(d.status), "fallback": bool(d.fallback),
            "slack_active": bool(d.slack_active), "toe_path": toe,
            "model_row": ctl.parameters(k)[0], **self._controller_numbers()}
        if loop.filtering:
            ekf = loop.ekf
            reply |= {"mu_std": ekf.mu_std, "log_theta": ekf.log_parameters,
                      "log_theta_std": ekf.log_parameter_std}
        reply["sent_wall_s"] = self.clock()
        return reply, lambda: loop.after_command(k, s_ctl, d)

    def _controller_numbers(self) -> Reply:
        ctl = self.loop.controller
        return {"accel_bias_inf": float(self.loop.observer.d_inf),
                "halved_steps": int(ctl.solver.counters()["halved_steps"] - self._halved0)}

    def _on_end(self, msg: dict, received: float) -> tuple[Reply, None]:
        self._need(started=True)
        self._in_order(msg, received)
        loop = self.loop
        q, dq = np.asarray(msg["q"], float), np.asarray(msg["dq"], float)
        if loop.filtering:  # the belief as ClosedLoop forms it: the EKF takes q, q̇ in first
            loop.ekf.update(q, dq)
        s_ctl = pack_state(q, dq, loop.estimator.a, loop.estimator.mu)
        self._started = False
        LOG.info("swing %d ended after step %d", self.swings, self._last_k)
        return {"type": "ended", "seq": msg["seq"], "s_ctl": s_ctl,
                **self._controller_numbers()}, None


def serve(server: ControllerServer, endpoint: str, *, stop: Callable[[], bool] = lambda: False,
          on_bound: Callable[[str], None] | None = None) -> None:
    """Answer on ``endpoint`` (bound, a ROUTER socket) until ``stop()`` is true (checked every
    :data:`POLL_MS`). ``on_bound(endpoint)``: called once bound, with the endpoint it bound
    (a ``*`` port resolved)."""
    import zmq
    from threadpoolctl import threadpool_limits

    from hneuro.sim.closedloop import BLAS_THREADS

    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.ROUTER)
    sock.setsockopt(zmq.LINGER, 0)
    try:
        sock.bind(endpoint)
    except zmq.ZMQError as exc:
        sock.close()
        raise ConfigError(None, "--bind", f"cannot bind {endpoint}: {exc}") from None
    bound = sock.getsockopt_string(zmq.LAST_ENDPOINT)
    if on_bound is not None:
        on_bound(bound)
    poller = zmq.Poller()
    poller.register(sock, zmq.POLLIN)
    try:
        with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):
            while not stop():
                if not poller.poll(POLL_MS):
                    continue
                frames = sock.recv_multipart()
                # ROUTER: [peer, (b"" from a REQ peer), payload]; the answer keeps the envelope
                envelope, payload = frames[:-1], frames[-1]
                reply, after = server.handle(payload)
                sock.send_multipart([*envelope, P.encode(reply)])
                if after is not None:
                    after()
    finally:
        sock.close()
