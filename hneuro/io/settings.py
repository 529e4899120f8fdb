"""Every configuration key, declared once: dotted name, type, unit, default, range and meaning.

The schemas — :data:`SUBJECT`, :data:`SCENARIO`, :data:`CAMPAIGN`, :data:`SESSION`,
:data:`CALIBRATION` — are what the loaders read through (:func:`hneuro.io.subject.load_subject`,
:func:`hneuro.io.scenario.load_scenario`, :func:`hneuro.campaign.spec.load_campaign`,
:func:`hneuro.io.session.load_session`, :func:`hneuro.io.protocol.load_protocol`: a
:class:`~hneuro.io.tables.Table` given a schema checks each key against its :class:`Setting`),
what ``hneuro schema`` prints and what the key tables of docs/configuration.md are generated from
(:func:`markdown_table`). The dataclasses the
loaders return take their defaults from here, so a default is written once.

Units are SI inside; degrees appear only in keys ending ``_deg`` (the file edge, converted to
radians on reading). A key written with a placeholder — ``muscles.<muscle>.T_f_s`` — is
declared once and stands for one concrete key per name (:data:`PLACEHOLDERS`); its default may
differ per name (:class:`PerName`). Cross-key rules (c5 ≥ 2 c4, μ₀ ≤ μ(t₀), …) are checked by
the loaders and stated here in ``rule``.

A :class:`Renamed` key is an old spelling that still reads (with one notice line) under its own
old declaration; the loader converts its value. A :class:`Removed` key is refused, with what
replaced it. This module needs only the standard library and the name tuples: reading a file
never imports Pinocchio, casadi or ProxQP.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING, Any

from hneuro.io import anthropometry as anth
from hneuro.io.names import (
    ANKLE_MUSCLES,
    AXES,
    CONTROLLER_MODELS,
    ESTIMATORS,
    FES_MUSCLES,
    LATENCY_MODES,
    SAFETY_FORMS,
    SEGMENTS,
    SOLVERS,
)
from hneuro.io.tables import NONNEG, POSITIVE, Bounds, fmt

if TYPE_CHECKING:
    from hneuro.io.tables import Table

PLACEHOLDERS: dict[str, tuple[str, ...]] = {
    "<muscle>": FES_MUSCLES,
    "<ankle_muscle>": ANKLE_MUSCLES,
    "<segment>": SEGMENTS,
}

# kind: what ``hneuro schema`` calls it (vectors and rows add their length)
KINDS = {
    "number": "number", "integer": "integer", "boolean": "boolean", "string": "string",
    "path": "path", "choice": "choice", "choice_or_number": "choice or number",
    "vector": "vector", "names": "names", "rows": "rows",
    "range": "range", "subset": "list", "paths": "paths", "numbers": "numbers",
    "integers": "integers", "values": "list",
}


class PerName(dict):
    """A default (or a default's note) that differs per placeholder name: ``PerName(kf=40.0,
    ke=60.0, …)``. A plain dict default would be ambiguous with a dict-valued setting."""


def _pick(value: Any, name: str) -> Any:
    return value[name] if isinstance(value, PerName) else value


def _toml(value: Any) -> str:
    """A value as it would be written in the file."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return fmt(value)
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return str(value)


@dataclass(frozen=True)
class Setting:
    """One configuration key.

    ``kind`` is one of :data:`KINDS`; ``unit`` an SI symbol (``1``: dimensionless, ``-``: not a
    quantity); ``default`` the value when the key is absent (None: none, or derived as ``note``
    says); ``bounds`` the interval of a number, of each vector element or of both ends of a
    range; ``choices`` the allowed values of a choice, subset or vector; ``length`` of a vector
    or names list, or the width of rows; ``required`` whether a file must give it; ``rule`` a
    cross-key condition the loader checks.
    """

    key: str
    kind: str
    unit: str
    meaning: str
    default: Any = None
    bounds: Bounds | None = None
    choices: tuple = ()
    length: int | None = None
    required: bool = False
    note: Any = ""
    rule: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"{self.key}: unknown kind {self.kind!r}")
        if self.kind in ("vector", "names", "rows") and self.length is None:
            raise ValueError(f"{self.key}: a {self.kind} needs a length")
        if self.kind in ("choice", "subset", "choice_or_number") and not self.choices:
            raise ValueError(f"{self.key}: a {self.kind} needs choices")

    @property
    def name(self) -> str:
        """The key's last part, as written in its table."""
        return self.key.rpartition(".")[2]

    def expand(self) -> tuple[Setting, ...]:
        """The concrete keys this declaration stands for (itself without a placeholder)."""
        for ph, names in PLACEHOLDERS.items():
            if ph in self.key:
                return tuple(replace(self, key=self.key.replace(ph, n),
                                     default=_pick(self.default, n), note=_pick(self.note, n))
                             for n in names)
        return (self,)

    def read(self, tab: Table, name: str, *, required: bool | None = None) -> Any:
        """The key ``name`` of ``tab`` checked against this declaration; its default if
        absent (``required`` overrides the declaration's)."""
        req = self.required if required is None else required
        if req and not tab.has(name):
            raise tab.error(name, f"required key is missing ({self.meaning})")
        k, default = self.kind, self.default
        if k == "number":
            return tab.number(name, default, bounds=self.bounds, required=req)
        if k == "integer":
            return tab.integer(name, default, bounds=self.bounds, required=req)
        if k == "boolean":
            return tab.boolean(name, default)
        if k in ("string", "path"):
            return tab.string(name, default, required=req)
        if k == "choice":
            return tab.string(name, default, choices=self.choices, required=req)
        if k == "choice_or_number":
            return tab.choice_or_number(name, default, choices=self.choices,
                                        bounds=self.bounds)
        if k == "vector":
            return tab.vector(name, default, self.length, bounds=self.bounds,
                              choices=self.choices, required=req)
        if k == "names":
            return tab.strings(name, self.length, required=req)
        if k == "rows":
            return tab.rows(name, default, self.length)
        if k == "range":
            return tab.range(name, default, bounds=self.bounds, required=req)
        if k == "subset":
            return tab.subset(name, default, self.choices)
        if k in ("numbers", "integers"):
            return tab.numbers(name, default, bounds=self.bounds, integer=k == "integers")
        return tab.paths(name, required=req)  # "paths"

    # ---------------------------------------------------------------- the schema's columns
    @property
    def type_text(self) -> str:
        kind = KINDS[self.kind]
        return f"{kind}[{self.length}]" if self.kind in ("vector", "names", "rows") else kind

    @property
    def default_text(self) -> str:
        if self.note:
            return self.note
        if self.required:
            return "required"
        if self.default is None:
            return "none"
        if self.kind == "range":
            low, high = self.default
            return _toml(low) if low == high else _toml([low, high])
        return _toml(self.default)

    @property
    def range_text(self) -> str:
        if self.kind in ("choice", "subset"):
            text = ", ".join(_toml(c).strip('"') for c in self.choices)
        elif self.kind == "choice_or_number":
            text = ", ".join(_toml(c).strip('"') for c in self.choices)
            text += f", or a number {self.bounds.text()}" if self.bounds else ", or a number"
        elif self.kind == "vector" and self.choices:
            text = "each " + " or ".join(_toml(c) for c in self.choices)
        elif self.bounds is not None:
            text = self.bounds.text()
            text = f"each {text}" if self.kind in ("vector", "numbers", "integers") else text
        else:
            text = "any" if self.kind in ("number", "integer", "vector", "range",
                                          "numbers", "integers") else ""
        return "; ".join(t for t in (text, self.rule) if t)


