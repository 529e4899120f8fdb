"""``hneuro device-sim``: a simulated device that flies one swing against ``hneuro serve``.

The device is the person's side of a :class:`~hneuro.sim.closedloop.ClosedLoop` (the plant as
the loop builds it: ``--plant-subject``, ``[mismatch]``; the sensor's noise and delay; the
disturbance) run in wall-clock time at the scenario's control period. Each period it measures,
sends the measurement (:mod:`hneuro.device.protocol`), and applies the answer:

- ``[controller] latency`` a fixed number L: from L into the period, as
  :func:`~hneuro.sim.closedloop.apply_period` does in process — or from its arrival when it
  comes later than L (counted: ``fixed_latency_overruns``); ``"measured"`` or ``"none"``: from
  its arrival;
- no command by the period's end (or a refusal): a **deadline miss**, the last plan's next input
  (the last command's ``u_next``) for the whole period;
- **watchdog**: no fresh command within :data:`WATCHDOG_PERIODS` periods of the last one (or of
  toe-off) → stimulation off (every FES input 0) and the motors in a damped hold
  (:func:`damped_hold`) from that moment to the swing's end, latched; logged, and the run's
  ``summary.json`` says so (``status`` "watchdog", ``error`` when and why).

It writes a normal run folder (:class:`~hneuro.sim.recorder.SwingRecorder`, the controller's
numbers taken from the server's messages) plus ``device.csv`` (:data:`DEVICE_COLUMNS`, one row per
period) and ``device.json`` (:class:`DeviceRun`'s summary: deadline misses, latency p50 / p99 /
max, the watchdog).
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hneuro.control.controller import Decision
from hneuro.device import protocol as P
from hneuro.io.atomic import atomic_path, write_text_atomic
from hneuro.io.errors import ConfigError
from hneuro.io.names import ACTUATORS, FES_MUSCLES
from hneuro.model.layout import MU, A, Q, pack_state
from hneuro.model.plant import PlantDiverged
from hneuro.sim.closedloop import STOP_TOLERANCE_M2, ClosedLoop, StepTiming, apply_period
from hneuro.sim.recorder import RunResult, SwingRecorder

WATCHDOG_PERIODS = 1.5  # no fresh command for this many periods: stimulation off, damped hold
HOLD_GAIN = 0.05  # the damped hold's motor command per rad/s of joint rate (fraction of peak)
HOLD_LIMIT = 0.3  # … at most this fraction of the motor's peak torque
HANDSHAKE_TIMEOUT_S = 60.0  # the server may still be building its controller
END_TIMEOUT_S = 1.0  # the server's answer to "end"
DEVICE_FILE, DEVICE_SUMMARY_FILE = "device.csv", "device.json"
_MOTOR_JOINT = {"hm": 0, "km": 1}  # the joint each motor drives (hip, knee)
_FES = [ACTUATORS.index(m) for m in FES_MUSCLES]

# device.csv: (name, unit, meaning), one row per control period
DEVICE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("t_s", "s", "device time of the period's start (since toe-off)"),
    ("seq", "1", "the measurement's sequence number (-1: none sent, the watchdog had tripped)"),
    ("fresh", "1", "1: this period's command arrived within the period"),
    ("latency_s", "s", "measurement sent → its command received (NaN: none)"),
    ("applied_latency_s", "s", "when the new command took effect in the period (the period: "
     "missed)"),
    ("command_age_s", "s", "at the period's end, the time since the newest fresh command "
     "arrived"),
    ("plan_age", "steps", "the server's plan age of the command in force (-1: none)"),
    ("deadline_miss", "1", "1: no command by the period's end (the last plan's next input)"),
    ("refused", "1", "1: the server refused this period's measurement"),
    ("watchdog", "1", "1: the watchdog has tripped (at the period's end)"),
    ("late_start_s", "s", "how late the period's measurement left against its schedule"),
    *((f"u_{a}", "1", f"the command in force at the period's end: {a}") for a in ACTUATORS),
)


def damped_hold(dq: np.ndarray, u_min: np.ndarray, u_max: np.ndarray) -> np.ndarray:
    """The watchdog's input: no stimulation (FES 0) and each motor opposing its joint's rate
    (:data:`HOLD_GAIN` per rad/s, at most :data:`HOLD_LIMIT`), within the bounds."""
    u = np.zeros(len(ACTUATORS))
    for motor, joint in _MOTOR_JOINT.items():
        u[ACTUATORS.index(motor)] = np.clip(-HOLD_GAIN * dq[joint], -HOLD_LIMIT, HOLD_LIMIT)
    return np.clip(u, u_min, u_max)


@dataclass
class DeviceRun:
    """A swing flown over the socket: the run's :class:`RunResult`, ``device.csv``'s rows and
    ``device.json``'s summary."""

    result: RunResult
    rows: list[dict[str, float]]
    summary: dict[str, Any] = field(default_factory=dict)

    def save(self, out_dir: str | Path) -> Path:
        out = self.result.save(out_dir)
        names = [c[0] for c in DEVICE_COLUMNS]
        with atomic_path(out / DEVICE_FILE) as tmp, open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            for row in self.rows:
                w.writerow([f"{row[n]:.10g}" for n in names])
        write_text_atomic(out / DEVICE_SUMMARY_FILE, json.dumps(self.summary, indent=2) + "\n")
        return out


