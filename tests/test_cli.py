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