@dataclass(frozen=True)
class Renamed:
    """An old spelling that still reads: ``old`` declares it as it was (its unit and range),
    ``new`` is the key it became, ``how`` says how the value maps (for the notice)."""

    old: Setting
    new: str
    how: str


@dataclass(frozen=True)
class Removed:
    """A key that no longer exists: a file that still sets it is refused with one line naming
    it and ``replaced_by`` (what replaced it, or why it went), never silently ignored — its
    value would change nothing, and the file's author would believe it did."""

    key: str
    replaced_by: str

    @property
    def problem(self) -> str:
        """The error's text after the file and key."""
        return f"removed ({self.replaced_by}; delete the key)"


@dataclass(frozen=True)
class Schema:
    """The keys of one kind of file, in declaration order."""

    name: str
    title: str
    declared: tuple[Setting, ...]
    renamed: tuple[Renamed, ...] = field(default=())
    removed: tuple[Removed, ...] = field(default=())

    @cached_property
    def settings(self) -> tuple[Setting, ...]:
        """Every concrete key (placeholders expanded), in declaration order."""
        return tuple(s for d in self.declared for s in d.expand())

    @cached_property
    def _index(self) -> dict[str, Setting]:
        index: dict[str, Setting] = {}
        for s in (*self.settings, *self.declared):
            if s.key in index and index[s.key] is not s and "<" not in s.key:
                raise ValueError(f"{self.name}: {s.key} declared twice")
            index[s.key] = s
        for r in self.removed:  # a key is either there or gone
            if r.key in index:
                raise ValueError(f"{self.name}: {r.key} is declared and removed")
        return index

    def __getitem__(self, key: str) -> Setting:
        """The declaration of a concrete key, or of a placeholder key (``muscles.<muscle>.c2``)."""
        return self._index[key]

    def __contains__(self, key: str) -> bool:
        return key in self._index

    def default(self, key: str) -> Any:
        """The default of ``key``; a placeholder key only if its default is the same for all."""
        value = self[key].default
        if isinstance(value, PerName):
            raise KeyError(f"{key}: the default differs per name; ask for a concrete key")
        return value

    def defaults(self, table: str) -> dict[str, Any]:
        """{name: default} of the keys directly in ``table`` (e.g. ``"controller"``)."""
        return {s.name: s.default for s in self.settings if s.key == f"{table}.{s.name}"}

    def removal(self, key: str) -> Removed | None:
        """The :class:`Removed` entry of concrete ``key``, or None if it was never removed."""
        return next((r for r in self.removed if r.key == key), None)

    def renamed_to(self, new_key: str) -> Renamed:
        for r in self.renamed:
            if r.new == new_key:
                return r
        raise KeyError(f"{self.name}: {new_key} has no old spelling")

    def children(self, table: str) -> list[str]:
        """Names allowed directly in ``table`` (keys and sub-tables; old spellings too)."""
        prefix = f"{table}." if table else ""
        keys = [s.key for s in self.settings] + [r.old.key for r in self.renamed]
        return sorted({k[len(prefix):].split(".")[0] for k in keys if k.startswith(prefix)})


# ================================================================================ subject
_WINTER_LENGTH = PerName({s: f"{anth.WINTER[s][1]:g} × height_m" for s in SEGMENTS})
_WINTER_MASS = PerName({s: f"{anth.WINTER[s][0]:g} × mass_kg" for s in SEGMENTS})
_MODEL_ONLY = "required in [model]"
_FACTOR = Bounds(0.0, 10.0, open_lo=True)  # a scale factor: positive, at most tenfold


def _per_muscle(kf: float, ke: float, pf: float, df: float) -> PerName:
    return PerName(kf=kf, ke=ke, pf=pf, df=df)


SUBJECT = Schema("subject", "Subject file", (
    Setting("subject.name", "string", "-", "the subject's name in results", note="file name"),
    Setting("subject.height_m", "number", "m", "body height (segments scale with it)",
            bounds=Bounds(0.5, 2.5), required=True, note="required unless [model]"),
    Setting("subject.mass_kg", "number", "kg", "body mass (segments scale with it)",
            bounds=POSITIVE, required=True, note="required unless [model]"),
    # Winter, Biomechanics and Motor Control of Human Movement, Table 4.1 (anthropometry.py)
    Setting("segments.<segment>.length_m", "number", "m",
            "segment length, joint to joint (foot: heel to toe); template URDF only",
            bounds=POSITIVE, note=_WINTER_LENGTH),
    Setting("segments.<segment>.mass_kg", "number", "kg", "segment mass; template URDF only",
            bounds=POSITIVE, note=_WINTER_MASS),
    Setting("exoskeleton.thigh_mass_kg", "number", "kg",
            "exoskeleton bar along the thigh (uniform, centred on the segment)", 0.0, NONNEG),
    Setting("exoskeleton.shank_mass_kg", "number", "kg", "exoskeleton bar along the shank",
            0.0, NONNEG),
    Setting("exoskeleton.foot_mass_kg", "number", "kg", "foot plate along the sole", 0.0,
            NONNEG),
    # 40 N·m: estimate for a wearable exoskeleton (30-60 N·m is typical)
    Setting("exoskeleton.hip_motor_Nm", "number", "N·m", "peak hip motor torque κ_h (u = ±1)",
            40.0, POSITIVE),
    Setting("exoskeleton.knee_motor_Nm", "number", "N·m", "peak knee motor torque κ_k (u = ±1)",
            40.0, POSITIVE),
    Setting("exoskeleton.motor_T_act_s", "number", "s", "motor time constant (estimate)", 0.02,
            POSITIVE),
    # Peak FES torques and fatigue/recovery times: the 2025 hybrid-neuroprosthesis model;
    # c2..c6: Anderson, Madigan & Nussbaum 2007, Table 3 (young males); see docs/parameters.md.
    Setting("muscles.<muscle>.tau_max_Nm", "number", "N·m", "peak FES torque",
            _per_muscle(40.0, 60.0, 60.0, 32.0), POSITIVE),
    Setting("muscles.<muscle>.c2", "number", "1", "torque-angle width: ψ_l = cos(c2 (θ − c3))",
            _per_muscle(0.869, 1.258, 1.391, 1.510), POSITIVE),
    Setting("muscles.<muscle>.c3_rad", "number", "rad",
            "angle of peak torque (Anderson's θ: knee flexion +, ankle dorsiflexion +)",
            _per_muscle(0.522, 1.133, 0.408, -0.187), Bounds(-3.2, 3.2)),
    Setting("muscles.<muscle>.c4_rad_s", "number", "rad/s", "torque-velocity shape c4",
            _per_muscle(2.008, 1.517, 0.987, 0.699), POSITIVE),
    Setting("muscles.<muscle>.c5_rad_s", "number", "rad/s", "torque-velocity shape c5",
            _per_muscle(5.233, 3.952, 3.558, 1.940), POSITIVE,
            rule="≥ 2 c4_rad_s (else ψ_v has a pole)"),
    Setting("muscles.<muscle>.c6", "number", "1", "eccentric plateau ψ_ecc = 1.1 + 0.2 c6",
            _per_muscle(0.304, 0.095, 0.295, 0.828), NONNEG),
    Setting("muscles.<muscle>.T_f_s", "number", "s", "fatigue time constant",
            _per_muscle(50.0, 40.0, 67.0, 56.0), POSITIVE),
    Setting("muscles.<muscle>.T_r_s", "number", "s", "recovery time constant",
            _per_muscle(100.0, 77.0, 125.0, 111.0), POSITIVE),
    # μ_min 0.2: the 2025 hybrid-neuroprosthesis model; also an FES OCP library's default
    Setting("muscles.<muscle>.mu_min", "number", "1", "fatigue floor μ_min of (2)", 0.2,
            Bounds(0.0, 1.0, open_lo=True, open_hi=True)),
    Setting("muscles.<muscle>.T_act_s", "number", "s",
            "activation time constant (estimate; literature 0.01-0.26 s)", 0.1, POSITIVE),
    Setting("passive.enabled", "boolean", "-",
            "Riener & Edrich 1999 elastic moments and viscous damping", True),
    # leg alone, estimates
    Setting("passive.hip_damping_Nms", "number", "N·m·s/rad", "hip viscous damping", 1.0,
            NONNEG),
    Setting("passive.knee_damping_Nms", "number", "N·m·s/rad", "knee viscous damping", 0.5,
            NONNEG),
    Setting("passive.ankle_damping_Nms", "number", "N·m·s/rad", "ankle viscous damping", 0.3,
            NONNEG),
    # 1: the published means; a mismatched plant ([mismatch] passive_scale) sets it
    Setting("passive.scale", "number", "1",
            "factor on the elastic moments and the damping together", 1.0, _FACTOR),
    Setting("model.urdf", "path", "-",
            "an existing URDF instead of the template (relative to this file)",
            required=True, note=_MODEL_ONLY, rule="no [segments] with it"),
    Setting("model.joints", "names", "-", "its hip, knee and ankle joints", length=3,
            required=True, note=_MODEL_ONLY),
    Setting("model.endpoint_frame", "string", "-", "the frame the toe is fixed to",
            required=True, note=_MODEL_ONLY),
    Setting("model.endpoint_offset_m", "vector", "m", "toe position in that frame",
            (0.0, 0.0, 0.0), length=3),
    Setting("model.forward_axis", "choice", "-", "the URDF axis pointing forward", "x",
            choices=AXES),
    Setting("model.up_axis", "choice", "-", "the URDF axis pointing up", "z", choices=AXES,
            rule="≠ forward_axis"),
    Setting("model.joint_signs", "vector", "1",
            "flip joint axes into hneuro's convention (−1: flip)", (1.0, 1.0, 1.0), length=3,
            choices=(1.0, -1.0)),
))

