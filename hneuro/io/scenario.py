"""A scenario: obstacle, swing, fatigue targets, controller settings, disturbance — one TOML file.

Every section is optional; a file may give only ``[obstacle]``. Defaults are the paper's
(γᵢ = 1500, μ₀ = 0.698, μ_pf(t₀) = μ_df(t₀) = 0.7, the Section V disturbance) plus the choices
documented on each field. Schema (SI units; ``_deg`` at the edges only):

- ``[obstacle]``: ``center_m = [x, z]`` (sagittal plane, hip frame; default: on the desired toe path
  at ``path_fraction`` of the swing, lowered by ``depth_fraction``·R so the path crosses the disc),
  ``radius_m``, ``path_fraction``, ``depth_fraction``
- ``[swing]``: ``duration_s``, ``landing_point_m = [x, z]``, ``time_limit_s``, ``keyframes_deg``
- ``[fatigue]``: ``mu_initial = {kf, ke, pf, df}``, ``mu0 = {pf, df}``
- ``[controller]``: ``dt_s``, ``horizon``, ``substeps``, ``alpha``, ``k1``, ``gamma_obstacle``,
  ``gamma_fatigue``, ``q_e``, ``q_r``, ``q_ex``, ``q_mu``, ``r_nu``, ``slack_weight``,
  ``max_iter``, ``max_cpu_time_s``, ``hessian`` (``gauss-newton`` | ``exact``),
  ``sampling_margin_m`` (default: computed, see ``MpcController.sampling_margin``)
- ``[disturbance]``: ``enabled``, ``accel_amplitude_deg_s2``, ``activation_amplitude``,
  ``frequency_hz``, ``phase_deg``, ``random_phase``, ``seed``
- ``[plant]``: ``dt_int_s``
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hneuro.io.names import ACTUATORS, FES_MUSCLES
from hneuro.io.tables import Table, read_toml

# (fraction of swing, hip, knee, ankle) [deg]: toe-off, initial, mid, terminal swing.
DEFAULT_KEYFRAMES_DEG = (
    (0.0, -10.0, 40.0, 20.0),
    (0.3, 15.0, 65.0, 5.0),
    (0.65, 25.0, 25.0, 0.0),
    (1.0, 20.0, 3.0, 0.0),
)


@dataclass(frozen=True)
class SwingSpec:
    """Timing and shape of the desired swing.

    ``duration_s``: swing time (0.7 s default: FES users swing slowly, and a 0.55 s swing needs
    ~75 N·m at the hip, more than a 40 N·m motor). ``landing_point_m``: optional (forward, up) toe
    target [m]; the terminal hip and knee angles are then solved by inverse kinematics.
    """

    duration_s: float = 0.7
    keyframes_deg: tuple[tuple[float, float, float, float], ...] = DEFAULT_KEYFRAMES_DEG
    landing_point_m: tuple[float, float] | None = None


@dataclass(frozen=True)
class Disturbance:
    enabled: bool = True
    accel_amplitude_rad_s2: float = float(np.deg2rad(48.3))
    activation_amplitude: float = 0.025
    frequency_hz: float = 2.0
    phase_rad: float = 0.0
    random_phase: bool = False
    seed: int = 0

    def phases(self) -> tuple[np.ndarray, np.ndarray]:
        """Phases [rad] of the 3 joint channels and the 6 activation channels."""
        if not self.random_phase:
            return np.full(3, self.phase_rad), np.full(6, self.phase_rad)
        rng = np.random.default_rng(self.seed)
        return rng.uniform(0, 2 * np.pi, 3), rng.uniform(0, 2 * np.pi, 6)


NO_DISTURBANCE = Disturbance(enabled=False)


@dataclass(frozen=True)
class ObstacleSpec:
    """A disc of ``radius_m`` [m] at ``center_m`` (forward, up) [m]; None = on the path."""

    center_m: tuple[float, float] | None = None
    radius_m: float = 0.04
    path_fraction: float = 0.5  # where on the desired path the default obstacle sits
    depth_fraction: float = 0.5  # how far (in R) its centre lies below that path point


@dataclass(frozen=True)
class FatigueSpec:
    """Initial fatigue states (also the desired μ_d) and the ZCBF floors μ₀ of pf, df."""

    mu_initial: dict[str, float] = field(
        default_factory=lambda: {"kf": 1.0, "ke": 1.0, "pf": 0.7, "df": 0.7})
    mu0: dict[str, float] = field(default_factory=lambda: {"pf": 0.698, "df": 0.698})

    def mu_d6(self) -> np.ndarray:
        """μ_d in actuator order (motors 1: they do not fatigue)."""
        return np.array([self.mu_initial.get(n, 1.0) for n in ACTUATORS])


@dataclass(frozen=True)
class ControllerSettings:
    """MPC settings. Weights: l = x̄ᵀQx̄ + νᵀRν with Q = diag(q_e, q_r, q_ex, q_mu) blocks.

    Defaults worked in the planning prototype (design.md §5): α = 10, k₁ = 50, Δt = 20 ms,
    N = 20 with 4 sub-steps (barriers checked every 5 ms).
    """

    dt_s: float = 0.02
    horizon: int = 20
    substeps: int = 4
    alpha: float = 10.0
    k1: float = 50.0
    gamma_obstacle: float = 1500.0
    gamma_fatigue: float = 1500.0
    q_e: float = 1e4
    q_r: float = 1e2
    q_ex: float = 1.0
    q_mu: float = 10.0
    r_nu: float = 1e-3
    # Exact L1 penalty: any weight above the rows' multipliers gives the unsoftened solution.
    # 1e3 (on rows scaled to ~unit size) gave the same Ipopt swings as 1e6 (toe paths within
    # 0.03 mm, no active slacks) and kept ProxQP at 3-6 iterations instead of hundreds.
    slack_weight: float = 1e3
    max_iter: int = 100
    max_cpu_time_s: float = 2.0
    hessian: str = "gauss-newton"
    sampling_margin_m: float | None = None  # None: the inter-sample sagitta (controller.py)


@dataclass(frozen=True)
class Scenario:
    """Everything about one swing experiment except the subject."""

    obstacle: ObstacleSpec = field(default_factory=ObstacleSpec)
    swing: SwingSpec = field(default_factory=SwingSpec)
    time_limit_s: float | None = None  # default: swing duration + 0.5 s
    fatigue: FatigueSpec = field(default_factory=FatigueSpec)
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    disturbance: Disturbance = field(default_factory=Disturbance)
    plant_dt_s: float = 1e-3
    file: Path | None = None

    @property
    def time_limit(self) -> float:
        return self.time_limit_s if self.time_limit_s is not None else self.swing.duration_s + 0.5


def _fraction_table(tab: Table, name: str, keys: tuple[str, ...], default: dict[str, float],
                    lo: float, hi: float) -> dict[str, float]:
    sub = tab.sub(name)
    out = {k: sub.number(k, default[k], lo=lo, hi=hi) for k in keys if k in default}
    sub.done()
    return out


def load_scenario(path: str | Path | None) -> Scenario:
    """Read and validate a scenario file (None: all defaults)."""
    if path is None:
        return Scenario()
    path = Path(path)
    root = Table(read_toml(path), path)
    d_obs, d_ctl, d_fat = ObstacleSpec(), ControllerSettings(), FatigueSpec()

    t = root.sub("obstacle")
    obstacle = ObstacleSpec(
        center_m=t.vector("center_m", None, 2),
        radius_m=t.number("radius_m", d_obs.radius_m, positive=True),
        path_fraction=t.number("path_fraction", d_obs.path_fraction, lo=0.0, hi=1.0),
        depth_fraction=t.number("depth_fraction", d_obs.depth_fraction, lo=-1.0, hi=1.0),
    )
    t.done()

    t = root.sub("swing")
    duration = t.number("duration_s", SwingSpec().duration_s, positive=True)
    landing = t.vector("landing_point_m", None, 2)
    time_limit = t.number("time_limit_s", None, positive=True)
    frames = DEFAULT_KEYFRAMES_DEG
    if t.has("keyframes_deg"):
        raw = t.raw("keyframes_deg")
        ok = (isinstance(raw, list) and len(raw) >= 2
              and all(isinstance(r, list) and len(r) == 4
                      and all(isinstance(x, int | float) and not isinstance(x, bool)
                              and np.isfinite(x) for x in r) for r in raw))
        fr = [r[0] for r in raw] if ok else []
        rising = all(b > a for a, b in zip(fr, fr[1:], strict=False))
        if not ok or fr[0] != 0 or fr[-1] != 1 or not rising:
            raise t.error("keyframes_deg", "must be rows [fraction, hip, knee, ankle] with "
                          "fractions rising from 0 to 1")
        frames = tuple(tuple(float(x) for x in r) for r in raw)
    t.done()
    if time_limit is not None and time_limit < duration:
        raise root.error("swing.time_limit_s", f"must be at least duration_s = {duration:g}")
    swing = SwingSpec(duration_s=duration, keyframes_deg=frames, landing_point_m=landing)

    t = root.sub("fatigue")
    mu_init = _fraction_table(t, "mu_initial", FES_MUSCLES, d_fat.mu_initial, 0.0, 1.0)
    mu0 = _fraction_table(t, "mu0", ("pf", "df"), d_fat.mu0, 0.0, 1.0)
    t.done()
    for g in ("pf", "df"):
        if mu0[g] > mu_init[g]:
            raise root.error(f"fatigue.mu0.{g}", f"floor {mu0[g]:g} lies above the initial "
                             f"fatigue state {mu_init[g]:g}: the swing would start unsafe")
    fatigue = FatigueSpec(mu_initial=mu_init, mu0=mu0)

    t = root.sub("controller")
    ctl = ControllerSettings(
        dt_s=t.number("dt_s", d_ctl.dt_s, lo=1e-3, hi=0.2),
        horizon=t.integer("horizon", d_ctl.horizon, lo=2, hi=200),
        substeps=t.integer("substeps", d_ctl.substeps, lo=1, hi=50),
        alpha=t.number("alpha", d_ctl.alpha, positive=True),
        k1=t.number("k1", d_ctl.k1, positive=True),
        gamma_obstacle=t.number("gamma_obstacle", d_ctl.gamma_obstacle, positive=True),
        gamma_fatigue=t.number("gamma_fatigue", d_ctl.gamma_fatigue, positive=True),
        q_e=t.number("q_e", d_ctl.q_e, positive=True),
        q_r=t.number("q_r", d_ctl.q_r, positive=True),
        q_ex=t.number("q_ex", d_ctl.q_ex, positive=True),
        q_mu=t.number("q_mu", d_ctl.q_mu, positive=True),
        r_nu=t.number("r_nu", d_ctl.r_nu, positive=True),
        slack_weight=t.number("slack_weight", d_ctl.slack_weight, positive=True),
        max_iter=t.integer("max_iter", d_ctl.max_iter, lo=1),
        max_cpu_time_s=t.number("max_cpu_time_s", d_ctl.max_cpu_time_s, positive=True),
        hessian=t.string("hessian", d_ctl.hessian, choices=("gauss-newton", "exact")),
        sampling_margin_m=t.number("sampling_margin_m", None, nonneg=True),
    )
    t.done()

    t = root.sub("disturbance")
    d = Disturbance()
    dist = Disturbance(
        enabled=t.boolean("enabled", d.enabled),
        accel_amplitude_rad_s2=np.deg2rad(
            t.number("accel_amplitude_deg_s2", np.rad2deg(d.accel_amplitude_rad_s2), nonneg=True)),
        activation_amplitude=t.number("activation_amplitude", d.activation_amplitude, nonneg=True),
        frequency_hz=t.number("frequency_hz", d.frequency_hz, nonneg=True),
        phase_rad=np.deg2rad(t.number("phase_deg", 0.0)),
        random_phase=t.boolean("random_phase", d.random_phase),
        seed=t.integer("seed", d.seed, lo=0),
    )
    t.done()

    t = root.sub("plant")
    plant_dt = t.number("dt_int_s", 1e-3, lo=1e-5, hi=1e-3)
    t.done()
    root.done()
    return Scenario(obstacle=obstacle, swing=swing, time_limit_s=time_limit, fatigue=fatigue,
                    controller=ctl, disturbance=dist, plant_dt_s=plant_dt, file=path)
