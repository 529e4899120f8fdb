"""Walking sessions: the carried-over state, risen landings, per-step obstacles, the folder."""

from __future__ import annotations

import numpy as np
import pytest

from hneuro.cli import main
from hneuro.io.names import ACTUATORS, FES_MUSCLES
from hneuro.io.runfolder import read_run
from hneuro.io.scenario import load_scenario, override
from hneuro.io.session import Rise, Session, SessionObstacle
from hneuro.io.sessionfolder import read_session
from hneuro.model.layout import FES_INDEX
from hneuro.model.rest import rest_activation, rest_fatigue
from hneuro.sim.walk import Walk

RISE = 0.03
ELLIPSE = SessionObstacle(steps=(3,), shape="ellipse", along_swing=0.5, below_path_m=0.01,
                          semi_axes_m=(0.06, 0.025), angle_rad=0.2)
DISC = SessionObstacle(steps=(1,), shape="disc", along_swing=0.5, below_path_m=0.02,
                       semi_axes_m=(0.04, 0.04))
RTI = override(load_scenario("paper"), {"controller.solver": "rti"})


@pytest.fixture(scope="module")
def walked(example_subject, tmp_path_factory):
    """Three swings, a rise from step 2, a disc on 1, nothing on 2, an ellipse on 3; once
    without and once with stance stimulation."""
    out = {}
    for name, stance in (("plain", 0.0), ("stance", 0.3)):
        session = Session(steps=3, rest_s=0.6,
                          stance_activation={"kf": 0.0, "ke": 0.1, "pf": stance, "df": stance},
                          obstacles=(DISC, ELLIPSE), rises=(Rise(2, RISE),))
        w = Walk(example_subject, RTI, session)
        result = w.run(progress=False)
        folder = result.save(tmp_path_factory.mktemp(name))
        out[name] = (w, result, folder)
    return out


@pytest.mark.parametrize("name", ["plain", "stance"])
def test_each_swing_starts_from_the_closed_form_rest_after_the_last(walked, name):
    w, result, _ = walked[name]
    plant = w.loop.plant_system
    u = np.zeros(len(ACTUATORS))
    u[FES_INDEX] = [w.session.stance_activation[m] for m in FES_MUSCLES]
    for before, after in zip(result.runs, result.runs[1:], strict=False):
        a_end, mu_end = (np.array([before.columns[f"{p}_{n}"][-1] for n in names])
                         for p, names in (("a", ACTUATORS), ("mu", FES_MUSCLES)))
        a_next = np.array([after.columns[f"a_{n}"][0] for n in ACTUATORS])
        mu_next = np.array([after.columns[f"mu_{m}"][0] for m in FES_MUSCLES])
        np.testing.assert_allclose(a_next, rest_activation(a_end, u, 0.6, plant.T_act),
                                   atol=1e-12, rtol=0)
        fat = plant.fatigue
        np.testing.assert_allclose(
            mu_next, rest_fatigue(mu_end, a_end[FES_INDEX], u[FES_INDEX], 0.6,
                                  plant.T_act[FES_INDEX], fat.T_f, fat.T_r, fat.mu_min),
            atol=1e-12, rtol=0)
        assert np.all(mu_next != mu_end)  # the rest did something
    # stance stimulation tires where rest recovers: μ_pf after a rest is lower with it
    plain, stance = walked["plain"][1].runs, walked["stance"][1].runs
    if name == "stance":
        assert stance[1].columns["mu_pf"][0] < plain[1].columns["mu_pf"][0]


def test_a_risen_step_lands_rise_m_higher(walked, example_subject):
    w, result, _ = walked["plain"]
    level = np.array(result.runs[0].summary["landing_point_m"])
    from hneuro.sim.closedloop import ClosedLoop

    alone = ClosedLoop(example_subject, RTI).reference.landing_point
    np.testing.assert_allclose(level, alone, atol=1e-12)  # step 1 lands as a swing alone
    for run in result.runs[1:]:
        np.testing.assert_allclose(run.summary["landing_point_m"], level + [0.0, RISE],
                                   atol=1e-9)
        assert run.summary["reached_target"]
        toe_end = np.array([run.columns["x_toe"][-1], run.columns["z_toe"][-1]])
        assert np.linalg.norm(toe_end - level - [0.0, RISE]) <= 0.01  # the stopping rule
    assert result.runs[0].summary["reached_target"]


def test_each_step_has_its_own_obstacle(walked):
    _, result, folder = walked["plain"]
    s1, s2, s3 = (r.summary for r in result.runs)
    assert s1["obstacle"]["radius_m"] == 0.04 and "semi_axes_m" not in s1["obstacle"]
    assert s2["obstacle"] is None and s2["min_clearance_m"] is None
    assert "theorem1" not in s2["theorems"] and not s2["collided"]
    assert s3["obstacle"]["semi_axes_m"] == [0.06, 0.025]
    assert s3["obstacle"]["angle_rad"] == 0.2
    assert s3["min_clearance_m"] > 0 and not s3["collided"]
    session = read_session(folder)
    assert np.isnan(session.steps["min_clearance_m"][1])
    assert session.steps["min_clearance_m"][2] == pytest.approx(s3["min_clearance_m"])
    assert read_run(session.step_dirs[2]).summary["obstacle"]["semi_axes_m"] == [0.06, 0.025]


def test_the_session_folder_adds_up(walked):
    _, result, folder = walked["plain"]
    session = read_session(folder)
    summary, steps = session.summary, session.steps
    assert summary["steps_walked"] == 3 and list(steps["step"]) == [1, 2, 3]
    assert summary["collisions"] == int(steps["collided"].sum()) == 0
    for k, run in enumerate(result.runs):
        assert steps["mu_df_end"][k] == pytest.approx(run.columns["mu_df"][-1], abs=1e-9)
        assert steps["peak_knee_flexion_deg"][k] == pytest.approx(
            np.rad2deg(run.columns["q_knee"].max()), abs=1e-6)
    np.testing.assert_allclose(steps["start_time_s"][1:],
                               np.cumsum(steps["duration_s"][:-1] + 0.6), atol=1e-9)
    assert summary["min_mu"]["df"] == pytest.approx(steps["min_mu_df"].min(), abs=1e-9)


def test_hneuro_walk_writes_a_session_folder(tmp_path, capsys):
    session = tmp_path / "s.toml"
    session.write_text("[walk]\nsteps = 5\nrest_s = 0.3\n[[walk.obstacles]]\nsteps = [2]\n")
    out = tmp_path / "walk"
    assert main(["walk", "example", "--session", str(session), "--steps", "2",
                 "--no-disturbance", "--out", str(out)]) == 0
    assert "Swings: 2 of 2 walked" in capsys.readouterr().out
    folder = read_session(out)
    assert len(folder.steps["step"]) == 2 and all(d.is_dir() for d in folder.step_dirs)
    assert np.isnan(folder.steps["min_clearance_m"][0])
    assert not np.isnan(folder.steps["min_clearance_m"][1])


def test_an_infeasible_rise_is_bad_input_naming_the_step(tmp_path, capsys):
    session = tmp_path / "s.toml"
    session.write_text("[walk]\nsteps = 3\n[[walk.rises]]\nfrom_step = 2\nrise_m = 0.3\n")
    assert main(["walk", "example", "--session", str(session), "--out",
                 str(tmp_path / "w")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "walk.rises[1].rise_m" in err[0] and "step 2" in err[0]
    assert not (tmp_path / "w").exists()
