"""Campaign specs (validation, sampling, variants over any scenario key) and single trials
(purity)."""

from __future__ import annotations

import logging
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hneuro.campaign import trial as campaign
from hneuro.campaign.spec import (
    load_campaign,
    rescaled_subject,
    sample_trial,
    trial_scenario,
)
from hneuro.campaign.table import columns, swept_columns
from hneuro.campaign.trial import run_setting, run_trial
from hneuro.cli import main
from hneuro.io.bundled import campaign_path
from hneuro.io.errors import ConfigError
from hneuro.io.settings import SCENARIO
from tests.campaign.specs import assert_same_rows, write_spec

ROOT = Path(__file__).resolve().parents[2]
SOLVER_LINE = '"controller.solver" = ["rti"]\n'


def _draw(spec, key: str):
    (d,) = [d for d in spec.draws if d.key == key]
    return d


def _sweep(path: Path, text: str) -> Path:
    """``path`` with more ``[variants]`` lines after the solver's."""
    path.write_text(path.read_text().replace(SOLVER_LINE, SOLVER_LINE + text))
    return path


def test_spec_reads_ranges_variants_and_relative_paths(tmp_path):
    spec = load_campaign(write_spec(tmp_path, trials=5))
    assert spec.trials == 5 and spec.seed == 3
    assert spec.swept == ("controller.safety", "controller.fatigue_cbf", "controller.solver")
    assert [v.name for v in spec.variants] == ["robust/fcbf/rti", "nominal/fcbf/rti"]
    assert spec.variants[1].settings() == {"controller.safety": "nominal",
                                           "controller.fatigue_cbf": True,
                                           "controller.solver": "rti"}
    assert spec.scenario_file == (tmp_path / "scenario.toml").resolve()
    radius = _draw(spec, "obstacle.radius_m")
    assert (radius.range.low, radius.range.high, radius.log) == (0.03, 0.05, False)
    # in the schema's order; keys the spec does not give are fixed at the scenario's value
    assert [d.key for d in spec.draws[:3]] == ["obstacle.along_swing", "obstacle.below_path_m",
                                               "obstacle.radius_m"]
    mass = _draw(spec, "mismatch.mass_scale")
    assert (mass.range.low, mass.range.high, mass.log) == (1.0, 1.0, True)


def test_trial_draws_depend_on_seed_and_index_only(tmp_path):
    spec = load_campaign(write_spec(tmp_path, trials=50))
    a, b = sample_trial(spec, 3), sample_trial(spec, 3)
    assert a == b
    draws = [sample_trial(spec, i) for i in range(50)]
    radii = np.array([d.values["obstacle.radius_m"] for d in draws])
    assert np.all((radii >= 0.03) & (radii <= 0.05)) and np.ptp(radii) > 0.01
    assert len({d.values["disturbance.phase_deg"] for d in draws}) == 50
    assert len({d.sensing_seed for d in draws}) == 50


def test_a_trial_scenario_is_the_specs_scenario_with_the_draws_and_the_variant(tmp_path):
    spec = load_campaign(write_spec(tmp_path))
    s = sample_trial(spec, 1)
    sc = trial_scenario(spec, spec.variants[1], s)
    assert sc.controller.horizon == 10  # from the spec's scenario file
    assert (sc.controller.safety, sc.controller.solver) == ("nominal", "rti")
    assert sc.obstacle.radius_m == s.values["obstacle.radius_m"]
    assert sc.disturbance.frequency_hz == s.values["disturbance.frequency_hz"]
    assert sc.disturbance.phase_rad == float(np.deg2rad(s.values["disturbance.phase_deg"]))
    assert sc.sensing.seed == s.sensing_seed
    assert trial_scenario(spec, spec.variants[0], s).controller.safety == "robust"


