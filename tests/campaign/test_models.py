"""The controller's model of each trial's person as a campaign variant: ``[variants] model =
["nominal", "identified", "oracle"]`` — the subject file, a model identified from a calibration
run on the person, the person's own numbers — paired on the same people."""

from __future__ import annotations

import numpy as np
import pytest

from hneuro.campaign import trial as campaign
from hneuro.campaign.report import grid_points, paired_stats
from hneuro.campaign.spec import MODEL_KEY, load_campaign, sample_trial, trial_scenario
from hneuro.campaign.table import columns, setting_columns
from hneuro.campaign.trial import run_trial
from hneuro.io.errors import ConfigError
from hneuro.io.mismatch import mismatched_subject
from tests.campaign.specs import write_spec

PERSON = """\
[mismatch]
mass_scale = [1.1, 1.2]
length_scale = [1.02, 1.03]
[mismatch.muscles.df]
tau_max_scale = [0.6, 0.7]
"""


def _spec(folder, models: str, person: str = PERSON, trials: int = 1):
    path = write_spec(folder, trials=trials, safety=("robust",))
    text = path.read_text().replace("[variants]", person + "[variants]")
    path.write_text(text + f"model = {models}\n")
    # the loop these tests were written for: exact measurements (the calibration's fit then
    # sees the person's own motion; under the device's noise see experiments/identification)
    (folder / "scenario.toml").write_text("[controller]\nhorizon = 5\n[sensing]\n"
                                          "q_noise_rad = 0.0\ndq_noise_rad_s = 0.0\n"
                                          "delay_s = 0.0\n")
    return path


def test_the_model_is_a_variant_with_its_own_column(tmp_path):
    spec = load_campaign(_spec(tmp_path, '["nominal", "oracle"]'))
    assert [v.name for v in spec.variants] == ["robust/fcbf/rti/nominal",
                                               "robust/fcbf/rti/oracle"]
    assert [v.model for v in spec.variants] == ["nominal", "oracle"]
    assert MODEL_KEY in columns(spec) and MODEL_KEY not in spec.variants[1].settings()
    row = setting_columns(spec.variants[1], sample_trial(spec, 0), 1)
    assert row[MODEL_KEY] == "oracle"
    # the model is not a scenario setting: both variants run the same scenario
    s0 = trial_scenario(spec, spec.variants[0], sample_trial(spec, 0))
    assert s0 == trial_scenario(spec, spec.variants[1], sample_trial(spec, 0))


@pytest.mark.parametrize("models, problem", [
    ('["nominal", "twin"]', "unknown variant 'twin'"),
    ('["oracle", "oracle"]', "lists a value twice"),
])
def test_an_unknown_model_names_the_key(tmp_path, models, problem):
    with pytest.raises(ConfigError) as err:
        load_campaign(_spec(tmp_path, models))
    assert err.value.key == "variants.model" and problem in err.value.problem


def test_the_oracle_is_the_person_before_the_same_obstacle(tmp_path):
    spec = load_campaign(_spec(tmp_path, '["nominal", "oracle"]'))
    setting = sample_trial(spec, 0)
    nominal_v, oracle_v = spec.variants
    scenario = trial_scenario(spec, oracle_v, setting)
    nominal = campaign._closed_loop(setting, scenario)
    nominal.configure(scenario)
    oracle = campaign._model_loop(setting, scenario, "oracle", nominal)
    person = mismatched_subject(nominal.subject, scenario.mismatch)
    assert oracle.subject == person  # the controller's model is the person …
    assert oracle.plant_system is oracle.system  # … and so is the plant
    assert nominal.plant_subject == person  # the nominal loop's plant: the same person
    # a longer leg: its own desired path moves, the obstacle stays in the world
    assert not np.allclose(oracle.reference.landing_point, nominal.reference.landing_point)
    assert np.allclose(oracle.obstacle.center, nominal.obstacle.center, atol=1e-12)
    rows = [{c: r[c] for c in columns(spec)} for r in (run_trial(spec, v, 0)
                                                      for v in spec.variants)]
    assert [r[MODEL_KEY] for r in rows] == ["nominal", "oracle"]
    assert all(r["status"] == "ok" for r in rows)
    assert rows[0]["obstacle_x_m"] == rows[1]["obstacle_x_m"]
    assert rows[0]["subject"] == rows[1]["subject"] == "example"
    # the report pairs the two models of the same people
    cells = grid_points(rows)
    assert cells[rows[0]["variant"]] == cells[rows[1]["variant"]]
    (pair,) = paired_stats(rows, [r["variant"] for r in rows])
    assert pair.trials == 1


def test_the_oracle_of_a_person_who_is_the_file_runs_the_nominal_swing(tmp_path):
    spec = load_campaign(_spec(tmp_path, '["nominal", "oracle"]', person=""))
    nominal, oracle = (run_trial(spec, v, 0) for v in spec.variants)
    for k in ("min_clearance_m", "final_error_m", "min_mu_df", "n_steps"):
        assert oracle[k] == pytest.approx(nominal[k], rel=1e-6, abs=1e-9), k


def test_the_identified_model_learns_the_person_from_a_calibration(tmp_path):
    """The identified loop's model is fitted to a calibration run on the trial's person (no
    truth read): closer to the person than the file in what the protocol excites."""
    spec = load_campaign(_spec(tmp_path, '["nominal", "identified"]'))
    setting = sample_trial(spec, 0)
    scenario = trial_scenario(spec, spec.variants[1], setting)
    nominal = campaign._closed_loop(setting, scenario)
    nominal.configure(scenario)
    loop = campaign._model_loop(setting, scenario, "identified", nominal)
    person, model, file = loop.plant_subject, loop.subject, nominal.subject
    assert person == mismatched_subject(file, scenario.mismatch)  # the plant is the person
    for get in (lambda s: s.segments["thigh"].mass_kg, lambda s: s.muscles["df"].tau_max_Nm):
        assert abs(get(model) - get(person)) < 0.5 * abs(get(file) - get(person))
    # the variants of one trial share one calibration
    assert campaign._model_loop(setting, scenario, "identified", nominal).subject == model