# ================================================================================ scenario
# [mismatch]: the plant's value of each quantity divided by the controller's model's
_MISMATCH = (
    ("mass_scale", "body segment masses (not the exoskeleton's parts: the device is known)"),
    ("inertia_scale", "body segments' inertias about their COM, beyond what mass and length give"),
    ("length_scale", "body segment lengths (thigh, shank, foot, ankle height)"),
    ("tau_max_scale", "peak FES torques τ_max of every muscle"),
    ("T_f_scale", "fatigue time constants T_f (< 1: fatigues faster)"),
    ("T_r_scale", "recovery time constants T_r"),
    ("T_act_scale", "FES activation time constants T_act"),
    ("passive_scale", "passive elastic moments and damping"),
    ("motor_scale", "peak motor torques κ_h, κ_k"),
)
_MUSCLE_FACTORS = ("tau_max_scale", "T_f_scale", "T_r_scale", "T_act_scale")

SCENARIO = Schema("scenario", "Scenario file", (
    Setting("obstacle.center_m", "vector", "m", "disc centre (forward, up) in the hip frame",
            length=2, note="on the path"),
    Setting("obstacle.radius_m", "number", "m", "disc radius", 0.04, POSITIVE),
    Setting("obstacle.along_swing", "number", "1",
            "without center_m: the centre is on the desired toe path at this fraction of the "
            "swing time", 0.5, Bounds(0.0, 1.0)),
    # half a radius: the desired path then crosses the disc, so the barrier has to act
    Setting("obstacle.below_path_m", "number", "m",
            "without center_m: how far below that path point the centre lies",
            bounds=Bounds(-0.5, 0.5), note="radius_m / 2"),
    # 0.7 s: FES users swing slowly, and a 0.55 s swing needs ~75 N·m at the hip, more than a
    # 40 N·m motor
    Setting("swing.duration_s", "number", "s", "swing time", 0.7, POSITIVE),
    Setting("swing.landing_point_m", "vector", "m",
            "toe target (forward, up); terminal hip and knee by inverse kinematics", length=2,
            note="last keyframe"),
    Setting("swing.time_limit_s", "number", "s", "when the run stops", bounds=POSITIVE,
            note="duration_s + 0.5", rule="≥ duration_s"),
    Setting("swing.keyframes_deg", "rows", "deg",
            "desired swing: rows [fraction of swing, hip, knee, ankle]",
            # toe-off, initial, mid and terminal swing
            ((0.0, -10.0, 40.0, 20.0), (0.3, 15.0, 65.0, 5.0), (0.65, 25.0, 25.0, 0.0),
             (1.0, 20.0, 3.0, 0.0)), length=4, note="toe-off, initial, mid, terminal swing",
            rule="fractions rise from 0 to 1"),
    # the paper: μ_pf(t₀) = μ_df(t₀) = 0.7, μ₀ = 0.698
    Setting("fatigue.mu_initial.<muscle>", "number", "1",
            "initial fatigue state μ(t₀), also the desired μ_d",
            PerName(kf=1.0, ke=1.0, pf=0.7, df=0.7), Bounds(0.0, 1.0)),
    Setting("fatigue.mu0.<ankle_muscle>", "number", "1", "fatigue ZCBF floor μ₀", 0.698,
            Bounds(0.0, 1.0), rule="≤ mu_initial"),
    # planning prototype (docs/design.md §5): α = 10, k₁ = 50, Δt = 20 ms, N = 20, 4 sub-steps
    Setting("controller.dt_s", "number", "s", "control step Δt", 0.02, Bounds(1e-3, 0.2)),
    Setting("controller.horizon", "integer", "1", "prediction horizon N (control steps)", 20,
            Bounds(2, 200)),
    Setting("controller.substeps", "integer", "1",
            "RK4 sub-steps per control step (every barrier holds at each)", 4, Bounds(1, 50)),
    Setting("controller.alpha", "number", "1/s", "α of the filtered error r = ė + α e", 10.0,
            POSITIVE),
    Setting("controller.k1", "number", "1", "gain k₁ of the virtual activation law", 50.0,
            POSITIVE),
    # The realistic default (issue 30), the paper's 1500 in scenarios/paper.toml: the toe
    # approaches the disc with a 33 ms time constant, which leaves a weaker or slower leg than
    # the model room to follow (the uncertain_person scenario's choice, experiments/mismatch_*).
    Setting("controller.gamma_obstacle", "number", "1",
            "obstacle ZCBF gain γ₁ (the paper's: 1500)", 30.0, POSITIVE),
    Setting("controller.gamma_fatigue", "number", "1", "fatigue ZCBF gains γ₂,₃ (paper)", 1500.0,
            POSITIVE),
    Setting("controller.q_e", "number", "1", "cost weight on the endpoint error e", 1e4,
            POSITIVE),
    Setting("controller.q_r", "number", "1", "cost weight on the filtered error r", 1e2,
            POSITIVE),
    Setting("controller.q_ex", "number", "1", "cost weight on the activation error e_x", 1.0,
            POSITIVE),
    Setting("controller.q_mu", "number", "1", "cost weight on the fatigue error μ̃", 10.0,
            POSITIVE),
    Setting("controller.r_nu", "number", "1", "cost weight on the input rate ν", 1e-3,
            POSITIVE),
    # Exact L1 penalty: any weight above the rows' multipliers gives the unsoftened solution.
    # 1e3 (on rows scaled to ~unit size) gave the same Ipopt swings as 1e6 (toe paths within
    # 0.03 mm, no active slacks) and kept ProxQP at 3-6 iterations instead of hundreds.
    Setting("controller.slack_weight", "number", "1", "L1 penalty on softened barrier rows",
            1e3, POSITIVE),
    Setting("controller.max_iter", "integer", "1", "Ipopt iterations per solve", 100,
            Bounds(1, None)),
    Setting("controller.max_cpu_time_s", "number", "s", "Ipopt CPU time per solve", 2.0,
            POSITIVE),
    Setting("controller.start_max_iter", "integer", "1",
            "Ipopt iterations of a swing's first (cold) solve, computed before the swing", 3000,
            Bounds(1, None)),
    Setting("controller.start_max_cpu_time_s", "number", "s",
            "Ipopt CPU time of a swing's first (cold) solve", 60.0, POSITIVE),
    # Ipopt, default swing: on the backed OCPs (robust-relaxed, robust-tunable) Gauss-Newton took
    # 60-100 iterations per step on the approach, the exact Hessian 7-19, at about the same cost
    # per iteration (~25 ms, both compiled); on the paper's robust form at γ = 30 Gauss-Newton
    # failed 17 of 30 solves and the toe entered the disc by 25 mm, the exact Hessian none
    # (+55 mm). Gauss-Newton drops the barrier rows' curvature, which those rows live on.
    Setting("controller.hessian", "choice", "-", "Ipopt Hessian", "exact",
            choices=("exact", "gauss-newton")),
    # RTI per step (hneuro bench, N = 10 / 20 / 40 / 80): HPIPM 6.4 / 9.3 / 19.1 / 39.8 ms, the
    # condensed QP 5.5 / 16.1 / 63.6 / 521 ms, the same toe path to 0.05 mm. HPIPM's Riccati
    # recursion is linear in N; condensing and a dense QP are not. (solvers.rti.BACKENDS)
    Setting("controller.rti_qp", "choice", "-",
            "RTI's QP solver: HPIPM on the stage-wise QP, or ProxQP on the condensed (dense) "
            "or the sparse QP", "hpipm", choices=("hpipm", "condensed", "sparse")),
    Setting("controller.sampling_margin_m", "number", "m",
            "disc inflation covering the gap between checked samples (0 allowed)", bounds=NONNEG,
            note="sagitta (v h)²/(8R)"),
    # The paper does not say where its barriers hold; "nodes" is its likely set-up.
    Setting("controller.enforce", "choice", "-",
            "where the barrier rows hold: every RK4 sub-step, or the shooting nodes only",
            "substeps", choices=("substeps", "nodes")),
    # the kinematic half of Theorem 1's ω (ε = z̄ − z), which no CBF form can see: a plant
    # 3 % longer than its model puts the true toe ~27 mm from the model's at 0.9 m from the hip
    Setting("controller.toe_error_m", "number", "m",
            "bound on the model's toe position error ‖z̄ − z‖ (segment lengths), added to the "
            "disc the OCP avoids", 0.0, NONNEG),
    # The same error bounded per state instead of by one radius: a leg (1 ± ε) × the model's
    # puts the toe within ε‖z‖ of the model's (control/barriers.py, obstacle_barrier).
    Setting("controller.length_uncertainty", "number", "1",
            "relative uncertainty ε of the segment lengths: the disc the OCP avoids grows by "
            "ε × the toe's distance from the hip, per state (0: the model's toe, the paper's)",
            0.03, Bounds(0.0, 0.5, open_hi=True)),
    # Offset-free MPC (Pannocchia & Rawlings 2003; Maeder, Borrelli & Morari 2009): the model
    # error the device sees in its joint rates, fed back into the prediction as a joint-
    # acceleration bias held over the horizon (hneuro.control.observer).
    Setting("controller.observer_time_constant_s", "number", "s",
            "time constant of the joint-acceleration bias observer (0: off, the paper's MPC)",
            0.05, NONNEG),
    # On RTI's default QP (HPIPM) the form with the fewest collisions in the safety-forms
    # campaigns and the RTI γ sweep; on the mismatch campaigns no form differed from another
    # (experiments/forms_discrete, experiments/mismatch_forms).
    Setting("controller.safety", "choice", "-",
            "safety form when no --safety is given (hneuro.control.barriers)", "discrete",
            choices=SAFETY_FORMS),
    Setting("controller.fatigue_cbf", "boolean", "-",
            "the fatigue ZCBFs (μ_pf, μ_df ≥ μ₀) in the MPC", True),
    # Ipopt solves each step's NLP to convergence; RTI one SQP iteration on HPIPM (real time).
    # RTI, decided by experiments/default_solver: on 100 paired trials of the three bundled
    # subjects neither collided, RTI reached the landing point in 100 (Ipopt 98) at a median
    # 8.2 ms per step against Ipopt's 224 ms, ten times the 20 ms control period.
    Setting("controller.solver", "choice", "-", "the OCP solver when no --solver is given",
            "rti", choices=SOLVERS),
    # λ = 5 in a single-run trial (issue 12): ξ₁ at e⁻⁵ once h₁ = R², i.e. the toe 0.41 R out
    # Margins from what the estimator does not know (hneuro.control.margins): the fatigue rows
    # on μ̂ − κσ_μ, the obstacle disc grown by κ times the toe's standard deviation along the
    # plan (the zoRO recursion of the EKF's covariance, parameters held constant). κ = 3 by data:
    # of κ = 1, 2, 3 on 60 mismatched people, the only one without a collision and with the
    # fewest fatigue-floor crossings (experiments/adaptive_kappa).
    Setting("controller.margin_kappa", "number", "1",
            "κ: the barriers backed off by κ standard deviations of the estimator's "
            "uncertainty propagated along the plan (0: none, the paper's; the EKF's "
            "uncertainty: the open-loop estimate has none, and no margins)", 3.0,
            Bounds(0.0, 10.0)),
    # What the device feels between a measurement and its command (hneuro.sim.closedloop):
    # "none" applies each input the instant it is computed (the paper's simulation); a number
    # [s] holds the previous input that long into each period; "measured" uses each step's own
    # wall time and counts a step whose work runs past the period as a deadline miss. 10 ms by
    # data: half the period, the budget a device's p99 must meet; on 300 mismatched people the
    # default with 10 ms collided in 0 (none: 1, "measured" on a loaded machine: 1, with 606
    # deadline misses), reproducibly where "measured" is one machine's load (experiments/latency).
    Setting("controller.latency", "choice_or_number", "s",
            "measurement-to-command latency: none, measured (each step's own computation, "
            "deadline misses counted) or a fixed time [s]", 0.01,
            Bounds(0.0, 0.2, open_hi=True), choices=LATENCY_MODES,
            rule="a fixed latency < controller.dt_s"),
    # A command computed from a measurement at t reaches the plant at t + latency: the plan
    # starts from the measured state carried forward over the latency the device expects (the
    # fixed one; with "measured", the median of the last steps' latencies) under the input the
    # plant still holds. Without it, 10 ms of latency collided in 47 of 300 mismatched people
    # against 0 without latency (experiments/latency).
    Setting("controller.latency_compensation", "boolean", "-",
            "plan from the measured state predicted over the expected latency (the previous "
            "input held)", True),
    Setting("controller.tunable_lambda", "number", "1",
            "robust-tunable: robust term weighted by exp(−λ h/h_ref)", 5.0, NONNEG),
    Setting("controller.relaxed_weight", "number", "1",
            "robust-relaxed: cost weight on (ω − 1)² of the decay multipliers", 1.0, POSITIVE),
    Setting("controller.robust_slack_weight", "number", "1",
            "robust-relaxed, robust-tunable: L1 weight of the robust rows' slacks (the nominal "
            "rows beneath keep slack_weight)", 10.0, POSITIVE),
    # Section V of the paper
    Setting("disturbance.enabled", "boolean", "-", "the Section V sinusoidal disturbance",
            True),
    Setting("disturbance.accel_amplitude_deg_s2", "number", "deg/s²",
            "amplitude of the joint-acceleration sinusoids", 48.3, NONNEG),
    Setting("disturbance.activation_amplitude", "number", "1",
            "amplitude of the activation sinusoids", 0.025, NONNEG),
    Setting("disturbance.frequency_hz", "number", "Hz", "frequency of every sinusoid", 2.0,
            NONNEG),
    Setting("disturbance.phase_deg", "number", "deg", "phase of every channel", 0.0),
    Setting("disturbance.random_phase", "boolean", "-",
            "draw each channel's phase from seed instead", False),
    Setting("disturbance.seed", "integer", "1", "seed of the random phases", 0, NONNEG),
    # The paper sets its 48.3 °/s² as 15 % of the largest expected angular acceleration; our
    # 0.7 s swing peaks at ~3100 °/s², so the same number is a ten times weaker disturbance.
    Setting("disturbance.accel_fraction", "number", "1",
            "joint-acceleration amplitude as a fraction of the reference swing's peak |q̈_d| "
            "(the paper's reading: 0.15); excludes accel_amplitude_deg_s2",
            bounds=Bounds(0.0, 10.0), note="none: accel_amplitude_deg_s2"),
    # the paper's disturbance sweep (Fig. 2): the amplitudes as given, times this factor
    Setting("disturbance.scale", "number", "1",
            "multiplies both amplitudes (after accel_fraction is resolved)", 1.0, NONNEG),
    Setting("plant.dt_int_s", "number", "s", "plant integration step", 1e-3,
            Bounds(1e-5, 1e-3)),
    Setting("plant.fes_delay_s", "number", "s",
            "electromechanical delay: FES commands reach the muscles this late (motors do not "
            "wait); resolved to the plant step", 0.0, Bounds(0.0, 0.2)),
    # What the device measures (hneuro.sim.sensing) and what it estimates instead
    # (hneuro.control.estimator).
    Setting("sensing.full_state", "boolean", "-",
            "the idealized loop: a and μ measured too; else estimated from the inputs sent",
            False),
    # The device's loop by default (estimates, docs/parameters.md "What a device measures"):
    # encoders read through backlash and straps to ~0.3°, rates differentiated and filtered,
    # a real-time bus between sensor and controller. The idealized loop is all three at 0
    # (scenarios/paper.toml).
    Setting("sensing.q_noise_rad", "number", "rad",
            "standard deviation of the joint-angle measurement noise", 0.005, NONNEG),
    Setting("sensing.dq_noise_rad_s", "number", "rad/s",
            "standard deviation of the joint-rate measurement noise", 0.03, NONNEG),
    Setting("sensing.delay_s", "number", "s",
            "measurement delay of q and q̇ (resolved to the plant step)", 0.003,
            Bounds(0.0, 0.1)),
    Setting("sensing.seed", "integer", "1", "seed of the measurement noise (reset per swing)",
            0, NONNEG),
    # The estimator (hneuro.control.ekf). Prior standard deviations of the log-parameters: a
    # log-uniform draw over the mismatch campaign's range [lo, hi] has σ = ln(hi/lo)/√12
    # (τ_max ×0.5–1.5: 0.32; masses ×0.8–1.2: 0.12; passive ×0.8–1.5: 0.18; T_f ×0.33–3: 0.64;
    # T_r ×0.5–2: 0.40).
    Setting("estimator.kind", "choice", "-",
            "how a, μ and the person's parameters are estimated: the model open loop from the "
            "inputs sent (the paper's), or an extended Kalman filter on the measured q, q̇",
            "ekf", choices=ESTIMATORS),
    Setting("estimator.adapt", "boolean", "-",
            "the EKF's parameter estimates become the MPC's model (else they are only "
            "recorded and feed the margins)", True),
    Setting("estimator.learn", "boolean", "-",
            "the measured motion corrects a, μ and the parameters (false: only q, q̇ — a "
            "Schmidt–Kalman filter that keeps the prior's a, μ and parameters and an honest "
            "covariance of them, for margins from a fixed prior)", True),
    Setting("estimator.tau_max_log_std", "number", "1",
            "prior σ of ln(τ_max ÷ the file's) of each FES muscle", 0.32, NONNEG),
    Setting("estimator.mass_log_std", "number", "1",
            "prior σ of ln(the leg links' mass ÷ the file's) (masses and inertias together)",
            0.12, NONNEG),
    Setting("estimator.passive_log_std", "number", "1",
            "prior σ of ln(passive torque ÷ the file's)", 0.18, NONNEG),
    Setting("estimator.T_f_log_std", "number", "1",
            "prior σ of ln(T_f ÷ the file's) of the ankle muscles", 0.64, NONNEG),
    Setting("estimator.T_r_log_std", "number", "1",
            "prior σ of ln(T_r ÷ the file's) of the ankle muscles", 0.40, NONNEG),
    Setting("estimator.mu_std", "number", "1",
            "prior σ of each μ(t₀) (0: the starting fatigue is known)", 0.0, NONNEG),
    # (estimate) the electromechanical delay of stimulated muscle is tens of milliseconds
    # (docs/parameters.md); the filter models it as a first-order lag and estimates its time.
    Setting("estimator.fes_delay_s", "number", "s",
            "prior of the stimulation's lag time constant τ_d (0: none, and not estimated)",
            0.02, Bounds(0.0, 0.2)),
    Setting("estimator.fes_delay_log_std", "number", "1", "prior σ of ln τ_d", 1.0, NONNEG),
    # (estimate) what the model leaves out of q̈: the FES delay, T_act and inertia errors and
    # the disturbance (48.3 °/s² = 0.84 rad/s²) show as a few rad/s² in the rate innovations.
    Setting("estimator.accel_noise_rad_s2", "number", "rad/s²",
            "process noise σ on each joint's q̈", 10.0, POSITIVE),
    Setting("estimator.activation_noise_per_s", "number", "1/s",
            "process noise σ on each ȧ (T_act errors, the FES delay)", 2.0, NONNEG),
    Setting("estimator.parameter_drift_per_sqrt_s", "number", "1/√s",
            "random-walk σ of the log-parameters (a person changes during a session)", 0.003,
            NONNEG),
    Setting("estimator.identification", "path", "-",
            "identification.json whose standard errors set the prior σ of the parameters it "
            "identified (the subject file then is hneuro identify's subject.toml)", ""),
    # The plant as another person: factors turning the controller's subject into the plant's
    # (hneuro.io.mismatch; literature ranges in docs/parameters.md).
    *(Setting(f"mismatch.{name}", "number", "1", meaning, 1.0,
              Bounds(0.5, 2.0) if name == "length_scale" else _FACTOR)
      for name, meaning in _MISMATCH),
    *(Setting(f"mismatch.muscles.<muscle>.{name}", "number", "1",
              f"this muscle's factor, times the table-wide {name}", 1.0, _FACTOR)
      for name, _ in _MISMATCH if name in _MUSCLE_FACTORS),
), renamed=(
    Renamed(Setting("obstacle.path_fraction", "number", "1", "old name of along_swing", 0.5,
                    Bounds(0.0, 1.0)), "obstacle.along_swing", "the same fraction"),
    Renamed(Setting("obstacle.depth_fraction", "number", "1",
                    "old: below_path_m in units of the radius", 0.5, Bounds(-1.0, 1.0)),
            "obstacle.below_path_m", "below_path_m = depth_fraction × radius_m"),
), removed=(
    # Knobs that lost in the research (experiments/safety_forms/notes.md), each off by default:
    # the default path is the one the product kept, so a file without them computes as before.
    Removed("controller.rti_qp_fallback",
            "RTI's second QP solver was not real-time safe (a cold ProxQP ran for seconds on "
            "the QPs HPIPM had failed); a failed QP is a failed step, the previous plan's input "
            "applied"),
    Removed("controller.rti_corrections",
            "RTI's correction iterations lost to plain RTI in the safety-forms experiments"),
    Removed("controller.observer_fade_s",
            "fading the observer's bias along the plan was no safer on the mismatch campaigns "
            "(experiments/mismatch_uncertain); it is held over the whole horizon"),
    Removed("controller.discrete_robust",
            "the discrete form carries no robust margin; the forms with one are safety = "
            "robust, robust-relaxed and robust-tunable"),
    Removed("controller.discrete_lookahead_s",
            "the discrete row on h₁ + κ ḣ₁ collided more often than on h₁ on the mismatch "
            "campaigns (experiments/mismatch_uncertain); the row is on h₁ itself"),
))

