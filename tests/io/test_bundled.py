"""Bundled files by name: every example resolves and loads, a wrong name lists the choices, and the
CLI takes names wherever it takes a subject or campaign file. What ships is what a user starts
from (at most 14 files); the research campaigns live in the checkout's experiments/, not in the
package."""

from __future__ import annotations

import importlib.resources
import tomllib
from dataclasses import fields, replace
from pathlib import Path

import pytest

import hneuro
from hneuro.campaign.spec import load_campaign
from hneuro.cli import main
from hneuro.io import bundled
from hneuro.io.bundled import (
    bundled_names,
    campaign_path,
    describe,
    resolve_campaign,
    resolve_scenario,
    resolve_subject,
    subject_path,
)
from hneuro.io.errors import ConfigError
from hneuro.io.scenario import load_scenario, setting_of
from hneuro.io.session import load_session
from hneuro.io.settings import SCENARIO

SUBJECTS = ("example", "fatigue_prone", "small")
CAMPAIGNS = ("adaptive", "default", "identify", "mismatch", "subjects")
SCENARIOS = ("paper", "uncertain_person", "walking")
SESSIONS = ("fatigue", "obstacles")
PROTOCOLS = ("default",)  # calibration protocols (kind "calibration")
MAX_BUNDLED = 14  # hneuro examples: a short list to start from, not the project's history

ROOT = Path(__file__).resolve().parents[2]
EXPERIMENTS = ROOT / "experiments"  # the checkout's research campaigns (not package data)
in_checkout = pytest.mark.skipif(not EXPERIMENTS.is_dir(), reason="experiments/ is the checkout's")


def test_bundled_names_are_the_shipped_files():
    assert bundled_names("subject") == SUBJECTS
    assert bundled_names("campaign") == CAMPAIGNS
    assert bundled_names("scenario") == SCENARIOS
    assert bundled_names("session") == SESSIONS
    assert bundled_names("calibration") == PROTOCOLS


def test_files_come_from_the_data_packages():
    assert bundled.URDF_DIR == importlib.resources.files("hneuro.urdf")
    assert bundled.CAMPAIGNS_DIR == importlib.resources.files("hneuro.campaigns")
    assert bundled.TEMPLATE_URDF.is_file() and bundled.TEMPLATE_URDF.name == "leg.urdf"