@pytest.mark.parametrize("edit, key, problem", [
    (("trials = 3", "trials = 0"), "trials", "must lie in [1, 10000000]"),
    (("radius_m = [0.03, 0.05]", "radius_m = [0.05, 0.03]"), "obstacle.radius_m", "reversed"),
    (('"controller.safety" = ["robust", "nominal"]', '"controller.safety" = ["robust", "safest"]'),
     "variants.controller.safety", "got 'safest'"),
    ((SOLVER_LINE, '"controller.solver" = ["acados"]\n'), "variants.controller.solver",
     "must be one of ipopt, rti"),
    ((SOLVER_LINE, SOLVER_LINE + '"controller.gamma_obstacle" = [30.0, -1.0]\n'),
     "variants.controller.gamma_obstacle", "must be positive, got -1"),
    ((SOLVER_LINE, SOLVER_LINE + '"controller.gama_obstacle" = [30.0]\n'),
     "variants.controller.gama_obstacle", "not a scenario key"),
    ((SOLVER_LINE, SOLVER_LINE + '"controller.horizon" = []\n'), "variants.controller.horizon",
     "non-empty list"),
    ((SOLVER_LINE, SOLVER_LINE + '"controller.horizon" = [5, 5]\n'),
     "variants.controller.horizon", "lists a value twice"),
    ((SOLVER_LINE, SOLVER_LINE + '"controller.gamma_obstacle" = [300.0, 300.0000001]\n'),
     "variants", "both named 'robust/fcbf/rti/gamma_obstacle=300'"),
    ((SOLVER_LINE, SOLVER_LINE + '"sensing.full_state" = [1]\n'), "variants.sensing.full_state",
     "true or false"),
    # a cross-key rule of the scenario, broken by one combination of the variants
    (('"controller.safety" = ["robust", "nominal"]',
      '"controller.safety" = ["robust", "discrete"]\n"controller.enforce" = ["nodes"]'),
     "variants.controller.safety", "substeps = 1"),
    ((SOLVER_LINE, SOLVER_LINE + '"swing.time_limit_s" = [0.5]\n'),
     "variants.swing.time_limit_s", "at least duration_s"),
    ((SOLVER_LINE, SOLVER_LINE + "rti_corrections = [0, 1]\n"), "variants.rti_corrections",
     "removed"),
    ((SOLVER_LINE, SOLVER_LINE + '"controller.rti_corrections" = [0, 1]\n'),
     "variants.controller.rti_corrections", "removed"),
    # a key drawn per trial is not also a variant: its row would record the draw
    ((SOLVER_LINE, SOLVER_LINE + '"obstacle.radius_m" = [0.04]\n'), "variants.obstacle.radius_m",
     "also drawn per trial"),
    ((SOLVER_LINE, SOLVER_LINE + '"sensing.seed" = [1, 2]\n'), "variants.sensing.seed",
     "cannot be swept"),
    (("seed = 3", "seed = 3\nworkers = 2"), "workers", "unknown key"),
    (("along_swing = [0.4, 0.6]", "along_swing = [0.4, 1.6]"), "obstacle.along_swing",
     "must lie in"),
    (("phase_deg = [0.0, 360.0]", 'phase_deg = "any"'), "disturbance.phase_deg", "range"),
    (("phase_deg = [0.0, 360.0]", "phase_deg = [0.0, nan]"), "disturbance.phase_deg", "finite"),
    (("radius_m = [0.03, 0.05]", "radius_m = [0.0, 0.05]"), "obstacle.radius_m", "positive"),
    (("seed = 3", "seed = 3.5"), "seed", "integer"),
    (("phase_deg = [0.0, 360.0]", "phase_deg = [0.0, 360.0]\nphase_rad = [0.0, 6.2832]"),
     "disturbance.phase_rad", "also given"),
])
def test_bad_spec_names_file_and_key_and_exits_2(tmp_path, capsys, edit, key, problem):
    path = write_spec(tmp_path)
    text = path.read_text()
    assert edit[0] in text
    path.write_text(text.replace(*edit))
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    assert err.value.key == key and problem in err.value.problem
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    msg = capsys.readouterr().err
    assert str(path) in msg and key in msg and "Traceback" not in msg
    assert not (tmp_path / "out").exists()  # nothing was started


