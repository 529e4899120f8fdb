"""A calibration protocol: the known inputs a clinic applies to a person before walking.

One TOML file (every key declared in :data:`hneuro.io.settings.CALIBRATION`, ``hneuro schema
calibration``; unknown keys are refused), run by :func:`hneuro.sim.calibration.calibrate` on a
simulated person — or by a device — into a :class:`~hneuro.io.recording.Recording`. Its blocks,
in this order, each skipped when its duration is 0::

    [protocol]                  # rate, start posture, torque sensors, the design's seed
    [rest]      start_s         # posture held, nothing else
    [motors]                    # stimulation off; hip and knee track a multisine by PD
    [stimulation]               # one muscle pulsed at a time, the motors holding the posture
    [fatiguing]                 # antagonists co-contracted in bouts, each muscle tested alone
                                # between bouts; then a recovery with test contractions only
    [rest]      end_s
    [safety]    joint_margin_deg

The motors' PD (``[motors]`` kp, kd, gravity compensation) holds the posture in every block. The
fatigue block's table is ``[fatiguing]``, not ``[fatigue]``: a scenario's ``[fatigue]`` (μ at
toe-off) is what tells a scenario file from the others (:mod:`hneuro.io.kinds`), so a protocol
must not share the name. What each block excites — the subject keys a fit may take from it — is
:meth:`Protocol.blocks`.

Cross-key rules (checked here, each refused as a :class:`~hneuro.io.errors.ConfigError` naming
the file and the key): the whole protocol lasts at most :data:`MAX_DURATION_S` (3 minutes: what a
person with a spinal cord injury can be asked to sit through), at least
:data:`~hneuro.io.recording.MIN_SAMPLES` samples; every multisine frequency is below the Nyquist
frequency of the rate; the ramps fit their block; a stimulation block holds at least one pulse, a
fatigue block at least one bout and one round of test contractions; a recovery follows a fatigue
block. That the start posture and the multisine stay inside the joint ranges less the margin
depends on the subject's leg: :func:`hneuro.sim.calibration.calibrate` checks it (naming this
file and the key too).

Degrees only at the edge (``_deg`` keys): :class:`Protocol` holds radians; :attr:`Protocol.settings`
keeps every key as the file writes it (defaults filled in), which is what a recording stores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hneuro.io.bundled import resolve
from hneuro.io.errors import ConfigError
from hneuro.io.kinds import check_kind
from hneuro.io.names import FES_MUSCLES, SEGMENTS
from hneuro.io.recording import DELAY_KEY, MIN_SAMPLES, Block
from hneuro.io.settings import CALIBRATION
from hneuro.io.tables import Table, read_toml

MAX_DURATION_S = 180.0  # a person with SCI can sit through 3 minutes of calibration; never more
KIND = "calibration"
# Antagonists at one joint, (the one that moves the joint positive, its opponent): knee flexion
# and ankle plantar flexion are positive in hneuro's convention.
PAIRS = (("kf", "ke"), ("pf", "df"))
JOINT_OF = {"kf": 1, "ke": 1, "pf": 2, "df": 2}
SIGN_OF = {"kf": 1.0, "ke": -1.0, "pf": 1.0, "df": -1.0}

_C = CALIBRATION


def _d(key: str) -> Any:
    return _C[key].default


def _per_muscle(pattern: str) -> dict[str, Any]:
    return {g: _C[pattern.replace("<muscle>", g)].default for g in FES_MUSCLES}


def _rad(values: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(math.radians(v) for v in values)


@dataclass(frozen=True)
class Motors:
    """``[motors]``: the multisine block (``duration_s`` 0: none) and the PD of every block."""

    duration_s: float = _d("motors.duration_s")
    frequencies_hz: tuple[float, ...] = _d("motors.frequencies_hz")
    amplitude_rad: tuple[float, float] = _rad(_d("motors.amplitude_deg"))  # type: ignore[assignment]
    ramp_s: float = _d("motors.ramp_s")
    kp_Nm_rad: tuple[float, float] = _d("motors.kp_Nm_rad")
    kd_Nms_rad: tuple[float, float] = _d("motors.kd_Nms_rad")
    gravity_compensation: bool = _d("motors.gravity_compensation")


@dataclass(frozen=True)
class Stimulation:
    """``[stimulation]``: one pulse of ``on_s`` after each pause of ``off_s``, the muscles in
    turn, each pulse's level drawn in ``level[muscle]`` = (low, high)."""

    duration_s: float = _d("stimulation.duration_s")
    muscles: tuple[str, ...] = _d("stimulation.muscles")
    on_s: float = _d("stimulation.on_s")
    off_s: float = _d("stimulation.off_s")
    level: dict[str, tuple[float, float]] = field(
        default_factory=lambda: _per_muscle("stimulation.level.<muscle>"))


