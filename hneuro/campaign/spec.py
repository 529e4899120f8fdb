"""A campaign: many disturbed swings over sampled subjects, obstacles, people and disturbances.

The specification is one TOML file (validated like every other input; relative paths are relative
to it). Every key is declared once, with its unit, default and range, in
:data:`hneuro.io.settings.CAMPAIGN` (``hneuro schema campaign``). A campaign varies scenario
settings in two ways, both by the scenario keys' own names and units (``hneuro schema
scenario``):

- **draws**, one per trial: ``[obstacle]``, ``[disturbance]``, ``[mismatch]``, ``[plant]`` and
  ``[sensing]`` give a range ``[low, high]`` (uniform; factors of ``[mismatch]`` uniform in their
  logarithm) or one number (fixed) for a scenario key;
- **variants**, every combination run on every trial: ``[variants]`` gives a list of values for
  any dotted scenario key — or ``list = [{…}, {…}]``, the variants one by one (an ablation whose
  combinations are not all meaningful).

::

    trials = 200                  # per variant
    seed = 1
    scenario = "uncertain_person" # optional: the scenario the draws and variants change
    [subjects]
    files = ["example"]           # one drawn per trial (uniformly)
    height_m = [1.55, 1.95]       # optional: rescale the drawn subject (Winter's fractions are
    mass_kg = [50.0, 100.0]       # linear, so segment lengths and masses scale with H and M)
    [obstacle]                    # relative to each trial's own desired toe path
    along_swing = [0.3, 0.7]
    below_path_m = [0.0, 0.02]
    radius_m = [0.03, 0.05]
    [disturbance]
    accel_amplitude_deg_s2 = [0.0, 48.3]
    phase_deg = [0.0, 360.0]
    [mismatch.muscles.df]
    tau_max_scale = [0.5, 1.2]
    [variants]
    "controller.safety" = ["robust", "nominal", "euclidean"]
    "controller.solver" = ["rti"]
    "controller.gamma_obstacle" = [30.0, 1500.0]

A trial is a pure function of (spec, variant, trial index): its draws come from the generator
seeded with ``(seed, index)``, in the schema's order, and do not depend on the variant, so all
variants of one trial face the same subject, obstacle, person and disturbance (paired
comparisons). A fixed value draws nothing from the generator. The measurement noise of trial i
is seeded from a child of the trial's seed sequence (``sensing.seed``), the same for every
variant. :func:`trial_scenario` turns a trial and a variant into one scenario (through
:func:`hneuro.io.scenario.override`, the one way to vary a setting); running it is
:mod:`hneuro.campaign.trial`.

Adding a key to the scenario schema makes it a variant with no other change. The old short
variant names (``safety``, ``solver``, ``horizon``, …) still read, with a notice.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hneuro.io.bundled import resolve_campaign, resolve_scenario, resolve_subject
from hneuro.io.errors import ConfigError
from hneuro.io.kinds import check_kind
from hneuro.io.names import SEGMENTS
from hneuro.io.scenario import Scenario, load_scenario, override, setting_of
from hneuro.io.settings import CAMPAIGN, SCENARIO, Setting
from hneuro.io.subject import Segment, Subject, load_subject
from hneuro.io.tables import Table, dotted, notice, read_toml

# The variant keys before any scenario key could be swept, and the key each now is.
OLD_VARIANT_KEYS = {
    "safety": "controller.safety", "fatigue_cbf": "controller.fatigue_cbf",
    "solver": "controller.solver", "full_state": "sensing.full_state",
    "horizon": "controller.horizon", "gamma_obstacle": "controller.gamma_obstacle",
    "observer_time_constant_s": "controller.observer_time_constant_s",
}
# How a variant's name shows a value: the historical short forms, else ``name=value``.
_LABELS = {
    "controller.safety": str,
    "controller.fatigue_cbf": lambda v: "fcbf" if v else "no-fcbf",
    "controller.solver": str,
    "sensing.full_state": lambda v: "full-state" if v else "device",
}
SEED_KEY = "sensing.seed"  # drawn per trial from its own child stream, not from a range
# The one variant key that is not a scenario key: the controller's model of the person.
MODEL_KEY = "model"
_LABELS[MODEL_KEY] = str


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


@dataclass(frozen=True)
class Draw:
    """One scenario key drawn per trial: ``key`` (dotted, the scenario's unit) from ``range``,
    uniformly in the logarithm when ``log`` (ratios)."""

    key: str
    range: Range
    log: bool = False

    def sample(self, rng: np.random.Generator) -> float:
        return self.range.draw_log(rng) if self.log else self.range.draw(rng)


def key_value(key: str, value: Any) -> str:
    """``key = value`` in a name: the key's last part, a float by ``:g`` (``gamma_obstacle=30``)."""
    return f"{key.rpartition('.')[2]}={value:g}" if isinstance(value, float) else \
        f"{key.rpartition('.')[2]}={value}"


def variant_label(key: str, value: Any) -> str:
    """How a variant's name shows ``key = value``: the historical short forms, else
    :func:`key_value`."""
    label = _LABELS.get(key)
    return label(value) if label is not None else key_value(key, value)


@dataclass(frozen=True)
class Variant:
    """One controller configuration that every trial is run with: scenario overrides by dotted
    key (the values in the spec's order), and the name that labels its rows."""

    overrides: tuple[tuple[str, Any], ...] = ()

    @property
    def name(self) -> str:
        return "/".join(variant_label(k, v) for k, v in self.overrides) or "scenario"

    def settings(self) -> dict[str, Any]:
        """The scenario overrides (the model is not a scenario setting: :attr:`model`)."""
        return {k: v for k, v in self.overrides if k != MODEL_KEY}

    @property
    def model(self) -> str:
        """The controller's model of the person (:data:`hneuro.io.names.CONTROLLER_MODELS`)."""
        return dict(self.overrides).get(MODEL_KEY, "nominal")

    def columns(self) -> dict[str, Any]:
        """The swept columns of its rows: every override, the model too."""
        return dict(self.overrides)


@dataclass(frozen=True)
class CampaignSpec:
    trials: int
    seed: int
    subject_files: tuple[Path, ...]
    height_m: Range | None
    mass_kg: Range | None
    draws: tuple[Draw, ...]  # in the schema's order: the order of the generator's draws
    variants: tuple[Variant, ...]
    swept: tuple[str, ...] = ()  # the dotted scenario keys [variants] gives, in its order
    scenario_file: Path | None = None
    file: Path | None = None

    def fingerprint(self) -> str:
        """SHA-256 of the spec and the contents of every file it names: a resumed campaign
        must be the same campaign."""
        h = hashlib.sha256(json.dumps(asdict(self), default=str, sort_keys=True).encode())
        for f in (*self.subject_files, self.scenario_file):
            if f is not None:
                h.update(Path(f).read_bytes())
        return h.hexdigest()

    def scenario(self) -> Scenario:
        """The scenario every trial starts from (its file's, or the defaults)."""
        return load_scenario(self.scenario_file)


@dataclass(frozen=True)
class TrialSetting:
    """What trial ``index`` draws: its subject file (rescaled to ``height_m`` [m], ``mass_kg``
    [kg] unless None) and a value for every drawn scenario key, in the key's unit."""

    index: int
    subject_file: Path
    height_m: float | None
    mass_kg: float | None
    values: dict[str, float]  # dotted scenario key → value (fixed ones too)
    sensing_seed: int = 0  # of the measurement noise, from (seed, index)

    def overrides(self) -> dict[str, Any]:
        return {**self.values, SEED_KEY: self.sensing_seed}


# ----------------------------------------------------------------------------- reading a spec
def draw_settings() -> tuple[Setting, ...]:
    """The campaign's ranges over scenario keys, in declaration (= draw) order."""
    return tuple(s for s in CAMPAIGN.settings if s.kind == "range" and s.key in SCENARIO)


def _read_draws(root: Table, base: Scenario) -> tuple[Draw, ...]:
    """Every range of the spec over a scenario key; a key the spec does not give is fixed at
    its campaign default, or (none declared) at the scenario's value."""
    tables: dict[str, Table] = {}

    def table(path: str) -> Table:
        if path not in tables:
            parent, _, name = path.rpartition(".")
            tables[path] = (table(parent) if parent else root).sub(name)
        return tables[path]

    draws = []
    for s in draw_settings():
        path, _, name = s.key.rpartition(".")
        tab = table(path)
        renamed = any(r.new == s.key for r in CAMPAIGN.renamed)
        (low_high, old) = tab.get_renamed(name) if renamed else (tab.get(name), False)
        if old:  # the only old spelling is phase_rad: the same range in degrees
            low_high = tuple(float(np.rad2deg(x)) for x in low_high)
        if low_high is None:
            low_high = (setting_of(base, s.key),) * 2
        draws.append(Draw(s.key, Range(*map(float, low_high)), log=s.key.startswith("mismatch.")))
    for path in sorted(tables, key=len, reverse=True):  # innermost first
        tables[path].done()
    return tuple(draws)


def _variant_key(tab: Table, file: Path, name: str) -> str:
    """The scenario key (or ``model``) a ``[variants]`` name stands for, refused if none."""
    key = name
    if name in OLD_VARIANT_KEYS:
        key = OLD_VARIANT_KEYS[name]
        notice(file, f"variants.{name}", f"old spelling, read as \"{key}\"; rename it")
    elif name == "rti_corrections":  # the one old short name whose key went too
        key = "controller.rti_corrections"
    if key == MODEL_KEY:
        return key
    removed = SCENARIO.removal(key)
    if removed is not None:
        raise tab.error(name, removed.problem)
    if key not in SCENARIO or "<" in key:
        raise tab.error(name, "unknown key: not a scenario key (hneuro schema scenario "
                        "lists them; write it dotted: \"controller.gamma_obstacle\")")
    return key


def _listed_variants(tab: Table, base: Scenario, file: Path) -> tuple[dict[str, list],
                                                                      list[tuple]]:
    """``[variants] list = [{…}, …]``: the variants as given, one table each (keys it does not
    name take the scenario's value, the model ``nominal``)."""
    raw = tab.raw("list")
    if not isinstance(raw, list) or not raw or not all(isinstance(v, dict) for v in raw):
        raise tab.error("list", "must be a non-empty list of tables, one per variant, e.g. "
                        "[{\"estimator.kind\" = \"ekf\"}, {model = \"oracle\"}]")
    entries = [{_variant_key(tab, file, k): v for k, v in dotted(e).items()} for e in raw]
    keys = list(dict.fromkeys(k for e in entries for k in e))
    for e in entries:
        if MODEL_KEY in e:  # read through its declaration: one of the models
            Table({MODEL_KEY: [e[MODEL_KEY]]}, file, tab.path, CAMPAIGN).get(MODEL_KEY)
    default = {k: "nominal" if k == MODEL_KEY else setting_of(base, k) for k in keys}
    combos = [tuple(e.get(k, default[k]) for k in keys) for e in entries]
    return {k: [] for k in keys}, combos


def _read_variants(tab: Table, base: Scenario, file: Path) -> tuple[tuple[str, ...],
                                                                   tuple[Variant, ...]]:
    """The swept keys and their variants — every combination of the keys' values, or the
    variants ``list`` names one by one — each checked by building its scenario (a bad value
    names ``variants.<key>`` in the spec)."""
    grid: dict[str, list] = {}
    names = tab.names()
    if "list" in names:
        if len(names) > 1:
            raise tab.error("list", "give the variants as a list or as keys with values, "
                            "not both")
        grid, combos = _listed_variants(tab, base, file)
    else:
        for name, raw in dotted({n: tab.raw(n) for n in names}).items():
            key = _variant_key(tab, file, name)
            if key == MODEL_KEY:
                # read through its declaration: a list of distinct models
                grid[key] = list(Table({name: raw}, file, tab.path, CAMPAIGN).get(name))
                continue
            if key in grid:
                raise tab.error(name, f"sweeps {key} twice")
            if not isinstance(raw, list) or not raw:
                raise tab.error(name, f"must be a non-empty list of values, got {raw!r}")
            if len({json.dumps(v) for v in raw}) != len(raw):
                raise tab.error(name, f"lists a value twice: {raw!r}")
            grid[key] = raw
        combos = list(itertools.product(*grid.values()))
    variants = tuple(Variant(tuple(zip(grid, combo, strict=True))) for combo in combos)
    for v in variants:  # every key, value and cross-key rule, before any trial runs
        override(base, v.settings(), source=file, key_prefix="variants.")
    names = [v.name for v in variants]  # a row is keyed by (trial, variant name)
    if len(set(names)) < len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise ConfigError(file, "variants", f"two variants are both named {twice!r} (values "
                          "equal to 6 significant digits); make them differ more")
    return tuple(grid), variants


def load_campaign(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign file; every subject and scenario it names is loaded once
    here, so a broken one is reported before any trial runs."""
    path = resolve_campaign(path)
    data = read_toml(path)
    check_kind(data, path, "campaign")
    root = Table(data, path, schema=CAMPAIGN)
    trials = root.get("trials")
    seed = root.get("seed")
    scenario_file = None
    if root.has("scenario"):
        scenario_file = resolve_scenario(root.get("scenario"), path.parent)
    base = load_scenario(scenario_file)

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

    draws = _read_draws(root, base)
    swept, variants = _read_variants(root.sub("variants"), base, path)
    root.done()
    # A swept key is the variant's: drawn too, its row would record the draw, not what ran.
    for d in draws:
        if d.key in swept and d.range.low != d.range.high:
            raise ConfigError(path, f"variants.{d.key}", f"is also drawn per trial ({d.key} = "
                              f"[{d.range.low:g}, {d.range.high:g}]); sweep it or draw it, not "
                              "both")
    if SEED_KEY in swept:
        raise ConfigError(path, f"variants.{SEED_KEY}", "is drawn per trial (each trial's "
                          "own noise seed); it cannot be swept")
    draws = tuple(d for d in draws if d.key not in swept)  # a fixed one draws nothing
    spec = CampaignSpec(trials=trials, seed=seed, subject_files=subject_files, height_m=height,
                        mass_kg=mass, draws=draws, variants=variants, swept=swept,
                        scenario_file=scenario_file, file=path)
    try:  # the draws' extremes against the scenario's cross-key rules
        trial_scenario(spec, variants[0], _extreme_setting(spec), base)
    except ConfigError as exc:
        raise ConfigError(path, exc.key, f"at the ends of the ranges: {exc.problem}") from None
    return spec


def _range(tab: Table, name: str) -> Range | None:
    low_high = tab.get(name)
    return None if low_high is None else Range(*low_high)


def _extreme_setting(spec: CampaignSpec) -> TrialSetting:
    return TrialSetting(0, spec.subject_files[0], None, None,
                        {d.key: d.range.high for d in spec.draws})


# ----------------------------------------------------------------------------- one trial
def sample_trial(spec: CampaignSpec, index: int) -> TrialSetting:
    """The draws of trial ``index``: a function of (seed, index) only, in a fixed order."""
    seq = np.random.SeedSequence([spec.seed, index])
    rng = np.random.default_rng(seq)  # the same stream as default_rng([seed, index])
    f = spec.subject_files[int(rng.integers(len(spec.subject_files)))]
    height = spec.height_m.draw(rng) if spec.height_m else None
    mass = spec.mass_kg.draw(rng) if spec.mass_kg else None
    values = {d.key: d.sample(rng) for d in spec.draws}  # dict order: the draw order
    # A child stream: the noise of trial i does not change when another key becomes a range.
    noise_seed = int(seq.spawn(1)[0].generate_state(1)[0])
    return TrialSetting(index=index, subject_file=f, height_m=height, mass_kg=mass,
                        values=values, sensing_seed=noise_seed)


def trial_subject(setting: TrialSetting) -> Subject:
    """The trial's subject: its file's, rescaled if the spec draws height or mass."""
    subject = load_subject(setting.subject_file)
    if setting.height_m is None and setting.mass_kg is None:
        return subject
    return rescaled_subject(subject, setting.height_m, setting.mass_kg)


def trial_scenario(spec: CampaignSpec, variant: Variant, setting: TrialSetting,
                   base: Scenario | None = None) -> Scenario:
    """The one scenario of (trial, variant): the spec's scenario (``base``, if already read)
    with the trial's draws and the variant's settings."""
    base = spec.scenario() if base is None else base
    return override(base, {**setting.overrides(), **variant.settings()}, source=spec.file)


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
