"""Scenario files: defaults, overrides and every bad input with file, key and problem."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from hneuro.cli import main
from hneuro.io.bundled import subject_path
from hneuro.io.errors import ConfigError
from hneuro.io.scenario import load_scenario


def test_obstacle_only_file_keeps_the_defaults(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[obstacle]\ncenter_m = [0.1, -0.9]\nradius_m = 0.03\n")
    sc = load_scenario(path)
    assert sc.obstacle.center_m == (0.1, -0.9) and sc.obstacle.radius_m == 0.03
    # the device loop's γ₁ (30) and the paper's γ₂,₃
    assert sc.controller.gamma_obstacle == 30.0 and sc.controller.gamma_fatigue == 1500.0
    assert sc.fatigue.mu0 == {"pf": 0.698, "df": 0.698}
    assert sc.fatigue.mu_initial["pf"] == 0.7 and sc.fatigue.mu_initial["df"] == 0.7
    assert sc.disturbance.enabled and sc.disturbance.frequency_hz == 2.0
    assert abs(np.rad2deg(sc.disturbance.accel_amplitude_rad_s2) - 48.3) < 1e-12
    assert sc.disturbance.activation_amplitude == 0.025


def test_overrides(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[controller]\nhorizon = 12\ngamma_obstacle = 300\n"
                    "[disturbance]\nenabled = false\n[swing]\nduration_s = 0.8\n")
    sc = load_scenario(path)
    assert sc.controller.horizon == 12 and sc.controller.gamma_obstacle == 300.0
    assert not sc.disturbance.enabled and sc.swing.duration_s == 0.8
    assert abs(sc.time_limit - 1.3) < 1e-12


BAD = [
    ("[obstacle]\ncenter_m = [0.1]\n", "obstacle.center_m", "list of 2"),
    ("[obstacle]\nradius_m = -0.02\n", "obstacle.radius_m", "positive"),
    ("[obstacle]\nradius_m = nan\n", "obstacle.radius_m", "finite"),
    ("[controller]\nhorizon = 1.5\n", "controller.horizon", "integer"),
    ("[controller]\nhessian = 'bfgs'\n", "controller.hessian", "one of"),
    ("[controller]\ngama_obstacle = 3\n", "controller.gama_obstacle", "unknown key"),
    ("[fatigue.mu0]\npf = 0.75\n", "fatigue.mu0.pf", "above the initial"),
    ("[fatigue.mu_initial]\ndf = 1.2\n", "fatigue.mu_initial.df", "[0, 1]"),
    ("[swing]\nkeyframes_deg = [[0, 1, 2]]\n", "swing.keyframes_deg", "rows"),
    ("[disturbance]\nenabled = 'yes'\n", "disturbance.enabled", "true or false"),
    ("[plant]\ndt_int_s = 0.01\n", "plant.dt_int_s", "[1e-05, 0.001]"),
    ("[obstacle\n", None, "TOML syntax error"),
]


@pytest.mark.parametrize("text,key,problem", BAD)
def test_bad_scenario_files(tmp_path, text, key, problem):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert str(path) in msg and problem in msg
    if key:
        assert key in msg


def test_cli_run_with_bad_scenario_exits_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text("[controller]\nhorizon = 0\n")
    code = main(["run", str(subject_path("example")), "--scenario", str(path), "--out",
                 str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "controller.horizon" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_infeasible_swing_is_reported(tmp_path, capsys):
    path = tmp_path / "fast.toml"
    path.write_text("[swing]\nduration_s = 0.45\n")
    code = main(["run", str(subject_path("example")), "--scenario", str(path), "--out",
                 str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "swing.duration_s" in err and "N·m at the hip" in err


def _notes(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "hneuro.io"]


@pytest.mark.parametrize("old, new", [
    ("path_fraction = 0.3", "along_swing = 0.3"),
    ("radius_m = 0.03\ndepth_fraction = 0.5", "radius_m = 0.03\nbelow_path_m = 0.015"),
    ("depth_fraction = -0.25", "below_path_m = -0.01"),  # 0.04 R: above the path
])
def test_old_obstacle_spellings_give_one_notice_and_the_same_obstacle(tmp_path, caplog, old, new):
    old_file, new_file = tmp_path / "old.toml", tmp_path / "new.toml"
    old_file.write_text(f"[obstacle]\n{old}\n")
    new_file.write_text(f"[obstacle]\n{new}\n")
    with caplog.at_level(logging.WARNING, logger="hneuro.io"):
        from_old = load_scenario(old_file)
    notes = _notes(caplog)
    old_key = "obstacle." + old.split("\n")[-1].split(" = ")[0]
    new_key = "obstacle." + new.split("\n")[-1].split(" = ")[0]
    assert len(notes) == 1 and "\n" not in notes[0]
    assert str(old_file) in notes[0] and old_key in notes[0] and new_key in notes[0]
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="hneuro.io"):
        from_new = load_scenario(new_file)
    assert not _notes(caplog)
    assert from_old.obstacle == from_new.obstacle  # floats compared exactly


def test_old_and_new_spelling_together_is_an_error(tmp_path, capsys):
    path = tmp_path / "both.toml"
    path.write_text("[obstacle]\nalong_swing = 0.4\npath_fraction = 0.4\n")
    code = main(["run", str(subject_path("example")), "--scenario", str(path), "--out",
                 str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert str(path) in err and "obstacle.path_fraction" in err and "also given" in err


class _Path:
    """A stand-in for the desired swing: place_obstacle reads only duration and sample()."""

    duration = 0.7

    def sample(self, times):
        t = float(times[0])

        class S:
            z = np.array([[0.3 * t + 0.1, -0.9 + 0.2 * t * t]])
        return S()


def test_default_obstacle_centre_is_bit_identical_to_the_old_fractions():
    from hneuro.control.controller import place_obstacle

    sc = load_scenario(None)
    shape = place_obstacle(sc, _Path())
    center, radius = shape.center_array, shape.radius
    ref = _Path()
    # the old rule: path_fraction = 0.5 of the swing, depth_fraction = 0.5 radii below the path
    old = ref.sample([0.5 * ref.duration]).z[0] - np.array([0.0, 0.5 * 0.04])
    assert radius == 0.04 and sc.obstacle.below_path_m == 0.02
    assert np.array_equal(center, old)  # to the bit, not approximately


def test_both_readings_of_the_disturbance_amplitude_is_an_error(tmp_path, capsys):
    path = tmp_path / "both.toml"
    path.write_text("[disturbance]\naccel_fraction = 0.15\naccel_amplitude_deg_s2 = 48.3\n")
    with pytest.raises(ConfigError, match="not both") as err:
        load_scenario(path)
    assert err.value.key == "disturbance.accel_fraction" and err.value.file == str(path)
    path.write_text("[disturbance]\naccel_fraction = 0.15\n[sensing]\ndelay_s = 0.01\n"
                    "q_noise_rad = 0.002\n[plant]\nfes_delay_s = 0.05\n")
    sc = load_scenario(path)
    assert sc.disturbance.accel_fraction == 0.15 and sc.sensing.delay_s == 0.01
    assert sc.sensing.q_noise_rad == 0.002 and sc.fes_delay_s == 0.05
    assert not sc.sensing.full_state  # the realistic loop is the default