@dataclass(frozen=True)
class Fatigue:
    """``[fatiguing]``: bouts of ``bout_s`` co-contraction at ``level``, each followed by a round
    of test contractions (every muscle alone, ``test_gap_s`` pause then ``test_s`` at
    ``test_level``) for ``duration_s``; then ``recovery_s`` with a round every
    ``test_every_s``. An antagonist pair's levels are shifted by the balance feedback (gains
    ``balance_kp``, ``balance_ki``) on its joint's measured error from the posture."""

    duration_s: float = _d("fatiguing.duration_s")
    muscles: tuple[str, ...] = _d("fatiguing.muscles")
    level: dict[str, float] = field(default_factory=lambda: _per_muscle("fatiguing.level.<muscle>"))
    bout_s: float = _d("fatiguing.bout_s")
    test_s: float = _d("fatiguing.test_s")
    test_gap_s: float = _d("fatiguing.test_gap_s")
    test_level: dict[str, float] = field(
        default_factory=lambda: _per_muscle("fatiguing.test_level.<muscle>"))
    balance_kp: float = _d("fatiguing.balance_kp")
    balance_ki: float = _d("fatiguing.balance_ki")
    recovery_s: float = _d("fatiguing.recovery_s")
    test_every_s: float = _d("fatiguing.test_every_s")

    @property
    def round_s(self) -> float:
        """One round of test contractions: every fatigued muscle once."""
        return len(self.muscles) * (self.test_gap_s + self.test_s)

    @property
    def pairs(self) -> tuple[tuple[str, str], ...]:
        """The antagonist pairs among :attr:`muscles` (co-contracted, balanced)."""
        return tuple(p for p in PAIRS if set(p) <= set(self.muscles))


@dataclass(frozen=True)
class Protocol:
    """A validated calibration protocol (SI, radians). ``settings``: every key with its value
    as the file writes it (degrees for ``_deg`` keys), defaults filled in; ``file``: where it
    came from (None: built in code)."""

    name: str = "default"
    rate_hz: float = _d("protocol.rate_hz")
    start_posture_rad: tuple[float, float, float] = _rad(  # type: ignore[assignment]
        _d("protocol.start_posture_deg"))
    motor_torque_sensors: bool = _d("protocol.motor_torque_sensors")
    plant_dt_s: float | None = _d("protocol.plant_dt_s")
    seed: int = _d("protocol.seed")
    rest_start_s: float = _d("rest.start_s")
    rest_end_s: float = _d("rest.end_s")
    motors: Motors = field(default_factory=Motors)
    stimulation: Stimulation = field(default_factory=Stimulation)
    fatigue: Fatigue = field(default_factory=Fatigue)
    joint_margin_rad: float = math.radians(_d("safety.joint_margin_deg"))
    settings: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    file: Path | None = None

    @property
    def spans(self) -> tuple[tuple[str, str, float], ...]:
        """(name, kind, duration [s]) of every block in order, those of duration 0 left out."""
        f = self.fatigue
        parts = (("rest", "rest", self.rest_start_s),
                 ("motors", "motors", self.motors.duration_s),
                 ("stimulation", "stimulation", self.stimulation.duration_s),
                 ("fatigue", "fatigue", f.duration_s),
                 ("recovery", "fatigue", f.recovery_s),
                 ("rest end", "rest", self.rest_end_s))
        return tuple(p for p in parts if p[2] > 0)

    @property
    def duration_s(self) -> float:
        return sum(d for _, _, d in self.spans)

    def blocks(self) -> tuple[Block, ...]:
        """The recording's blocks: time spans and the subject keys each excites.

        - motors: every segment's mass (the ankle is held, but the foot swings with the shank)
          and ``passive.scale`` (hip and knee move through their passive moments);
        - stimulation: each pulsed muscle's ``tau_max_Nm`` and ``T_act_s``, and
          ``fes_delay_s`` (the electromechanical delay, seen in the pulse edges: not a subject
          key, the identification reports it);
        - fatigue: each fatigued muscle's ``T_f_s`` and ``T_r_s`` (it recovers between bouts);
        - recovery: each fatigued muscle's ``T_r_s``;
        - rest: nothing.
        """
        excites: dict[str, tuple[str, ...]] = {
            "rest": (), "rest end": (),
            "motors": (*(f"segments.{s}.mass_kg" for s in SEGMENTS), "passive.scale"),
            "stimulation": (*(f"muscles.{g}.{k}" for g in self.stimulation.muscles
                              for k in ("tau_max_Nm", "T_act_s")), DELAY_KEY),
            "fatigue": tuple(f"muscles.{g}.{k}" for g in self.fatigue.muscles
                             for k in ("T_f_s", "T_r_s")),
            "recovery": tuple(f"muscles.{g}.T_r_s" for g in self.fatigue.muscles),
        }
        out, t = [], 0.0
        for name, kind, dur in self.spans:
            out.append(Block(name, kind, t, t + dur, excites[name]))
            t += dur
        return tuple(out)

    def as_dict(self) -> dict[str, Any]:
        """Every key, nested as the TOML file nests it (what ``recording.json`` stores)."""
        out: dict[str, Any] = {}
        for key, value in self.settings.items():
            *tables, name = key.split(".")
            node = out
            for t in tables:
                node = node.setdefault(t, {})
            node[name] = list(value) if isinstance(value, tuple) else value
        return out


