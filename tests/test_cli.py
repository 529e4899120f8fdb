"""The command line as a shell user meets it."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hneuro.cli import build_parser, main
from hneuro.io.bundled import bundled_path
from hneuro.io.errors import ConfigError
from hneuro.io.names import SOLVERS
from hneuro.io.settings import SCENARIO


def test_a_closed_pipe_ends_quietly():
    """`hneuro schema | head -1`: the reader has left; no error line, no traceback."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first line is written
    proc = subprocess.run([sys.executable, "-m", "hneuro.cli", "schema"], stdout=write_end,
                          stderr=subprocess.PIPE, timeout=60)
    os.close(write_end)
    assert proc.stderr.decode() == ""
    assert proc.returncode == 141


@pytest.mark.parametrize("command", ["run", "walk"])
@pytest.mark.parametrize("argv, key, problem", [
    (["--set", "controller.gamma_obstacle=-1"], "--set controller.gamma_obstacle",
     "must be positive, got -1"),
    (["--set", "controller.gama_obstacle=30"], "--set controller.gama_obstacle",
     "not a scenario key"),
    (["--set", "swing.time_limit_s=0.5"], "--set swing.time_limit_s", "at least duration_s"),
    (["--set", "controller.gamma_obstacle"], "--set", "must be KEY=VALUE"),
    (["--safety", "discrete", "--set", 'controller.enforce="nodes"'], "--safety",
     "substeps = 1"),
])
def test_a_bad_setting_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, command,
                                                                argv, key, problem):
    out = tmp_path / "X"
    assert main([command, "example", *argv, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert err.startswith(f"hneuro: error: command line: {key}: ")
    assert problem in err and captured.out == ""
    assert not out.exists()


@pytest.mark.parametrize("argv", [
    ["run", "example", "--out", "{file}"],
    ["walk", "example", "--out", "{file}"],
    ["paper", "--out", "{file}"],
    ["campaign", "default", "--out", "{file}/below"],
    ["bench", "--out", "{file}"],
    ["view", "{run}", "--html", "{dir}"],
    ["report", "{dir}", "--out", "{dir}"],
    ["urdf", "example", "-o", "{dir}"],
])
def test_an_output_path_of_the_wrong_kind_is_refused_before_any_work(tmp_path, capsys, argv):
    """A folder where a file stands, a file where the output is a folder, a path below a file:
    one line naming the option, exit 2, before anything is built or run (without the check
    `run` would swing first and fail at the save, with another message)."""
    existing = tmp_path / "a_file.txt"
    existing.write_text("mine\n")
    folder = tmp_path / "a_folder"
    folder.mkdir()
    args = [a.format(file=existing, dir=folder, run=tmp_path) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "command line: -" in err
    assert existing.read_text() == "mine\n" and list(folder.iterdir()) == []
    assert "is a file" in err or "is a folder" in err


# ----------------------------------------------------------------------------- helpers
def _one_error_line(capsys) -> str:
    """The single stderr line of a refused command (and nothing on stdout)."""
    captured = capsys.readouterr()
    err = captured.err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("hneuro: error: ") and captured.out == "", captured
    return err.strip()


class _Ran(Exception):
    """Raised by a stand-in for the work a command does: reaching it means the work began."""


def _nothing_runs(monkeypatch) -> None:
    """Every command's work raises :class:`_Ran` if it is reached (the closed loop, a walk,
    the paper, the bench, a campaign, the figures)."""
    def boom(*args, **kwargs):
        raise _Ran

    for target in ("hneuro.sim.closedloop.ClosedLoop", "hneuro.sim.walk.Walk",
                   "hneuro.studies.paper.run_paper", "hneuro.studies.bench.run_bench",
                   "hneuro.campaign.runner.run_campaign", "hneuro.viz.plots.plot_run"):
        monkeypatch.setattr(target, boom)


def _folder_with(path, *names: str):
    path.mkdir(parents=True, exist_ok=True)
    for name in names:
        (path / name).write_text(f"old {name}\n")
    return path


def _contents(path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(path.iterdir())}


# ----------------------------------------------------------------------------- output folders
OUT_COMMANDS = [
    ["run", "example", "--out", "{out}"],
    ["walk", "example", "--out", "{out}"],
    ["paper", "--quick", "--out", "{out}"],
    ["bench", "--out", "{out}"],
    ["campaign", "default", "--out", "{out}"],
    ["plot", "{out}/..", "--out", "{out}"],
]


@pytest.mark.parametrize("argv", OUT_COMMANDS, ids=lambda a: a[0])
def test_a_folder_of_other_files_is_refused_unless_force(tmp_path, capsys, monkeypatch, argv):
    """Someone's notes in --out: one line naming the option, what is there and --force; the
    folder untouched and nothing run."""
    _nothing_runs(monkeypatch)
    out = _folder_with(tmp_path / "out", "notes.txt", "draft.md")
    assert main([a.format(out=out) for a in argv]) == 2
    err = _one_error_line(capsys)
    assert err.startswith(f"hneuro: error: command line: --out: {out} is not empty and not a ")
    assert "draft.md, notes.txt" in err and "--force" in err
    assert _contents(out) == {"draft.md": "old draft.md\n", "notes.txt": "old notes.txt\n"}


@pytest.mark.parametrize("argv", OUT_COMMANDS, ids=lambda a: a[0])
def test_force_clears_the_folder_before_the_work_starts(tmp_path, monkeypatch, argv):
    seen = []

    def work(*args, **kwargs):
        seen.append(sorted(p.name for p in out.iterdir()))
        (out / "new.txt").write_text("new\n")  # the command wrote its output
        raise _Ran

    for target in ("hneuro.sim.closedloop.ClosedLoop", "hneuro.sim.walk.Walk",
                   "hneuro.studies.paper.run_paper", "hneuro.studies.bench.run_bench",
                   "hneuro.campaign.runner.run_campaign", "hneuro.viz.plots.plot_run"):
        monkeypatch.setattr(target, work)
    out = _folder_with(tmp_path / "out", "notes.txt", "old.png")
    if argv[0] == "plot":  # plot reads its run folder before it draws
        monkeypatch.setattr("hneuro.viz.rundata.load_run", lambda folder: None)
    with pytest.raises(_Ran):
        main([a.format(out=out) for a in argv] + ["--force"])
    assert seen == [[]]
    assert _contents(out) == {"new.txt": "new\n"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no copy of the old files left


def test_a_previous_run_folder_is_emptied_and_restored_if_nothing_was_written(tmp_path, capsys,
                                                                             monkeypatch):
    """A previous run folder is replaced without --force, its old files (a plot's PNG
    included) gone before the loop starts; if the command then writes nothing (here the loop
    refuses), the old files come back: a failed start never costs the previous result."""
    seen = []
    out = _folder_with(tmp_path / "run", "summary.json", "trajectory.csv", "toe_path.png")

    def loop(*args, **kwargs):
        seen.append(sorted(p.name for p in out.iterdir()))
        raise ConfigError(None, "--set", "refused by the test")

    monkeypatch.setattr("hneuro.sim.closedloop.ClosedLoop", loop)
    assert main(["run", "example", "--out", str(out)]) == 2
    assert seen == [[]]
    captured = capsys.readouterr()  # the line that says the controller is being built, then …
    assert captured.out.startswith("building the controller for example")
    assert captured.err.strip() == "hneuro: error: command line: --set: refused by the test"
    assert set(_contents(out)) == {"summary.json", "trajectory.csv", "toe_path.png"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_previous_bench_is_replaced_and_report_only_keeps_it(tmp_path, monkeypatch, capsys):
    out = _folder_with(tmp_path / "bench", "bench.json", "report.md", "stale.png")

    def run_bench(folder, **kwargs):
        (folder / "bench.json").write_text("{}\n")

    monkeypatch.setattr("hneuro.studies.bench.run_bench", run_bench)
    assert main(["bench", "--out", str(out)]) == 0
    assert _contents(out) == {"bench.json": "{}\n"}  # no stale report or figure beside it

    monkeypatch.setattr("hneuro.studies.bench.bench_report", lambda data: "report\n")
    (out / "keep.png").write_text("mine\n")
    assert main(["bench", "--out", str(out), "--report-only"]) == 0
    assert _contents(out) == {"bench.json": "{}\n", "keep.png": "mine\n",
                              "report.md": "report\n"}
    capsys.readouterr()
    assert main(["bench", "--out", str(out), "--report-only", "--force"]) == 2
    assert "--force" in _one_error_line(capsys)


def test_a_previous_campaign_needs_resume_or_force(tmp_path, capsys, monkeypatch):
    _nothing_runs(monkeypatch)
    out = _folder_with(tmp_path / "c", "trials.csv", "campaign.json", "report.md")
    assert main(["campaign", "default", "--out", str(out)]) == 2
    err = _one_error_line(capsys)
    assert err.startswith(f"hneuro: error: command line: --out: {out} is a campaign folder")
    assert "--resume to continue it" in err and "--force to clear it" in err
    assert set(_contents(out)) == {"trials.csv", "campaign.json", "report.md"}

    assert main(["campaign", "default", "--out", str(out), "--resume", "--force"]) == 2
    assert "--force" in _one_error_line(capsys)
    with pytest.raises(_Ran):  # --resume continues the folder as it is
        main(["campaign", "default", "--out", str(out), "--resume"])
    assert set(_contents(out)) == {"trials.csv", "campaign.json", "report.md"}

    other = _folder_with(tmp_path / "notes", "notes.txt")
    assert main(["campaign", "default", "--out", str(other), "--resume"]) == 2
    assert "is not a campaign folder" in _one_error_line(capsys)


def test_force_never_clears_the_current_directory(tmp_path, capsys, monkeypatch):
    _nothing_runs(monkeypatch)
    here = _folder_with(tmp_path / "work", "notes.txt")
    monkeypatch.chdir(here)
    for out in (".", ".."):
        assert main(["run", "example", "--out", out, "--force"]) == 2
        assert "will not clear" in _one_error_line(capsys)
    assert _contents(here) == {"notes.txt": "old notes.txt\n"}


def test_plot_replaces_its_old_pngs_but_not_the_run_beside_them(tmp_path, monkeypatch):
    out = _folder_with(tmp_path / "run", "summary.json", "trajectory.csv", "old.png")

    def plot_run(run, folder):
        (Path(folder) / "toe_path.png").write_text("new\n")
        return [Path(folder) / "toe_path.png"]

    monkeypatch.setattr("hneuro.viz.rundata.load_run", lambda folder: None)
    monkeypatch.setattr("hneuro.viz.plots.plot_run", plot_run)
    assert main(["plot", str(tmp_path / "elsewhere"), "--out", str(out)]) == 0
    assert set(_contents(out)) == {"summary.json", "trajectory.csv", "toe_path.png"}


# ----------------------------------------------------------------------------- wrong kinds
@pytest.mark.parametrize("argv, kind, expected", [
    (["run", "example", "--scenario", "{subject}", "--out", "{out}"], "subject", "scenario"),
    (["run", "{scenario}", "--out", "{out}"], "scenario", "subject"),
    (["run", "example", "--plant-subject", "{session}", "--out", "{out}"], "session",
     "subject"),
    (["walk", "example", "--session", "{campaign}", "--out", "{out}"], "campaign", "session"),
    (["walk", "example", "--scenario", "{session}", "--out", "{out}"], "session", "scenario"),
    (["campaign", "{subject}", "--out", "{out}"], "subject", "campaign"),
    (["info", "{scenario}"], "scenario", "subject"),
])
def test_a_file_of_the_wrong_kind_says_what_it_is(tmp_path, capsys, monkeypatch, argv, kind,
                                                  expected):
    _nothing_runs(monkeypatch)
    files = {k: bundled_path(k, n) for k, n in [("subject", "example"), ("scenario", "paper"),
                                                ("campaign", "default"),
                                                ("session", "fatigue")]}
    out = tmp_path / "out"
    assert main([a.format(out=out, **files) for a in argv]) == 2
    assert _one_error_line(capsys) == (
        f"hneuro: error: {files[kind]} is a {kind} file, not a {expected} (see `hneuro schema "
        f"{kind}`)")
    assert not out.exists()


def test_a_bad_scenario_is_refused_before_a_controller_is_built(tmp_path, capsys, monkeypatch):
    """The loop is never constructed, and the refusal is quick (no model compiled)."""
    _nothing_runs(monkeypatch)
    bad = tmp_path / "s.toml"
    bad.write_text("[controller]\nhorizon = 1\n")
    start = time.perf_counter()
    assert main(["run", "example", "--scenario", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert time.perf_counter() - start < 5.0
    assert f"{bad}: controller.horizon: " in _one_error_line(capsys)


# ----------------------------------------------------------------------------- view --html
def test_view_html_writes_the_file_and_starts_no_server(tmp_path, capsys, monkeypatch,
                                                        example_system):
    import meshcat
    import meshcat.visualizer

    from tests.viz.conftest import write_synthetic_run

    def no_server(*args, **kwargs):
        raise AssertionError("hneuro view --html started a meshcat server")

    monkeypatch.setattr(meshcat.visualizer, "start_zmq_server_as_subprocess", no_server)
    real = meshcat.Visualizer
    run = write_synthetic_run(tmp_path / "run", example_system)
    html = tmp_path / "replay.html"
    assert main(["view", str(run), "--html", str(html)]) == 0
    captured = capsys.readouterr()
    assert captured.out == f"wrote {html} (self-contained, opens offline)\n"
    assert "http" not in captured.out + captured.err
    text = html.read_text()
    assert "<script" in text and "MeshCat.Viewer" in text and "data:application" in text
    assert meshcat.Visualizer is real  # the stand-in window was for that one call


# ----------------------------------------------------------------------------- help texts
def _options():
    """(command, action) for every argument of every subcommand."""
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for name, p in sub.choices.items():
        for action in p._actions:
            if action.help is not argparse.SUPPRESS:
                yield name, action


def test_every_option_of_every_command_has_help():
    missing = [(name, a.option_strings or a.dest) for name, a in _options()
               if not (a.help or "").strip()]
    assert missing == []
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert all(c.help for c in sub._choices_actions)  # each command's one line in `hneuro -h`


def test_every_value_says_what_goes_there():
    """A value's placeholder is chosen (FOLDER, FILE, N, PERSON, …) or its choices are listed,
    never argparse's upper-cased option name (OUT, HTML, WORKERS)."""
    vague = [(name, a.option_strings or a.dest) for name, a in _options()
             if a.nargs != 0 and a.metavar is None and a.choices is None]
    assert vague == []
    metavars = {(name, a.dest): a.metavar for name, a in _options()}
    assert metavars[("run", "plant_subject")] == "PERSON"
    assert metavars[("run", "out")] == metavars[("campaign", "out")] == "FOLDER"
    assert metavars[("view", "html")] == "FILE"


def test_solver_help_names_the_scenario_default_and_what_the_other_is_for():
    helps = {(name, a.dest): a.help for name, a in _options()}
    default = SCENARIO.default("controller.solver")
    (other,) = [s for s in SOLVERS if s != default]
    text = helps[("run", "solver")]
    assert f"the scenario's [controller] solver, {default} unless it sets one" in text
    assert text.index(f"{default}: ") < text.index(f"{other}: ")  # the default's use first
    assert helps[("walk", "solver")].startswith("the OCP solver (default: rti)")
    for name in ("run", "walk", "paper"):
        assert all(f"{s}: " in helps[(name, "solver")] for s in SOLVERS)


def test_every_folder_command_has_force():
    with_out = {name for name, a in _options() if a.metavar == "FOLDER" and a.option_strings}
    with_force = {name for name, a in _options() if "--force" in a.option_strings}
    assert with_out == with_force == {"run", "walk", "calibrate", "identify",
                                          "paper", "bench", "campaign", "plot", "device-sim"}


def _hand_recording(folder: Path, *, excites=("muscles.kf.tau_max_Nm",)) -> Path:
    """A small recording written without hneuro's writer (a lab's own, in the format)."""
    import json

    import numpy as np

    from hneuro.io.recording import REQUIRED

    folder.mkdir(parents=True, exist_ok=True)
    t = np.arange(0.0, 8.0, 0.01)
    cols = {"t_s": t, "q_hip_rad": 0.3 + 0.2 * np.sin(t), "q_knee_rad": 0.5 + 0.1 * np.sin(t),
            "q_ankle_rad": 0 * t, "v_hip_rad_s": 0.2 * np.cos(t),
            "v_knee_rad_s": 0.1 * np.cos(t), "v_ankle_rad_s": 0 * t}
    lines = [",".join(REQUIRED)] + [",".join(repr(float(cols.get(c, np.zeros_like(t))[i]))
                                             for c in REQUIRED) for i in range(len(t))]
    (folder / "recording.csv").write_text("\n".join(lines) + "\n")
    (folder / "recording.json").write_text(json.dumps({
        "format": 1, "rate_hz": 100.0,
        "blocks": [{"name": "motors", "kind": "motors", "start_s": 0.0, "end_s": 8.0,
                    "excites": list(excites)}]}))
    return folder


def _drop_column(folder: Path) -> None:
    lines = (folder / "recording.csv").read_text().splitlines()
    (folder / "recording.csv").write_text("\n".join(",".join(x.split(",")[:-1])
                                                    for x in lines) + "\n")


def _nan(folder: Path) -> None:
    lines = (folder / "recording.csv").read_text().splitlines()
    lines[40] = ",".join(lines[40].split(",")[:3] + ["nan"] + lines[40].split(",")[4:])
    (folder / "recording.csv").write_text("\n".join(lines) + "\n")


def _gap(folder: Path) -> None:
    lines = (folder / "recording.csv").read_text().splitlines()
    (folder / "recording.csv").write_text("\n".join(lines[:300] + lines[320:]) + "\n")


def _short(folder: Path) -> None:
    lines = (folder / "recording.csv").read_text().splitlines()
    (folder / "recording.csv").write_text("\n".join(lines[:20]) + "\n")


@pytest.mark.parametrize("spoil, problem", [
    (_drop_column, "column missing"), (_nan, "not a finite number"), (_gap, "a gap"),
    (_short, "too short"),
    (None, "the protocol did not excite what it claims"),
])
def test_identify_refuses_a_bad_recording_in_one_line(tmp_path, capsys, spoil, problem):
    cal = _hand_recording(tmp_path / "cal")
    if spoil is not None:
        spoil(cal)
    assert main(["identify", "example", str(cal), "--out", str(tmp_path / "id")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and problem in err and "recording" in err
    assert not (tmp_path / "id").exists()  # nothing written