def test_a_fixed_scenario_key_may_be_swept_and_is_then_no_draw(tmp_path):
    """Every draw key not given in the spec is a fixed draw (it draws nothing); sweeping one
    makes it the variant's, in one column, and leaves every other draw as it was."""
    plain = load_campaign(write_spec(tmp_path / "plain"))
    swept = load_campaign(_sweep(write_spec(tmp_path / "swept"),
                                 '"sensing.q_noise_rad" = [0.0, 0.002]\n'))
    assert "sensing.q_noise_rad" not in [d.key for d in swept.draws]
    names = columns(swept)
    assert names.count("sensing.q_noise_rad") == 1
    assert swept_columns(names)[-1] == "sensing.q_noise_rad"
    s, p = sample_trial(swept, 4), sample_trial(plain, 4)
    assert s.values == {k: v for k, v in p.values.items() if k != "sensing.q_noise_rad"}
    assert s.sensing_seed == p.sensing_seed
    assert [trial_scenario(swept, v, s).sensing.q_noise_rad for v in swept.variants] == \
        [0.0, 0.002, 0.0, 0.002]


def test_phase_is_drawn_in_degrees_and_reaches_the_scenario_in_radians(tmp_path):
    path = write_spec(tmp_path, trials=50)
    path.write_text(path.read_text().replace("phase_deg = [0.0, 360.0]", "phase_deg = [90, 180]"))
    spec = load_campaign(path)
    phase = _draw(spec, "disturbance.phase_deg")
    assert (phase.range.low, phase.range.high) == (90.0, 180.0)
    phases = [sample_trial(spec, i).values["disturbance.phase_deg"] for i in range(50)]
    assert min(phases) >= 90.0 and max(phases) <= 180.0 and np.ptp(phases) > 50.0
    s = sample_trial(spec, 0)
    rad = trial_scenario(spec, spec.variants[0], s).disturbance.phase_rad
    assert np.pi / 2 <= rad <= np.pi and rad == float(np.deg2rad(phases[0]))


def test_old_phase_rad_still_reads_with_one_notice_and_the_same_spec(tmp_path, caplog):
    old_path = write_spec(tmp_path / "old")
    old_path.write_text(old_path.read_text().replace("phase_deg = [0.0, 360.0]",
                                                     "phase_rad = [0.0, 3.141592653589793]"))
    new_path = write_spec(tmp_path / "new180")
    new_path.write_text(new_path.read_text().replace("phase_deg = [0.0, 360.0]",
                                                     "phase_deg = [0.0, 180.0]"))
    with caplog.at_level(logging.WARNING, logger="hneuro.io"):
        old = load_campaign(old_path)
    notes = [r.getMessage() for r in caplog.records if r.name == "hneuro.io"]
    assert len(notes) == 1 and "\n" not in notes[0]
    assert str(old_path) in notes[0] and "disturbance.phase_rad" in notes[0]
    assert "disturbance.phase_deg" in notes[0]
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="hneuro.io"):
        new180 = load_campaign(new_path)
    assert not caplog.records  # the new spelling is quiet
    assert _draw(old, "disturbance.phase_deg").range.high == 180.0  # converted to degrees
    assert replace(old, file=None, scenario_file=None) == replace(new180, file=None,
                                                                  scenario_file=None)
    assert sample_trial(old, 7) == sample_trial(new180, 7)


def test_old_short_variant_names_read_with_a_notice_each(tmp_path, caplog):
    dotted = load_campaign(_sweep(write_spec(tmp_path / "dotted"),
                                  '"controller.horizon" = [5]\n'))
    old_path = write_spec(tmp_path / "old")
    text = old_path.read_text()
    for short in ("safety", "fatigue_cbf", "solver"):
        text = text.replace(f'"controller.{short}" =', f"{short} =")
    old_path.write_text(text.replace('solver = ["rti"]\n', 'solver = ["rti"]\nhorizon = [5]\n'))
    with caplog.at_level(logging.WARNING, logger="hneuro.io"):
        old = load_campaign(old_path)
    notes = [r.getMessage() for r in caplog.records if r.name == "hneuro.io"]
    assert len(notes) == 4 and all(str(old_path) in n and "rename it" in n for n in notes)
    assert any("variants.horizon" in n and '"controller.horizon"' in n for n in notes)
    assert old.swept == dotted.swept and old.variants == dotted.variants
    assert [v.name for v in old.variants] == ["robust/fcbf/rti/horizon=5",
                                              "nominal/fcbf/rti/horizon=5"]


