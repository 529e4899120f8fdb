"""Campaign specs (validation, sampling) and single trials (purity)."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest

from hneuro.campaign import trial as campaign
from hneuro.campaign.spec import load_campaign, rescaled_subject, sample_trial
from hneuro.campaign.table import NAMES
from hneuro.campaign.trial import run_setting, run_trial
from hneuro.cli import main
from hneuro.io.errors import ConfigError
from tests.campaign.specs import assert_same_rows, write_spec


def test_spec_reads_ranges_variants_and_relative_paths(tmp_path):
    spec = load_campaign(write_spec(tmp_path, trials=5))
    assert spec.trials == 5 and spec.seed == 3
    assert [v.name for v in spec.variants] == ["robust/fcbf/rti", "nominal/fcbf/rti"]
    assert spec.scenario_file == (tmp_path / "scenario.toml").resolve()
    assert (spec.radius_m.low, spec.radius_m.high) == (0.03, 0.05)


def test_trial_draws_depend_on_seed_and_index_only(tmp_path):
    spec = load_campaign(write_spec(tmp_path, trials=50))
    a, b = sample_trial(spec, 3), sample_trial(spec, 3)
    assert a == b
    draws = [sample_trial(spec, i) for i in range(50)]
    radii = np.array([d.radius_m for d in draws])
    assert np.all((radii >= 0.03) & (radii <= 0.05)) and np.ptp(radii) > 0.01
    assert len({d.phase_rad for d in draws}) == 50


@pytest.mark.parametrize("edit, key, problem", [
    (("trials = 3", "trials = 0"), "trials", "must lie in [1, 10000000]"),
    (("radius_m = [0.03, 0.05]", "radius_m = [0.05, 0.03]"), "obstacle.radius_m", "reversed"),
    (('safety = ["robust", "nominal"]', 'safety = ["robust", "safest"]'), "variants.safety",
     "unknown variant 'safest'"),
    (('solver = ["rti"]', 'solver = ["acados"]'), "variants.solver", "unknown variant"),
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
    path.write_text(path.read_text().replace(*edit))
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    assert err.value.key == key and problem in err.value.problem
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    msg = capsys.readouterr().err
    assert str(path) in msg and key in msg and "Traceback" not in msg
    assert not (tmp_path / "out").exists()  # nothing was started


def test_phase_is_read_in_degrees_and_drawn_in_radians(tmp_path):
    path = write_spec(tmp_path, trials=50)
    path.write_text(path.read_text().replace("phase_deg = [0.0, 360.0]", "phase_deg = [90, 180]"))
    spec = load_campaign(path)
    assert (spec.phase_rad.low, spec.phase_rad.high) == (np.pi / 2, np.pi)
    phases = [sample_trial(spec, i).phase_rad for i in range(50)]
    assert min(phases) >= np.pi / 2 and max(phases) <= np.pi and np.ptp(phases) > 1.0


def test_old_phase_rad_still_reads_with_one_notice_and_the_same_spec(tmp_path, caplog):
    new = load_campaign(write_spec(tmp_path / "new"))
    old_path = write_spec(tmp_path / "old")
    # [0, pi] rad is [0, 180] deg to the bit: the two spellings give the same spec and draws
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
    assert replace(old, file=None, scenario_file=None) == replace(new180, file=None,
                                                                  scenario_file=None)
    assert sample_trial(old, 7) == sample_trial(new180, 7)
    assert new.phase_rad.high == 2 * np.pi  # the full circle, where 6.2832 was a rounding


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
    assert set(first) == set(NAMES) and first["status"] == "ok"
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
    wider = run_setting(spec, v, replace(setting, radius_m=setting.radius_m + 0.01))
    assert wider["obstacle_radius_m"] == pytest.approx(setting.radius_m + 0.01)
    assert wider["min_clearance_m"] < sampled["min_clearance_m"]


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
    path = write_spec(tmp_path, trials=1, safety=("nominal",))
    text = path.read_text().replace('solver = ["rti"]',
                                    'solver = ["rti"]\nhorizon = [5, 8]\ngamma_obstacle = [300.0]')
    path.write_text(text)
    spec = load_campaign(path)
    assert [v.name for v in spec.variants] == ["nominal/fcbf/rti/N5/g300",
                                               "nominal/fcbf/rti/N8/g300"]
    rows = [run_trial(spec, v, 0) for v in spec.variants]
    assert [(r["horizon"], r["gamma_obstacle"]) for r in rows] == [(5, 300.0), (8, 300.0)]
    assert rows[0]["min_clearance_m"] != rows[1]["min_clearance_m"]  # two OCPs, not one


def test_observer_variants_run_their_time_constant(tmp_path):
    path = write_spec(tmp_path, trials=1, safety=("nominal",))
    path.write_text(path.read_text().replace(
        'solver = ["rti"]',
        'solver = ["rti"]\nhorizon = [5]\nobserver_time_constant_s = [0.0, 0.05]'))
    spec = load_campaign(path)
    assert [v.name for v in spec.variants] == ["nominal/fcbf/rti/N5/observer0s",
                                               "nominal/fcbf/rti/N5/observer0.05s"]
    off, on = (run_trial(spec, v, 0) for v in spec.variants)
    assert (off["observer_time_constant_s"], on["observer_time_constant_s"]) == (0.0, 0.05)
    assert off["accel_bias_inf_rad_s2"] == 0.0 < on["accel_bias_inf_rad_s2"]


def test_correction_variants_run_their_count(tmp_path):
    path = write_spec(tmp_path, trials=1, safety=("nominal",))
    path.write_text(path.read_text().replace(
        'solver = ["rti"]', 'solver = ["rti"]\nhorizon = [5]\nrti_corrections = [0, 1]'))
    spec = load_campaign(path)
    assert [v.name for v in spec.variants] == ["nominal/fcbf/rti/N5/corr0",
                                               "nominal/fcbf/rti/N5/corr1"]
    loop = campaign._closed_loop(spec, sample_trial(spec, 0), "rti", 5, "nominal")
    loop.controller.solver.correction_tol = -1.0  # every step's plan counts as misleading
    plain, corrected = (run_trial(spec, v, 0) for v in spec.variants)
    assert plain["corrected_steps"] == 0
    assert corrected["corrected_steps"] == corrected["n_steps"]
    assert plain["min_clearance_m"] != corrected["min_clearance_m"]
    assert loop.controller.solver.corrections == 1  # the last variant's
    loop.run(progress=False, disturbance=False)  # no variant: the scenario's (0)
    assert loop.controller.solver.corrections == 0
    with pytest.raises(ValueError, match="rti_corrections must be"):
        loop.run(progress=False, rti_corrections=-1)
