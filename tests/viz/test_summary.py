"""The printed summary of a swing and of a walking session: what it says about the obstacle, the
landing point, fatigue and the solver, in words and clinical units, in at most 15 lines."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from hneuro.io.sessionfolder import read_session
from hneuro.viz.summary import MAX_LINES, run_summary_text, session_summary_text
from tests.viz.conftest import CODE

# a real run (``hneuro run example``), committed for the figure examples
REAL_RUN = Path(__file__).resolve().parents[2] / "docs" / "images" / "figures" / "run"


@pytest.fixture(scope="module")
def real() -> dict:
    return json.loads((REAL_RUN / "summary.json").read_text())


def _check_shape(text: str) -> list[str]:
    lines = text.splitlines()
    assert 0 < len(lines) <= MAX_LINES
    for line in lines:
        assert not CODE.search(line), line
    return lines


def test_a_clean_real_run(real):
    lines = _check_shape(run_summary_text(real, folder="/tmp/run"))
    text = "\n".join(lines)
    c, err = real["min_clearance_m"], real["final_error_m"]
    assert not real["collided"] and real["reached_target"]  # what this run did
    assert f"Obstacle: cleared by {c * 1000:.1f} mm" in text
    assert f"Landing point: reached, the toe {err * 1000:.1f} mm from it" in text
    pf = next(line for line in lines if "plantarflexors (FES):" in line)
    assert f"{real['min_mu']['pf'] * 100:.1f} %" in pf and "floor 69.8 %" in pf
    assert "above it" in pf and "BELOW" not in text
    assert f"median solve time {real['solve_time_s']['median'] * 1000:.1f} ms" in text
    assert "Solver: 0 failures in 30 control steps" in text
    assert "COLLIDED" not in text and "MISSED" not in text
    assert lines[0].startswith("Swing of example") and "discrete-time CBF, Ipopt" in lines[0]
    assert lines[-1].startswith("Folder: /tmp/run")


def test_a_collided_run_says_how_deep(real):
    s = copy.deepcopy(real) | {"collided": True, "min_clearance_m": -0.0021}
    text = run_summary_text(s)
    _check_shape(text)
    assert "Obstacle: COLLIDED: the toe went 2.1 mm into it." in text
    assert "cleared" not in text


def test_a_missed_run_says_by_how_much_and_why(real):
    s = copy.deepcopy(real) | {"reached_target": False, "final_error_m": 0.0352,
                               "simulated_time_s": 1.2, "n_steps": 60}
    text = run_summary_text(s)
    _check_shape(text)
    assert ("Landing point: MISSED by 35.2 mm: the swing ran out of time (its limit, 1.20 s) "
            "before the toe came within 10 mm of it.") in text


def test_a_diverged_run_says_it_stopped(real):
    s = copy.deepcopy(real) | {"status": "diverged", "reached_target": False,
                               "error": "plant state non-finite (q_knee) at control step 12"}
    lines = _check_shape(run_summary_text(s))
    assert lines[1] == ("Status: STOPPED, diverged: plant state non-finite (q_knee) at control "
                        "step 12")
    assert any(line.startswith("Landing point: MISSED") and "stopped early" in line
               for line in lines)


def test_fatigue_below_its_floor_and_solver_trouble(real):
    s = copy.deepcopy(real)
    s["min_mu"]["df"] = 0.690
    s |= {"solver_failures": 3, "max_consecutive_failures": 2, "slack_steps": 4,
          "plant_subject": "small", "fatigue_cbf": False}
    lines = _check_shape(run_summary_text(s))
    df = next(line for line in lines if "dorsiflexors (FES):" in line)
    assert "69.0 %" in df and "BELOW it by 0.8 points" in df
    pf = next(line for line in lines if "plantarflexors (FES):" in line)
    assert "above it" in pf
    text = "\n".join(lines)
    assert "Solver: 3 failures in 30 control steps" in text
    assert "at most 2 failures in a row" in text and "relaxed (slack) at 4 steps" in text
    assert "simulated on small's leg" in lines[0] and "fatigue ZCBFs off" in lines[0]


def test_no_obstacle_and_an_old_summary():
    text = run_summary_text({"subject": "example", "obstacle": None, "reached_target": True})
    _check_shape(text)
    assert "Obstacle: none in this swing." in text
    assert "plantarflexors (FES): not recorded" in text


# --- a walking session ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def session(synthetic_session_dir):
    return read_session(synthetic_session_dir)


def test_a_session_summary(session):
    lines = _check_shape(session_summary_text(session.summary, session.steps, folder="w"))
    text = "\n".join(lines)
    steps = session.steps
    assert "Swings: 3 of 3 walked, 1.0 s of rest between two." in text
    hit = steps["step"][steps["collided"] > 0.5]
    assert list(hit) == [1]  # the fixture: the disc is hit, the ellipse cleared, one without
    depth = -np.nanmin(steps["min_clearance_m"]) * 1000
    assert (f"Obstacle: COLLIDED in 1 of 2 swings (swing 1); deepest {depth:.1f} mm into it "
            "(swing 1) (1 swing had none).") in text
    assert "Landing point: reached in all 3 swings" in text
    pf = next(line for line in lines if "plantarflexors (FES):" in line)
    end = steps["mu_pf_end"][-1] * 100
    assert f"{end:.1f} % at the end" in pf and "floor 69.8 %" in pf
    assert "Solver: 0 failures in all swings; median solve time 10.0 ms" in text
    assert lines[-1] == "Folder: w (figures and report.html)"


def test_a_session_with_misses_and_a_fall_below_the_floor(session):
    steps = {k: np.array(v, float) for k, v in session.steps.items()}
    steps["reached_target"][1] = 0.0
    steps["final_error_m"][1] = 0.0431
    steps["solver_failures"][2] = 5.0
    summary = copy.deepcopy(session.summary)
    summary["min_mu"]["pf"] = 0.69
    summary["first_step_below_mu0"]["pf"] = 2
    summary["steps"] = 5  # asked for five, walked three: the third diverged
    lines = _check_shape(session_summary_text(summary, steps))
    text = "\n".join(lines)
    assert ("Landing point: MISSED in 1 of 3 swings (swing 2), worst by 43.1 mm (swing 2): "
            "out of time") in text
    pf = next(line for line in lines if "plantarflexors (FES):" in line)
    assert "BELOW it by 0.8 points, from swing 2 on" in pf
    assert "Solver: 5 failures in all swings, most in swing 3" in text
    assert "Swings: 3 of 5 walked" in text and "Status: STOPPED after swing 3" in text


def test_a_session_summary_without_steps(session):
    text = session_summary_text(session.summary)
    _check_shape(text)
    assert f"Obstacle: {session.summary['collisions']} of 3 swings collided." in text


def test_the_devices_timing_is_told_when_recorded(real):
    assert not any(line.startswith("Timing:") for line in run_summary_text(real).splitlines())
    s = copy.deepcopy(real) | {
        "latency_mode": "fixed", "latency_s": {"p50": 0.0052, "p99": 0.0079, "max": 0.0081},
        "applied_latency_s": {"p50": 0.01, "p99": 0.01, "max": 0.01}, "deadline_misses": 2,
        "start_time_s": 0.094}
    lines = _check_shape(run_summary_text(s, folder="/tmp/run"))
    i = next(i for i, line in enumerate(lines) if line.startswith("Timing:"))
    assert lines[i] == ("Timing: measurement to command 5.2 ms median, 7.9 ms p99, 8.1 ms "
                        "max;")
    assert "applied 10 ms into the period; 2 deadline misses; first plan 94 ms" in lines[i + 1]
    measured = run_summary_text(s | {"latency_mode": "measured", "deadline_misses": 1})
    assert "applied when computed (latency measured); 1 deadline miss;" in measured