# ================================================================================ campaign
def _fixed(value: float) -> tuple[float, float]:
    return (value, value)


_R0 = SCENARIO.default("obstacle.radius_m")

CAMPAIGN = Schema("campaign", "Campaign file", (
    Setting("trials", "integer", "1", "trials per variant", bounds=Bounds(1, 10_000_000),
            required=True),
    Setting("seed", "integer", "1", "trial i draws from the generator seeded by (seed, i)", 0,
            NONNEG),
    Setting("scenario", "path", "-",
            "scenario file: controller, swing and fatigue settings (relative to this file)",
            note="the paper's"),
    Setting("subjects.files", "paths", "-",
            "subject files, one drawn per trial (relative to this file)", required=True),
    Setting("subjects.height_m", "range", "m", "rescale the drawn subject to this height",
            bounds=Bounds(0.5, 2.5), note="the file's"),
    Setting("subjects.mass_kg", "range", "kg", "rescale the drawn subject to this mass",
            bounds=POSITIVE, note="the file's"),
    Setting("obstacle.along_swing", "range", "1",
            "the centre is on the trial's desired toe path at this fraction of the swing time",
            _fixed(SCENARIO.default("obstacle.along_swing")), Bounds(0.0, 1.0)),
    Setting("obstacle.below_path_m", "range", "m", "how far below that path point",
            _fixed(0.5 * _R0), SCENARIO["obstacle.below_path_m"].bounds),
    Setting("obstacle.radius_m", "range", "m", "disc radius", _fixed(_R0), POSITIVE),
    Setting("disturbance.accel_amplitude_deg_s2", "range", "deg/s²",
            "amplitude of the joint-acceleration sinusoids",
            _fixed(SCENARIO.default("disturbance.accel_amplitude_deg_s2")), NONNEG),
    Setting("disturbance.activation_amplitude", "range", "1",
            "amplitude of the activation sinusoids",
            _fixed(SCENARIO.default("disturbance.activation_amplitude")), NONNEG),
    Setting("disturbance.frequency_hz", "range", "Hz", "frequency of every sinusoid",
            _fixed(SCENARIO.default("disturbance.frequency_hz")), POSITIVE),
    Setting("disturbance.phase_deg", "range", "deg",
            "phase of every channel (one draw per trial)", (0.0, 360.0)),
    # The plant as another person, drawn per trial after every key above (so a spec without
    # these keys draws exactly what it drew before they existed). A factor is a ratio, so it
    # is drawn uniformly in its logarithm: [0.5, 2] is as likely below 1 as above.
    *(Setting(f"mismatch.{name}", "range", "1", f"{meaning}; log-uniform",
              bounds=SCENARIO[f"mismatch.{name}"].bounds, note="the scenario's")
      for name, meaning in _MISMATCH),
    *(Setting(f"mismatch.muscles.<muscle>.{name}", "range", "1",
              f"this muscle's own factor, times the table-wide {name}; log-uniform",
              bounds=SCENARIO[f"mismatch.muscles.<muscle>.{name}"].bounds,
              note="the scenario's")
      for name in _MUSCLE_FACTORS),
    Setting("plant.fes_delay_s", "range", "s",
            "FES electromechanical delay (resolved to the plant step)",
            bounds=SCENARIO["plant.fes_delay_s"].bounds, note="the scenario's"),
    Setting("sensing.q_noise_rad", "range", "rad", "joint-angle noise standard deviation",
            bounds=SCENARIO["sensing.q_noise_rad"].bounds, note="the scenario's"),
    Setting("sensing.dq_noise_rad_s", "range", "rad/s", "joint-rate noise standard deviation",
            bounds=SCENARIO["sensing.dq_noise_rad_s"].bounds, note="the scenario's"),
    Setting("sensing.delay_s", "range", "s", "measurement delay of q and q̇",
            bounds=SCENARIO["sensing.delay_s"].bounds, note="the scenario's"),
    # Any scenario key, by its dotted name (quoted in TOML); every combination is a variant.
    Setting("variants.<scenario_key>", "values", "-",
            "values of a scenario key to run, e.g. \"controller.gamma_obstacle\" = [30, 1500]",
            note="the scenario's"),
    Setting("variants.list", "values", "-",
            "instead of keys with values: the variants one by one, each a table of dotted "
            "scenario keys (and model) to their values, e.g. [{\"estimator.kind\" = \"ekf\"}, "
            "{model = \"oracle\"}]; a key a variant does not name takes the scenario's value",
            note="none: every combination of the keys' values"),
    # Not a scenario key: who the controller's model is (hneuro.campaign.trial).
    Setting("variants.model", "subset", "-",
            "the controller's model of each trial's person: the subject file as written "
            "(nominal), identified from a calibration run on that person with the trial's "
            "seed (identified), or the person's own numbers (oracle)", ("nominal",),
            choices=CONTROLLER_MODELS),
), renamed=(
    Renamed(Setting("disturbance.phase_rad", "range", "rad", "old: phase_deg in radians",
                    (0.0, 6.283185307179586)),
            "disturbance.phase_deg",
            "in radians; the old [0, 6.2832] is phase_deg = [0, 360]"),
))