def _swept_anywhere() -> set[str]:
    """Every key a bundled or experiment spec sweeps."""
    specs = [campaign_path(n) for n in ("default", "mismatch", "subjects")]
    specs += sorted((ROOT / "experiments").glob("*/spec.toml"))
    assert len(specs) > 20
    return {k for p in specs for k in tomllib.loads(p.read_text()).get("variants", {})}


def test_a_scenario_key_no_campaign_swept_is_a_variant_with_no_code(tmp_path):
    """``disturbance.scale`` came with the scenario schema (and its loader) alone; nothing in
    hneuro.campaign names it. Swept, it names the variants, has its column, reaches the
    scenario and the swing: a four times stronger disturbance, a larger ‖ω‖∞."""
    assert not {"disturbance.scale", "controller.q_e"} & _swept_anywhere()
    for code in (ROOT / "hneuro" / "campaign").glob("*.py"):
        assert "disturbance.scale" not in code.read_text() and "q_e" not in code.read_text()
    path = _sweep(write_spec(tmp_path, trials=1, safety=("robust",)),
                  '"disturbance.scale" = [0.0, 4.0]\n')
    spec = load_campaign(path)
    assert [v.name for v in spec.variants] == ["robust/fcbf/rti/scale=0",
                                               "robust/fcbf/rti/scale=4"]
    assert swept_columns(columns(spec)) == ["controller.safety", "controller.fatigue_cbf",
                                            "controller.solver", "disturbance.scale"]
    calm, strong = (run_trial(spec, v, 0) for v in spec.variants)
    assert (calm["disturbance.scale"], strong["disturbance.scale"]) == (0.0, 4.0)
    assert calm["status"] == strong["status"] == "ok"
    assert calm["omega_inf"] < strong["omega_inf"]
    assert calm["min_clearance_m"] != strong["min_clearance_m"]
    # a weight of the OCP too: another structure, so another loop (built when run)
    q_e = load_campaign(_sweep(write_spec(tmp_path / "q_e"), '"controller.q_e" = [1.0, 50.0]\n'))
    s = sample_trial(q_e, 0)
    assert [trial_scenario(q_e, v, s).controller.q_e for v in q_e.variants] == [1.0, 50.0] * 2
    assert q_e.variants[1].name == "robust/fcbf/rti/q_e=50"


def test_a_key_declared_only_in_this_test_is_a_variant(tmp_path, monkeypatch):
    """Adding a scenario key — its declaration and the settings field it fills — makes it
    sweepable: the spec, its variants' names, the table's columns and the trial's scenario
    follow with no campaign code touched. Without the declaration the spec is refused."""
    import dataclasses

    from hneuro.campaign import spec as spec_module
    from hneuro.campaign import table as table_module
    from hneuro.io import scenario as scenario_module
    from hneuro.io import settings
    from hneuro.io.tables import POSITIVE

    path = _sweep(write_spec(tmp_path, safety=("robust",)),
                  '"controller.test_gain" = [2.0, 3.0]\n')
    with pytest.raises(ConfigError, match="not a scenario key"):
        load_campaign(path)
    new = settings.Setting("controller.test_gain", "number", "1", "a gain only this test has",
                           1.0, POSITIVE)
    old = settings.SCENARIO
    schema = settings.Schema(old.name, old.title, (*old.declared, new), old.renamed,
                             old.removed)
    for module in (settings, scenario_module, spec_module, table_module):
        monkeypatch.setattr(module, "SCENARIO", schema)
    fields = dataclasses.make_dataclass(
        "ControllerSettings", [("test_gain", float, dataclasses.field(default=1.0))],
        bases=(scenario_module.ControllerSettings,), frozen=True)
    monkeypatch.setattr(scenario_module, "ControllerSettings", fields)
    spec = load_campaign(path)
    assert [v.name for v in spec.variants] == ["robust/fcbf/rti/test_gain=2",
                                               "robust/fcbf/rti/test_gain=3"]
    assert "controller.test_gain" in swept_columns(columns(spec))
    assert table_module.column_type("controller.test_gain") is float
    setting = sample_trial(spec, 0)
    assert [trial_scenario(spec, v, setting).controller.test_gain
            for v in spec.variants] == [2.0, 3.0]
    with pytest.raises(ConfigError, match="variants.controller.test_gain"):  # its bounds hold
        load_campaign(_sweep(write_spec(tmp_path / "bad", safety=("robust",)),
                             '"controller.test_gain" = [-1.0]\n'))


