"""``calibrate``: a calibration protocol run on a simulated person, recorded as a device would.

The device is ``subject``: its exoskeleton (motor peak torques κ), and its own model, used for the
motors' gravity feed-forward only. The person is ``mismatched_subject(person or subject,
scenario.mismatch)``, simulated by :class:`~hneuro.model.plant.Plant` with the scenario's FES
delay and the protocol's plant step (``protocol.plant_dt_s``, else the scenario's
``plant.dt_int_s``), without the swing's Section V disturbance (a test load of the controller, not
part of a person); the person starts rested (μ = 1), at the start posture, at rest. The device
sees the person through :class:`~hneuro.sim.sensing.Sensor` only — q and q̇ late and noisy as the
scenario's ``[sensing]`` says, the noise seeded from the scenario's ``sensing.seed`` and
``seed`` together — and everything it computes acts on those measurements.

Once per period 1/``protocol.rate_hz`` the device measures, computes and sends a command that is
held for the period (the FES part reaches the muscles ``fes_delay_s`` late, in the plant):

- motors: PD of ``[motors]`` on the measured angles and rates toward the desired hip and knee
  angles — the multisine in the motors block, the start posture everywhere else — plus, with
  ``motors.gravity_compensation``, the device model's gravity torque at the measured angles;
  divided by the device's κ and clipped to ±1;
- stimulation: the protocol's pulses (stimulation block), and in the fatigue block its
  co-contraction bouts and test contractions. During a bout each antagonist pair (kf/ke, pf/df)
  is balanced on its joint's measured error e from the posture: w = balance_kp e +
  balance_ki ∫e, the positive muscle (kf, pf) at level·(1 − w), its opponent at level·(1 + w),
  clipped to [0, 1] — the ankle has no motor, and a pair fixed at the device model's levels
  would turn a person whose muscles differ from the model's into a joint driven to its limit.

Safety: no command ever leaves the actuator bounds (clipped, then asserted). If a measured joint
comes within ``safety.joint_margin_deg`` of its range limit (the device leg's Pinocchio limits,
the URDF's) while any stimulation is on, stimulation stops for the rest of the protocol — the
person answered the protocol unlike what it was designed for, and a clinician would stop too —
while the motors go on holding the posture or tracking their multisine; ``meta["safety"]``
records when, which joint and in which block. The start posture and the motors' multisine are
checked to lie inside the ranges less the margin before anything runs (:class:`ConfigError`
naming the protocol file and key).

What is recorded (:class:`~hneuro.io.recording.Recording`): per period, the measured q and q̇ the
command was computed from, the command, and — with torque sensors (``motor_torque``, else
``protocol.motor_torque_sensors``) — the torque the motors exert then, κ × motor activation of
the person's plant. ``meta``: ``protocol`` (name, file, every key), ``subject`` (the device's
name), ``mu_initial`` (1: rested), ``safety``, and ``simulation`` — the simulator's truth (the
person's name, mismatch factors, FES delay, plant step, sensing, seed), which a device would not
know and a fit must not read.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from hneuro.io.errors import ConfigError
from hneuro.io.mismatch import mismatched_subject
from hneuro.io.names import FES_MUSCLES, JOINTS
from hneuro.io.protocol import JOINT_OF, PAIRS, Fatigue, Protocol, load_protocol
from hneuro.io.recording import Block, Recording
from hneuro.io.scenario import NO_DISTURBANCE, Scenario
from hneuro.io.subject import Subject
from hneuro.model.layout import ACTUATOR, MOTOR_INDEX, NA, A, pack_state
from hneuro.model.plant import Plant
from hneuro.model.system import Neuroprosthesis
from hneuro.sim.sensing import Sensor

MU_INITIAL = 1.0  # a calibration starts rested
_FES = np.array([ACTUATOR[g] for g in FES_MUSCLES])
_HIP_KNEE = [0, 1]


@dataclass(frozen=True)
class Plan:
    """The protocol on the recording's grid (n samples at ``t``): desired hip and knee angles
    ``q_d`` (n, 2) [rad], open-loop stimulation ``fes`` (n, 4, FES_MUSCLES order) and where the
    co-contraction bouts are (``bout``, n bool)."""

    t: np.ndarray
    q_d: np.ndarray
    fes: np.ndarray
    bout: np.ndarray


def plan(protocol: Protocol) -> Plan:
    """Every open-loop part of ``protocol``'s commands, sample by sample (pure, no plant)."""
    p = protocol
    rate = p.rate_hz
    n = int(round(p.duration_s * rate))
    t = np.arange(n) / rate
    q_d = np.tile(np.array(p.start_posture_rad)[_HIP_KNEE], (n, 1))
    fes = np.zeros((n, len(FES_MUSCLES)))
    bout = np.zeros(n, bool)
    rng = np.random.default_rng(p.seed)
    col = {g: i for i, g in enumerate(FES_MUSCLES)}

    def span(a: float, b: float) -> np.ndarray:
        return (t >= a - 1e-9) & (t < b - 1e-9)

    for blk in p.blocks():
        b0, b1 = blk.start_s, blk.end_s
        if blk.name == "motors":
            m = p.motors
            inside = span(b0, b1)
            tau = t[inside] - b0
            ramp = np.ones_like(tau)
            if m.ramp_s > 0:
                ramp = (_smooth(np.clip(tau / m.ramp_s, 0, 1))
                        * _smooth(np.clip((b1 - b0 - tau) / m.ramp_s, 0, 1)))
            freqs = np.array(m.frequencies_hz)
            for j in range(2):
                phases = rng.uniform(0.0, 2 * np.pi, len(freqs))
                wave = np.sin(2 * np.pi * freqs[None, :] * tau[:, None] + phases).sum(axis=1)
                peak = float(np.max(np.abs(wave))) or 1.0
                q_d[inside, j] += m.amplitude_rad[j] * ramp * wave / peak
        elif blk.name == "stimulation":
            s = p.stimulation
            k, start = 0, b0 + s.off_s
            while start + s.on_s <= b1 + 1e-9:
                g = s.muscles[k % len(s.muscles)]
                lo, hi = s.level[g]
                fes[span(start, start + s.on_s), col[g]] = rng.uniform(lo, hi)
                start += s.on_s + s.off_s
                k += 1
        elif blk.name == "fatigue":
            f = p.fatigue
            start = b0
            while start + f.bout_s + f.round_s <= b1 + 1e-9:
                on = span(start, start + f.bout_s)
                bout |= on
                for g in f.muscles:
                    fes[on, col[g]] = f.level[g]
                _test_round(fes, span, col, f, start + f.bout_s)
                start += f.bout_s + f.round_s
        elif blk.name == "recovery":
            f = p.fatigue
            start = b0
            while start + f.round_s <= b1 + 1e-9:
                _test_round(fes, span, col, f, start)
                start += f.test_every_s
    return Plan(t, q_d, fes, bout)