class _EstimateView:
    """The server's estimator as its messages report it (a, μ from its belief s_ctl; the
    EKF's σ and ϑ when it filters): what :class:`SwingRecorder` reads of it."""

    def __init__(self, s0: np.ndarray):
        self.a, self.mu = s0[A].copy(), s0[MU].copy()
        self.mu_std = np.zeros(len(FES_MUSCLES))
        self.log_parameters = self.log_parameter_std = np.zeros(0)

    def take(self, s_ctl: np.ndarray, msg: dict[str, Any]) -> None:
        self.a, self.mu = s_ctl[A].copy(), s_ctl[MU].copy()
        if "mu_std" in msg:
            self.mu_std = np.asarray(msg["mu_std"], float)
            self.log_parameters = np.asarray(msg["log_theta"], float)
            self.log_parameter_std = np.asarray(msg["log_theta_std"], float)

    def state(self) -> None:  # the filter's state stays on the server
        return None


class _ObserverView:
    def __init__(self, time_constant_s: float):
        self.time_constant_s, self.d_inf = time_constant_s, 0.0


class _RemoteLoop:
    """The device's :class:`ClosedLoop` as the recorder reads it, with the controller's running
    numbers (estimator, observer) from the server's messages instead of its own."""

    def __init__(self, loop: ClosedLoop, s0: np.ndarray):
        self._loop = loop
        self.estimator = _EstimateView(s0)
        self.ekf = self.estimator if loop.filtering else None
        self.observer = _ObserverView(loop.observer.time_constant_s)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._loop, name)


class _Link:
    """A DEALER socket to the server: send a message, wait (polling, never blocking) for an
    answer to it."""

    def __init__(self, endpoint: str):
        import zmq

        self._zmq = zmq
        self.sock = zmq.Context.instance().socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        try:
            self.sock.connect(endpoint)
        except zmq.ZMQError as exc:
            self.sock.close()
            raise ConfigError(None, "--connect", f"cannot connect to {endpoint}: {exc}") from None
        self.poller = zmq.Poller()
        self.poller.register(self.sock, zmq.POLLIN)
        self.stray = 0  # answers to earlier messages (late commands), dropped

    def send(self, msg: dict[str, Any]) -> None:
        self.sock.send(P.encode(msg), self._zmq.NOBLOCK)

    def wait(self, until: float, seq: int | None = None) -> dict[str, Any] | None:
        """The next answer (to ``seq``, when given) before ``until`` (perf_counter), or None."""
        while True:
            left = until - time.perf_counter()
            if left <= 0 or not self.poller.poll(max(1, int(math.ceil(left * 1e3)))):
                if time.perf_counter() >= until:
                    return None
                continue
            try:
                msg = P.decode(self.sock.recv(self._zmq.NOBLOCK), P.SERVER_MESSAGES)
            except P.ProtocolError:
                self.stray += 1
                continue
            if seq is None or msg.get("seq") in (seq, None):
                return msg
            self.stray += 1

    def ask(self, msg: dict[str, Any], expect: str, timeout_s: float,
            endpoint: str) -> dict[str, Any]:
        self.send(msg)
        answer = self.wait(time.perf_counter() + timeout_s, msg.get("seq"))
        if answer is None:
            raise ConfigError(None, "--connect", f"no answer to {msg['type']} from {endpoint} "
                              f"within {timeout_s:g} s: is hneuro serve running there?")
        if answer["type"] == "refused":
            raise ConfigError(None, "--connect", f"the server refused {msg['type']}: "
                              f"{answer['reason']}")
        if answer["type"] != expect:
            raise ConfigError(None, "--connect", f"the server answered {msg['type']} with "
                              f"{answer['type']}, not {expect}")
        return answer

    def close(self) -> None:
        self.sock.close()


