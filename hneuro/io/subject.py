"""A subject: one person's leg, exoskeleton and muscles, read from one TOML file.

Nothing in the code changes per subject. The schema (all SI units):

- ``[subject]``: ``name``, ``height_m``, ``mass_kg`` (height, mass required unless ``[model]``)
- ``[segments.<seg>]`` for thigh, shank, foot: ``length_m``, ``mass_kg`` (override Winter)
- ``[exoskeleton]``: ``thigh_mass_kg``, ``shank_mass_kg``, ``foot_mass_kg``, ``hip_motor_Nm``,
  ``knee_motor_Nm``, ``motor_T_act_s``
- ``[muscles.<group>]`` for kf, ke, pf, df: ``tau_max_Nm``, ``c2``, ``c3_rad``, ``c4_rad_s``,
  ``c5_rad_s``, ``c6``, ``T_act_s``, ``T_f_s``, ``T_r_s``, ``mu_min``
- ``[passive]``: ``enabled``, ``hip_damping_Nms``, ``knee_damping_Nms``, ``ankle_damping_Nms``
- ``[model]``: ``urdf``, ``joints`` (hip, knee, ankle), ``endpoint_frame``,
  ``endpoint_offset_m``, ``forward_axis``, ``up_axis``, ``joint_signs`` (±1: flip an axis into
  hneuro's convention)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hneuro.io import anthropometry as anth
from hneuro.io.bundled import resolve_subject
from hneuro.io.names import AXES, FES_MUSCLES, SEGMENTS
from hneuro.io.tables import Table, read_toml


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
    mu_min: float = 0.2  # 2025 hybrid-neuroprosthesis model; also an FES OCP library's default
    T_act_s: float = 0.1  # estimate; literature spans 0.01-0.26 s


# Anderson, Madigan & Nussbaum 2007, Table 3 (young males) for c2..c6; peak FES torques and
# fatigue/recovery times from the 2025 hybrid-neuroprosthesis model (parameters.md).
DEFAULT_MUSCLES: dict[str, MuscleParams] = {
    "kf": MuscleParams(40.0, 0.869, 0.522, 2.008, 5.233, 0.304, T_f_s=50.0, T_r_s=100.0),
    "ke": MuscleParams(60.0, 1.258, 1.133, 1.517, 3.952, 0.095, T_f_s=40.0, T_r_s=77.0),
    "pf": MuscleParams(60.0, 1.391, 0.408, 0.987, 3.558, 0.295, T_f_s=67.0, T_r_s=125.0),
    "df": MuscleParams(32.0, 1.510, -0.187, 0.699, 1.940, 0.828, T_f_s=56.0, T_r_s=111.0),
}


@dataclass(frozen=True)
class Segment:
    """A body segment: length [m] (joint to joint; heel to toe for the foot) and mass [kg]."""

    length_m: float
    mass_kg: float


@dataclass(frozen=True)
class Exoskeleton:
    """Exoskeleton parts rigidly attached to each segment, and its two motors.

    Each part is modelled as a uniform bar along its segment, centred at the segment's midpoint
    (the foot plate along the sole). κ_h, κ_k are peak motor torques [N·m] for u ∈ [-1, 1]
    (40 N·m: estimate for a wearable exoskeleton, 30-60 N·m is typical).
    """

    thigh_mass_kg: float = 0.0
    shank_mass_kg: float = 0.0
    foot_mass_kg: float = 0.0
    hip_motor_Nm: float = 40.0
    knee_motor_Nm: float = 40.0
    motor_T_act_s: float = 0.02  # estimate

    def mass_of(self, segment: str) -> float:
        return getattr(self, f"{segment}_mass_kg")


@dataclass(frozen=True)
class Passive:
    """Passive joint torques: Riener & Edrich 1999 elastic moments plus viscous damping.

    Damping [N·m·s/rad]: hip 1.0, knee 0.5, ankle 0.3 for the leg alone (estimate).
    """

    enabled: bool = True
    hip_damping_Nms: float = 1.0
    knee_damping_Nms: float = 0.5
    ankle_damping_Nms: float = 0.3

    @property
    def damping(self) -> tuple[float, float, float]:
        return (self.hip_damping_Nms, self.knee_damping_Nms, self.ankle_damping_Nms)


@dataclass(frozen=True)
class UrdfSource:
    """An existing URDF used instead of the template (``[model]``)."""

    urdf: Path
    joints: tuple[str, str, str]
    endpoint_frame: str
    endpoint_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    forward_axis: str = "x"
    up_axis: str = "z"
    joint_signs: tuple[float, float, float] = (1.0, 1.0, 1.0)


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


def _read_muscle(tab: Table, base: MuscleParams) -> MuscleParams:
    m = MuscleParams(
        tau_max_Nm=tab.number("tau_max_Nm", base.tau_max_Nm, positive=True),
        c2=tab.number("c2", base.c2, positive=True),
        c3_rad=tab.number("c3_rad", base.c3_rad, lo=-3.2, hi=3.2),
        c4_rad_s=tab.number("c4_rad_s", base.c4_rad_s, positive=True),
        c5_rad_s=tab.number("c5_rad_s", base.c5_rad_s, positive=True),
        c6=tab.number("c6", base.c6, nonneg=True),
        T_f_s=tab.number("T_f_s", base.T_f_s, positive=True),
        T_r_s=tab.number("T_r_s", base.T_r_s, positive=True),
        mu_min=tab.number("mu_min", base.mu_min),
        T_act_s=tab.number("T_act_s", base.T_act_s, positive=True),
    )
    if not 0.0 < m.mu_min < 1.0:
        raise tab.error("mu_min", f"must lie in (0, 1), got {m.mu_min:g}")
    # ψ_v's concentric branch has a pole at ω = 2 c4 c5 / (4 c4 - 2 c5) when c5 < 2 c4.
    if m.c5_rad_s < 2 * m.c4_rad_s:
        raise tab.error(
            "c5_rad_s",
            f"must be at least 2*c4_rad_s = {2 * m.c4_rad_s:g} (else the torque-velocity curve "
            f"has a pole at positive shortening velocity), got {m.c5_rad_s:g}",
        )
    tab.done()
    return m


def load_subject(path: str | Path) -> Subject:
    """Read and validate a subject file; raise :class:`ConfigError` on any problem."""
    path = resolve_subject(path)  # a TOML path, or a bundled name such as "example"
    path = Path(path)
    root = Table(read_toml(path), path)

    subj = root.sub("subject")
    has_model = root.has("model")
    name = subj.string("name", default=path.stem)
    height = subj.number("height_m", positive=True, required=not has_model)
    mass = subj.number("mass_kg", positive=True, required=not has_model)
    if height is not None and not 0.5 <= height <= 2.5:
        raise subj.error("height_m", f"must lie in [0.5, 2.5] m, got {height:g}")
    subj.done()

    seg_tab = root.sub("segments")
    segments: dict[str, Segment] = {}
    for seg in SEGMENTS:
        tab = seg_tab.sub(seg)
        if has_model and (tab.has("length_m") or tab.has("mass_kg")):
            raise tab.error(None, "segment overrides apply to the template URDF only, not [model]")
        length = tab.number("length_m", positive=True)
        seg_mass = tab.number("mass_kg", positive=True)
        tab.done()
        if not has_model:
            d_len, d_mass = anth.segment_defaults(seg, height, mass)
            segments[seg] = Segment(length or d_len, seg_mass or d_mass)
    seg_tab.done()

    exo_tab = root.sub("exoskeleton")
    e = Exoskeleton()
    exo = Exoskeleton(
        thigh_mass_kg=exo_tab.number("thigh_mass_kg", e.thigh_mass_kg, nonneg=True),
        shank_mass_kg=exo_tab.number("shank_mass_kg", e.shank_mass_kg, nonneg=True),
        foot_mass_kg=exo_tab.number("foot_mass_kg", e.foot_mass_kg, nonneg=True),
        hip_motor_Nm=exo_tab.number("hip_motor_Nm", e.hip_motor_Nm, positive=True),
        knee_motor_Nm=exo_tab.number("knee_motor_Nm", e.knee_motor_Nm, positive=True),
        motor_T_act_s=exo_tab.number("motor_T_act_s", e.motor_T_act_s, positive=True),
    )
    exo_tab.done()

    mus_tab = root.sub("muscles")
    muscles = {g: _read_muscle(mus_tab.sub(g), DEFAULT_MUSCLES[g]) for g in FES_MUSCLES}
    mus_tab.done()

    pas_tab = root.sub("passive")
    p = Passive()
    passive = Passive(
        enabled=pas_tab.boolean("enabled", p.enabled),
        hip_damping_Nms=pas_tab.number("hip_damping_Nms", p.hip_damping_Nms, nonneg=True),
        knee_damping_Nms=pas_tab.number("knee_damping_Nms", p.knee_damping_Nms, nonneg=True),
        ankle_damping_Nms=pas_tab.number("ankle_damping_Nms", p.ankle_damping_Nms, nonneg=True),
    )
    pas_tab.done()

    model = None
    if has_model:
        mt = root.sub("model")
        urdf_rel = mt.string("urdf", required=True)
        urdf_path = (path.parent / urdf_rel).resolve()
        if not urdf_path.is_file():
            raise mt.error("urdf", f"URDF file not found: {urdf_path}")
        joints = mt.strings("joints", 3, required=True)
        frame = mt.string("endpoint_frame", required=True)
        offset = mt.vector("endpoint_offset_m", (0.0, 0.0, 0.0), 3)
        fwd = mt.string("forward_axis", "x", choices=AXES)
        up = mt.string("up_axis", "z", choices=AXES)
        signs = mt.vector("joint_signs", (1.0, 1.0, 1.0), 3)
        if any(x not in (1.0, -1.0) for x in signs):
            raise mt.error("joint_signs", f"must be three of 1 or -1, got {list(signs)}")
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