def test_missing_subject_file_is_reported_before_any_trial(tmp_path):
    path = write_spec(tmp_path)
    path.write_text(path.read_text().replace("example.toml", "nobody.toml"))
    with pytest.raises(ConfigError, match="nobody.toml: file not found"):
        load_campaign(path)


def test_rescaled_subject_equals_anthropometric_defaults(example_subject):
    s = rescaled_subject(example_subject, 1.90, 90.0)
    assert s.segments["thigh"].length_m == pytest.approx(0.245 * 1.90)
    assert s.segments["shank"].mass_kg == pytest.approx(0.0465 * 90.0)
    assert s.exoskeleton == example_subject.exoskeleton and s.file is None


def test_trial_is_pure_even_on_a_reused_controller(tmp_path):
    spec = load_campaign(write_spec(tmp_path, trials=3))
    robust, nominal = spec.variants
    campaign._LOOPS.clear()
    first = run_trial(spec, robust, 1)
    run_trial(spec, nominal, 0)  # a different obstacle, disturbance and variant in between
    again = run_trial(spec, robust, 1)
    campaign._LOOPS.clear()
    fresh = run_trial(spec, robust, 1)
    assert set(first) == set(columns(spec)) and first["status"] == "ok"
    assert first["controller.safety"] == "robust"
    assert_same_rows(first, again, rtol=0.0)  # the same solver objects: to the bit
    assert_same_rows(first, fresh)
    # the obstacle really moved with the trial: its centre sits below the desired path
    other = run_trial(spec, robust, 2)
    assert other["obstacle_x_m"] != first["obstacle_x_m"]


def test_a_trial_runs_on_given_draws(tmp_path):
    """run_setting is run_trial on draws the caller may change (scripts/replicas.py)."""
    spec = load_campaign(write_spec(tmp_path, trials=2))
    v = spec.variants[0]
    setting = sample_trial(spec, 1)
    sampled = run_trial(spec, v, 1)
    assert_same_rows(run_setting(spec, v, setting), sampled)
    radius = setting.values["obstacle.radius_m"] + 0.01
    wider = run_setting(spec, v, replace(setting, values={**setting.values,
                                                          "obstacle.radius_m": radius}))
    assert wider["obstacle.radius_m"] == radius
    # the changed draw reached the swing (which way its clearance moves is the closed loop's:
    # a controller that sees the wider disc may steer around it further)
    assert wider["min_clearance_m"] != sampled["min_clearance_m"]


def test_injected_fault_raises_in_the_trial(tmp_path, monkeypatch):
    spec = load_campaign(write_spec(tmp_path, trials=2))
    monkeypatch.setenv(campaign.FAULT_ENV, "raise-once:1")
    with pytest.raises(RuntimeError, match="injected fault in trial 1"):
        run_trial(spec, spec.variants[0], 1, attempt=1)
    assert run_trial(spec, spec.variants[0], 1, attempt=2)["attempts"] == 2


def test_rescaled_subjects_run_uncompiled_and_are_named(tmp_path):
    path = write_spec(tmp_path, trials=2, safety=("robust",))
    path.write_text(path.read_text().replace(
        "[obstacle]", "height_m = [1.70, 1.80]\nmass_kg = [65.0, 75.0]\n[obstacle]"))
    spec = load_campaign(path)
    s = sample_trial(spec, 0)
    assert 1.70 <= s.height_m <= 1.80 and 65.0 <= s.mass_kg <= 75.0
    row = run_trial(spec, spec.variants[0], 0)
    assert row["status"] == "ok" and row["subject"].startswith("example_H")
    assert row["height_m"] == s.height_m and row["n_steps"] > 10