def handshake(link: _Link, loop: ClosedLoop, endpoint: str,
              timeout_s: float = HANDSHAKE_TIMEOUT_S) -> dict[str, Any]:
    """hello → ready: both name the same subject and protocol version, and the server's period
    is the scenario's (else :class:`ConfigError`)."""
    ready = link.ask({"type": "hello", "protocol": P.PROTOCOL_VERSION,
                      "subject": loop.subject.name, "client": "hneuro device-sim"},
                     "ready", timeout_s, endpoint)
    if ready["protocol"] != P.PROTOCOL_VERSION or ready["subject"] != loop.subject.name:
        raise ConfigError(None, "--connect", f"the server speaks protocol {ready['protocol']} for "
                          f"{ready['subject']!r}, this device {P.PROTOCOL_VERSION} for "
                          f"{loop.subject.name!r}")
    dt = loop.controller.dt
    if abs(ready["dt_s"] - dt) > 1e-12:
        raise ConfigError(None, "--connect", f"the server's control period is {ready['dt_s']:g} s, "
                          f"this device's scenario {dt:g} s: serve and device-sim must run the "
                          "same scenario")
    return ready


def fly(loop: ClosedLoop, endpoint: str, *, say: Callable[[str], None] = lambda s: None,
        timeout_s: float = HANDSHAKE_TIMEOUT_S) -> DeviceRun:
    """One swing of ``loop``'s configured scenario against the server at ``endpoint``, in
    wall-clock time (see the module's description)."""
    link = _Link(endpoint)
    try:
        handshake(link, loop, endpoint, timeout_s)
        say(f"connected to {endpoint}: protocol {P.PROTOCOL_VERSION}, {loop.subject.name}")
        started = link.ask({"type": "start"}, "started", timeout_s, endpoint)
        return _Swing(loop, link, endpoint, started["start_time_s"], say).fly()
    finally:
        link.close()


