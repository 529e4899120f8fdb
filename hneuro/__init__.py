"""hneuro: robust MPC with zeroing control barrier functions for a hybrid neuroprosthesis.

Quick start::

    import hneuro
    subject = hneuro.load_subject("example")         # a bundled subject, or a TOML path
    leg = hneuro.Leg.from_subject(subject)           # Pinocchio model + casadi twin
    scenario = hneuro.override(hneuro.load_scenario("paper"), {"controller.safety": "robust"})
    result = hneuro.run(subject, scenario)           # one disturbed closed-loop swing
    recording = hneuro.calibrate(subject)            # a calibration session on the person
    fitted = hneuro.identify(subject, recording)     # the subject identified from it

The package is layered along the data flow, each stage importing only the ones before it:
``hneuro.io`` (files → dataclasses) → ``hneuro.model`` → ``hneuro.control`` → ``hneuro.sim`` →
``hneuro.campaign`` (beside it ``hneuro.studies``: the paper's experiment, the bench;
``hneuro.identification``, the fit of a subject to a recording, sees only io and model);
``hneuro.solvers`` is generic and imports nothing of the others, and
``hneuro.viz`` reads runs. The names below are imported on first use, so reading a subject file
never loads Pinocchio, casadi or ProxQP.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "ConfigError": "hneuro.io.errors",
    "Subject": "hneuro.io.subject",
    "load_subject": "hneuro.io.subject",
    "Scenario": "hneuro.io.scenario",
    "SwingSpec": "hneuro.io.scenario",
    "Disturbance": "hneuro.io.scenario",
    "load_scenario": "hneuro.io.scenario",
    "override": "hneuro.io.scenario",
    "ACTUATORS": "hneuro.model.layout",
    "STATE_NAMES": "hneuro.model.layout",
    "pack_state": "hneuro.model.layout",
    "GRAVITY": "hneuro.model.leg",
    "Leg": "hneuro.model.leg",
    "Neuroprosthesis": "hneuro.model.system",
    "Plant": "hneuro.model.plant",
    "PlantStep": "hneuro.model.plant",
    "Reference": "hneuro.control.reference",
    "ClosedLoop": "hneuro.sim.closedloop",
    "RunResult": "hneuro.sim.closedloop",
    "run": "hneuro.sim.closedloop",
    "walk": "hneuro.sim.walk",
    "Walk": "hneuro.sim.walk",
    "Session": "hneuro.io.session",
    "load_session": "hneuro.io.session",
    "ObstacleShape": "hneuro.model.obstacle",
    "load_campaign": "hneuro.campaign.spec",
    "load_protocol": "hneuro.io.protocol",
    "Recording": "hneuro.io.recording",
    "read_recording": "hneuro.io.recording",
    "write_recording": "hneuro.io.recording",
    "calibrate": "hneuro.sim.calibration",
    "identify": "hneuro.identification",
    "Identification": "hneuro.identification",
    "write_identification": "hneuro.identification",
    "run_campaign": "hneuro.campaign.runner",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'hneuro' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