def _smooth(x: np.ndarray) -> np.ndarray:
    """0 → 1 with zero slope at both ends (a raised cosine)."""
    return np.asarray(0.5 - 0.5 * np.cos(np.pi * x))


def _test_round(fes: np.ndarray, span: Callable[[float, float], np.ndarray],
                col: dict[str, int], f: Fatigue, start: float) -> None:
    """One round of test contractions from ``start``: each muscle alone, in turn."""
    for g in f.muscles:
        start += f.test_gap_s
        fes[span(start, start + f.test_s), col[g]] = f.test_level[g]
        start += f.test_s


def joint_ranges(system: Neuroprosthesis) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) joint limits [rad] of ``system``'s leg (its URDF's), hip, knee, ankle."""
    model = system.leg.model
    return (np.array(model.lowerPositionLimit, float).copy(),
            np.array(model.upperPositionLimit, float).copy())


def check_in_range(protocol: Protocol, system: Neuroprosthesis) -> None:
    """The start posture and the motors' desired paths inside the joint ranges less the margin;
    :class:`ConfigError` naming the protocol's file and key otherwise."""
    lo, hi = joint_ranges(system)
    lo, hi = lo + protocol.joint_margin_rad, hi - protocol.joint_margin_rad
    q0 = np.array(protocol.start_posture_rad)
    for j, name in enumerate(JOINTS):
        if not lo[j] <= q0[j] <= hi[j]:
            raise ConfigError(protocol.file, "protocol.start_posture_deg",
                              f"the {name} at {math.degrees(q0[j]):g}° is outside its range "
                              f"less the margin, [{math.degrees(lo[j]):.1f}, "
                              f"{math.degrees(hi[j]):.1f}]°")
    if protocol.motors.duration_s > 0:
        for j in _HIP_KNEE:
            amp = protocol.motors.amplitude_rad[j]
            if q0[j] - amp < lo[j] - 1e-9 or q0[j] + amp > hi[j] + 1e-9:
                raise ConfigError(protocol.file, "motors.amplitude_deg",
                                  f"the {JOINTS[j]} would swing over "
                                  f"[{math.degrees(q0[j] - amp):.1f}, "
                                  f"{math.degrees(q0[j] + amp):.1f}]°, outside its range less "
                                  f"the margin, [{math.degrees(lo[j]):.1f}, "
                                  f"{math.degrees(hi[j]):.1f}]°")


