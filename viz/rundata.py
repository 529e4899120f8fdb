"""Reading a run folder (written by ``RunResult.save``) into :class:`RunData`.

The format — file names, columns, summary keys — and the reader are
:mod:`hneuro.io.runfolder`'s; this module adds what the figures and the replay want on top.
Everything is in SI units as stored: seconds, metres, radians. Problems with the folder's files
raise :class:`hneuro.io.errors.ConfigError` naming the file and the problem, so the CLI can print
one line instead of a traceback.
"""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

from hneuro.io.errors import ConfigError
from hneuro.io.names import ACTUATORS, FES_MUSCLES, JOINTS, MOTORS, clinical_label
from hneuro.io.runfolder import (
    PREDICTION_FILE,
    REQUIRED_COLUMNS,
    SUBJECT_COPY,
    SUMMARY_FILE,
    TOE_SAMPLES_FILE,
    TRAJECTORY_FILE,
    URDF_FILE,
    RunFolder,
    read_run,
)
from hneuro.io.subject import Exoskeleton, load_subject
from hneuro.model.obstacle import ObstacleShape
from hneuro.viz.obstacles import obstacle_shape

# Re-exported: the plots and the replay index columns by these names (MOTORS are bounded in
# [-1, 1], the FES channels in [0, 1]).
__all__ = ["ACTUATORS", "FES_MUSCLES", "JOINTS", "MOTORS", "PREDICTION_FILE", "REQUIRED_COLUMNS",
           "SUMMARY_FILE", "TOE_SAMPLES_FILE", "TRAJECTORY_FILE", "URDF_FILE", "RunData",
           "controller_words", "load_run"]


def controller_words(summary: dict) -> str:
    """The controller of a run or session summary in words, e.g. "robust ZCBF, Ipopt" (and
    "fatigue ZCBFs off" when they were); "" if the summary does not say."""
    if "safety" not in summary:
        return ""
    words = f"{clinical_label(summary['safety'])}, {clinical_label(summary.get('solver', '?'))}"
    if summary.get("fatigue_cbf") is False:
        words += ", fatigue ZCBFs off"
    return words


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
        """A short name for legends: the safety form and solver in words
        (:func:`controller_words`), else the folder name."""
        return controller_words(self.summary) or self.path.name

    @cached_property
    def exoskeleton(self) -> Exoskeleton:
        """The controller's exoskeleton, for the motors' peak torques κ [N·m]: from the run's
        copy of its subject file, else the bundled subject the summary names, else the
        schema's default exoskeleton (:attr:`exoskeleton_source` says which)."""
        return self._exoskeleton[0]

    @property
    def exoskeleton_source(self) -> str:
        """Where :attr:`exoskeleton` came from: "subject.toml", "bundled subject NAME" or
        "default exoskeleton" (the last only when neither could be read)."""
        return self._exoskeleton[1]

    @cached_property
    def _exoskeleton(self) -> tuple[Exoskeleton, str]:
        # A folder written before the subject was copied, or a copy whose [model] URDF path was
        # relative to its original place, still plots: the bundled subject of that name is the
        # same file in every install.
        copy = self.path / SUBJECT_COPY
        if copy.is_file():
            try:
                return load_subject(copy).exoskeleton, SUBJECT_COPY
            except ConfigError:
                pass
        name = self.summary.get("subject")
        if isinstance(name, str):
            try:
                return load_subject(name).exoskeleton, f"bundled subject {name}"
            except ConfigError:
                pass
        return Exoskeleton(), "default exoskeleton"

    @property
    def motor_peak_Nm(self) -> dict[str, float]:
        """κ of each motor [N·m]: the controller's (u = ±1 commands ±κ)."""
        exo = self.exoskeleton
        return {"hm": float(exo.hip_motor_Nm), "km": float(exo.knee_motor_Nm)}

    @property
    def plant_motor_scale(self) -> float:
        """The plant's κ over the controller's (``[mismatch] motor_scale``; 1 without one)."""
        mismatch = self.summary.get("mismatch") or {}
        return float(mismatch.get("motor_scale", 1.0))


def load_run(run_dir: str | Path) -> RunData:
    """Load a run folder. Raises ConfigError (file, problem) for anything missing or malformed.

    Required: ``summary.json``, ``trajectory.csv`` (all of :data:`REQUIRED_COLUMNS`, at least one
    complete numeric row) and ``leg.urdf``. Optional: ``toe_samples.csv``, ``prediction.csv``.
    """
    return read_run(run_dir, RunData)