def load_protocol(path: str | Path = "default") -> Protocol:
    """Read and validate a calibration protocol, by path or bundled name (``default``);
    :class:`ConfigError` naming the file and the key on any problem."""
    path = resolve(KIND, path)
    data = read_toml(path)
    check_kind(data, path, KIND)
    return protocol_from_dict(data, path)


def protocol_from_dict(data: dict[str, Any], path: str | Path | None) -> Protocol:
    """A :class:`Protocol` from a TOML table (``path``: named by errors)."""
    file = Path(path) if path is not None else None
    root = Table(data, file, schema=_C)
    values: dict[str, Any] = {}

    def read(tab: Table, name: str) -> Any:
        values[tab.key(name)] = value = tab.get(name)
        return value

    def table(name: str, keys: tuple[str, ...]) -> dict[str, Any]:
        tab = root.sub(name)
        got = {k: read(tab, k) for k in keys}
        for sub in ("level", "test_level"):
            if f"{name}.{sub}" in {s.key.rpartition(".")[0] for s in _C.settings}:
                st = tab.sub(sub)
                got[sub] = {g: read(st, g) for g in FES_MUSCLES}
                st.done()
        tab.done()
        return got

    p = table("protocol", ("name", "rate_hz", "start_posture_deg", "motor_torque_sensors",
                           "plant_dt_s", "seed"))
    if p["name"] is None:
        p["name"] = values["protocol.name"] = file.stem if file is not None else "protocol"
    rest = table("rest", ("start_s", "end_s"))
    m = table("motors", ("duration_s", "frequencies_hz", "amplitude_deg", "ramp_s", "kp_Nm_rad",
                         "kd_Nms_rad", "gravity_compensation"))
    s = table("stimulation", ("duration_s", "muscles", "on_s", "off_s"))
    f = table("fatiguing", ("duration_s", "muscles", "bout_s", "test_s", "test_gap_s",
                          "balance_kp", "balance_ki", "recovery_s", "test_every_s"))
    safety = table("safety", ("joint_margin_deg",))
    root.done()
    values = {st.key: values[st.key] for st in _C.settings}  # the schema's order

    motors = Motors(duration_s=m["duration_s"], frequencies_hz=tuple(m["frequencies_hz"]),
                    amplitude_rad=_rad(m["amplitude_deg"]),  # type: ignore[arg-type]
                    ramp_s=m["ramp_s"], kp_Nm_rad=m["kp_Nm_rad"], kd_Nms_rad=m["kd_Nms_rad"],
                    gravity_compensation=m["gravity_compensation"])
    stim = Stimulation(duration_s=s["duration_s"], muscles=tuple(s["muscles"]), on_s=s["on_s"],
                       off_s=s["off_s"], level=s["level"])
    fat = Fatigue(duration_s=f["duration_s"], muscles=tuple(f["muscles"]), level=f["level"],
                  bout_s=f["bout_s"], test_s=f["test_s"], test_gap_s=f["test_gap_s"],
                  test_level=f["test_level"], balance_kp=f["balance_kp"],
                  balance_ki=f["balance_ki"], recovery_s=f["recovery_s"],
                  test_every_s=f["test_every_s"])
    proto = Protocol(name=p["name"], rate_hz=p["rate_hz"],
                     start_posture_rad=_rad(p["start_posture_deg"]),  # type: ignore[arg-type]
                     motor_torque_sensors=p["motor_torque_sensors"], plant_dt_s=p["plant_dt_s"],
                     seed=p["seed"], rest_start_s=rest["start_s"], rest_end_s=rest["end_s"],
                     motors=motors, stimulation=stim, fatigue=fat,
                     joint_margin_rad=math.radians(safety["joint_margin_deg"]), settings=values,
                     file=file)
    check_protocol(proto)
    return proto


