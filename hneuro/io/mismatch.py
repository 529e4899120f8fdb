"""The plant as another person: a scenario's ``[mismatch]`` factors and the subject they make.

The controller plans with its subject's model; the plant may be someone else. ``[mismatch]``
states how the plant differs, as factors (plant value ÷ model value, all 1 by default) declared in
:data:`hneuro.io.settings.SCENARIO`::

    [mismatch]
    mass_scale = 1.15            # thigh, shank and foot 15 % heavier
    [mismatch.muscles.df]
    tau_max_scale = 0.7          # dorsiflexors 30 % weaker …
    T_f_scale = 0.5              # … and fatiguing twice as fast

A per-muscle factor multiplies the table-wide one of the same name. :func:`mismatched_subject`
applies them (pure, no Pinocchio: the URDF is generated from the result as for any subject).
``Mismatch.flat()`` is what ``summary.json`` records under ``mismatch``: every factor, 1 included,
as flat dotted keys (``mass_scale``, ``muscles.df.tau_max_scale``) — a fixed set of keys, so a
reader or a campaign table can address any of them without knowing the defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from hneuro.io.names import FES_MUSCLES, SEGMENTS
from hneuro.io.settings import SCENARIO
from hneuro.io.subject import Subject
from hneuro.io.tables import Table

_D = SCENARIO.defaults("mismatch")
MUSCLE_FACTORS = ("tau_max_scale", "T_f_scale", "T_r_scale", "T_act_scale")
PLANT_SUFFIX = "_plant"  # a mismatched plant's default name: <controller's subject>_plant


@dataclass(frozen=True)
class MuscleMismatch:
    """One muscle's own factors (``[mismatch.muscles.<muscle>]``), on top of the table-wide ones."""

    tau_max_scale: float = SCENARIO.default("mismatch.muscles.<muscle>.tau_max_scale")
    T_f_scale: float = SCENARIO.default("mismatch.muscles.<muscle>.T_f_scale")
    T_r_scale: float = SCENARIO.default("mismatch.muscles.<muscle>.T_r_scale")
    T_act_scale: float = SCENARIO.default("mismatch.muscles.<muscle>.T_act_scale")


@dataclass(frozen=True)
class Mismatch:
    """Factors turning the controller's subject into the plant's (plant ÷ model, dimensionless).

    Body: segment masses, inertias about the COM (beyond what mass and length imply), lengths.
    Muscles: τ_max, T_f, T_r, T_act of every FES muscle, times each muscle's own factor
    (:attr:`muscles`). Passive: the whole passive torque F. Motors: both peak torques.
    """

    mass_scale: float = _D["mass_scale"]
    inertia_scale: float = _D["inertia_scale"]
    length_scale: float = _D["length_scale"]
    tau_max_scale: float = _D["tau_max_scale"]
    T_f_scale: float = _D["T_f_scale"]
    T_r_scale: float = _D["T_r_scale"]
    T_act_scale: float = _D["T_act_scale"]
    passive_scale: float = _D["passive_scale"]
    motor_scale: float = _D["motor_scale"]
    muscles: dict[str, MuscleMismatch] = field(
        default_factory=lambda: {g: MuscleMismatch() for g in FES_MUSCLES})

    def factor(self, muscle: str, name: str) -> float:
        """The factor ``name`` (one of :data:`MUSCLE_FACTORS`) for ``muscle``: table-wide × own."""
        return getattr(self, name) * getattr(self.muscles[muscle], name)

    def flat(self) -> dict[str, float]:
        """Every factor under its dotted key, in the schema's order (what ``summary.json``
        records): ``mass_scale``, …, ``muscles.kf.tau_max_scale``, …"""
        out = {f.name: float(getattr(self, f.name)) for f in fields(self) if f.name != "muscles"}
        for name in MUSCLE_FACTORS:
            for g in FES_MUSCLES:
                out[f"muscles.{g}.{name}"] = float(getattr(self.muscles[g], name))
        return out

    def split(self, keys) -> tuple[Mismatch, Mismatch]:
        """(known, rest): the factors under the flat ``keys`` (as :meth:`flat` names them) and
        all the others, each with 1 elsewhere. Factors multiply, so the two applied one after
        the other make this mismatch: a controller whose model is the subject times ``known``
        faces a plant that is that model times ``rest``."""
        keys = set(keys)
        unknown = keys - set(MISMATCH_KEYS)
        if unknown:
            raise ValueError(f"no mismatch factor {sorted(unknown)}")
        flat = self.flat()
        return (Mismatch.from_flat({k: v if k in keys else 1.0 for k, v in flat.items()}),
                Mismatch.from_flat({k: 1.0 if k in keys else v for k, v in flat.items()}))

    @classmethod
    def from_flat(cls, flat: dict[str, float]) -> Mismatch:
        """The mismatch of a :meth:`flat` dict (every key required)."""
        top = {f.name: flat[f.name] for f in fields(cls) if f.name != "muscles"}
        muscles = {g: MuscleMismatch(**{n: flat[f"muscles.{g}.{n}"] for n in MUSCLE_FACTORS})
                   for g in FES_MUSCLES}
        return cls(**top, muscles=muscles)

    @property
    def is_identity(self) -> bool:
        """True when every factor is 1: the plant is the subject itself."""
        return all(v == 1.0 for v in self.flat().values())