class _Swing:
    """One swing's wall-clock loop (:func:`fly`)."""

    def __init__(self, loop: ClosedLoop, link: _Link, endpoint: str, start_time_s: float,
                 say: Callable[[str], None]):
        self.loop, self.link, self.endpoint, self.say = loop, link, endpoint, say
        self.plant, s0, dist, peak = loop.begin_plant()
        self.remote = _RemoteLoop(loop, s0)
        self.rec = SwingRecorder(self.remote, s0, dist, peak, start_time_s)
        self.start_time_s = start_time_s
        sys = loop.plant_system
        self.u_min, self.u_max = sys.u_min, sys.u_max
        self.rows: list[dict[str, float]] = []
        self.latencies: list[float] = []
        self.decide: list[float] = []
        self.counts = dict.fromkeys(("deadline_misses", "refused", "fixed_latency_overruns"), 0)
        self.trip: dict[str, Any] | None = None

    def fly(self) -> DeviceRun:
        loop, ctl, plant, rec = self.loop, self.loop.controller, self.plant, self.rec
        dt, mode = ctl.dt, loop.scenario.controller.latency
        n_max = int(np.ceil(loop.scenario.time_limit / dt))
        landing = loop.reference.landing_point
        u_prev = plant.state[A].copy()  # in stance the device drove the initial activations
        u_held: np.ndarray | None = None
        s_ctl_last = plant.state.copy()
        halved = 0
        plan_age = -1
        error, reached = None, False
        t0 = time.perf_counter() + 0.002  # toe-off, device time 0
        wall0 = time.time() - time.perf_counter()  # perf_counter → wall clock
        last_fresh = 0.0  # [s] device time of the newest fresh command (toe-off: the first plan)
        self.say("toe-off")
        seq = 0
        felt: float | None = None  # how far into its period the last fresh command acted
        for k in range(n_max):
            t_k = k * dt
            _sleep_until(t0 + t_k)
            s = plant.state.copy()
            q, dq, _ = loop.sensor.measure()
            row = {"t_s": t_k, "seq": -1, "fresh": 0, "latency_s": math.nan,
                   "applied_latency_s": math.nan, "plan_age": plan_age, "deadline_miss": 0,
                   "refused": 0, "late_start_s": time.perf_counter() - t0 - t_k}
            u_before = u_prev
            timing: StepTiming | None = None
            d: Decision
            if self.trip is None:
                seq += 1
                row["seq"] = seq
                sent = time.perf_counter()
                self.link.send({"type": "measurement", "seq": seq, "t_s": t_k,
                                "sent_wall_s": wall0 + sent, "q": q, "dq": dq,
                                **({} if felt is None else {"felt_latency_s": felt})})
                watchdog_at = last_fresh + WATCHDOG_PERIODS * dt
                until = t0 + min(t_k + dt, watchdog_at)
                answer = self.link.wait(until, seq)
                arrived = time.perf_counter()
                if answer is not None and answer["type"] == "refused":
                    self.counts["refused"] += 1
                    row["refused"] = 1
                    self.say(f"refused (seq {seq}): {answer['reason']}")
                    answer = None
                    # a refusal is no command: wait out the period as a miss would
                    until = t0 + min(t_k + dt, watchdog_at)
                    _sleep_until(until)
                    arrived = time.perf_counter()
                if answer is not None and arrived - t0 - t_k >= dt:
                    self.link.stray += 1  # it came with the period's end: too late to apply
                    answer = None
                if answer is not None:  # a fresh command
                    offset = arrived - t0 - t_k
                    latency = arrived - sent
                    if isinstance(mode, float):
                        applied = mode if offset <= mode else offset
                        self.counts["fixed_latency_overruns"] += offset > mode
                    else:
                        applied = offset
                    last_fresh = arrived - t0
                    u = np.asarray(answer["u"], float)
                    u_held = (None if answer["u_next"] is None
                              else np.asarray(answer["u_next"], float))
                    s_ctl = np.asarray(answer["s_ctl"], float)
                    s_ctl_last = s_ctl
                    self.remote.estimator.take(s_ctl, answer)
                    self.remote.observer.d_inf = answer["accel_bias_inf"]
                    halved, plan_age = answer["halved_steps"], answer["plan_age"]
                    d = Decision(u, None, answer["fallback"], answer["solve_time_s"],
                                 answer["preparation_time_s"], answer["feedback_time_s"],
                                 answer["iterations"], answer["status"], answer["slack_active"])
                    toe = (None if answer["toe_path"] is None
                           else np.asarray(answer["toe_path"], float))
                    self.latencies.append(latency)
                    self.decide.append(answer["decide_s"])
                    felt = applied
                    row |= {"fresh": 1, "latency_s": latency, "applied_latency_s": applied,
                            "plan_age": plan_age}
                    do = StepTiming(latency, 0.0, applied, False, 0.0)
                    u_end = u
                else:  # no command in time: the last plan's next input, or the watchdog
                    waited = arrived - sent
                    u_miss = u_held if u_held is not None else u_prev
                    self.counts["deadline_misses"] += 1
                    row |= {"deadline_miss": 1, "applied_latency_s": dt}
                    toe, s_ctl = None, pack_state(q, dq, s_ctl_last[A], s_ctl_last[MU])
                    if t0 + watchdog_at <= arrived and t0 + watchdog_at < t0 + t_k + dt:
                        w = max(0.0, watchdog_at - t_k)  # the trip, into this period
                        self._trip(watchdog_at, wall0 + t0 + watchdog_at, wall0 + arrived,
                                   watchdog_at - last_fresh)
                        u_end = damped_hold(dq, self.u_min, self.u_max)
                        do = StepTiming(waited, 0.0, w, False, 0.0)
                        u_before = u_miss
                    else:
                        u_end = u_miss
                        do = StepTiming(waited, 0.0, dt, True, 0.0)
                        u_before = u_miss
                    d = Decision(u_end, None, False, 0.0, 0.0, 0.0, 0,
                                 "watchdog" if self.trip else "deadline miss", False)
                    timing = StepTiming(waited, 0.0, dt, True, 0.0)
            else:  # tripped: the damped hold, no controller
                u_end = damped_hold(dq, self.u_min, self.u_max)
                s_ctl = pack_state(q, dq, s_ctl_last[A], s_ctl_last[MU])
                d = Decision(u_end, None, False, 0.0, 0.0, 0.0, 0, "watchdog", False)
                toe = None
                do = StepTiming(0.0, 0.0, 0.0, False, 0.0)
            try:
                step = apply_period(plant, u_end, u_before, do, dt)
            except PlantDiverged as exc:
                error = f"{exc} at control step {k}; the run stopped there"
                break
            cycle = time.perf_counter() - t0 - t_k - row["late_start_s"]
            if row["fresh"]:
                timing = replace(do, cycle=cycle)
                loop.omega.update(s_ctl, u_end, np.asarray(answer["model_row"], float),
                                  step.samples)
            elif timing is not None:
                timing = replace(timing, cycle=cycle)
            rec.step(t_k, s, s_ctl, d, toe, timing)
            rec.samples(step)
            loop.sensor.record(step.samples)
            u_prev = u_end
            age = (k + 1) * dt - last_fresh
            row |= {"command_age_s": age, "watchdog": int(self.trip is not None),
                    **{f"u_{a}": float(u_end[i]) for i, a in enumerate(ACTUATORS)}}
            self.rows.append(row)
            z_new = loop.plant_system.leg.fk(plant.state[Q])
            if np.sum((z_new - landing) ** 2) <= STOP_TOLERANCE_M2 and (k + 1) * dt >= \
                    0.5 * loop.reference.duration:
                reached = True
                break
        wall = time.perf_counter() - t0
        s_end = plant.state.copy()
        q, dq, _ = loop.sensor.measure()
        s_ctl_end = pack_state(q, dq, s_ctl_last[A], s_ctl_last[MU])
        if self.trip is None:
            seq += 1
            try:
                ended = self.link.ask({"type": "end", "seq": seq, "q": q, "dq": dq}, "ended",
                                      END_TIMEOUT_S, self.endpoint)
                s_ctl_end = np.asarray(ended["s_ctl"], float)
                self.remote.estimator.take(s_ctl_end, ended)
                self.remote.observer.d_inf = ended["accel_bias_inf"]
                halved = ended["halved_steps"]
            except ConfigError as exc:
                self.say(f"no end of swing from the server ({exc.problem})")
        rec.step(len(rec.rows) * dt, s_end, s_ctl_end, None)
        result = rec.result(s_end, reached=reached, error=error, wall_time_s=wall,
                            halved_steps=halved)
        if self.trip is not None:
            result.run_summary = replace(result.run_summary, status="watchdog",
                                         error=self.trip["message"])
        return DeviceRun(result, self.rows, self._summary(mode, dt))

    def _trip(self, t_s: float, wall_s: float, noticed_wall_s: float, after: float) -> None:
        message = (f"watchdog: no fresh command for {after * 1e3:.1f} ms "
                   f"({WATCHDOG_PERIODS:g} periods) at t = {t_s:.3f} s; stimulation off and "
                   "the motors in a damped hold from then on")
        self.trip = {"tripped": True, "t_s": t_s, "wall_s": wall_s,
                     "noticed_wall_s": noticed_wall_s, "after_last_command_s": after,
                     "message": message}
        self.say(message)

    def _summary(self, mode: Any, dt: float) -> dict[str, Any]:
        def q3(x: list[float]) -> dict[str, float | None]:
            if not x:
                return {"p50": None, "p99": None, "max": None}
            a = np.asarray(x)
            return {"p50": float(np.median(a)), "p99": float(np.percentile(a, 99)),
                    "max": float(a.max())}

        return {"protocol": P.PROTOCOL_VERSION, "endpoint": self.endpoint,
                "subject": self.loop.subject.name, "plant_subject": self.loop.plant_subject.name,
                "dt_s": dt, "latency_mode": mode if isinstance(mode, str) else "fixed",
                "fixed_latency_s": mode if isinstance(mode, float) else None,
                "periods": len(self.rows), "commands": len(self.latencies),
                **self.counts, "stray_answers": self.link.stray,
                "latency_s": q3(self.latencies), "server_decide_s": q3(self.decide),
                "max_late_start_s": max((r["late_start_s"] for r in self.rows), default=0.0),
                "start_time_s": self.start_time_s,
                "watchdog": self.trip or {"tripped": False}}


def _sleep_until(t: float) -> None:
    """Sleep until perf_counter() reaches ``t`` (at once if it has)."""
    left = t - time.perf_counter()
    if left > 0:
        time.sleep(left)
