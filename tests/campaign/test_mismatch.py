"""Campaigns whose plant is another person: [mismatch], [plant] fes_delay_s and [sensing] in a
spec, drawn per trial after the older keys, paired across variants, run on a reused
controller, recorded in trials.csv."""

from __future__ import annotations

import numpy as np
import pytest

from hneuro.campaign import trial as campaign
from hneuro.campaign.runner import run_campaign
from hneuro.campaign.spec import load_campaign, sample_trial, trial_scenario
from hneuro.campaign.table import columns, read_trials, setting_columns
from hneuro.campaign.trial import run_trial
from hneuro.cli import main
from hneuro.io.bundled import campaign_path
from hneuro.io.errors import ConfigError
from hneuro.io.mismatch import MISMATCH_KEYS
from tests.campaign.specs import assert_same_rows, write_spec

DRAWN = """\
[mismatch]
mass_scale = [0.8, 1.2]
T_f_scale = [0.5, 2.0]
[mismatch.muscles.df]
tau_max_scale = [0.5, 1.5]
[plant]
fes_delay_s = [0.0, 0.05]
[sensing]
q_noise_rad = [0.0, 0.002]
dq_noise_rad_s = 0.01
delay_s = [0.0, 0.01]
"""

# What sample_trial drew for the bundled specs before [mismatch] existed: (subject, along_swing,
# below_path_m, radius_m, accel_amplitude_deg_s2, activation_amplitude, frequency_hz, phase_rad)
# — the phase then in radians, now drawn in degrees from the same variate
BEFORE = {
    ("default", 0): ("example", 0.5047286498801027, 0.019009273926518706, 0.03288319225439267,
                     45.819768296728874, 0.007795786300262137, 1.8466528979451513,
                     5.200608776207033),
    ("default", 57): ("example", 0.30146516666198603, 0.019802041857715627, 0.04506549997383803,
                      26.945818913369703, 0.0136180672065063, 1.2208385670549535,
                      4.106547162730094),
    ("subjects", 0): ("fatigue_prone", 0.4193964573656493, 0.016284514811885607,
                      0.03183831884270194, 28.984855404141086, 0.018214013170294866,
                      1.3758021467332069, 0.3464964785996422),
    ("subjects", 57): ("small", 0.6771634275514402, 0.00466166533375735, 0.046118326146539074,
                       6.8426666965556535, 0.018876168616466238, 1.2291781773246646,
                       0.7080662653840958),
}
OLDER_KEYS = ("obstacle.along_swing", "obstacle.below_path_m", "obstacle.radius_m",
              "disturbance.accel_amplitude_deg_s2", "disturbance.activation_amplitude",
              "disturbance.frequency_hz")
PHASE = "disturbance.phase_deg"
MISMATCH = tuple(f"mismatch.{k}" for k in MISMATCH_KEYS)


def _with(path, text: str, before: str = "[variants]"):
    path.write_text(path.read_text().replace(before, text + before))
    return path


def _older(setting) -> tuple:
    return (setting.subject_file.stem, *(setting.values[k] for k in OLDER_KEYS),
            setting.values[PHASE])


@pytest.mark.parametrize("name, index", list(BEFORE))
def test_bundled_specs_draw_what_they_drew_before(name, index):
    s = sample_trial(load_campaign(campaign_path(name)), index)
    *older, phase_rad = BEFORE[(name, index)]
    assert _older(s)[:-1] == tuple(older)  # to the bit
    assert s.values[PHASE] == pytest.approx(np.rad2deg(phase_rad), rel=1e-14, abs=0)
    assert {s.values[k] for k in MISMATCH} == {1.0}
    assert s.values["plant.fes_delay_s"] == s.values["sensing.q_noise_rad"] == 0.0


def test_new_ranges_leave_the_older_draws_alone(tmp_path):
    plain = load_campaign(write_spec(tmp_path / "plain", trials=20))
    drawn = load_campaign(_with(write_spec(tmp_path / "drawn", trials=20), DRAWN))
    for i in range(20):
        a, b = sample_trial(plain, i), sample_trial(drawn, i)
        assert _older(a) == _older(b)
        assert b.values["mismatch.mass_scale"] != 1.0 and b.values["plant.fes_delay_s"] > 0.0
        # the noise seed is the trial's, whatever else the spec draws
        assert a.sensing_seed == b.sensing_seed
    assert len({sample_trial(drawn, i).sensing_seed for i in range(20)}) == 20


