"""The command line as a shell user meets it."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from hneuro.cli import main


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
