"""Reading a run folder (written by ``RunResult.save``) into :class:`RunData`.

The format — file names, columns, summary keys — and the reader are
:mod:`hneuro.io.runfolder`'s; this module adds what the figures and the replay want on top.
Everything is in SI units as stored: seconds, metres, radians. Problems with the folder's files
raise :class:`hneuro.io.errors.ConfigError` naming the file and the problem, so the CLI can print
one line instead of a traceback.
"""

from __future__ import annotations

from pathlib import Path

from hneuro.io.errors import ConfigError
from hneuro.io.names import ACTUATORS, FES_MUSCLES, JOINTS, MOTORS
from hneuro.io.runfolder import (
    PREDICTION_FILE,
    REQUIRED_COLUMNS,
    SUMMARY_FILE,
    TOE_SAMPLES_FILE,
    TRAJECTORY_FILE,
    URDF_FILE,
    RunFolder,
    read_run,
)
from hneuro.model.obstacle import ObstacleShape
from hneuro.viz.obstacles import obstacle_shape

# Re-exported: the plots and the replay index columns by these names (MOTORS are bounded in
# [-1, 1], the FES channels in [0, 1]).
__all__ = ["ACTUATORS", "FES_MUSCLES", "JOINTS", "MOTORS", "PREDICTION_FILE", "REQUIRED_COLUMNS",
           "SUMMARY_FILE", "TOE_SAMPLES_FILE", "TRAJECTORY_FILE", "URDF_FILE", "RunData",
           "load_run"]


class RunData(RunFolder):
    """One closed-loop run as loaded from its folder (see :class:`RunFolder`: ``summary``,
    ``columns``, ``urdf``, ``toe_samples``, ``predictions`` and the ``t``, ``q``, ``toe``,
    ``toe_desired``, ``obstacle``, ``mu0`` views), plus a legend label and the obstacle's
    full shape (``obstacle`` gives a disc's centre and radius, ρ for an ellipse)."""

    @property
    def obstacle_shape(self) -> ObstacleShape | None:
        """``summary.json``'s obstacle as a disc or an ellipse [m, rad]; None if it is null or
        absent. A malformed entry raises :class:`ConfigError` naming the file and the key."""
        try:
            return obstacle_shape(self.summary.get("obstacle"))
        except ValueError as exc:
            raise ConfigError(self.path / SUMMARY_FILE, "obstacle", str(exc)) from None

    @property
    def label(self) -> str:
        """A short name for legends: the safety form and solver, else the folder name."""
        s = self.summary
        if "safety" in s:
            return f"{s['safety']}/{s.get('solver', '?')}"
        return self.path.name


def load_run(run_dir: str | Path) -> RunData:
    """Load a run folder. Raises ConfigError (file, problem) for anything missing or malformed.

    Required: ``summary.json``, ``trajectory.csv`` (all of :data:`REQUIRED_COLUMNS`, at least one
    complete numeric row) and ``leg.urdf``. Optional: ``toe_samples.csv``, ``prediction.csv``.
    """
    return read_run(run_dir, RunData)