# ================================================================================ session
SESSION = Schema("session", "Session file", (
    Setting("walk.steps", "integer", "1", "swings of the stimulated leg", 20,
            Bounds(1, 10_000), note="20 (--steps overrides)"),
    Setting("walk.rest_s", "number", "s",
            "between two swings (this leg's stance): a and μ evolve by (3) and (2)", 0.6,
            NONNEG),
    Setting("walk.stance_activation.<muscle>", "number", "1",
            "FES held during each rest (motors rest at 0)", 0.0, Bounds(0.0, 1.0)),
    Setting("walk.obstacles.steps", "integers", "1",
            "the swings (1-based) this obstacle table applies to", bounds=Bounds(1, None),
            note="every step", rule="≤ walk.steps; a later table overrides"),
    Setting("walk.obstacles.shape", "choice", "-", "disc or ellipse", "disc",
            choices=("disc", "ellipse")),
    Setting("walk.obstacles.along_swing", "number", "1",
            "the centre is on that swing's desired path at this fraction of its time", 0.5,
            Bounds(0.0, 1.0)),
    Setting("walk.obstacles.below_path_m", "number", "m", "centre below that path point",
            bounds=Bounds(-0.5, 0.5), note="radius_m / 2 (ellipse: semi_axes_m[1] / 2)"),
    Setting("walk.obstacles.radius_m", "number", "m", "disc radius", 0.04, POSITIVE,
            rule="disc only"),
    Setting("walk.obstacles.semi_axes_m", "vector", "m",
            "ellipse semi-axes along x (forward) and z (up) before rotation", length=2,
            bounds=POSITIVE, rule="ellipse only, required"),
    Setting("walk.obstacles.angle_deg", "number", "deg",
            "ellipse rotation, counter-clockwise", 0.0, Bounds(-180.0, 180.0),
            rule="ellipse only"),
    Setting("walk.rises.from_step", "integer", "1",
            "from this swing on, each landing is rise_m higher than that swing's start",
            bounds=Bounds(1, None), required=True, rule="≤ walk.steps; a later table overrides"),
    Setting("walk.rises.rise_m", "number", "m", "the riser (negative: down)", bounds=Bounds(
        -0.3, 0.3), required=True),
))