def test_grid_variants_run_their_horizon_and_gamma(tmp_path):
    path = _sweep(write_spec(tmp_path, trials=1, safety=("nominal",)),
                  '"controller.horizon" = [5, 8]\n"controller.gamma_obstacle" = [300.0]\n')
    spec = load_campaign(path)
    assert [v.name for v in spec.variants] == ["nominal/fcbf/rti/horizon=5/gamma_obstacle=300",
                                               "nominal/fcbf/rti/horizon=8/gamma_obstacle=300"]
    rows = [run_trial(spec, v, 0) for v in spec.variants]
    assert [(r["controller.horizon"], r["controller.gamma_obstacle"]) for r in rows] == \
        [(5, 300.0), (8, 300.0)]
    assert rows[0]["min_clearance_m"] != rows[1]["min_clearance_m"]  # two OCPs, not one


def test_observer_variants_run_their_time_constant(tmp_path):
    path = _sweep(write_spec(tmp_path, trials=1, safety=("nominal",)),
                  '"controller.horizon" = [5]\n'
                  '"controller.observer_time_constant_s" = [0.0, 0.05]\n')
    spec = load_campaign(path)
    assert [v.name for v in spec.variants] == [
        "nominal/fcbf/rti/horizon=5/observer_time_constant_s=0",
        "nominal/fcbf/rti/horizon=5/observer_time_constant_s=0.05"]
    off, on = (run_trial(spec, v, 0) for v in spec.variants)
    assert (off["controller.observer_time_constant_s"],
            on["controller.observer_time_constant_s"]) == (0.0, 0.05)
    assert off["accel_bias_inf_rad_s2"] == 0.0 < on["accel_bias_inf_rad_s2"]


def _listed(path: Path, entries: str) -> Path:
    """``path`` with its ``[variants]`` replaced by ``list = [entries]``."""
    text = path.read_text()
    path.write_text(text[:text.index("[variants]")] + f"[variants]\nlist = [{entries}]\n")
    return path


def test_listed_variants_are_run_as_given_with_the_scenarios_values_elsewhere(tmp_path):
    """An ablation: the variants one by one, not every combination (margins need the EKF)."""
    path = _listed(write_spec(tmp_path, trials=2),
                   '{"estimator.kind" = "open-loop"}, '
                   '{"estimator.kind" = "ekf", "controller.margin_kappa" = 3.0}, '
                   '{model = "oracle"}')
    spec = load_campaign(path)
    assert spec.swept == ("estimator.kind", "controller.margin_kappa", "model")
    kappa = SCENARIO.default("controller.margin_kappa")  # the spec's scenario names none
    assert [v.columns() for v in spec.variants] == [
        {"estimator.kind": "open-loop", "controller.margin_kappa": kappa, "model": "nominal"},
        {"estimator.kind": "ekf", "controller.margin_kappa": 3.0, "model": "nominal"},
        {"estimator.kind": SCENARIO.default("estimator.kind"), "controller.margin_kappa": kappa,
         "model": "oracle"}]
    s = sample_trial(spec, 0)
    sc = trial_scenario(spec, spec.variants[1], s)
    assert (sc.estimator.kind, sc.controller.margin_kappa) == ("ekf", 3.0)


@pytest.mark.parametrize("entries, key, problem", [
    ('{"estimator.kind" = "kalman"}', "variants.estimator.kind", "kalman"),
    ('{"controller.nonsense" = 1.0}', "variants.controller.nonsense", "not a scenario key"),
    ('{model = "clairvoyant"}', "variants.model", "clairvoyant"),
])
def test_a_bad_listed_variant_names_its_key(tmp_path, entries, key, problem):
    with pytest.raises(ConfigError) as err:
        load_campaign(_listed(write_spec(tmp_path, trials=1), entries))
    assert err.value.key == key and problem in str(err.value)


def test_a_list_and_keys_together_are_refused(tmp_path):
    path = write_spec(tmp_path, trials=1)
    path.write_text(path.read_text() + 'list = [{"estimator.kind" = "ekf"}]\n')
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    assert err.value.key == "variants.list"
