"""override(): the one way to vary a setting — every key, value and cross-key rule checked as a
file's, the error naming the key (and where it came from)."""

from __future__ import annotations

import numpy as np
import pytest

from hneuro.io.errors import ConfigError
from hneuro.io.scenario import Scenario, load_scenario, override, setting_of


@pytest.mark.parametrize("settings, key, problem", [
    # a bad value
    ({"controller.gamma_obstacle": -1}, "controller.gamma_obstacle", "must be positive, got -1"),
    ({"controller.horizon": 1.5}, "controller.horizon", "integer"),
    ({"controller.solver": "acados"}, "controller.solver", "one of ipopt, rti"),
    ({"sensing.full_state": 1}, "sensing.full_state", "true or false"),
    ({"disturbance.scale": -2.0}, "disturbance.scale", "non-negative"),
    # not a key
    ({"controller.gama_obstacle": 30.0}, "controller.gama_obstacle", "not a scenario key"),
    ({"gamma_obstacle": 30.0}, "gamma_obstacle", "not a scenario key"),
    ({"fatigue.mu0.<ankle_muscle>": 0.6}, "fatigue.mu0.<ankle_muscle>", "not a scenario key"),
    ({"controller.rti_corrections": 1}, "controller.rti_corrections", "removed"),
    # a cross-key rule broken
    ({"controller.safety": "discrete", "controller.enforce": "nodes"}, "controller.safety",
     "substeps = 1"),
    ({"fatigue.mu0.df": 0.75}, "fatigue.mu0.df", "above the initial fatigue state"),
    ({"swing.time_limit_s": 0.5}, "swing.time_limit_s", "at least duration_s = 0.7"),
    ({"disturbance.accel_fraction": 0.15}, "disturbance.accel_fraction",
     "not both"),
])
def test_a_bad_override_is_a_config_error_naming_the_key(tmp_path, settings, key, problem):
    base = Scenario()
    if key == "disturbance.accel_fraction":  # the file gives the amplitude already
        path = tmp_path / "s.toml"
        path.write_text("[disturbance]\naccel_amplitude_deg_s2 = 30.0\n")
        base = load_scenario(path)
    with pytest.raises(ConfigError) as err:
        override(base, settings)
    assert err.value.key == key and problem in err.value.problem
    # reported where the setting came from, under the name it was given by
    with pytest.raises(ConfigError) as err:
        override(base, settings, source="command line", key_prefix="--set ")
    assert err.value.key == f"--set {key}" and problem in err.value.problem
    assert str(err.value).startswith(f"command line: --set {key}: ")


def test_a_bad_override_of_a_file_names_the_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[controller]\nhorizon = 7\n")
    with pytest.raises(ConfigError) as err:
        override(load_scenario(path), {"controller.gamma_obstacle": 0.0})
    assert err.value.file == str(path) and err.value.key == "controller.gamma_obstacle"


def test_an_override_starts_from_the_file_and_leaves_it_alone(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[controller]\nhorizon = 7\n[obstacle]\nradius_m = 0.05\n")
    sc = load_scenario(path)
    o = override(sc, {"controller.gamma_obstacle": 30.0, "disturbance.phase_deg": 90,
                      "disturbance.scale": 2, "controller.substeps": np.int64(2),
                      "obstacle.center_m": (0.1, -0.8)})
    assert o.controller.horizon == 7 and o.obstacle.radius_m == 0.05 and o.file == path
    assert o.controller.gamma_obstacle == 30.0 and o.controller.substeps == 2
    assert o.disturbance.phase_rad == float(np.deg2rad(90.0))  # in the key's unit: degrees
    assert o.disturbance.scale == 2.0 and o.obstacle.center_m == (0.1, -0.8)
    assert sc.controller.gamma_obstacle == 30.0 and sc.source == {  # the default's γ₁
        "controller": {"horizon": 7}, "obstacle": {"radius_m": 0.05}}
    assert setting_of(o, "controller.gamma_obstacle") == 30.0
    assert setting_of(o, "controller.horizon") == 7
    assert setting_of(o, "controller.q_e") == setting_of(Scenario(), "controller.q_e") \
        == Scenario().controller.q_e
    assert override(o, {}) == o and override(sc, {"controller.horizon": 7}) == sc


def test_a_scenario_changed_by_dataclasses_replace_is_refused():
    """Its TOML (where override starts) no longer says what it holds: the change would vanish."""
    from dataclasses import replace

    from hneuro.io.scenario import ObstacleSpec, Scenario, override

    moved = replace(Scenario(), obstacle=ObstacleSpec(radius_m=0.05))
    with pytest.raises(ValueError, match="changed outside override"):
        override(moved, {"controller.gamma_obstacle": 30.0})
    kept = override(override(Scenario(), {"obstacle.radius_m": 0.05}),
                    {"controller.gamma_obstacle": 30.0})
    assert kept.obstacle.radius_m == 0.05 and kept.controller.gamma_obstacle == 30.0
