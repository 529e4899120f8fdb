"""Subject files: every bad input names its file and key and exits with status 2."""

from __future__ import annotations

import logging
import subprocess
import sys

import pytest

import hneuro
from hneuro.cli import main
from hneuro.io.anthropometry import WINTER
from hneuro.io.bundled import HUMAN_LEFT_LEG, bundled, example_robot_data_urdf, subject_path
from tests.conftest import model_subject_toml

GOOD = """
[subject]
name = "t"
height_m = 1.7
mass_kg = 70.0
"""


def _write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


BAD = [
    ("[subject]\nname = 't'\nheight_m = 1.7\n", "subject.mass_kg", "missing"),
    ("[subject\nname = 't'\n", None, "TOML syntax error"),
    (GOOD + "colour = 'red'\n", "subject.colour", "unknown key"),
    (GOOD + "[exoskeleton]\nhip_motr_Nm = 40\n", "exoskeleton.hip_motr_Nm", "unknown key"),
    (GOOD.replace("70.0", '"heavy"'), "subject.mass_kg", "must be a number"),
    (GOOD.replace("70.0", "nan"), "subject.mass_kg", "finite"),
    (GOOD.replace("1.7", "inf"), "subject.height_m", "finite"),
    (GOOD.replace("70.0", "-3"), "subject.mass_kg", "positive"),
    (GOOD + "[segments.shank]\nlength_m = 0\n", "segments.shank.length_m", "positive"),
    (GOOD + "[muscles.df]\nmu_min = 1.5\n", "muscles.df.mu_min", "(0, 1)"),
    (GOOD + "[muscles.pf]\nc5_rad_s = 1.0\n", "muscles.pf.c5_rad_s", "pole"),
    (GOOD + "[passive]\nenabled = 1\n", "passive.enabled", "true or false"),
]


@pytest.mark.parametrize("text,key,problem", BAD)
def test_bad_subject_files(tmp_path, capsys, text, key, problem):
    path = _write(tmp_path, text)
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and problem in err
    if key:
        assert key in err
    assert "Traceback" not in err and err.count("\n") == 1


def _model_toml(tmp_path, **override):
    return model_subject_toml(tmp_path / "model.toml", **override)


def test_model_subject_loads_and_adds_exoskeleton(tmp_path):
    path = _model_toml(tmp_path)
    path.write_text(path.read_text() + "[exoskeleton]\nshank_mass_kg = 2.0\n")
    subject = hneuro.load_subject(path)
    leg = hneuro.Leg.from_subject(subject)
    bare = hneuro.Leg.from_urdf(example_robot_data_urdf(), **HUMAN_LEFT_LEG)
    assert abs(leg.model.inertias[2].mass - bare.model.inertias[2].mass - 2.0) < 1e-12


@pytest.mark.parametrize("override,key,problem", [
    ({"joints": ("left_hip_Z", "left_knee_Q", "left_ankle_Z")}, "model.joints[1]",
     "'left_knee_Q' not in"),
    ({"endpoint_frame": "left_toe"}, "model.endpoint_frame", "'left_toe' not in"),
    ({"joint_signs": (1.0, 0.5, 1.0)}, "model.joint_signs", "1 or -1"),
    ({"up_axis": "-x"}, "model.up_axis", "must differ from forward_axis"),
])
def test_wrong_names_in_model(tmp_path, capsys, override, key, problem):
    path = _model_toml(tmp_path, **override)
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert key in err and problem in err and str(path) in err


def test_segment_overrides_and_model_exclude_each_other(tmp_path, capsys):
    path = _model_toml(tmp_path)
    path.write_text(path.read_text() + "[segments.thigh]\nlength_m = 0.4\n")
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert "segments.thigh" in err and "template URDF only" in err and err.count("\n") == 1


def test_missing_file_exit_status_from_real_process(tmp_path):
    missing = tmp_path / "nope.toml"
    proc = subprocess.run([sys.executable, "-m", "hneuro.cli", "info", str(missing)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "file not found" in proc.stderr and str(missing) in proc.stderr
    assert "Traceback" not in proc.stderr


def test_unwritable_output_is_a_clean_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code = main(["urdf", str(subject_path("example")), "-o", str(blocker / "leg.urdf")])
    err = capsys.readouterr().err
    assert code == 2 and str(blocker) in err and "Traceback" not in err


# ----------------------------------------------------------------------------- lengths vs height
@pytest.fixture
def notes(caplog, monkeypatch):
    """The notice lines (hneuro.io.tables.notice) of the test, none swallowed by the
    once-per-process memory of an earlier test."""
    from hneuro.io import tables

    monkeypatch.setattr(tables, "_NOTICED", set())
    caplog.set_level(logging.WARNING, logger="hneuro.io")
    return lambda: [r.getMessage() for r in caplog.records if r.name == "hneuro.io"]


@pytest.mark.parametrize("segment, length, ratio", [
    ("thigh", 0.9, 2.16),  # the whole leg as the thigh
    ("shank", 0.3, 0.72),  # just below the band: 0.75 x 0.418 m = 0.314 m
    ("foot", 26.0, 100.62),  # centimetres
])
def test_a_length_that_does_not_fit_the_height_is_one_notice(tmp_path, notes, segment, length,
                                                              ratio):
    path = _write(tmp_path, GOOD + f"[segments.{segment}]\nlength_m = {length}\n")
    subject = hneuro.load_subject(path)
    assert subject.segments[segment].length_m == length  # a notice, not a refusal
    expected = WINTER[segment][1] * 1.7
    assert notes() == [f"hneuro: note: {path}: segments.{segment}.length_m: {length:g} m is "
                       f"{ratio:.2f} × the {expected:.3f} m expected from height_m = 1.7 "
                       f"(Winter: {WINTER[segment][1]:g} × height); outside 0.75-1.33 ×, "
                       "check the length and the height"]


@pytest.mark.parametrize("length", [0.75 * 0.245 * 1.7 + 1e-9, 0.4, 4 / 3 * 0.245 * 1.7 - 1e-9])
def test_a_length_within_the_band_is_quiet(tmp_path, notes, length):
    hneuro.load_subject(_write(tmp_path, GOOD + f"[segments.thigh]\nlength_m = {length!r}\n"))
    assert notes() == []


def test_no_bundled_subject_gets_a_notice(notes):
    subjects = [b for b in bundled() if b.kind == "subject"]
    assert {b.name for b in subjects} >= {"example", "small", "fatigue_prone"}
    for b in subjects:
        hneuro.load_subject(b.path)
    assert notes() == []


def test_the_notice_reaches_the_cli_user_as_one_line(tmp_path):
    path = _write(tmp_path, GOOD + "[segments.thigh]\nlength_m = 0.9\n")
    proc = subprocess.run([sys.executable, "-m", "hneuro.cli", "info", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0
    assert proc.stderr.splitlines() == [
        f"hneuro: note: {path}: segments.thigh.length_m: 0.9 m is 2.16 × the 0.416 m expected "
        "from height_m = 1.7 (Winter: 0.245 × height); outside 0.75-1.33 ×, check the length "
        "and the height"]