def test_ranges_are_drawn_per_trial_reproducibly_and_paired(tmp_path):
    path = _with(write_spec(tmp_path, trials=400), DRAWN)
    spec = load_campaign(path)
    draws = [sample_trial(spec, i) for i in range(400)]
    assert sample_trial(load_campaign(path), 17) == draws[17]  # a fresh read, the same draws
    mass = np.array([d.values["mismatch.mass_scale"] for d in draws])
    tf = np.array([d.values["mismatch.T_f_scale"] for d in draws])
    df = np.array([d.values["mismatch.muscles.df.tau_max_scale"] for d in draws])
    assert mass.min() >= 0.8 and mass.max() <= 1.2 and np.ptp(mass) > 0.35
    assert df.min() >= 0.5 and df.max() <= 1.5
    # log-uniform: halving and doubling are equally likely (uniform would put 1/3 below 1)
    assert 0.44 < np.mean(tf < 1.0) < 0.56
    # factors the spec does not give stay the scenario's (here: 1), and draw nothing
    others = set(MISMATCH) - {"mismatch.mass_scale", "mismatch.T_f_scale",
                              "mismatch.muscles.df.tau_max_scale"}
    assert {d.values[k] for d in draws for k in others} == {1.0}
    delay = np.array([d.values["plant.fes_delay_s"] for d in draws])
    assert delay.min() >= 0.0 and delay.max() <= 0.05 and np.ptp(delay) > 0.04
    assert {d.values["sensing.dq_noise_rad_s"] for d in draws} == {0.01}
    assert all(0.0 <= d.values["sensing.delay_s"] <= 0.01 for d in draws)
    # every variant's row of a trial carries the same draws
    rows = [setting_columns(v, draws[5], 1) for v in spec.variants]
    assert len(rows) == 2
    for col in ("mismatch.mass_scale", "mismatch.muscles.df.tau_max_scale", "plant.fes_delay_s",
                "sensing.q_noise_rad", "sensing.delay_s", "sensing.seed"):
        assert rows[0][col] == rows[1][col] == draws[5].overrides()[col]
    for v in spec.variants:  # and every variant's scenario
        sc = trial_scenario(spec, v, draws[5])
        assert (sc.sensing.q_noise_rad, sc.sensing.seed) == (
            draws[5].values["sensing.q_noise_rad"], draws[5].sensing_seed)
        assert sc.mismatch.flat()["muscles.df.tau_max_scale"] == \
            draws[5].values["mismatch.muscles.df.tau_max_scale"]
        assert sc.fes_delay_s == draws[5].values["plant.fes_delay_s"]


def test_a_scenario_mismatch_is_the_default_and_full_state_a_variant(tmp_path):
    path = write_spec(tmp_path, trials=3, safety=("robust",))
    (tmp_path / "scenario.toml").write_text(
        "[controller]\nhorizon = 10\n[mismatch]\nlength_scale = 1.02\n[plant]\n"
        "fes_delay_s = 0.03\n")
    _with(path, "[mismatch]\nmass_scale = [0.9, 1.1]\n")
    path.write_text(path.read_text().replace(
        '"controller.solver" = ["rti"]', '"controller.solver" = ["rti"]\n'
        '"sensing.full_state" = [false, true]'))
    spec = load_campaign(path)
    s = sample_trial(spec, 1)
    assert s.values["mismatch.length_scale"] == 1.02 and s.values["plant.fes_delay_s"] == 0.03
    assert 0.9 <= s.values["mismatch.mass_scale"] <= 1.1
    assert [v.name for v in spec.variants] == ["robust/fcbf/rti/device",
                                               "robust/fcbf/rti/full-state"]
    assert [setting_columns(v, s, 1)["sensing.full_state"] for v in spec.variants] == \
        [False, True]
    device, full = (trial_scenario(spec, v, s) for v in spec.variants)
    assert (device.sensing.full_state, full.sensing.full_state) == (False, True)
    assert device.mismatch.length_scale == full.mismatch.length_scale == 1.02