@pytest.mark.parametrize("name", SUBJECTS)
def test_every_bundled_subject_resolves_and_loads(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a name, not a path relative to the checkout
    assert resolve_subject(name) == subject_path(name) == bundled.SUBJECTS_DIR / f"{name}.toml"
    subject = hneuro.load_subject(name)
    assert subject.name == name and subject.file == subject_path(name)


@pytest.mark.parametrize("name", CAMPAIGNS)
def test_every_bundled_campaign_resolves_and_loads(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = resolve_campaign(name)
    assert path == campaign_path(name)
    spec = load_campaign(path)  # its subjects are bundled names, resolved from any folder
    assert spec.trials >= 1 and all(Path(f).is_file() for f in spec.subject_files)


def test_unknown_name_is_one_error_naming_the_choices(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError) as err:
        resolve_subject("nosuch")
    msg = str(err.value)
    assert msg.startswith("nosuch: file not found") and "\n" not in msg
    assert all(name in msg for name in SUBJECTS)
    with pytest.raises(ConfigError, match=", ".join(CAMPAIGNS)):
        resolve_campaign("nosuch")
    with pytest.raises(ConfigError, match=", ".join(SCENARIOS)):
        resolve_scenario("slow_swing")  # an experiment's (experiments/scenarios/), not bundled
    assert resolve_scenario("walking") == bundled.CAMPAIGNS_DIR / "scenarios" / "walking.toml"
    with pytest.raises(ConfigError, match="example, fatigue_prone, small"):
        hneuro.load_subject("nosuch")


def test_a_missing_path_is_not_replaced_by_a_bundled_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for text in ("example.toml", "subjects/example", "./example"):
        with pytest.raises(ConfigError, match="file not found"):
            resolve_subject(text)


def test_an_existing_file_wins_over_a_bundled_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "example").write_text('[subject]\nname = "mine"\nheight_m = 1.6\nmass_kg = 60.0\n')
    assert resolve_subject("example") == Path("example")
    assert hneuro.load_subject("example").name == "mine"


def test_relative_paths_are_taken_from_base(tmp_path):
    # How a campaign spec names its subjects: relative to the spec's own folder.
    got = resolve_subject("../urdf/subjects/example.toml", bundled.CAMPAIGNS_DIR)
    assert got.is_absolute() and got == subject_path("example").resolve()
    assert resolve_subject("small", tmp_path) == subject_path("small")  # a name needs no base
    (tmp_path / "mine.toml").write_text("")
    assert resolve_subject("mine.toml", tmp_path) == (tmp_path / "mine.toml").resolve()


def test_description_is_the_first_sentence_of_the_leading_comment(tmp_path):
    assert describe(subject_path("example")) == (
        "The default subject: an adult of average build in a hybrid neuroprosthesis.")
    long = describe(subject_path("fatigue_prone"))
    assert len(long) <= 90 and long.endswith("…") and long.startswith("The default subject with")
    bare = tmp_path / "bare.toml"
    bare.write_text('\n[subject]\nname = "Ann"  # comment after a key\nheight_m = 1.6\n')
    assert describe(bare) == "subject Ann"


def test_cli_takes_bundled_names(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["info", "fatigue_prone"]) == 0
    assert "leg 'fatigue_prone'" in capsys.readouterr().out
    assert main(["urdf", "small", "-o", "s.urdf"]) == 0
    assert "<robot" in (tmp_path / "s.urdf").read_text()
    assert main(["info", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nosuch" in err and "example, fatigue_prone, small" in err
    assert main(["campaign", "nosuch", "--out", "c"]) == 2
    assert ", ".join(CAMPAIGNS) in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_cli_info_defaults_to_the_example_subject(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["info"]) == 0
    assert "leg 'example'" in capsys.readouterr().out


def test_cli_examples_lists_one_line_per_bundled_file(capsys):
    assert main(["examples"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == (len(SUBJECTS) + len(CAMPAIGNS) + len(SCENARIOS) + len(SESSIONS)
                          + len(PROTOCOLS))
    expected = ([("subject", n) for n in SUBJECTS] + [("scenario", n) for n in SCENARIOS]
                + [("campaign", n) for n in CAMPAIGNS] + [("session", n) for n in SESSIONS]
                + [("calibration", n) for n in PROTOCOLS])
    for line, (kind, name) in zip(lines, expected, strict=True):
        fields = line.split()
        assert fields[:2] == [kind, name] and Path(fields[2]).is_file()
        assert Path(fields[2]).stem == name and len(fields) > 3  # and a description


def test_hneuro_examples_is_a_short_list(capsys):
    assert main(["examples"]) == 0
    assert len(capsys.readouterr().out.splitlines()) <= MAX_BUNDLED
    # nothing but the TOML files named above sits in the data folders (no report, no research)
    for folder in (bundled.SUBJECTS_DIR, bundled.CAMPAIGNS_DIR, bundled.CAMPAIGNS_DIR / "scenarios",
                   bundled.CAMPAIGNS_DIR / "sessions", bundled.CAMPAIGNS_DIR / "protocols"):
        assert {p.name for p in folder.iterdir() if p.is_file()} - {"__init__.py"} == {
            p.name for p in folder.glob("*.toml")}


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_bundled_scenario_loads(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert load_scenario(name).file == resolve_scenario(name)


@pytest.mark.parametrize("name", SESSIONS)
def test_every_bundled_session_loads(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    load_session(name)


# What the device's loop (the default) changes against the paper's idealized one.
REALISTIC = {"controller.gamma_obstacle": (30.0, 1500.0),
             "controller.length_uncertainty": (0.03, 0.0),
             "controller.observer_time_constant_s": (0.05, 0.0),
             "controller.margin_kappa": (3.0, 0.0), "controller.latency": (0.01, "none"),
             "sensing.q_noise_rad": (0.005, 0.0),
             "sensing.dq_noise_rad_s": (0.03, 0.0), "sensing.delay_s": (0.003, 0.0),
             "estimator.kind": ("ekf", "open-loop")}


def test_the_paper_scenario_is_the_defaults_but_the_device_loop():
    """The default is the device's loop; the paper's idealized loop is one file away, and
    differs from the defaults in those keys only."""
    paper, defaults = load_scenario("paper"), load_scenario(None)
    for key, (device, ideal) in REALISTIC.items():
        assert SCENARIO.default(key) == device and setting_of(paper, key) == ideal, key
    assert replace(paper.controller, gamma_obstacle=30.0, length_uncertainty=0.03,
                   observer_time_constant_s=0.05, margin_kappa=3.0,
                   latency=0.01) == defaults.controller
    assert replace(paper.sensing, q_noise_rad=0.005, dq_noise_rad_s=0.03, delay_s=0.003) == \
        defaults.sensing
    assert replace(paper.estimator, kind="ekf") == defaults.estimator
    for f in fields(paper):
        if f.name not in ("file", "source", "controller", "sensing", "estimator"):
            assert getattr(paper, f.name) == getattr(defaults, f.name), f.name
    written = tomllib.loads(resolve_scenario("paper").read_text())
    assert {"obstacle", "swing", "fatigue", "controller", "disturbance"} <= set(written)
    assert {"dt_s", "horizon", "gamma_obstacle", "gamma_fatigue"} <= set(written["controller"])


def _experiments() -> list[Path]:
    return sorted(EXPERIMENTS.glob("*/spec.toml")) if EXPERIMENTS.is_dir() else []


@in_checkout
def test_no_research_spec_or_scenario_is_bundled():
    names = {p.parent.name for p in _experiments()}
    assert len(names) > 20
    assert names & set(bundled_names("campaign")) == set(CAMPAIGNS)  # the three copies below
    research = {p.stem for p in (EXPERIMENTS / "scenarios").glob("*.toml")}
    assert research and not research & set(bundled_names("scenario"))


@in_checkout
@pytest.mark.parametrize("name", CAMPAIGNS)
def test_the_experiments_copies_of_the_bundled_specs_are_the_same(name):
    assert (EXPERIMENTS / name / "spec.toml").read_bytes() == campaign_path(name).read_bytes()


@in_checkout
@pytest.mark.parametrize("spec", _experiments(), ids=lambda p: p.parent.name)
def test_every_runnable_experiment_loads_and_every_retired_one_is_refused(spec, tmp_path,
                                                                         monkeypatch):
    # make experiments runs each folder that has no file named "retired"
    monkeypatch.chdir(tmp_path)  # its paths are relative to the spec or bundled names
    assert (spec.parent / "notes.md").is_file()
    if (spec.parent / "retired").exists():
        with pytest.raises(ConfigError):
            load_campaign(spec)
    else:
        loaded = load_campaign(spec)
        assert loaded.trials >= 1 and all(Path(f).is_file() for f in loaded.subject_files)