NO_MISMATCH = Mismatch()
MISMATCH_KEYS: tuple[str, ...] = tuple(NO_MISMATCH.flat())


def read_mismatch(tab: Table) -> Mismatch:
    """The ``[mismatch]`` table (read through its declarations: a bad value, an unknown key or
    an unknown muscle is a :class:`~hneuro.io.errors.ConfigError` naming file and key)."""
    scalars = {f.name: tab.get(f.name) for f in fields(Mismatch) if f.name != "muscles"}
    mt = tab.sub("muscles")
    muscles = {}
    for g in FES_MUSCLES:
        t = mt.sub(g)
        muscles[g] = MuscleMismatch(**{name: t.get(name) for name in MUSCLE_FACTORS})
        t.done()
    mt.done()
    tab.done()
    return Mismatch(**scalars, muscles=muscles)


def mismatched_subject(subject: Subject, mismatch: Mismatch, name: str | None = None) -> Subject:
    """The plant's subject: ``subject`` changed by ``mismatch`` (pure; ``subject`` unchanged).

    - Body segments (thigh, shank, foot): masses × ``mass_scale``, lengths × ``length_scale``
      (with the body height, which sets the ankle height and so the toe; the body mass follows
      the masses), and each inertia about
      its COM × ``inertia_scale`` on top of what the new mass and length give (I = m (ρ L)²
      × inertia_scale). The exoskeleton's parts are the device, known to the controller: their
      masses are not scaled. For a ``[model]`` subject the same three factors rescale its URDF's
      leg links (:func:`hneuro.model.urdfgen.prepare_urdf`).
    - Muscles: τ_max, T_f, T_r, T_act of each × :meth:`Mismatch.factor` (table-wide × own);
      c2…c6 and μ_min unchanged.
    - Passive: the whole passive torque F (elastic moments and damping) × ``passive_scale``.
    - Motors: κ_h, κ_k × ``motor_scale`` (their time constant unchanged).

    The result is named ``name`` or ``<subject's name>_plant``. An all-ones mismatch without a
    name returns ``subject`` itself, so the plant is then exactly the controller's model.
    """
    if mismatch.is_identity and name is None:
        return subject
    m = mismatch
    muscles = {g: replace(p, tau_max_Nm=p.tau_max_Nm * m.factor(g, "tau_max_scale"),
                          T_f_s=p.T_f_s * m.factor(g, "T_f_scale"),
                          T_r_s=p.T_r_s * m.factor(g, "T_r_scale"),
                          T_act_s=p.T_act_s * m.factor(g, "T_act_scale"))
               for g, p in subject.muscles.items()}
    ex = subject.exoskeleton
    exo = replace(ex, hip_motor_Nm=ex.hip_motor_Nm * m.motor_scale,
                  knee_motor_Nm=ex.knee_motor_Nm * m.motor_scale)
    passive = replace(subject.passive, scale=subject.passive.scale * m.passive_scale)
    body: dict = {}
    if subject.model is None:
        body["segments"] = {s: replace(seg, length_m=seg.length_m * m.length_scale,
                                       mass_kg=seg.mass_kg * m.mass_scale,
                                       inertia_scale=seg.inertia_scale * m.inertia_scale)
                            for s, seg in subject.segments.items() if s in SEGMENTS}
        body["height_m"] = subject.height_m * m.length_scale if subject.height_m else None
        body["mass_kg"] = subject.mass_kg * m.mass_scale if subject.mass_kg else None
    else:
        src = subject.model
        body["model"] = replace(src, mass_scale=src.mass_scale * m.mass_scale,
                                inertia_scale=src.inertia_scale * m.inertia_scale,
                                length_scale=src.length_scale * m.length_scale)
    return replace(subject, name=name or f"{subject.name}{PLANT_SUFFIX}", muscles=muscles,
                   exoskeleton=exo, passive=passive, **body)
