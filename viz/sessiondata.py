"""A session folder's swings on the session's clock, for its figures and its replay.

The format — ``session.json``, ``steps.csv``, ``steps/NNN/`` — and its reader are
:mod:`hneuro.io.sessionfolder`'s; this module loads each swing's run folder as :class:`RunData`
and places it at its ``start_time_s`` [s] from the session's start. Problems raise
:class:`~hneuro.io.errors.ConfigError` naming the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hneuro.io.errors import ConfigError
from hneuro.io.sessionfolder import STEPS_FILE, SessionFolder
from hneuro.viz.rundata import RunData, load_run


@dataclass(frozen=True)
class SessionSwing:
    """Swing ``step`` (1-based) of a session: its run and when it starts [s] on the session's
    clock."""

    step: int
    start_s: float
    run: RunData

    @property
    def t(self) -> np.ndarray:
        """The run's control-step times on the session's clock [s]."""
        return self.start_s + self.run.t

    @property
    def end_s(self) -> float:
        """When the swing's last row is, on the session's clock [s]."""
        return self.start_s + float(self.run.t[-1])


def session_swings(session: SessionFolder) -> list[SessionSwing]:
    """Every swing of ``session`` in ``steps.csv`` order, its run folder loaded."""
    starts = session.steps["start_time_s"]
    steps = session.steps["step"]
    swings = []
    for i, (k, t0, d) in enumerate(zip(steps, starts, session.step_dirs, strict=True)):
        if not math.isfinite(t0) or t0 < 0.0:
            raise ConfigError(session.root / STEPS_FILE, f"line {i + 2}",
                              f"start_time_s must be a time ≥ 0 [s], got {t0!r}")
        swings.append(SessionSwing(int(k), float(t0), load_run(d)))
    return swings