# ================================================================================ calibration
# A calibration protocol (hneuro.io.protocol, run by hneuro.sim.calibration): known motor and
# stimulation inputs, in blocks rest → motors → stimulation → fatigue → recovery → rest. The
# defaults are the bundled protocol ``default`` (campaigns/protocols/default.toml, which says why
# each number is what it is), except plant_dt_s, a simulation setting the file gives.
_LEVEL = Bounds(0.0, 1.0)
_TOTAL = "rest + motors + stimulation + fatigue + recovery ≤ 180 s"

CALIBRATION = Schema("calibration", "Calibration protocol", (
    Setting("protocol.name", "string", "-", "the protocol's name in recordings",
            note="file name"),
    Setting("protocol.rate_hz", "number", "Hz",
            "the device's loop and recording rate: measure, command, record once per period",
            100.0, Bounds(20.0, 1000.0)),
    Setting("protocol.start_posture_deg", "vector", "deg",
            "hip, knee, ankle posture held at rest and between motions", (20.0, 30.0, 15.0),
            length=3, rule="inside the joint ranges less safety.joint_margin_deg"),
    Setting("protocol.motor_torque_sensors", "boolean", "-",
            "the device measures its motor torques (tau_hm_Nm, tau_km_Nm columns)", False),
    Setting("protocol.plant_dt_s", "number", "s",
            "the simulated plant's RK4 step during calibration (a simulation setting)",
            bounds=Bounds(1e-5, 5e-3), note="the scenario's plant.dt_int_s"),
    Setting("protocol.seed", "integer", "1",
            "seed of the multisine phases and of the stimulation pulse levels (the design; "
            "the sensor noise has calibrate's own seed)", 0, NONNEG),
    Setting("rest.start_s", "number", "s", "rest before the first block (posture held)", 2.0,
            NONNEG, rule=_TOTAL),
    Setting("rest.end_s", "number", "s", "rest after the last block", 2.0, NONNEG),
    Setting("motors.duration_s", "number", "s",
            "motors-only block, stimulation off: hip and knee track a multisine (0: no block)",
            36.0, NONNEG),
    Setting("motors.frequencies_hz", "numbers", "Hz",
            "the multisine's frequencies, the same for hip and knee (their phases differ)",
            (0.1, 0.22, 0.37, 0.55, 0.8, 1.1, 1.5), POSITIVE, rule="< protocol.rate_hz / 2"),
    Setting("motors.amplitude_deg", "vector", "deg",
            "peak deviation of the hip and knee desired paths from the start posture",
            (25.0, 25.0), NONNEG, length=2,
            rule="posture ± amplitude inside the ranges less the margin"),
    Setting("motors.ramp_s", "number", "s", "the multisine fades in and out over this time",
            2.0, NONNEG, rule="≤ motors.duration_s / 2"),
    Setting("motors.kp_Nm_rad", "vector", "N·m/rad",
            "hip and knee PD stiffness on the measured angles, in every block", (80.0, 60.0),
            NONNEG, length=2),
    Setting("motors.kd_Nms_rad", "vector", "N·m·s/rad",
            "hip and knee PD damping on the measured rates, in every block", (8.0, 5.0),
            NONNEG, length=2),
    Setting("motors.gravity_compensation", "boolean", "-",
            "add the device model's gravity torque at the measured angles to the PD", True),
    Setting("stimulation.duration_s", "number", "s",
            "stimulation pulses, one muscle at a time, the motors holding the posture "
            "(0: no block)", 32.0, NONNEG),
    Setting("stimulation.muscles", "subset", "-", "the muscles pulsed, in turn",
            FES_MUSCLES, choices=FES_MUSCLES),
    Setting("stimulation.on_s", "number", "s", "length of each pulse", 1.0, POSITIVE),
    Setting("stimulation.off_s", "number", "s", "pause before each pulse", 1.0, POSITIVE),
    # pf and df move the ankle alone (no motor there): pf at 0.1 already takes the default
    # subject's ankle to ~36° of its 40° plantar-flexion limit
    Setting("stimulation.level.<muscle>", "range", "1",
            "each pulse's level, drawn uniformly in [low, high] (one number: fixed)",
            PerName(kf=(0.2, 0.5), ke=(0.2, 0.5), pf=(0.02, 0.06), df=(0.1, 0.3)), _LEVEL),
    Setting("fatiguing.duration_s", "number", "s",
            "fatiguing phase: antagonists co-contracted, test contractions between bouts "
            "(0: no fatigue block)", 72.0, NONNEG),
    Setting("fatiguing.muscles", "subset", "-",
            "the muscles fatigued (an antagonist pair at one joint is co-contracted)",
            FES_MUSCLES, choices=FES_MUSCLES),
    Setting("fatiguing.level.<muscle>", "number", "1",
            "the co-contraction level (a pair's levels are balanced by the feedback below)",
            PerName(kf=0.8, ke=0.6, pf=0.85, df=1.0), _LEVEL),
    Setting("fatiguing.bout_s", "number", "s", "length of one co-contraction bout", 12.0,
            POSITIVE),
    Setting("fatiguing.test_s", "number", "s",
            "length of each test contraction (one muscle alone, after each bout and in the "
            "recovery)", 1.0, POSITIVE),
    Setting("fatiguing.test_gap_s", "number", "s", "pause before each test contraction", 0.5,
            POSITIVE),
    Setting("fatiguing.test_level.<muscle>", "number", "1", "the test contraction's level",
            PerName(kf=0.35, ke=0.3, pf=0.04, df=0.2), _LEVEL),
    Setting("fatiguing.balance_kp", "number", "1/rad",
            "antagonist balance: level shift per radian of the joint's error from the posture",
            1.0, NONNEG),
    Setting("fatiguing.balance_ki", "number", "1/(rad·s)",
            "antagonist balance: integral gain on that error", 2.0, NONNEG),
    Setting("fatiguing.recovery_s", "number", "s",
            "recovery after the fatiguing phase: no stimulation but test contractions", 36.0,
            NONNEG),
    Setting("fatiguing.test_every_s", "number", "s",
            "period of a round of test contractions (every fatigued muscle) in the recovery",
            10.0, POSITIVE, rule="≥ one round's length"),
    Setting("safety.joint_margin_deg", "number", "deg",
            "stimulation stops for the rest of the protocol when a measured joint comes this "
            "close to its range limit", 5.0, Bounds(0.0, 30.0)),
))

