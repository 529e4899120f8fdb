"""A swing must start inside the safe sets, and errors about a swing name the file behind it."""

from __future__ import annotations

from dataclasses import replace

import pytest

from hneuro.cli import main
from hneuro.io.bundled import subject_path
from hneuro.io.errors import ConfigError
from hneuro.io.scenario import (
    FatigueSpec,
    ObstacleSpec,
    Scenario,
    SwingSpec,
    override,
)
from hneuro.model.obstacle import ObstacleShape
from hneuro.sim.closedloop import ClosedLoop

SCENARIO = override(Scenario(), {"controller.horizon": 5, "controller.solver": "rti"})


def _start_toe(subject) -> list[float]:
    from hneuro.control.reference import Reference
    from hneuro.model.system import Neuroprosthesis

    return Reference(Neuroprosthesis(subject)).sample([0.0]).z[0].tolist()


def test_a_toe_inside_the_obstacle_at_t0_is_refused(example_subject, tmp_path, capsys):
    toe = _start_toe(example_subject)
    inside = replace(SCENARIO, obstacle=ObstacleSpec(center_m=tuple(toe), radius_m=0.03))
    with pytest.raises(ConfigError, match="starts inside the obstacle") as err:
        ClosedLoop(example_subject, inside, compiled=False)
    assert err.value.key == "obstacle.center_m"
    assert err.value.file == str(example_subject.file)  # no scenario file: the subject's
    # from the command line: one line naming the scenario file, status 2, no run folder
    scen = tmp_path / "inside.toml"
    scen.write_text(f"[obstacle]\ncenter_m = [{toe[0]}, {toe[1] + 0.01}]\nradius_m = 0.03\n")
    out = tmp_path / "run"
    assert main(["run", str(subject_path("example")), "--scenario", str(scen), "--solver",
                 "rti", "--out", str(out)]) == 2
    msg = capsys.readouterr().err.strip()
    assert len(msg.splitlines()) == 1 and str(scen) in msg and "safe start" in msg
    assert not out.exists()


def test_a_disc_just_clear_of_the_toe_runs(example_subject):
    toe = _start_toe(example_subject)
    near = replace(SCENARIO, obstacle=ObstacleSpec(center_m=(toe[0], toe[1] - 0.031),
                                                   radius_m=0.03))
    ClosedLoop(example_subject, near, compiled=False)  # 1 mm clear: accepted


def test_moving_the_obstacle_onto_the_toe_is_refused(example_subject):
    loop = ClosedLoop(example_subject, SCENARIO, compiled=False)
    with pytest.raises(ConfigError, match="starts inside the obstacle"):
        loop.set_obstacle(ObstacleShape.disc(_start_toe(example_subject), 0.02))


def test_fatigue_below_its_floor_at_t0_is_refused(example_subject):
    # the loader refuses this too; a scenario built in Python must not slip past
    tired = replace(SCENARIO, fatigue=FatigueSpec(
        mu_initial={"kf": 1.0, "ke": 1.0, "pf": 0.7, "df": 0.69}, mu0={"pf": 0.698, "df": 0.698}))
    with pytest.raises(ConfigError, match="below its floor") as err:
        ClosedLoop(example_subject, tired, compiled=False)
    assert err.value.key == "fatigue.mu_initial.df"


def test_an_infeasible_swing_names_the_subject_file(example_subject):
    fast = replace(SCENARIO, swing=SwingSpec(duration_s=0.3))
    with pytest.raises(ConfigError, match="swing needs") as err:
        ClosedLoop(example_subject, fast, compiled=False)
    assert err.value.file == str(example_subject.file) and err.value.key == "swing.duration_s"
