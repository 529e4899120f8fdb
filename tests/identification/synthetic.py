"""Synthetic calibration recordings from the true plant, for the identification tests.

A person is the example subject with known changes; the true plant (Pinocchio forward dynamics,
FES delay) runs a simple excitation written here — a multi-sine the motors track with a PD law,
then stimulation pulses, then intermittent contractions for fatigue — and the device's sensor
(:class:`hneuro.sim.sensing.Sensor`) measures it with noise. Not the calibration protocol of
``hneuro calibrate``: the identification must work on any recording of this format.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hneuro.io.recording import Block, Recording
from hneuro.io.scenario import SensingSpec
from hneuro.io.subject import Subject
from hneuro.model.layout import ACTUATOR, pack_state
from hneuro.model.plant import Plant
from hneuro.model.system import Neuroprosthesis
from hneuro.sim.sensing import Sensor

RATE_HZ = 100.0
DT_INT_S = 5e-3  # the plant's RK4 step: the leg's fastest mode (the foot on the ankle's
# passive stiffness, ~8 Hz) is far slower than 1/(5 ms); the FES delay resolves to it
# An encoder's resolution and a differentiated rate's noise, on time (the default SensingSpec is
# a device's: noisier, and 3 ms late).
NOISE = SensingSpec(q_noise_rad=0.002, dq_noise_rad_s=0.02, delay_s=0.0, seed=7)


@dataclass(frozen=True)
class Changes:
    """How the person differs from the prior subject (factors, 1: the same)."""

    thigh: float = 1.15
    shank: float = 0.9
    foot: float = 1.1
    passive: float = 1.3
    tau_max: tuple[tuple[str, float], ...] = (("ke", 0.7), ("kf", 1.2))
    T_act: tuple[tuple[str, float], ...] = (("ke", 1.5),)
    T_f: tuple[tuple[str, float], ...] = (("ke", 0.6),)


def person(prior: Subject, ch: Changes = Changes()) -> Subject:
    segs = {s: dataclasses.replace(seg, mass_kg=seg.mass_kg * getattr(ch, s))
            for s, seg in prior.segments.items()}
    muscles = dict(prior.muscles)
    for g, f in ch.tau_max:
        muscles[g] = dataclasses.replace(muscles[g], tau_max_Nm=muscles[g].tau_max_Nm * f)
    for g, f in ch.T_act:
        muscles[g] = dataclasses.replace(muscles[g], T_act_s=muscles[g].T_act_s * f)
    for g, f in ch.T_f:
        muscles[g] = dataclasses.replace(muscles[g], T_f_s=muscles[g].T_f_s * f)
    return dataclasses.replace(
        prior, name=f"{prior.name}_person", segments=segs, muscles=muscles,
        passive=dataclasses.replace(prior.passive, scale=prior.passive.scale * ch.passive))


def _multisine(t, freqs_hz, amp, phase_seed):
    rng = np.random.default_rng(phase_seed)
    phases = rng.uniform(0, 2 * np.pi, len(freqs_hz))
    return amp * sum(np.sin(2 * np.pi * f * t + p) for f, p in zip(freqs_hz, phases, strict=True)
                     ) / np.sqrt(len(freqs_hz))


def _stimulation(t0, duration, muscles, rng, levels, on_s=1.0, off_s=1.0):
    """(times [s], muscle, level) of one-muscle pulses, the muscles in turn."""
    pulses, t, i = [], t0 + off_s, 0
    while t + on_s <= t0 + duration:
        g = muscles[i % len(muscles)]
        pulses.append((t, t + on_s, g, rng.uniform(*levels[g])))
        t += on_s + off_s
        i += 1
    return pulses


# What each block kind excites (the recording's ``excites``), unless simulate is told otherwise.
EXCITES = {
    "motors": tuple(f"segments.{s}.mass_kg" for s in ("thigh", "shank", "foot"))
    + ("passive.scale",),
    "stimulation": tuple(f"muscles.{g}.{k}" for g in ("kf", "ke", "pf", "df")
                         for k in ("tau_max_Nm", "T_act_s")),
    "fatigue": ("muscles.ke.T_f_s",),
}


def simulate(subject: Subject, *, motors_s=20.0, stimulation_s=24.0, fatigue_s=0.0,
             fes_delay_s=0.03, torque_sensors=False, seed=1,
             excites: dict[str, tuple[str, ...]] | None = None) -> Recording:
    """The recording of ``subject``'s plant: rest 1 s, motors, stimulation, fatigue blocks
    (each claiming ``excites[kind]``, default :data:`EXCITES`)."""
    claims = EXCITES if excites is None else {**EXCITES, **excites}
    system = Neuroprosthesis(subject)
    plant = Plant(system, dt_int=DT_INT_S, fes_delay_s=fes_delay_s)
    sensor = Sensor(NOISE, DT_INT_S)
    q0 = np.array([0.2, 0.4, 0.0])
    s0 = pack_state(q0, np.zeros(3), np.zeros(6), np.ones(4))
    plant.reset(s0)
    sensor.reset(s0)
    dt = 1.0 / RATE_HZ
    rng = np.random.default_rng(seed)
    spans = [("rest", "rest", 1.0), ("motors", "motors", motors_s),
             ("stimulation", "stimulation", stimulation_s), ("fatigue", "fatigue", fatigue_s)]
    blocks, start = [], 0.0
    for name, kind, dur in spans:
        if dur > 0:
            blocks.append((name, kind, start, start + dur))
            start += dur
    n = int(round(start * RATE_HZ))
    t = np.arange(n) * dt
    pulses = []
    for name, _, b0, b1 in blocks:
        if name == "stimulation":
            pulses += _stimulation(b0, b1 - b0, ("kf", "ke", "pf", "df"), rng,
                                   {"kf": (0.3, 0.6), "ke": (0.3, 0.6), "pf": (0.1, 0.2),
                                    "df": (0.15, 0.3)})
        if name == "fatigue":  # intermittent contractions, then test pulses during recovery
            half = 0.6 * (b1 - b0)
            pulses += [(s, s + 3.0, "ke", 0.5) for s in np.arange(b0 + 1.0, b0 + half - 3, 4.0)]
            pulses += [(s, s + 1.0, "ke", 0.5) for s in np.arange(b0 + half + 3, b1 - 1, 5.0)]
    # Desired joint paths: the motors' multi-sine (rich in frequency for the rigid-body fit),
    # else a slow posture to hold against the muscles.
    motors = next(b for b in blocks if b[0] == "motors")
    in_motors = (t >= motors[2]) & (t < motors[3])
    ramp = np.clip((t - motors[2]) / 2.0, 0, 1) * np.clip((motors[3] - t) / 2.0, 0, 1)
    hip_d = 0.25 + np.where(in_motors, ramp * _multisine(t, (0.2, 0.45, 0.8, 1.3), 0.45, 11), 0)
    knee_d = 0.6 + np.where(in_motors, ramp * _multisine(t, (0.3, 0.6, 1.0, 1.7), 0.45, 12), 0)
    knee_d = np.maximum(knee_d, 0.1)
    kp, kd = np.array([80.0, 50.0]), np.array([8.0, 4.0])
    kappa = np.array([subject.exoskeleton.hip_motor_Nm, subject.exoskeleton.knee_motor_Nm])
    Q, V, U, TAU = (np.empty((n, 3)), np.empty((n, 3)), np.zeros((n, 6)), np.empty((n, 2)))
    i_hm, i_km = ACTUATOR["hm"], ACTUATOR["km"]
    for k in range(n):
        q_meas, v_meas, _ = sensor.measure()
        Q[k], V[k] = q_meas, v_meas
        s = plant.state
        # the device's own PD on the true state (the excitation is not part of what is fitted)
        tau = kp * (np.array([hip_d[k], knee_d[k]]) - s[[0, 1]]) - kd * s[[3, 4]]
        u = np.zeros(6)
        u[[i_hm, i_km]] = np.clip(tau / kappa, -1, 1)
        for p0, p1, g, level in pulses:
            if p0 <= t[k] < p1:
                u[ACTUATOR[g]] = level
        U[k] = u
        TAU[k] = kappa * s[6 + np.array([i_hm, i_km])]  # the torque the motors exert now
        step = plant.step(u, dt)
        sensor.record(step.samples)
    return Recording(t=t, q=Q, v=V, u=U, motor_torque=TAU if torque_sensors else None,
                     blocks=tuple(Block(nm, kind, b0, b1, claims.get(kind, ()))
                                  for nm, kind, b0, b1 in blocks),
                     meta={"protocol": {"name": "synthetic test excitation"}})