def _sensor_seed(scenario: Scenario, seed: int) -> int:
    return int(np.random.SeedSequence([scenario.sensing.seed, seed]).generate_state(1)[0])


def _bar(n: int, name: str, progress: bool | None) -> Any:
    show = sys.stderr.isatty() if progress is None else progress
    return tqdm(total=n, desc=f"calibrate {name}", unit="sample", disable=not show,
                mininterval=0.5)


def calibrate(subject: Subject, person: Subject | None = None, scenario: Scenario | None = None,
              protocol: Protocol | str | Path | None = None, *, seed: int = 0,
              motor_torque: bool | None = None, progress: bool | None = None) -> Recording:
    """The recording of ``protocol`` (a :class:`Protocol`, a file or a bundled name; None: the
    bundled ``default``) run by ``subject``'s device on ``person`` (None: the subject itself)
    changed by ``scenario.mismatch``, with ``scenario``'s FES delay, plant step and sensing
    (None: the defaults). ``seed`` reseeds the sensor noise (with the scenario's
    ``sensing.seed``); ``motor_torque`` records the motors' torques (None: the protocol's
    ``protocol.motor_torque_sensors``); ``progress``: a bar on stderr (None: when it is a
    terminal). See the module docstring for what the device does and records."""
    sc = scenario or Scenario()
    proto = protocol if isinstance(protocol, Protocol) else load_protocol(protocol or "default")
    torque = proto.motor_torque_sensors if motor_torque is None else bool(motor_torque)
    device = Neuroprosthesis(subject)
    check_in_range(proto, device)
    truth = mismatched_subject(person or subject, sc.mismatch)
    plant_system = device if truth == subject else Neuroprosthesis(truth)
    dt_plant = proto.plant_dt_s if proto.plant_dt_s is not None else sc.plant_dt_s
    sensing = replace(sc.sensing, seed=_sensor_seed(sc, seed))
    plant = Plant(plant_system, NO_DISTURBANCE, dt_int=dt_plant, fes_delay_s=sc.fes_delay_s)
    sensor = Sensor(sensing, dt_plant)
    s0 = pack_state(proto.start_posture_rad, np.zeros(3), np.zeros(NA),
                    np.full(len(FES_MUSCLES), MU_INITIAL))
    plant.reset(s0)
    sensor.reset(plant.state)

    pl = plan(proto)
    n, dt = len(pl.t), 1.0 / proto.rate_hz
    Q, V, U = np.empty((n, 3)), np.empty((n, 3)), np.zeros((n, NA))
    TAU = np.empty((n, 2)) if torque else None
    kappa_device = np.array([subject.exoskeleton.hip_motor_Nm, subject.exoskeleton.knee_motor_Nm])
    kappa_plant = np.array([truth.exoskeleton.hip_motor_Nm, truth.exoskeleton.knee_motor_Nm])
    kp, kd = np.array(proto.motors.kp_Nm_rad), np.array(proto.motors.kd_Nms_rad)
    q_post = np.array(proto.start_posture_rad)
    lo, hi = joint_ranges(device)
    safe_lo, safe_hi = lo + proto.joint_margin_rad, hi - proto.joint_margin_rad
    blocks = proto.blocks()
    block_at = _block_index(pl.t, blocks)
    fat = proto.fatigue
    pairs = [p for p in PAIRS if set(p) <= set(fat.muscles)]
    integral = {p: 0.0 for p in pairs}
    col = {g: i for i, g in enumerate(FES_MUSCLES)}
    stopped: dict[str, Any] | None = None
    exits = 0
    bar = _bar(n, subject.name, progress)
    for k in range(n):
        q_m, v_m, _ = sensor.measure()
        Q[k], V[k] = q_m, v_m
        outside = (q_m < safe_lo) | (q_m > safe_hi)
        exits += bool(outside.any())
        u = np.zeros(NA)
        # motors: PD on the measurements (+ the device model's gravity torque)
        tau = kp * (pl.q_d[k] - q_m[_HIP_KNEE]) - kd * v_m[_HIP_KNEE]
        if proto.motors.gravity_compensation:
            tau = tau + device.leg.h(q_m, np.zeros(3))[_HIP_KNEE]
        u[MOTOR_INDEX] = tau / kappa_device
        # stimulation, unless stopped
        fes = pl.fes[k].copy()
        if pl.bout[k]:
            for pos, neg in pairs:
                e = q_m[JOINT_OF[pos]] - q_post[JOINT_OF[pos]]
                integral[(pos, neg)] += e * dt
                w = fat.balance_kp * e + fat.balance_ki * integral[(pos, neg)]
                fes[col[pos]] = fat.level[pos] * (1.0 - w)
                fes[col[neg]] = fat.level[neg] * (1.0 + w)
        if stopped is None and outside.any() and fes.any():
            j = int(np.flatnonzero(outside)[0])
            stopped = {"t_s": float(pl.t[k]), "joint": JOINTS[j],
                       "angle_deg": math.degrees(float(q_m[j])),
                       "range_deg": [math.degrees(lo[j]), math.degrees(hi[j])],
                       "margin_deg": math.degrees(proto.joint_margin_rad),
                       "block": blocks[block_at[k]].name}
        if stopped is not None:
            fes[:] = 0.0
        u[_FES] = fes
        u = np.clip(u, device.u_min, device.u_max)
        assert np.all(u >= device.u_min) and np.all(u <= device.u_max), u
        U[k] = u
        if TAU is not None:  # what the motors exert now: κ × the motors' activation
            TAU[k] = kappa_plant * plant.state[A][MOTOR_INDEX]
        step = plant.step(u, dt)
        sensor.record(step.samples)
        bar.update(1)
    bar.close()
    meta = {
        "protocol": {"name": proto.name, "file": str(proto.file) if proto.file else None,
                     "settings": proto.as_dict()},
        "subject": subject.name,
        "mu_initial": MU_INITIAL,
        "safety": {"stimulation_stopped": stopped, "samples_outside_margin": exits},
        "simulation": {
            "person": truth.name, "mismatch": sc.mismatch.flat(),
            "fes_delay_s": plant.fes_lag * dt_plant, "plant_dt_s": dt_plant,
            "sensing": asdict(sensing), "seed": seed,
            "scenario": str(sc.file) if sc.file else None,
        },
    }
    return Recording(t=pl.t, q=Q, v=V, u=U, blocks=blocks, motor_torque=TAU, meta=meta)


def _block_index(t: np.ndarray, blocks: tuple[Block, ...]) -> np.ndarray:
    """The index of the block each sample of ``t`` lies in."""
    starts = np.array([b.start_s for b in blocks])
    index = np.searchsorted(starts, t + 1e-9, side="right") - 1
    return np.asarray(np.clip(index, 0, len(blocks) - 1))

