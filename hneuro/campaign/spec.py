"""A campaign: many disturbed swings over sampled subjects, obstacles and disturbances.

The specification is one TOML file (validated like every other input; relative paths are relative
to it). Every key is declared once, with its unit, default and range, in
:data:`hneuro.io.settings.CAMPAIGN` (``hneuro schema campaign``); the obstacle and disturbance keys
are the scenario file's, in the same units. Ranges are ``[low, high]`` (uniform) or a single
number (fixed)::

    trials = 200                  # per variant
    seed = 1
    scenario = "my_scenario.toml" # optional: controller, swing and fatigue settings
    [subjects]
    files = ["../urdf/subjects/example.toml"]     # one drawn per trial (uniformly)
    height_m = [1.55, 1.95]       # optional: rescale the drawn subject (Winter's fractions are
    mass_kg = [50.0, 100.0]       # linear, so segment lengths and masses scale with H and M)
    [obstacle]                    # relative to each trial's own desired toe path
    along_swing = [0.3, 0.7]      # fraction of the swing time at which the centre is on the path
    below_path_m = [0.0, 0.02]    # how far below that path point the centre sits [m]
    radius_m = [0.03, 0.05]
    [disturbance]                 # Section V's sinusoids, one phase for every channel
    accel_amplitude_deg_s2 = [0.0, 48.3]
    activation_amplitude = [0.0, 0.025]
    frequency_hz = [1.0, 3.0]
    phase_deg = [0.0, 360.0]      # read as radians (TrialSetting, trials.csv: phase_rad)
    [mismatch]                    # optional: the plant is another person (plant ÷ model)
    mass_scale = [0.8, 1.2]       # any factor of a scenario's [mismatch], drawn log-uniformly
    [mismatch.muscles.df]
    tau_max_scale = [0.5, 1.2]    # one muscle's own factor, times the table-wide one
    [plant]
    fes_delay_s = [0.0, 0.05]     # optional: FES electromechanical delay [s]
    [sensing]                     # optional: measurement noise [rad, rad/s] and delay [s]
    q_noise_rad = [0.0, 0.001]
    [variants]                    # every combination is a variant
    safety = ["robust", "nominal", "euclidean"]
    fatigue_cbf = [true]
    solver = ["rti"]
    full_state = [false]          # true: the idealized loop (a, μ measured), for comparison
    horizon = [5, 20]             # optional grids: the controller's N and γ₁
    gamma_obstacle = [100.0, 1500.0]

A trial is a pure function of (spec, variant, trial index): its random draws come from the
generator seeded with ``(seed, index)`` and do not depend on the variant, so all variants of one
trial face the same subject, obstacle and disturbance (paired comparisons), and a worker that
reuses a built controller resets everything a swing could leave behind. Running a trial is
:mod:`hneuro.campaign.trial`; this module only reads the spec and draws the trials.

``[mismatch]``, ``[plant] fes_delay_s`` and ``[sensing]`` default to the scenario file's values
(fixed); a key given here replaces the scenario's. They are drawn after every older key, in the
schema's order, and a fixed value draws nothing from the generator, so a spec that gives none
of them draws exactly the trials it drew before they existed. Factors are ratios and drawn
uniformly in their logarithm; delays and noise levels uniformly. The measurement noise of trial
i is seeded from (seed, i) too (a child of the trial's seed sequence, so it does not depend on
which keys are drawn), the same for every variant; the scenario's ``sensing.seed`` is unused.
``full_state`` is a variant, not a draw: the idealized and the device's loop are two
controllers run on the same trials.

The old spelling ``phase_rad`` (radians; ``[0.0, 6.2832]`` was the full circle) still reads, with
a notice, and gives the very same ranges and draws as before.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from hneuro.io.bundled import resolve_campaign, resolve_scenario, resolve_subject
from hneuro.io.mismatch import MISMATCH_KEYS, MUSCLE_FACTORS, NO_MISMATCH, Mismatch
from hneuro.io.names import FES_MUSCLES, SEGMENTS
from hneuro.io.scenario import Disturbance, SensingSpec, load_scenario
from hneuro.io.settings import CAMPAIGN
from hneuro.io.subject import Segment, Subject, load_subject
from hneuro.io.tables import Table, read_toml


@dataclass(frozen=True)
class Range:
    """Uniform on [low, high]; low == high is a fixed value."""

    low: float
    high: float

    def draw(self, rng: np.random.Generator) -> float:
        return self.low if self.low == self.high else float(rng.uniform(self.low, self.high))

    def draw_log(self, rng: np.random.Generator) -> float:
        """Uniform in the logarithm (for factors, 0 < low): ratios r and 1/r equally likely."""
        if self.low == self.high:
            return self.low
        return float(np.exp(rng.uniform(np.log(self.low), np.log(self.high))))

    @classmethod
    def fixed(cls, value: float) -> Range:
        return cls(float(value), float(value))


@dataclass(frozen=True)
class Variant:
    """One controller configuration that every trial is run with."""

    safety: str
    fatigue_cbf: bool
    solver: str
    full_state: bool = False  # the idealized loop: a and μ measured instead of estimated
    horizon: int | None = None  # None: the scenario's
    gamma_obstacle: float | None = None  # None: the scenario's
    observer_time_constant_s: float | None = None  # None: the scenario's; 0: off
    rti_corrections: int | None = None  # None: the scenario's; RTI only

    @property
    def name(self) -> str:
        # the device's loop keeps the names variants had before it existed; the grids' settings
        # are appended only when the spec sweeps them
        base = f"{self.safety}/{'fcbf' if self.fatigue_cbf else 'no-fcbf'}/{self.solver}"
        base = f"{base}/full-state" if self.full_state else base
        if self.horizon is not None:
            base += f"/N{self.horizon}"
        base += f"/g{self.gamma_obstacle:g}" if self.gamma_obstacle is not None else ""
        tau = self.observer_time_constant_s
        base += f"/observer{tau:g}s" if tau is not None else ""
        return base + (f"/corr{self.rti_corrections}" if self.rti_corrections is not None else "")


@dataclass(frozen=True)
class CampaignSpec:
    trials: int
    seed: int
    subject_files: tuple[Path, ...]
    height_m: Range | None
    mass_kg: Range | None
    along_swing: Range
    below_path_m: Range
    radius_m: Range
    accel_amplitude_deg_s2: Range
    activation_amplitude: Range
    frequency_hz: Range
    phase_rad: Range
    variants: tuple[Variant, ...]
    scenario_file: Path | None = None
    file: Path | None = None
    # flat mismatch key (hneuro.io.mismatch.MISMATCH_KEYS, in that order) → its range; fixed
    # at the scenario's factor where the spec gives none
    mismatch: dict[str, Range] = field(
        default_factory=lambda: {k: Range.fixed(v) for k, v in NO_MISMATCH.flat().items()})
    fes_delay_s: Range = Range.fixed(0.0)
    q_noise_rad: Range = Range.fixed(0.0)
    dq_noise_rad_s: Range = Range.fixed(0.0)
    sensing_delay_s: Range = Range.fixed(0.0)

    def fingerprint(self) -> str:
        """SHA-256 of the spec and the contents of every file it names: a resumed campaign
        must be the same campaign."""
        h = hashlib.sha256(json.dumps(asdict(self), default=str, sort_keys=True).encode())
        for f in (*self.subject_files, self.scenario_file):
            if f is not None:
                h.update(Path(f).read_bytes())
        return h.hexdigest()


@dataclass(frozen=True)
class TrialSetting:
    """What trial ``index`` draws (SI units but the disturbance's °/s², as in the spec)."""

    index: int
    subject_file: Path
    height_m: float | None  # None: the file's subject as it is
    mass_kg: float | None
    along_swing: float
    below_path_m: float
    radius_m: float
    accel_amplitude_deg_s2: float
    activation_amplitude: float
    frequency_hz: float
    phase_rad: float
    # the plant as another person: every factor under its flat key (1 where none applies)
    mismatch: dict[str, float] = field(default_factory=NO_MISMATCH.flat)
    fes_delay_s: float = 0.0  # [s]
    q_noise_rad: float = 0.0  # [rad], standard deviation
    dq_noise_rad_s: float = 0.0  # [rad/s], standard deviation
    sensing_delay_s: float = 0.0  # [s]
    sensing_seed: int = 0  # of the measurement noise, from (seed, index)

    def disturbance(self) -> Disturbance:
        return Disturbance(enabled=True,
                           accel_amplitude_rad_s2=float(np.deg2rad(self.accel_amplitude_deg_s2)),
                           activation_amplitude=self.activation_amplitude,
                           frequency_hz=self.frequency_hz, phase_rad=self.phase_rad)

    def plant_mismatch(self) -> Mismatch:
        """The drawn factors as the closed loop takes them."""
        return Mismatch.from_flat(self.mismatch)

    def sensing(self, full_state: bool) -> SensingSpec:
        """What the device measures in this trial (``full_state``: the variant's loop)."""
        return SensingSpec(full_state=full_state, q_noise_rad=self.q_noise_rad,
                           dq_noise_rad_s=self.dq_noise_rad_s, delay_s=self.sensing_delay_s,
                           seed=self.sensing_seed)


# ----------------------------------------------------------------------------- reading a spec
def _range(tab: Table, name: str) -> Range | None:
    low_high = tab.get(name)
    return None if low_high is None else Range(*low_high)


def load_campaign(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign file; every subject and scenario it names is loaded once
    here, so a broken one is reported before any trial runs."""
    path = resolve_campaign(path)
    root = Table(read_toml(path), path, schema=CAMPAIGN)
    trials = root.get("trials")
    seed = root.get("seed")
    scenario_file = None
    if root.has("scenario"):
        scenario_file = resolve_scenario(root.get("scenario"), path.parent)
    scenario = load_scenario(scenario_file)  # the defaults of what the spec does not draw

    t = root.sub("subjects")
    subject_files = tuple(resolve_subject(f, path.parent) for f in t.get("files"))
    height = _range(t, "height_m")
    mass = _range(t, "mass_kg")
    t.done()
    for f in subject_files:
        subject = load_subject(f)
        if (height or mass) and not subject.segments:
            raise root.error("subjects", f"{f} describes its own URDF ([model]); it cannot be "
                             "rescaled by height_m / mass_kg")

    t = root.sub("obstacle")
    along = _range(t, "along_swing")
    below = _range(t, "below_path_m")
    radius = _range(t, "radius_m")
    t.done()

    t = root.sub("disturbance")
    accel = _range(t, "accel_amplitude_deg_s2")
    act = _range(t, "activation_amplitude")
    freq = _range(t, "frequency_hz")
    (low, high), in_rad = t.get_renamed("phase_deg")
    # the old phase_rad is used as written, so an old spec draws (and fingerprints) as before
    phase = Range(low, high) if in_rad else Range(float(np.deg2rad(low)),
                                                  float(np.deg2rad(high)))
    t.done()

    mismatch = _mismatch_ranges(root.sub("mismatch"), scenario.mismatch.flat())

    t = root.sub("plant")
    fes_delay = _range(t, "fes_delay_s") or Range.fixed(scenario.fes_delay_s)
    t.done()

    t = root.sub("sensing")
    sens = scenario.sensing
    q_noise = _range(t, "q_noise_rad") or Range.fixed(sens.q_noise_rad)
    dq_noise = _range(t, "dq_noise_rad_s") or Range.fixed(sens.dq_noise_rad_s)
    sensing_delay = _range(t, "delay_s") or Range.fixed(sens.delay_s)
    t.done()

    t = root.sub("variants")
    safety, fatigue, solver, full, horizons, gammas, taus, corrections = (
        t.get(k) for k in ("safety", "fatigue_cbf", "solver", "full_state", "horizon",
                           "gamma_obstacle", "observer_time_constant_s", "rti_corrections"))
    t.done()
    root.done()
    full = full or (sens.full_state,)
    horizons = tuple(int(n) for n in horizons) if horizons else (None,)
    gammas = tuple(float(g) for g in gammas) if gammas else (None,)
    taus = tuple(float(x) for x in taus) if taus else (None,)
    corrections = tuple(int(k) for k in corrections) if corrections else (None,)
    variants = tuple(Variant(*v) for v in itertools.product(safety, fatigue, solver, full,
                                                             horizons, gammas, taus,
                                                             corrections))
    return CampaignSpec(trials=trials, seed=seed, subject_files=subject_files, height_m=height,
                        mass_kg=mass, along_swing=along, below_path_m=below, radius_m=radius,
                        accel_amplitude_deg_s2=accel, activation_amplitude=act,
                        frequency_hz=freq, phase_rad=phase, variants=variants,
                        scenario_file=scenario_file, file=path, mismatch=mismatch,
                        fes_delay_s=fes_delay, q_noise_rad=q_noise, dq_noise_rad_s=dq_noise,
                        sensing_delay_s=sensing_delay)


def _mismatch_ranges(tab: Table, base: dict[str, float]) -> dict[str, Range]:
    """The ``[mismatch]`` table's ranges under their flat keys, in :data:`MISMATCH_KEYS` order;
    a factor the spec does not give is fixed at ``base`` (the scenario's). An unknown factor or
    muscle is an unknown key (:meth:`Table.done`)."""
    given: dict[str, Range | None] = {k: _range(tab, k) for k in MISMATCH_KEYS if "." not in k}
    muscles = tab.sub("muscles")
    for g in FES_MUSCLES:
        t = muscles.sub(g)
        given |= {f"muscles.{g}.{n}": _range(t, n) for n in MUSCLE_FACTORS}
        t.done()
    muscles.done()
    tab.done()
    return {k: given[k] or Range.fixed(base[k]) for k in MISMATCH_KEYS}


# ----------------------------------------------------------------------------- one trial
def sample_trial(spec: CampaignSpec, index: int) -> TrialSetting:
    """The draws of trial ``index``: a function of (seed, index) only, in a fixed order."""
    seq = np.random.SeedSequence([spec.seed, index])
    rng = np.random.default_rng(seq)  # the same stream as default_rng([seed, index])
    f = spec.subject_files[int(rng.integers(len(spec.subject_files)))]
    height = spec.height_m.draw(rng) if spec.height_m else None
    mass = spec.mass_kg.draw(rng) if spec.mass_kg else None
    # Keyword arguments are evaluated left to right: this is the draw order, do not reorder.
    old = dict(
        along_swing=spec.along_swing.draw(rng), below_path_m=spec.below_path_m.draw(rng),
        radius_m=spec.radius_m.draw(rng),
        accel_amplitude_deg_s2=spec.accel_amplitude_deg_s2.draw(rng),
        activation_amplitude=spec.activation_amplitude.draw(rng),
        frequency_hz=spec.frequency_hz.draw(rng), phase_rad=spec.phase_rad.draw(rng))
    # Drawn after all of the above (fixed values draw nothing), so older specs are unchanged.
    mismatch = {k: r.draw_log(rng) for k, r in spec.mismatch.items()}
    new = dict(fes_delay_s=spec.fes_delay_s.draw(rng), q_noise_rad=spec.q_noise_rad.draw(rng),
               dq_noise_rad_s=spec.dq_noise_rad_s.draw(rng),
               sensing_delay_s=spec.sensing_delay_s.draw(rng))
    # A child stream: the noise of trial i does not change when another key becomes a range.
    noise_seed = int(seq.spawn(1)[0].generate_state(1)[0])
    return TrialSetting(index=index, subject_file=f, height_m=height, mass_kg=mass, **old,
                        mismatch=mismatch, **new, sensing_seed=noise_seed)


def rescaled_subject(subject: Subject, height_m: float | None, mass_kg: float | None) -> Subject:
    """The subject with its segments scaled to a new height [m] and body mass [kg].

    Winter's segment fractions are linear in H and M, so this equals the anthropometric subject
    for files that use the defaults and keeps explicit segment overrides in proportion.
    """
    h = height_m if height_m is not None else subject.height_m
    m = mass_kg if mass_kg is not None else subject.mass_kg
    kh, km = h / subject.height_m, m / subject.mass_kg
    segs = {s: Segment(subject.segments[s].length_m * kh, subject.segments[s].mass_kg * km)
            for s in SEGMENTS}
    return replace(subject, name=f"{subject.name}{RESCALED_SUFFIX.format(h=h, m=m)}", file=None,
                   height_m=h, mass_kg=m, segments=segs)


RESCALED_SUFFIX = "_H{h:.3f}_M{m:.1f}"


def base_subject_name(name: str) -> str:
    """The subject file's name behind a rescaled subject's (``example_H1.800_M80.0`` →
    ``example``), for grouping trials by subject."""
    return re.sub(r"_H\d+\.\d{3}_M\d+\.\d$", "", name)


def trial_keys(spec: CampaignSpec) -> list[tuple[int, str]]:
    """Every (trial, variant name) of the campaign, trial-major (so a partial campaign has
    every variant of its first trials)."""
    return [(i, v.name) for i in range(spec.trials) for v in spec.variants]


def variant_by_name(spec: CampaignSpec) -> dict[str, Variant]:
    return {v.name: v for v in spec.variants}

