"""[mismatch]: the factors read from a scenario, the plant subject they make, bad values refused."""

from __future__ import annotations

import json
from dataclasses import fields, replace

import pytest

from hneuro.cli import main
from hneuro.io.errors import ConfigError
from hneuro.io.mismatch import (
    MISMATCH_KEYS,
    MUSCLE_FACTORS,
    NO_MISMATCH,
    Mismatch,
    MuscleMismatch,
    mismatched_subject,
)
from hneuro.io.names import FES_MUSCLES, SEGMENTS
from hneuro.io.runfolder import RunSummary
from hneuro.io.scenario import load_scenario
from hneuro.io.subject import MuscleParams

# The probe: thigh and shank ~15 % heavier, ankle muscles 30 % weaker, df fatiguing
# twice as fast; plus one factor of every other kind, each a different number, so that a factor
# applied to the wrong quantity shows.
PROBE_TOML = """
[mismatch]
mass_scale = 1.15
inertia_scale = 1.3
length_scale = 1.1
tau_max_scale = 0.9
T_f_scale = 0.8
T_r_scale = 1.25
T_act_scale = 1.5
passive_scale = 0.7
motor_scale = 0.6

[mismatch.muscles.pf]
tau_max_scale = 0.7

[mismatch.muscles.df]
tau_max_scale = 0.7
T_f_scale = 0.5
"""


@pytest.fixture()
def probe(tmp_path) -> Mismatch:
    path = tmp_path / "probe.toml"
    path.write_text(PROBE_TOML)
    return load_scenario(path).mismatch


def test_the_table_arrives_and_per_muscle_factors_multiply(probe):
    assert (probe.mass_scale, probe.length_scale, probe.motor_scale) == (1.15, 1.1, 0.6)
    assert probe.muscles["df"] == MuscleMismatch(tau_max_scale=0.7, T_f_scale=0.5)
    assert probe.muscles["kf"] == MuscleMismatch()
    assert probe.factor("df", "tau_max_scale") == pytest.approx(0.9 * 0.7)
    assert probe.factor("df", "T_f_scale") == pytest.approx(0.8 * 0.5)
    assert probe.factor("ke", "T_f_scale") == 0.8
    assert not probe.is_identity and NO_MISMATCH.is_identity
    assert load_scenario(None).mismatch == NO_MISMATCH


def test_flat_keys_are_every_factor_in_schema_order(probe):
    flat = probe.flat()
    assert tuple(flat) == MISMATCH_KEYS and len(MISMATCH_KEYS) == 9 + 4 * len(FES_MUSCLES)
    assert flat["mass_scale"] == 1.15 and flat["muscles.df.T_f_scale"] == 0.5
    assert flat["muscles.kf.tau_max_scale"] == 1.0  # ones recorded too: a fixed set of keys
    assert MUSCLE_FACTORS == tuple(f.name for f in fields(MuscleMismatch))


def test_mismatched_subject_scales_exactly_what_it_should(example_subject, probe):
    s = example_subject
    p = mismatched_subject(s, probe)
    assert p.name == "example_plant" and mismatched_subject(s, probe, "bob").name == "bob"
    for seg in SEGMENTS:  # body segments: mass, length, inertia factor
        a, b = s.segments[seg], p.segments[seg]
        assert b.mass_kg == pytest.approx(1.15 * a.mass_kg)
        assert b.length_m == pytest.approx(1.1 * a.length_m)
        assert b.inertia_scale == pytest.approx(1.3 * a.inertia_scale)
    assert p.height_m == pytest.approx(1.1 * s.height_m)  # ankle height, hence the toe
    scaled = {"tau_max_Nm": "tau_max_scale", "T_f_s": "T_f_scale", "T_r_s": "T_r_scale",
              "T_act_s": "T_act_scale"}
    for g in FES_MUSCLES:
        for f in fields(MuscleParams):
            want = getattr(s.muscles[g], f.name)
            if f.name in scaled:
                want *= probe.factor(g, scaled[f.name])
            assert getattr(p.muscles[g], f.name) == pytest.approx(want, rel=1e-15), (g, f.name)
    assert p.muscles["df"].tau_max_Nm == pytest.approx(0.63 * s.muscles["df"].tau_max_Nm)
    assert p.muscles["df"].T_f_s == pytest.approx(0.4 * s.muscles["df"].T_f_s)
    # the device is known: exoskeleton masses and the motor time constant stay; torques scale
    e, f = s.exoskeleton, p.exoskeleton
    assert (f.thigh_mass_kg, f.shank_mass_kg, f.foot_mass_kg, f.motor_T_act_s) == \
        (e.thigh_mass_kg, e.shank_mass_kg, e.foot_mass_kg, e.motor_T_act_s)
    assert (f.hip_motor_Nm, f.knee_motor_Nm) == pytest.approx((0.6 * e.hip_motor_Nm,
                                                               0.6 * e.knee_motor_Nm))
    assert p.passive == replace(s.passive, scale=0.7)  # damping fields untouched: F × 0.7
    assert p.model is None and p.file == s.file
    assert s.segments["thigh"].inertia_scale == 1.0 and s.name == "example"  # s unchanged


