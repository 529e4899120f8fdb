"""hneuro: robust MPC with zeroing control barrier functions for a hybrid neuroprosthesis.

Quick start::

    import hneuro
    subject = hneuro.load_subject("urdf/subjects/example.toml")
    leg = hneuro.Leg.from_subject(subject)          # Pinocchio model + casadi twin
    system = hneuro.Neuroprosthesis(subject, leg)   # actuators, activation, fatigue
    plant = hneuro.Plant(system, hneuro.Disturbance())
"""

from .actuation import ACTUATORS
from .campaign import load_campaign
from .closedloop import ClosedLoop, RunResult, run
from .cluster import run_campaign
from .disturbance import Disturbance
from .errors import ConfigError
from .leg import GRAVITY, Leg
from .plant import Plant, PlantStep
from .reference import Reference, SwingSpec
from .scenario import Scenario, load_scenario
from .subject import Subject, load_subject
from .system import STATE_NAMES, Neuroprosthesis, pack_state

__all__ = [
    "ACTUATORS",
    "ClosedLoop",
    "Reference",
    "RunResult",
    "Scenario",
    "SwingSpec",
    "load_campaign",
    "load_scenario",
    "run",
    "run_campaign",
    "ConfigError",
    "Disturbance",
    "GRAVITY",
    "Leg",
    "Neuroprosthesis",
    "Plant",
    "PlantStep",
    "STATE_NAMES",
    "Subject",
    "load_subject",
    "pack_state",
]
