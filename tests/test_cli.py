"""The command line as a shell user meets it."""

from __future__ import annotations

import os
import subprocess
import sys


def test_a_closed_pipe_ends_quietly():
    """`hneuro schema | head -1`: the reader has left; no error line, no traceback."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first line is written
    proc = subprocess.run([sys.executable, "-m", "hneuro.cli", "schema"], stdout=write_end,
                          stderr=subprocess.PIPE, timeout=60)
    os.close(write_end)
    assert proc.stderr.decode() == ""
    assert proc.returncode == 141