SCHEMAS: dict[str, Schema] = {s.name: s for s in (SUBJECT, SCENARIO, CAMPAIGN, SESSION,
                                                     CALIBRATION)}

COLUMNS = ("key", "type", "unit", "default", "range", "meaning")


def _rows(schema: Schema) -> list[tuple[str, ...]]:
    return [(s.key, s.type_text, s.unit, s.default_text, s.range_text, s.meaning)
            for s in schema.settings]


# The columns a narrow terminal may wrap, and their share of what is left beside the key, type
# and unit (short tokens, never wrapped): the meaning is the longest text and gets twice the room.
_WRAP_WEIGHT = {3: 1.0, 4: 1.0, 5: 2.0}
_GAP = "  "


def _wrap_widths(natural: list[int], least: list[int], width: int) -> list[int] | None:
    """Column widths within ``width``, or None if even each column's longest word does not fit:
    the unwrapped columns keep theirs; each wrappable one starts at its longest word and the
    room left is shared by :data:`_WRAP_WEIGHT`, none getting more than its longest cell
    needs."""
    fixed = sum(natural[i] for i in range(len(natural)) if i not in _WRAP_WEIGHT)
    widths = [natural[i] if i not in _WRAP_WEIGHT else least[i] for i in range(len(natural))]
    room = width - fixed - len(_GAP) * (len(natural) - 1) - sum(least[i] for i in _WRAP_WEIGHT)
    if room < 0:
        return None
    while room > 0:
        wanting = [i for i in _WRAP_WEIGHT if widths[i] < natural[i]]
        if not wanting:
            break
        total = sum(_WRAP_WEIGHT[i] for i in wanting)
        given = 0
        for i in wanting:  # at least one character each round, so the loop ends
            add = min(natural[i] - widths[i], max(1, int(room * _WRAP_WEIGHT[i] / total)),
                      room - given)
            widths[i] += add
            given += add
        room -= given
    return widths


