"""A subject's numbers as one vector θ: the input that makes the model's derivatives parametric.

Compiled derivatives are keyed by their generated C. With the subject's numbers folded into the
graph as constants, every new or edited subject (a 1 kg change included) meant a new compile;
with θ an input, the C is the same for every subject of one structure (the URDF's tree, joint
axes and orientations, which muscles and whether passive moments are on), so the machine
compiles once and every subject, calibrated or identified, reuses it.

θ = [rigid-body numbers of the leg's URDF (:class:`hneuro.model.leg.RigidBodyNumbers`),
per FES muscle (kf, ke, pf, df) :data:`MUSCLE_FIELDS`, :data:`EXOSKELETON_FIELDS`,
:data:`PASSIVE_FIELDS`], each in the subject file's unit (SI).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hneuro.io.names import FES_MUSCLES
from hneuro.io.subject import Subject
from hneuro.model.leg import Leg

MUSCLE_FIELDS = ("tau_max_Nm", "c2", "c3_rad", "c4_rad_s", "c5_rad_s", "c6", "T_f_s", "T_r_s",
                 "mu_min", "T_act_s")
EXOSKELETON_FIELDS = ("hip_motor_Nm", "knee_motor_Nm", "motor_T_act_s")
PASSIVE_FIELDS = ("hip_damping_Nms", "knee_damping_Nms", "ankle_damping_Nms", "scale")


def _other_fields() -> list[tuple[str, str, str]]:
    """(table, muscle or "", field) of every number after the rigid-body block, in θ's order."""
    return ([("muscles", g, f) for g in FES_MUSCLES for f in MUSCLE_FIELDS]
            + [("exoskeleton", "", f) for f in EXOSKELETON_FIELDS]
            + [("passive", "", f) for f in PASSIVE_FIELDS])


@dataclass(frozen=True)
class SubjectNumbers:
    """θ of one subject: ``names`` (dotted, e.g. ``muscles.kf.tau_max_Nm``,
    ``urdf.link.thigh.mass``) and ``values``; the first ``n_rigid`` are the leg's."""

    names: tuple[str, ...]
    values: np.ndarray
    n_rigid: int

    @classmethod
    def of(cls, subject: Subject, leg: Leg) -> SubjectNumbers:
        rigid = leg.numbers
        others = _other_fields()
        values = [_number(subject, t, g, f) for t, g, f in others]
        names = tuple(f"urdf.{n}" for n in rigid.names) + tuple(
            ".".join(x for x in (t, g, f) if x) for t, g, f in others)
        return cls(names, np.concatenate([rigid.values, np.asarray(values, float)]),
                   len(rigid.values))

    @property
    def size(self) -> int:
        return len(self.values)

    def split(self, subject: Subject, theta):
        """(θ's rigid-body block, ``subject`` with its muscle, exoskeleton and passive numbers
        replaced by θ's entries): θ may be symbolic (casadi SX) or numeric."""
        n = self.n_rigid
        entries = iter(theta[n + k] for k in range(self.size - n))
        muscles = dict(subject.muscles)
        exo, passive = {}, {}
        for t, g, f in _other_fields():
            value = next(entries)
            if t == "muscles":
                muscles[g] = dataclasses.replace(muscles[g], **{f: value})
            else:
                (exo if t == "exoskeleton" else passive)[f] = value
        return theta[:n], dataclasses.replace(
            subject, muscles=muscles,
            exoskeleton=dataclasses.replace(subject.exoskeleton, **exo),
            passive=dataclasses.replace(subject.passive, **passive))


def _number(subject: Subject, table: str, muscle: str, field: str) -> float:
    owner = subject.muscles[muscle] if table == "muscles" else getattr(subject, table)
    return float(getattr(owner, field))