def test_an_all_ones_mismatch_is_the_subject_itself(example_subject):
    assert mismatched_subject(example_subject, Mismatch()) is example_subject
    twin = mismatched_subject(example_subject, Mismatch(), name="twin")
    assert twin == replace(example_subject, name="twin")


def test_a_model_subject_carries_the_body_factors_to_its_urdf(example_subject):
    from hneuro.io.bundled import example_robot_data_urdf
    from hneuro.io.subject import UrdfSource

    model = replace(example_subject, segments={}, model=UrdfSource(
        example_robot_data_urdf(), ("a", "b", "c"), "foot"))
    p = mismatched_subject(model, Mismatch(mass_scale=1.2, length_scale=1.1, inertia_scale=0.9))
    assert (p.model.mass_scale, p.model.length_scale, p.model.inertia_scale) == (1.2, 1.1, 0.9)
    assert p.segments == {} and p.model.urdf == model.model.urdf


def test_the_summary_records_plant_and_factors_and_reads_old_folders(probe):
    from tests.io.test_runfolder import OLD_SUMMARY_JSON

    old = RunSummary.from_json(OLD_SUMMARY_JSON)  # written before the plant could differ
    assert old.plant_subject is None and old.mismatch is None
    new = replace(old, plant_subject="example_plant", mismatch=probe.flat())
    data = json.loads(new.to_json())
    assert data["plant_subject"] == "example_plant"
    assert data["mismatch"]["muscles.df.T_f_scale"] == 0.5
    assert RunSummary.from_json(new.to_json()) == new
    del data["mismatch"]["mass_scale"]
    with pytest.raises(ConfigError) as err:
        RunSummary.from_dict(data)
    assert err.value.key == "mismatch" and "mass_scale" in err.value.problem


@pytest.mark.parametrize("table, line, key, words", [
    ("mismatch", "mass_scale = 0.0", "mismatch.mass_scale", "lie in (0, 10]"),
    ("mismatch", "T_f_scale = -0.5", "mismatch.T_f_scale", "lie in (0, 10]"),
    ("mismatch", "motor_scale = nan", "mismatch.motor_scale", "finite"),
    ("mismatch", "tau_max_scale = 11.0", "mismatch.tau_max_scale", "lie in (0, 10]"),
    ("mismatch", "length_scale = 3.0", "mismatch.length_scale", "lie in [0.5, 2]"),
    ("mismatch", 'passive_scale = "half"', "mismatch.passive_scale", "must be a number"),
    ("mismatch", "mass_scal = 1.1", "mismatch.mass_scal", "unknown key (did you mean mass_scale"),
    ("mismatch.muscles.xf", "T_f_scale = 0.5", "mismatch.muscles.xf", "unknown key"),
    ("mismatch.muscles.df", "T_f_scale = 0.0", "mismatch.muscles.df.T_f_scale", "(0, 10]"),
    ("mismatch.muscles.df", "c2_scale = 1.1", "mismatch.muscles.df.c2_scale", "unknown key"),
])
def test_bad_mismatch_is_one_line_naming_file_and_key(tmp_path, capsys, table, line, key,
                                                      words):
    path = tmp_path / "bad.toml"
    path.write_text(f"[{table}]\n{line}\n")
    code = main(["run", "example", "--scenario", str(path), "--solver", "rti",
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err and f"{key}:" in err and words in err, err
    assert not (tmp_path / "out").exists()  # refused before anything ran


def test_a_bad_plant_subject_is_one_line(tmp_path, capsys):
    code = main(["run", "example", "--plant-subject", str(tmp_path / "nobody.toml"),
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "nobody.toml" in err and err.count("\n") == 1



def test_split_hands_each_factor_to_one_side_and_the_product_is_the_whole(example_subject):
    m = Mismatch(mass_scale=1.1, length_scale=0.97, tau_max_scale=0.9,
                 muscles={**Mismatch().muscles, "df": MuscleMismatch(tau_max_scale=0.6,
                                                                      T_f_scale=2.0)})
    known, rest = m.split(["length_scale", "muscles.df.tau_max_scale"])
    assert known.length_scale == 0.97 and known.muscles["df"].tau_max_scale == 0.6
    assert known.mass_scale == 1.0 and known.muscles["df"].T_f_scale == 1.0
    assert rest.length_scale == 1.0 and rest.muscles["df"].tau_max_scale == 1.0
    assert rest.mass_scale == 1.1 and rest.tau_max_scale == 0.9
    assert rest.muscles["df"].T_f_scale == 2.0
    a, b = known.flat(), rest.flat()
    assert all(a[k] * b[k] == v for k, v in m.flat().items())
    # the model that knows part, times the rest, is the plant
    two = mismatched_subject(mismatched_subject(example_subject, known, name="k"), rest)
    one = mismatched_subject(example_subject, m)
    assert two.muscles["df"].tau_max_Nm == pytest.approx(one.muscles["df"].tau_max_Nm)
    assert two.segments["shank"].length_m == pytest.approx(one.segments["shank"].length_m)
    assert two.segments["thigh"].mass_kg == pytest.approx(one.segments["thigh"].mass_kg)
    with pytest.raises(ValueError, match="no mismatch factor"):
        m.split(["lenght_scale"])