def _wrap(text: str, width: int, indent: str = "") -> list[str]:
    """``text`` in lines of at most ``width`` characters, never splitting a word (a dotted key,
    a range such as ``[0.001, 0.2]`` broken at its hyphen or inside would misread)."""
    return textwrap.wrap(text, width, initial_indent=indent, subsequent_indent=indent,
                         break_long_words=False, break_on_hyphens=False) or [""]


def _table_lines(rows: list[tuple[str, ...]], widths: list[int], wrap: bool) -> list[str]:
    lines = []
    for r in rows:
        cells = [_wrap(c, w) if wrap and i in _WRAP_WEIGHT else [c]
                 for i, (c, w) in enumerate(zip(r, widths, strict=True))]
        for k in range(max(len(c) for c in cells)):
            parts = [(c[k] if k < len(c) else "").ljust(w)
                     for c, w in zip(cells, widths, strict=True)]
            lines.append(_GAP.join(parts).rstrip())
    return lines


def _record_lines(rows: list[tuple[str, ...]], width: int) -> list[str]:
    """The keys one below another, for a terminal too narrow for the table: ``key  type
    unit``, then the default and range and the meaning indented beneath."""
    lines = []
    for key, kind, unit, default, allowed, meaning in rows:
        lines += _wrap(_GAP.join((key, kind, unit)), width)
        lines += _wrap(f"default {default}" + (f"; range {allowed}" if allowed else ""), width,
                       "    ")
        lines += _wrap(meaning, width, "    ")
    return lines


def text_table(schema: Schema, width: int | None = None) -> str:
    """``hneuro schema``: a header, one aligned row per concrete key, then the old spellings and
    the removed keys (lines starting with ``#``).

    ``width`` (a terminal's columns) wraps the default, range and meaning cells onto more lines
    of the same row, or, where even that does not fit, lists the keys one below another; no line
    is then longer than ``width`` unless one word on it (a dotted key) is. None keeps each row
    on one line."""
    rows = _rows(schema)
    natural = [max(len(r[i]) for r in (COLUMNS, *rows)) for i in range(len(COLUMNS))]
    least = [max(len(w) for r in (COLUMNS, *rows) for w in [*r[i].split(), ""])
             for i in range(len(COLUMNS))]
    widths = natural if width is None else _wrap_widths(natural, least, width)
    if widths is None:
        lines = _record_lines(rows, width)
    else:
        lines = _table_lines([COLUMNS, *rows], widths, wrap=width is not None)
    notes = [f"# old spelling {r.old.key} ({r.old.unit}): read as {r.new} ({r.how})"
             for r in schema.renamed]
    notes += [f"# removed {g.key}: {g.replaced_by}" for g in schema.removed]
    for note in notes:
        lines += [note] if width is None else _wrap_note(note, width)
    return "\n".join(lines)


def _wrap_note(note: str, width: int) -> list[str]:
    """A ``#`` line wrapped with ``#   `` before each continuation, so every line still reads
    as a comment."""
    return textwrap.wrap(note, width, subsequent_indent="#   ", break_long_words=False,
                         break_on_hyphens=False)


def _json_value(value: Any) -> Any:
    """A default as JSON holds it: tuples as lists, everything else as it is."""
    if isinstance(value, tuple | list):
        return [_json_value(v) for v in value]
    return value


def _json_bounds(bounds: Bounds | None) -> dict[str, Any] | None:
    if bounds is None:
        return None
    return {"min": bounds.lo, "max": bounds.hi, "min_open": bounds.open_lo,
            "max_open": bounds.open_hi}


def _json_setting(s: Setting) -> dict[str, Any]:
    return {
        "key": s.key, "type": KINDS[s.kind], "length": s.length, "unit": s.unit,
        "default": _json_value(s.default), "default_text": s.default_text,
        "required": s.required, "bounds": _json_bounds(s.bounds),
        "choices": _json_value(s.choices) if s.choices else None, "range_text": s.range_text,
        "rule": s.rule or None, "description": s.meaning,
    }


def json_schema(schema: Schema) -> dict[str, Any]:
    """``hneuro schema --format json``: every concrete key of ``schema`` with its type, unit,
    default (the value, and as the table writes it), bounds or choices and description, then
    the old spellings and the removed keys. SI units as the file writes them (``_deg`` keys
    in degrees); ``bounds`` is None for an unbounded key, an end None for an open side."""
    return {
        "kind": schema.name,
        "title": schema.title,
        "keys": [_json_setting(s) for s in schema.settings],
        "old_spellings": [{**_json_setting(r.old), "read_as": r.new, "how": r.how}
                          for r in schema.renamed],
        "removed": [{"key": g.key, "replaced_by": g.replaced_by} for g in schema.removed],
    }


def markdown_table(schema: Schema) -> str:
    """The key table of ``schema`` in docs/configuration.md (a test keeps the page equal to
    this)."""
    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for key, *rest in _rows(schema):
        lines.append("| " + " | ".join([f"`{key}`", *map(cell, rest)]) + " |")
    for r in schema.renamed:
        lines.append("")
        lines.append(f"Old spelling `{r.old.key}` ({r.old.unit}) still reads, with a notice: "
                     f"as `{r.new}` ({r.how}).")
    for g in schema.removed:
        lines.append("")
        lines.append(f"Removed `{g.key}`: a file that sets it is refused ({g.replaced_by}).")
    return "\n".join(lines)


def markdown_block(schema: Schema) -> str:
    """The table between docs/configuration.md's marker comments, markers included."""
    name = schema.name
    return f"<!-- schema:{name} -->\n{markdown_table(schema)}\n<!-- /schema:{name} -->"
