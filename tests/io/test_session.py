"""Session files: what they read to, and one clear line with exit status 2 for bad ones."""

from __future__ import annotations

import math

import pytest

from hneuro.cli import main
from hneuro.io.errors import ConfigError
from hneuro.io.session import Session, load_session

GOOD = """
[walk]
steps = 6
rest_s = 0.8
[walk.stance_activation]
pf = 0.2
[[walk.obstacles]]
steps = [2, 5]
shape = "ellipse"
along_swing = 0.4
below_path_m = 0.01
semi_axes_m = [0.06, 0.025]
angle_deg = 30.0
[[walk.obstacles]]
steps = [5, 6]
radius_m = 0.03
[[walk.rises]]
from_step = 4
rise_m = 0.05
[[walk.rises]]
from_step = 6
rise_m = 0.0
"""


def _write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_session_file_reads_to_its_steps_obstacles_and_rises(tmp_path):
    s = load_session(_write(tmp_path, GOOD))
    assert (s.steps, s.rest_s) == (6, 0.8)
    assert s.stance_activation == {"kf": 0.0, "ke": 0.0, "pf": 0.2, "df": 0.0}
    assert s.obstacle_of(1) is None and s.obstacle_of(3) is None
    ell = s.obstacle_of(2)
    assert ell.shape == "ellipse" and ell.semi_axes_m == (0.06, 0.025)
    assert ell.angle_rad == pytest.approx(math.radians(30.0))
    disc = s.obstacle_of(5)  # a later table overrides
    assert disc.shape == "disc" and disc.semi_axes_m == (0.03, 0.03)
    assert disc.below_path_m == 0.015  # default: half the radius
    assert [s.rise_of(k) for k in range(1, 7)] == [0.0, 0.0, 0.0, 0.05, 0.05, 0.0]


def test_steps_from_the_command_line_say_how_many_swings_to_walk(tmp_path):
    path = _write(tmp_path, GOOD)
    longer, shorter = load_session(path, steps=9), load_session(path, steps=3)
    assert (longer.steps, shorter.steps) == (9, 3)
    assert longer.obstacle_of(9) is None and longer.rise_of(9) == 0.0  # past the tables
    assert shorter.obstacle_of(2) == load_session(path).obstacle_of(2)
    # the file's own step numbers are checked against the file's own walk.steps
    bad = _write(tmp_path, GOOD.replace("steps = 6", "steps = 4"), "bad.toml")
    with pytest.raises(ConfigError, match=r"walk.obstacles\[1\].steps: lists step 5, but the "
                                          r"session has 4 steps"):
        load_session(bad, steps=9)


def test_the_default_session_puts_the_scenarios_obstacle_on_every_step():
    s = Session.default(4)
    assert s.steps == 4 and s.scenario_obstacle and s.obstacles == ()


@pytest.mark.parametrize("text, key, problem", [
    ("[walk]\nstep = 3\n", "walk.step", "unknown key (did you mean steps?)"),
    ("[walk]\nrest_s = -0.1\n", "walk.rest_s", "must be"),
    ("[walk]\nsteps = 3\n[[walk.obstacles]]\nsteps = [4]\n", "walk.obstacles[1].steps",
     "lists step 4, but the session has 3 steps"),
    ("[walk]\nsteps = 3\n[[walk.rises]]\nfrom_step = 7\nrise_m = 0.02\n",
     "walk.rises[1].from_step", "is step 7, but the session has 3 steps"),
    ("[[walk.obstacles]]\nshape = \"ellipse\"\n", "walk.obstacles[1].semi_axes_m",
     "required key is missing"),
    ("[[walk.obstacles]]\nradius_m = 0.03\nangle_deg = 10.0\n", "walk.obstacles[1].angle_deg",
     "is for an ellipse"),
    ("[[walk.obstacles]]\nshape = \"ellipse\"\nsemi_axes_m = [0.05, 0.02]\nradius_m = 0.03\n",
     "walk.obstacles[1].radius_m", "is for a disc"),
    ("[[walk.obstacles]]\nshape = \"square\"\n", "walk.obstacles[1].shape", "must be one of"),
    ("[walk]\nobstacles = 3\n", "walk.obstacles", "must be an array of tables"),
    ("[walk.stance_activation]\npf = 1.5\n", "walk.stance_activation.pf", "must"),
    ("[[walk.rises]]\nfrom_step = 2\n", "walk.rises[1].rise_m", "required key is missing"),
])
def test_a_bad_session_file_is_one_line_naming_file_and_key(tmp_path, capsys, text, key,
                                                            problem):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_session(path)
    assert err.value.key == key and problem in err.value.problem
    assert main(["walk", "example", "--session", str(path), "--out",
                 str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and key in lines[0]
    assert not (tmp_path / "out").exists()  # nothing was run, nothing half-written


def test_the_bundled_sessions_read(tmp_path):
    from hneuro.io.bundled import bundled_names

    names = bundled_names("session")
    assert "fatigue" in names
    for name in names:
        assert load_session(name).steps >= 1