def check_protocol(p: Protocol) -> None:
    """The cross-key rules (see the module docstring); :class:`ConfigError` naming the key."""
    def err(key: str, problem: str) -> ConfigError:
        return ConfigError(p.file, key, problem)

    total = 0.0
    for key, dur in (("rest.start_s", p.rest_start_s), ("motors.duration_s", p.motors.duration_s),
                     ("stimulation.duration_s", p.stimulation.duration_s),
                     ("fatiguing.duration_s", p.fatigue.duration_s),
                     ("fatiguing.recovery_s", p.fatigue.recovery_s), ("rest.end_s", p.rest_end_s)):
        total += dur
        if total > MAX_DURATION_S + 1e-9:
            raise err(key, f"makes the protocol {total:g} s long (rest, motors, stimulation, "
                      f"fatigue, recovery, rest so far); a calibration lasts at most "
                      f"{MAX_DURATION_S:g} s, what a person with a spinal cord injury can sit "
                      f"through")
    if total * p.rate_hz < MIN_SAMPLES:
        raise err("protocol.rate_hz", f"{total:g} s at {p.rate_hz:g} Hz is fewer than "
                  f"{MIN_SAMPLES} samples")
    m = p.motors
    nyquist = p.rate_hz / 2.0
    high = [x for x in m.frequencies_hz if x >= nyquist]
    if high:
        raise err("motors.frequencies_hz", f"{high[0]:g} Hz is not below the Nyquist "
                  f"frequency {nyquist:g} Hz of protocol.rate_hz = {p.rate_hz:g}")
    if m.ramp_s > m.duration_s / 2.0 and m.duration_s > 0:
        raise err("motors.ramp_s", f"must be at most half of motors.duration_s "
                  f"({m.duration_s:g} s), got {m.ramp_s:g}")
    s = p.stimulation
    if 0 < s.duration_s < s.off_s + s.on_s:
        raise err("stimulation.duration_s", f"{s.duration_s:g} s holds no pulse (off_s + on_s "
                  f"= {s.off_s + s.on_s:g} s)")
    f = p.fatigue
    if 0 < f.duration_s < f.bout_s + f.round_s:
        raise err("fatiguing.duration_s", f"{f.duration_s:g} s holds no bout and round of test "
                  f"contractions ({f.bout_s + f.round_s:g} s)")
    if f.recovery_s > 0 and f.duration_s == 0:
        raise err("fatiguing.recovery_s", "a recovery needs a fatigue block before it "
                  "(fatiguing.duration_s > 0)")
    if f.recovery_s > 0 and f.test_every_s < f.round_s:
        raise err("fatiguing.test_every_s", f"must be at least one round of test contractions "
                  f"({f.round_s:g} s: {len(f.muscles)} × (test_gap_s + test_s)), got "
                  f"{f.test_every_s:g}")
    if p.plant_dt_s is not None and p.plant_dt_s > 1.0 / p.rate_hz:
        raise err("protocol.plant_dt_s", f"must not exceed the loop period 1/rate_hz = "
                  f"{1.0 / p.rate_hz:g} s, got {p.plant_dt_s:g}")
