"""The plant as a person of its own: equal to the model it is today's run; else its own leg,
muscles and toe, while nothing unsafe leaves the controller. RTI, N = 5, uncompiled: fast."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import hneuro
from hneuro.cli import main
from hneuro.io.names import ACTUATORS
from hneuro.io.runfolder import WALL_CLOCK_COLUMNS
from hneuro.io.scenario import load_scenario, override
from hneuro.model.layout import Q
from hneuro.sim.closedloop import ClosedLoop

SC = override(load_scenario("paper"), {"controller.horizon": 5, "controller.solver": "rti"})
TIMING = WALL_CLOCK_COLUMNS


def _loop(subject, scenario=SC, **kw) -> ClosedLoop:
    return ClosedLoop(subject, scenario, compiled=False, **kw)


@pytest.fixture(scope="module")
def today(example_subject):
    return _loop(example_subject).run(progress=False)


@pytest.fixture(scope="module")
def longer_plant(example_subject):
    """A plant whose body segments are 10 % longer than the controller believes."""
    loop = _loop(example_subject, override(SC, {"mismatch.length_scale": 1.1}))
    return loop, loop.run(progress=False)


def _assert_same_run(a, b, tol=1e-9):
    assert a.summary["n_steps"] == b.summary["n_steps"]
    for name, col in a.columns.items():
        if name not in TIMING:
            np.testing.assert_allclose(b[name], col, rtol=0, atol=tol, err_msg=name)
    np.testing.assert_allclose(b.samples_toe, a.samples_toe, rtol=0, atol=tol)
    for key in ("min_clearance_m", "omega_inf", "final_error_m"):
        assert b.summary[key] == pytest.approx(a.summary[key], abs=tol), key


def test_a_plant_equal_to_the_subject_is_todays_run(example_subject, today, tmp_path):
    same = _loop(example_subject, plant_subject=example_subject)
    assert same.plant_system is same.system  # nothing rebuilt
    ones = _loop(example_subject, override(SC, {"mismatch.mass_scale": 1.0,
                                                "mismatch.muscles.df.T_f_scale": 1.0}))
    assert ones.plant_subject is example_subject
    for loop in (same, ones):
        r = loop.run(progress=False)
        _assert_same_run(today, r)
        assert r.summary["plant_subject"] == "example"
        assert set(r.summary["mismatch"].values()) == {1.0}
    assert today.plant_urdf == today.urdf


def test_a_twin_plant_on_its_own_model_gives_the_same_run(example_subject, today):
    """The real path: an equal person under another name gets its own Neuroprosthesis, Leg
    and Pinocchio model, built once and reused by every run."""
    loop = _loop(example_subject, plant_subject=replace(example_subject, name="twin"))
    assert loop.plant_system is not loop.system
    assert loop.plant_system.leg.model is not loop.system.leg.model
    built = loop.plant_system
    for _ in range(2):
        r = loop.run(progress=False)
        _assert_same_run(today, r)
        assert r.summary["plant_subject"] == "twin" and loop.plant_system is built


def test_the_true_toe_is_the_plants_kinematics(longer_plant, today, tmp_path):
    loop, r = longer_plant
    plant_leg, model_leg = loop.plant_system.leg, loop.system.leg
    q = np.column_stack([r[f"q_{j}"] for j in ("hip", "knee", "ankle")])
    toe = np.column_stack([r["x_toe"], r["z_toe"]])
    true = np.array([plant_leg.fk(x) for x in q])
    believed = np.array([model_leg.fk(x) for x in q])
    np.testing.assert_allclose(toe, true, rtol=0, atol=1e-12)
    np.testing.assert_allclose(true, 1.1 * believed, rtol=1e-12)  # the same q, another leg
    assert np.min(np.linalg.norm(true - believed, axis=1)) > 0.05  # ~ a tenth of the leg
    assert np.allclose(r.samples_toe[0], plant_leg.fk(loop.initial_state()[Q]), atol=1e-12)
    zc, R = loop.obstacle.center_array, loop.obstacle.radius
    clearance = np.linalg.norm(r.samples_toe - zc, axis=1) - R
    assert r.summary["min_clearance_m"] == pytest.approx(clearance.min(), abs=1e-15)
    # ω holds the kinematic model error now (it was the disturbance over one step)
    assert r.summary["omega_parts_inf"]["epsilon"] > 0.05
    assert today.summary["omega_parts_inf"]["epsilon"] < 0.005
    s = r.summary
    assert s["plant_subject"] == "example_plant" and s["mismatch"]["length_scale"] == 1.1
    out = r.save(tmp_path / "run")
    assert (out / "plant.urdf").read_text() == plant_leg.urdf != model_leg.urdf
    assert (out / "leg.urdf").read_text() == model_leg.urdf
    assert json.loads((out / "summary.json").read_text())["mismatch"]["mass_scale"] == 1.0


def test_nothing_unsafe_leaves_the_controller_with_a_strong_mismatch(example_subject):
    strong = {"mass_scale": 1.5, "inertia_scale": 1.5, "length_scale": 0.9,
              "tau_max_scale": 0.5, "T_f_scale": 0.2, "T_act_scale": 2.0, "passive_scale": 2.0,
              "motor_scale": 0.6}
    loop = _loop(example_subject, override(SC, {f"mismatch.{k}": v for k, v in strong.items()}))
    r = loop.run(progress=False)
    U = np.column_stack([r[f"u_{n}"] for n in ACTUATORS])[:-1]
    assert len(U) >= 10 and np.all(np.isfinite(U))
    sys = loop.system
    assert np.all(U >= sys.u_min) and np.all(U <= sys.u_max)
    assert r.summary["u_within_bounds"] and r.summary["status"] == "ok"
    assert loop.plant_system.subject.muscles["df"].tau_max_Nm == pytest.approx(
        0.5 * example_subject.muscles["df"].tau_max_Nm)


def test_a_plant_subject_and_a_mismatch_compose(example_subject, small_subject):
    loop = _loop(example_subject, override(SC, {"mismatch.mass_scale": 1.15}),
                 plant_subject=small_subject)
    p = loop.plant_subject
    assert p.name == "small_plant"
    assert p.segments["thigh"].mass_kg == pytest.approx(1.15 * small_subject.segments["thigh"]
                                                        .mass_kg)
    assert p.segments["thigh"].length_m == small_subject.segments["thigh"].length_m == 0.41
    assert loop.subject is example_subject and loop.system.subject is example_subject


def test_cli_and_api_take_a_plant_subject(tmp_path, capsys, example_subject, small_subject):
    scen = tmp_path / "s.toml"
    scen.write_text("[controller]\nhorizon = 5\n[disturbance]\nenabled = false\n")
    code = main(["run", "example", "--plant-subject", "small", "--scenario", str(scen),
                 "--solver", "rti", "--out", str(tmp_path / "out")])
    assert code == 0
    assert "Swing of example, simulated on small's leg" in capsys.readouterr().out
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["subject"] == "example" and s["plant_subject"] == "small"
    assert (tmp_path / "out" / "plant.urdf").read_text() != \
        (tmp_path / "out" / "leg.urdf").read_text()
    r = hneuro.run(example_subject, override(load_scenario(scen), {"controller.solver": "rti"}),
                   plant_subject=small_subject, progress=False)
    assert r.summary["plant_subject"] == "small"  # the same swing as the command line's
    assert r.summary["min_clearance_m"] == pytest.approx(s["min_clearance_m"], abs=1e-6)


def test_length_uncertainty_keeps_a_longer_legs_toe_out(example_subject):
    """A plant 3 % longer than its model puts the toe ~27 mm from where the model computes it:
    on the model's toe the OCP keeps its barrier and the true toe enters the disc (measured
    −26.8 mm); with ``[controller] length_uncertainty = 0.03`` the disc grows by ε‖z‖ per
    state and the true toe clears (+1.0 mm)."""
    from hneuro.control.controller import path_point

    clearances = {}
    for eps in (0.0, 0.03):
        sc = override(SC, {"controller.length_uncertainty": eps, "mismatch.length_scale": 1.03,
                           "disturbance.enabled": False, "obstacle.along_swing": 0.55,
                           "obstacle.below_path_m": 0.0, "obstacle.radius_m": 0.04})
        loop = _loop(example_subject, sc)
        np.testing.assert_array_equal(loop.obstacle.center_array,
                                      path_point(loop.reference, 0.55, 0.0))
        s = loop.run(progress=False).summary
        assert s["length_uncertainty"] == eps
        clearances[eps] = s["min_clearance_m"]
    assert clearances[0.0] < -0.02
    assert clearances[0.03] > 0.0