@pytest.mark.parametrize("text, key, problem", [
    ("[mismatch]\nmass_scale = [1.2, 0.8]\n", "mismatch.mass_scale", "reversed"),
    ("[mismatch]\ninertia_scale = [0.0, 1.2]\n", "mismatch.inertia_scale", "(0, 10]"),
    ("[mismatch]\nmotor_scale = -0.5\n", "mismatch.motor_scale", "(0, 10]"),
    ("[mismatch.muscles.df]\nT_f_scale = [0.0, 2.0]\n", "mismatch.muscles.df.T_f_scale",
     "(0, 10]"),
    ("[mismatch]\nmass_scal = [0.8, 1.2]\n", "mismatch.mass_scal", "did you mean mass_scale"),
    ("[mismatch.muscles.ta]\ntau_max_scale = 0.8\n", "mismatch.muscles.ta", "unknown key"),
    ("[mismatch.muscles.df]\ntau_max = 0.8\n", "mismatch.muscles.df.tau_max", "unknown key"),
    ("[mismatch]\nlength_scale = [0.3, 1.0]\n", "mismatch.length_scale", "[0.5, 2]"),
    ("[plant]\nfes_delay_s = [0.0, 0.5]\n", "plant.fes_delay_s", "[0, 0.2]"),
    ("[sensing]\nq_noise_rad = [-0.01, 0.01]\n", "sensing.q_noise_rad", "non-negative"),
    ("[sensing]\ndelay_s = \"late\"\n", "sensing.delay_s", "range"),
    ("[sensing]\nseed = 4\n", "sensing.seed", "unknown key"),
])
def test_bad_values_name_file_and_key_and_exit_2(tmp_path, capsys, text, key, problem):
    path = _with(write_spec(tmp_path), text)
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    assert err.value.key == key and problem in err.value.problem
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    msg = capsys.readouterr().err.strip()
    assert "\n" not in msg and str(path) in msg and key in msg and "Traceback" not in msg
    assert not (tmp_path / "out").exists()


def test_full_state_variant_must_be_a_boolean(tmp_path):
    path = write_spec(tmp_path)
    path.write_text(path.read_text().replace('"controller.solver" = ["rti"]',
                                             '"controller.solver" = ["rti"]\nfull_state = [1]'))
    with pytest.raises(ConfigError) as err:  # the old short name, read as the scenario key
        load_campaign(path)
    assert err.value.key == "variants.sensing.full_state"
    assert "true or false" in err.value.problem


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """2 trials × 1 variant, horizon 5, a drawn mismatch, delays and noise."""
    folder = tmp_path_factory.mktemp("tiny")
    path = _with(write_spec(folder, trials=2, safety=("robust",)), DRAWN)
    (folder / "scenario.toml").write_text("[controller]\nhorizon = 5\n")
    return load_campaign(path)


def test_tiny_mismatch_campaign_runs_and_records_the_draws(tiny, tmp_path):
    done = run_campaign(tiny, tmp_path, workers=1, progress=False, log=lambda *_: None)
    assert done.ran == 2 and done.errors == 0
    rows = read_trials(tmp_path / "trials.csv")
    assert tuple(rows[0]) == columns(tiny)
    for r in rows:
        s = sample_trial(tiny, r["trial"])
        assert r["status"] == "ok"
        assert {k: r[k] for k in s.values} == s.values  # every draw, exactly
        assert r["sensing.seed"] == s.sensing_seed and r["sensing.dq_noise_rad_s"] == 0.01
        assert r["mismatch.muscles.df.tau_max_scale"] != 1.0 and r["plant.fes_delay_s"] > 0.0
        assert 0.2 < r["min_mu_estimated_pf"] <= 0.7 and 0.2 < r["min_mu_estimated_df"] <= 0.7
    assert rows[0]["mismatch.mass_scale"] != rows[1]["mismatch.mass_scale"]


def test_the_plant_is_the_drawn_person_and_the_reused_loop_forgets_it(tiny):
    v = tiny.variants[0]
    campaign._LOOPS.clear()
    first = run_trial(tiny, v, 0)
    loop = next(iter(campaign._LOOPS.values()))
    (plant,) = loop.people._systems.values()  # the one person built so far
    s = sample_trial(tiny, 0)
    model, true = loop.subject, plant.subject
    assert loop.plant_system is plant and loop.system is not plant  # the controller kept its own
    assert true.muscles["df"].tau_max_Nm == pytest.approx(
        model.muscles["df"].tau_max_Nm * s.values["mismatch.muscles.df.tau_max_scale"],
        rel=1e-12)
    assert true.segments["thigh"].mass_kg == pytest.approx(
        model.segments["thigh"].mass_kg * s.values["mismatch.mass_scale"], rel=1e-12)
    assert loop.scenario.fes_delay_s == s.values["plant.fes_delay_s"]
    assert loop.sensor.spec.seed == s.sensing_seed
    run_trial(tiny, v, 1)  # another person, delay and noise in between
    again = run_trial(tiny, v, 0)
    assert_same_rows(first, again, rtol=0.0)  # the same solver objects: to the bit
    assert len(loop.people._systems) == 2
