"""A subject: one person's leg, exoskeleton and muscles, read from one TOML file.

Nothing in the code changes per subject. Every key — ``[subject]``, ``[segments.<segment>]``,
``[exoskeleton]``, ``[muscles.<muscle>]``, ``[passive]``, ``[model]`` — is declared once, with
its unit, default, range and meaning, in :data:`hneuro.io.settings.SUBJECT` (``hneuro schema
subject`` prints them); the dataclasses here take their defaults from there. This module adds the
cross-key rules: height and mass are required unless ``[model]`` names an existing URDF, segment
overrides apply to the template only, c5 ≥ 2 c4, up and forward axes differ.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from hneuro.io import anthropometry as anth
from hneuro.io.bundled import resolve_subject
from hneuro.io.kinds import check_kind
from hneuro.io.names import FES_MUSCLES, SEGMENTS
from hneuro.io.settings import SUBJECT
from hneuro.io.tables import Table, notice, read_toml

_EXO, _PAS, _MODEL = (SUBJECT.defaults(t) for t in ("exoskeleton", "passive", "model"))


@dataclass(frozen=True)
class MuscleParams:
    """One FES-driven muscle group.

    Torque ψ = tau_max · ψ_l(θ) · ψ_v(ω), Anderson et al. 2007 (c2..c6, joint angle θ in Anderson's
    convention, shortening velocity ω > 0 concentric); fatigue (2) with T_f, T_r [s], μ_min;
    activation (3) with T_act [s].
    """

    tau_max_Nm: float
    c2: float
    c3_rad: float
    c4_rad_s: float
    c5_rad_s: float
    c6: float
    T_f_s: float
    T_r_s: float
    mu_min: float = SUBJECT.default("muscles.<muscle>.mu_min")
    T_act_s: float = SUBJECT.default("muscles.<muscle>.T_act_s")


# Anderson et al. 2007 and the 2025 hybrid-neuroprosthesis model: the numbers and their sources
# are the declarations' (hneuro.io.settings.SUBJECT).
DEFAULT_MUSCLES: dict[str, MuscleParams] = {
    g: MuscleParams(**{f.name: SUBJECT.default(f"muscles.{g}.{f.name}")
                       for f in fields(MuscleParams)})
    for g in FES_MUSCLES
}


@dataclass(frozen=True)
class Segment:
    """A body segment: length [m] (joint to joint; heel to toe for the foot) and mass [kg].

    ``inertia_scale`` multiplies its rotational inertia about its COM, Winter's m (ρ L)² with ρ
    the radius-of-gyration fraction: 1 for a subject file, another value for a mismatched plant
    (:func:`hneuro.io.mismatch.mismatched_subject`) whose inertia errs beyond its mass and length.
    """

    length_m: float
    mass_kg: float
    inertia_scale: float = 1.0


@dataclass(frozen=True)
class Exoskeleton:
    """Exoskeleton parts rigidly attached to each segment, and its two motors.

    Each part is modelled as a uniform bar along its segment, centred at the segment's midpoint
    (the foot plate along the sole). κ_h, κ_k are peak motor torques [N·m] for u ∈ [-1, 1]
    (40 N·m: estimate for a wearable exoskeleton, 30-60 N·m is typical); motor time constant [s].
    """

    thigh_mass_kg: float = _EXO["thigh_mass_kg"]
    shank_mass_kg: float = _EXO["shank_mass_kg"]
    foot_mass_kg: float = _EXO["foot_mass_kg"]
    hip_motor_Nm: float = _EXO["hip_motor_Nm"]
    knee_motor_Nm: float = _EXO["knee_motor_Nm"]
    motor_T_act_s: float = _EXO["motor_T_act_s"]

    def mass_of(self, segment: str) -> float:
        return getattr(self, f"{segment}_mass_kg")


@dataclass(frozen=True)
class Passive:
    """Passive joint torques: Riener & Edrich 1999 elastic moments plus viscous damping.

    Damping [N·m·s/rad]: hip 1.0, knee 0.5, ankle 0.3 for the leg alone (estimate). ``scale``
    multiplies the whole passive torque F, elastic and viscous (1: these means).
    """

    enabled: bool = _PAS["enabled"]
    hip_damping_Nms: float = _PAS["hip_damping_Nms"]
    knee_damping_Nms: float = _PAS["knee_damping_Nms"]
    ankle_damping_Nms: float = _PAS["ankle_damping_Nms"]
    scale: float = _PAS["scale"]

    @property
    def damping(self) -> tuple[float, float, float]:
        return (self.hip_damping_Nms, self.knee_damping_Nms, self.ankle_damping_Nms)


@dataclass(frozen=True)
class UrdfSource:
    """An existing URDF used instead of the template (``[model]``).

    ``mass_scale``, ``inertia_scale`` and ``length_scale`` (1 for a subject file) rescale its leg
    links for a mismatched plant: see :func:`hneuro.model.urdfgen.prepare_urdf`.
    """

    urdf: Path
    joints: tuple[str, str, str]
    endpoint_frame: str
    endpoint_offset_m: tuple[float, float, float] = _MODEL["endpoint_offset_m"]
    forward_axis: str = _MODEL["forward_axis"]
    up_axis: str = _MODEL["up_axis"]
    joint_signs: tuple[float, float, float] = _MODEL["joint_signs"]
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    length_scale: float = 1.0


@dataclass(frozen=True)
class Subject:
    """One person in a hybrid neuroprosthesis. Build it with :func:`load_subject`."""

    name: str
    file: Path | None
    height_m: float | None
    mass_kg: float | None
    segments: dict[str, Segment] = field(default_factory=dict)
    exoskeleton: Exoskeleton = field(default_factory=Exoskeleton)
    muscles: dict[str, MuscleParams] = field(default_factory=lambda: dict(DEFAULT_MUSCLES))
    passive: Passive = field(default_factory=Passive)
    model: UrdfSource | None = None

    @classmethod
    def from_anthropometry(cls, name: str, height_m: float, mass_kg: float, **kw) -> Subject:
        """A template subject from height [m] and body mass [kg] alone (Winter's fractions)."""
        segs = {s: Segment(*anth.segment_defaults(s, height_m, mass_kg)) for s in SEGMENTS}
        return cls(name=name, file=None, height_m=height_m, mass_kg=mass_kg, segments=segs, **kw)


def _read_fields(tab: Table, cls: type) -> Any:
    """``cls`` from the keys of ``tab`` named like its fields (each read by its declaration),
    then no key left over."""
    obj = cls(**{f.name: tab.get(f.name) for f in fields(cls)})
    tab.done()
    return obj


def _read_muscle(tab: Table) -> MuscleParams:
    m = _read_fields(tab, MuscleParams)  # the defaults of muscles.<g>.* are g's
    # ψ_v's concentric branch has a pole at ω = 2 c4 c5 / (4 c4 - 2 c5) when c5 < 2 c4.
    if m.c5_rad_s < 2 * m.c4_rad_s:
        raise tab.error(
            "c5_rad_s",
            f"must be at least 2*c4_rad_s = {2 * m.c4_rad_s:g} (else the torque-velocity curve "
            f"has a pole at positive shortening velocity), got {m.c5_rad_s:g}",
        )
    return m


# Winter's length fractions are adult means, and a person's segments depart from them by a few
# per cent (the bundled small subject's long thigh is 1.05 ×): a quarter short or a third long
# is a slip, not anatomy (centimetres for metres, the whole leg as the thigh, another file's
# height). The band is symmetric in the ratio (0.75 = 1 / (4/3)), wide enough that no real
# person trips it.
LENGTH_FIT = (0.75, 4 / 3)


def _check_length_fits_height(tab: Table, path: Path, seg: str, length: float,
                              expected: float, height: float) -> None:
    """One notice line if a given segment length is far from what the height predicts; the
    file still loads (a model of an unusual leg may be meant), but a slip is caught early."""
    ratio = length / expected
    if LENGTH_FIT[0] <= ratio <= LENGTH_FIT[1]:
        return
    frac = anth.WINTER[seg][1]
    notice(path, tab.key("length_m"),
           f"{length:g} m is {ratio:.2f} × the {expected:.3f} m expected from height_m = "
           f"{height:g} (Winter: {frac:g} × height); outside {LENGTH_FIT[0]:g}-"
           f"{LENGTH_FIT[1]:.2f} ×, check the length and the height")


def load_subject(path: str | Path) -> Subject:
    """Read and validate a subject file; raise :class:`ConfigError` on any problem."""
    path = resolve_subject(path)  # a TOML path, or a bundled name such as "example"
    path = Path(path)
    data = read_toml(path)
    check_kind(data, path, "subject")
    root = Table(data, path, schema=SUBJECT)

    subj = root.sub("subject")
    has_model = root.has("model")
    name = subj.get("name") or path.stem
    height = subj.get("height_m", required=not has_model)
    mass = subj.get("mass_kg", required=not has_model)
    subj.done()

    seg_tab = root.sub("segments")
    segments: dict[str, Segment] = {}
    for seg in SEGMENTS:
        tab = seg_tab.sub(seg)
        if has_model and (tab.has("length_m") or tab.has("mass_kg")):
            raise tab.error(None, "segment overrides apply to the template URDF only, not [model]")
        length = tab.get("length_m")
        seg_mass = tab.get("mass_kg")
        tab.done()
        if not has_model:  # Winter's fractions of height and mass where the file gives none
            d_len, d_mass = anth.segment_defaults(seg, height, mass)
            if length is not None:
                _check_length_fits_height(tab, path, seg, length, d_len, height)
            segments[seg] = Segment(d_len if length is None else length,
                                    d_mass if seg_mass is None else seg_mass)
    seg_tab.done()

    exo = _read_fields(root.sub("exoskeleton"), Exoskeleton)
    mus_tab = root.sub("muscles")
    muscles = {g: _read_muscle(mus_tab.sub(g)) for g in FES_MUSCLES}
    mus_tab.done()
    passive = _read_fields(root.sub("passive"), Passive)

    model = None
    if has_model:
        mt = root.sub("model")
        urdf_path = (path.parent / mt.get("urdf")).resolve()
        if not urdf_path.is_file():
            raise mt.error("urdf", f"URDF file not found: {urdf_path}")
        joints = mt.get("joints")
        frame = mt.get("endpoint_frame")
        offset = mt.get("endpoint_offset_m")
        fwd = mt.get("forward_axis")
        up = mt.get("up_axis")
        signs = mt.get("joint_signs")
        if fwd.lstrip("-") == up.lstrip("-"):
            raise mt.error("up_axis", f"must differ from forward_axis ({fwd!r}), got {up!r}")
        mt.done()
        model = UrdfSource(urdf_path, joints, frame, offset, fwd, up, signs)
    root.done()
    return Subject(
        name=name,
        file=path,
        height_m=height,
        mass_kg=mass,
        segments=segments,
        exoskeleton=exo,
        muscles=muscles,
        passive=passive,
        model=model,
    )
