"""A scenario: obstacle, swing, fatigue targets, controller settings, disturbance — one TOML file.

Every section is optional; a file may give only ``[obstacle]``. Defaults are the paper's
(γᵢ = 1500, μ₀ = 0.698, μ_pf(t₀) = μ_df(t₀) = 0.7, the Section V disturbance) plus the choices
documented beside each declaration. Every key — ``[obstacle]``, ``[swing]``, ``[fatigue]``,
``[controller]``, ``[disturbance]``, ``[plant]`` — is declared once, with its unit, default,
range and meaning, in :data:`hneuro.io.settings.SCENARIO` (``hneuro schema scenario``); the
dataclasses here take their defaults from there. SI units inside; ``_deg`` keys are converted to
radians on reading. This module adds the cross-key rules: time_limit_s ≥ duration_s, keyframe
fractions rise from 0 to 1, μ₀ ≤ μ(t₀).

Without ``center_m`` the obstacle sits on the desired toe path at ``along_swing`` of the swing
time, ``below_path_m`` below it (default half its radius, so the desired path crosses the disc).
The old spellings ``path_fraction`` (= ``along_swing``) and ``depth_fraction`` (in radii:
``below_path_m`` = ``depth_fraction`` × ``radius_m``) still read, with a notice.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from hneuro.io.bundled import resolve_scenario
from hneuro.io.errors import ConfigError
from hneuro.io.kinds import check_kind
from hneuro.io.mismatch import Mismatch, read_mismatch
from hneuro.io.names import ACTUATORS, ANKLE_MUSCLES, FES_MUSCLES
from hneuro.io.settings import SCENARIO
from hneuro.io.tables import Table, read_toml

_OBS, _SWING, _CTL, _DIST = (SCENARIO.defaults(t) for t in
                             ("obstacle", "swing", "controller", "disturbance"))

# (fraction of swing, hip, knee, ankle) [deg]: toe-off, initial, mid, terminal swing.
DEFAULT_KEYFRAMES_DEG: tuple[tuple[float, float, float, float], ...] = _SWING["keyframes_deg"]


@dataclass(frozen=True)
class SwingSpec:
    """Timing and shape of the desired swing.

    ``duration_s``: swing time (0.7 s default: FES users swing slowly, and a 0.55 s swing needs
    ~75 N·m at the hip, more than a 40 N·m motor). ``landing_point_m``: optional (forward, up) toe
    target [m]; the terminal hip and knee angles are then solved by inverse kinematics.
    """

    duration_s: float = _SWING["duration_s"]
    keyframes_deg: tuple[tuple[float, float, float, float], ...] = DEFAULT_KEYFRAMES_DEG
    landing_point_m: tuple[float, float] | None = None


@dataclass(frozen=True)
class Disturbance:
    """Section V's sinusoids: joint accelerations [rad/s²] and activations, at ``frequency_hz``
    with one phase [rad] for every channel, or random phases drawn from ``seed``."""

    enabled: bool = _DIST["enabled"]
    accel_amplitude_rad_s2: float = float(np.deg2rad(_DIST["accel_amplitude_deg_s2"]))
    activation_amplitude: float = _DIST["activation_amplitude"]
    frequency_hz: float = _DIST["frequency_hz"]
    phase_rad: float = float(np.deg2rad(_DIST["phase_deg"]))
    random_phase: bool = _DIST["random_phase"]
    seed: int = _DIST["seed"]
    # None: accel_amplitude_rad_s2 as given; else that fraction of the reference's peak |q̈_d|
    # (resolved by the closed loop, which knows the reference).
    accel_fraction: float | None = None
    scale: float = _DIST["scale"]  # multiplies both amplitudes (after accel_fraction)

    def phases(self) -> tuple[np.ndarray, np.ndarray]:
        """Phases [rad] of the 3 joint channels and the 6 activation channels."""
        if not self.random_phase:
            return np.full(3, self.phase_rad), np.full(6, self.phase_rad)
        rng = np.random.default_rng(self.seed)
        return rng.uniform(0, 2 * np.pi, 3), rng.uniform(0, 2 * np.pi, 6)


NO_DISTURBANCE = Disturbance(enabled=False)


@dataclass(frozen=True)
class SensingSpec:
    """What the controller measures: q and q̇ with Gaussian noise (standard deviations
    ``q_noise_rad`` [rad], ``dq_noise_rad_s`` [rad/s], seeded by ``seed``), ``delay_s`` [s] late;
    a and μ only with ``full_state`` (else it estimates them)."""

    full_state: bool = SCENARIO.default("sensing.full_state")
    q_noise_rad: float = SCENARIO.default("sensing.q_noise_rad")
    dq_noise_rad_s: float = SCENARIO.default("sensing.dq_noise_rad_s")
    delay_s: float = SCENARIO.default("sensing.delay_s")
    seed: int = SCENARIO.default("sensing.seed")


@dataclass(frozen=True)
class EstimatorSpec:
    """How the controller estimates what it does not measure (``[estimator]``): ``kind``
    ``open-loop`` (its model from the inputs sent) or ``ekf`` (an extended Kalman filter on the
    measured q, q̇ that also estimates the person's parameters, :mod:`hneuro.control.ekf`),
    its prior σ of each log-parameter and of μ(t₀), its process noise, and whether the
    estimates become the MPC's model (``adapt``). ``identification``: an identification.json
    (path, relative to the scenario file) whose standard errors replace the prior σ of what
    it identified; "" none."""

    kind: str = SCENARIO.default("estimator.kind")
    adapt: bool = SCENARIO.default("estimator.adapt")
    learn: bool = SCENARIO.default("estimator.learn")
    tau_max_log_std: float = SCENARIO.default("estimator.tau_max_log_std")
    mass_log_std: float = SCENARIO.default("estimator.mass_log_std")
    passive_log_std: float = SCENARIO.default("estimator.passive_log_std")
    T_f_log_std: float = SCENARIO.default("estimator.T_f_log_std")
    T_r_log_std: float = SCENARIO.default("estimator.T_r_log_std")
    mu_std: float = SCENARIO.default("estimator.mu_std")
    fes_delay_s: float = SCENARIO.default("estimator.fes_delay_s")
    fes_delay_log_std: float = SCENARIO.default("estimator.fes_delay_log_std")
    accel_noise_rad_s2: float = SCENARIO.default("estimator.accel_noise_rad_s2")
    activation_noise_per_s: float = SCENARIO.default("estimator.activation_noise_per_s")
    parameter_drift_per_sqrt_s: float = SCENARIO.default("estimator.parameter_drift_per_sqrt_s")
    identification: str = SCENARIO.default("estimator.identification")


@dataclass(frozen=True)
class ObstacleSpec:
    """A disc of ``radius_m`` [m] at ``center_m`` (forward, up) [m]; None = on the desired toe
    path at ``along_swing`` (fraction of the swing time), ``below_path_m`` [m] below it (None:
    half the radius, so the desired path crosses the disc)."""

    center_m: tuple[float, float] | None = None
    radius_m: float = _OBS["radius_m"]
    along_swing: float = _OBS["along_swing"]
    below_path_m: float | None = None

    def __post_init__(self) -> None:
        if self.below_path_m is None:  # 0.5 * R, as the old depth_fraction = 0.5 gave, to the bit
            object.__setattr__(self, "below_path_m", 0.5 * self.radius_m)


@dataclass(frozen=True)
class FatigueSpec:
    """Initial fatigue states (also the desired μ_d) and the ZCBF floors μ₀ of pf, df."""

    mu_initial: dict[str, float] = field(default_factory=lambda: {
        g: SCENARIO.default(f"fatigue.mu_initial.{g}") for g in FES_MUSCLES})
    mu0: dict[str, float] = field(default_factory=lambda: {
        g: SCENARIO.default(f"fatigue.mu0.{g}") for g in ANKLE_MUSCLES})

    def mu_d6(self) -> np.ndarray:
        """μ_d in actuator order (motors 1: they do not fatigue)."""
        return np.array([self.mu_initial.get(n, 1.0) for n in ACTUATORS])


@dataclass(frozen=True)
class ControllerSettings:
    """MPC settings. Weights: l = x̄ᵀQx̄ + νᵀRν with Q = diag(q_e, q_r, q_ex, q_mu) blocks.

    Defaults worked in the planning prototype (docs/design.md §5): α = 10, k₁ = 50, Δt = 20 ms,
    N = 20 with 4 sub-steps (barriers checked every 5 ms).
    """

    dt_s: float = _CTL["dt_s"]
    horizon: int = _CTL["horizon"]
    substeps: int = _CTL["substeps"]
    alpha: float = _CTL["alpha"]
    k1: float = _CTL["k1"]
    gamma_obstacle: float = _CTL["gamma_obstacle"]
    gamma_fatigue: float = _CTL["gamma_fatigue"]
    q_e: float = _CTL["q_e"]
    q_r: float = _CTL["q_r"]
    q_ex: float = _CTL["q_ex"]
    q_mu: float = _CTL["q_mu"]
    r_nu: float = _CTL["r_nu"]
    slack_weight: float = _CTL["slack_weight"]  # exact L1 penalty; why 1e3: see settings.py
    max_iter: int = _CTL["max_iter"]
    max_cpu_time_s: float = _CTL["max_cpu_time_s"]
    start_max_iter: int = _CTL["start_max_iter"]
    start_max_cpu_time_s: float = _CTL["start_max_cpu_time_s"]
    hessian: str = _CTL["hessian"]
    rti_qp: str = _CTL["rti_qp"]  # "hpipm" | "condensed" | "sparse": RTI's QP solver
    sampling_margin_m: float | None = None  # None: the inter-sample sagitta (controller.py)
    enforce: str = _CTL["enforce"]  # "substeps" | "nodes": where the barrier rows hold
    safety: str = _CTL["safety"]  # the form used when none is asked for
    fatigue_cbf: bool = _CTL["fatigue_cbf"]  # the fatigue ZCBFs on
    solver: str = _CTL["solver"]  # "ipopt" | "rti"
    toe_error_m: float = _CTL["toe_error_m"]  # [m] model-error margin on the disc
    length_uncertainty: float = _CTL["length_uncertainty"]  # ε: lengths within (1 ± ε)×
    observer_time_constant_s: float = _CTL["observer_time_constant_s"]  # [s]; 0: no observer
    margin_kappa: float = _CTL["margin_kappa"]  # κ of the estimator's margins; 0: none
    latency: str | float = _CTL["latency"]  # "none" | "measured" | fixed [s]
    latency_compensation: bool = _CTL["latency_compensation"]  # plan from t + latency
    tunable_lambda: float = _CTL["tunable_lambda"]
    relaxed_weight: float = _CTL["relaxed_weight"]
    robust_slack_weight: float = _CTL["robust_slack_weight"]


@dataclass(frozen=True)
class Scenario:
    """Everything about one swing experiment except the subject."""

    obstacle: ObstacleSpec = field(default_factory=ObstacleSpec)
    swing: SwingSpec = field(default_factory=SwingSpec)
    time_limit_s: float | None = None  # default: swing duration + 0.5 s
    fatigue: FatigueSpec = field(default_factory=FatigueSpec)
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    disturbance: Disturbance = field(default_factory=Disturbance)
    plant_dt_s: float = SCENARIO.default("plant.dt_int_s")
    fes_delay_s: float = SCENARIO.default("plant.fes_delay_s")
    sensing: SensingSpec = field(default_factory=SensingSpec)
    estimator: EstimatorSpec = field(default_factory=EstimatorSpec)
    # the plant as another person (hneuro.io.mismatch); all ones: the plant is the subject
    mismatch: Mismatch = field(default_factory=Mismatch)
    file: Path | None = None
    # the file's TOML as read, with any overrides applied (:func:`override` starts from it)
    source: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def time_limit(self) -> float:
        return self.time_limit_s if self.time_limit_s is not None else self.swing.duration_s + 0.5


def _per_muscle(tab: Table, muscles: tuple[str, ...]) -> dict[str, float]:
    out = {g: tab.get(g) for g in muscles}
    tab.done()
    return out


def load_scenario(path: str | Path | None) -> Scenario:
    """Read and validate a scenario file, by path or bundled name (None: all defaults)."""
    if path is None:
        return Scenario()
    path = resolve_scenario(path)
    data = read_toml(path)
    check_kind(data, path, "scenario")
    return scenario_from_dict(data, path)


def override(scenario: Scenario, overrides: Mapping[str, Any], *,
             source: str | Path | None = None, key_prefix: str = "") -> Scenario:
    """``scenario`` with some keys set: ``{"controller.gamma_obstacle": 30.0, …}``, any dotted
    key of :data:`~hneuro.io.settings.SCENARIO`, in its file unit (``_deg`` keys in degrees).

    The one way to vary a setting: the campaign's variants and draws, the paper's sweeps and the
    command line's options all come through here. The overrides are written into the file's
    TOML and the result read as a file would be, so every key is checked against the schema and
    every cross-key rule holds. A bad value is reported against ``source`` (default: the
    scenario's file) under ``key_prefix + key``.
    """
    # An override starts from the file's TOML: a scenario changed since by dataclasses.replace
    # has a stale one, and its changes would silently vanish here.
    if scenario_from_dict(scenario.source, scenario.file) != scenario:
        raise ValueError("this scenario was changed outside override() (dataclasses.replace?): "
                         "its TOML no longer says what it holds; build it with override()")
    data = copy.deepcopy(scenario.source)
    for key, value in overrides.items():
        if key not in SCENARIO or "<" in key:
            removed = SCENARIO.removal(key)
            raise ConfigError(source or scenario.file, key_prefix + key,
                              removed.problem if removed else
                              "not a scenario key (hneuro schema scenario lists them)")
        *tables, name = key.split(".")
        node = data
        for t in tables:
            node = node.setdefault(t, {})
        value = value.item() if isinstance(value, np.generic) else value
        node[name] = list(value) if isinstance(value, tuple) else value
    try:
        return scenario_from_dict(data, scenario.file)
    except ConfigError as exc:
        if source is None:
            raise
        raise ConfigError(source, key_prefix + exc.key if exc.key else None,
                          exc.problem) from None


def setting_of(scenario: Scenario, key: str) -> Any:
    """The value of dotted ``key`` as the scenario's file gives it, else its declared default
    (for keys read as written — a number, a flag — not for those the loader converts)."""
    node: Any = scenario.source
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return SCENARIO.default(key)
        node = node[part]
    return node


def scenario_from_dict(data: dict[str, Any], path: Path | None) -> Scenario:
    """The scenario of a file's TOML ``data`` (already read), reported against ``path``."""
    root = Table(data, path, schema=SCENARIO)

    t = root.sub("obstacle")
    radius = t.get("radius_m")
    along, _ = t.get_renamed("along_swing")  # old path_fraction: the same fraction
    below, in_radii = t.get_renamed("below_path_m")
    if in_radii:  # the old depth_fraction counted in radii; this product is what it gave
        below = below * radius
    obstacle = ObstacleSpec(center_m=t.get("center_m"), radius_m=radius, along_swing=along,
                            below_path_m=below)
    t.done()

    t = root.sub("swing")
    duration = t.get("duration_s")
    time_limit = t.get("time_limit_s")
    frames = t.get("keyframes_deg")
    fr = [r[0] for r in frames]
    if fr[0] != 0 or fr[-1] != 1 or any(b <= a for a, b in zip(fr, fr[1:], strict=False)):
        raise t.error("keyframes_deg", "must be rows [fraction, hip, knee, ankle] with "
                      f"fractions rising from 0 to 1, got fractions {fr}")
    swing = SwingSpec(duration_s=duration, keyframes_deg=frames,
                      landing_point_m=t.get("landing_point_m"))
    t.done()
    if time_limit is not None and time_limit < duration:
        raise root.error("swing.time_limit_s", f"must be at least duration_s = {duration:g}")

    t = root.sub("fatigue")
    mu_init = _per_muscle(t.sub("mu_initial"), FES_MUSCLES)
    mu0 = _per_muscle(t.sub("mu0"), ANKLE_MUSCLES)
    t.done()
    for g in ANKLE_MUSCLES:
        if mu0[g] > mu_init[g]:
            raise root.error(f"fatigue.mu0.{g}", f"floor {mu0[g]:g} lies above the initial "
                             f"fatigue state {mu_init[g]:g}: the swing would start unsafe")
    fatigue = FatigueSpec(mu_initial=mu_init, mu0=mu0)

    t = root.sub("controller")
    # a file that names both is refused here; the default form meets enforce = "nodes" in the
    # controller, which knows the form a run uses (MpcController._flags)
    names_safety = t.has("safety")
    ctl = ControllerSettings(**{f.name: t.get(f.name) for f in fields(ControllerSettings)})
    t.done()
    if isinstance(ctl.latency, float) and ctl.latency >= ctl.dt_s:
        raise root.error("controller.latency", f"a fixed latency of {ctl.latency:g} s is not "
                         f"shorter than the control step dt_s = {ctl.dt_s:g} s: every command "
                         "would miss its period")
    if names_safety and ctl.safety == "discrete" and ctl.enforce == "nodes" and ctl.substeps > 1:
        raise root.error("controller.safety", "the discrete form compares consecutive "
                         "sub-steps; with enforce = \"nodes\" it needs substeps = 1")

    t = root.sub("disturbance")
    if t.has("accel_fraction") and t.has("accel_amplitude_deg_s2"):
        raise t.error("accel_fraction", "give accel_fraction or accel_amplitude_deg_s2, not both")
    dist = Disturbance(
        accel_fraction=t.get("accel_fraction"),
        enabled=t.get("enabled"),
        accel_amplitude_rad_s2=float(np.deg2rad(t.get("accel_amplitude_deg_s2"))),
        activation_amplitude=t.get("activation_amplitude"),
        frequency_hz=t.get("frequency_hz"),
        phase_rad=float(np.deg2rad(t.get("phase_deg"))),
        random_phase=t.get("random_phase"),
        seed=t.get("seed"),
        scale=t.get("scale"),
    )
    t.done()

    t = root.sub("plant")
    plant_dt, fes_delay = t.get("dt_int_s"), t.get("fes_delay_s")
    t.done()

    t = root.sub("sensing")
    sensing = SensingSpec(**{f.name: t.get(f.name) for f in fields(SensingSpec)})
    t.done()

    t = root.sub("estimator")
    estimator = EstimatorSpec(**{f.name: t.get(f.name) for f in fields(EstimatorSpec)})
    t.done()
    if estimator.identification:
        ident = Path(estimator.identification)
        if not ident.is_absolute() and path is not None:
            ident = Path(path).parent / ident
        if not ident.is_file():
            raise root.error("estimator.identification", f"no such file: {ident}")
        estimator = replace(estimator, identification=str(ident))
    mismatch = read_mismatch(root.sub("mismatch"))
    root.done()
    return Scenario(obstacle=obstacle, swing=swing, time_limit_s=time_limit, fatigue=fatigue,
                    controller=ctl, disturbance=dist, plant_dt_s=plant_dt, fes_delay_s=fes_delay,
                    sensing=sensing, estimator=estimator, mismatch=mismatch, file=path,
                    source=data)
