"""One campaign trial: the swing of one (variant, trial index), run on a reused controller.

A trial is a pure function of (spec, variant, index): :func:`hneuro.campaign.spec.sample_trial`
draws its conditions, and a worker that reuses a built :class:`ClosedLoop` resets everything a
swing could leave behind.

The controller is always the drawn subject's (built and compiled once per worker); the plant is
``mismatched_subject(subject, trial's mismatch)``, set on the reused loop before every swing
(:meth:`ClosedLoop.set_plant`, which keeps the last few plant systems, ~65 ms each to build,
for the other variants of the same trial) with the trial's FES delay and sensing.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import replace

from hneuro.campaign.spec import CampaignSpec, TrialSetting, Variant, rescaled_subject, sample_trial
from hneuro.campaign.table import result_row
from hneuro.control.controller import path_point
from hneuro.io.scenario import Scenario, load_scenario
from hneuro.io.subject import load_subject
from hneuro.model.obstacle import ObstacleShape
from hneuro.sim.closedloop import ClosedLoop

FAULT_ENV = "HNEURO_CAMPAIGN_FAULT"  # test hook, see :func:`_inject_fault`

# Built controllers, per worker process: a subject from a file is built (and compiled) once and
# reused by every trial that draws it.
_LOOPS: OrderedDict[tuple, ClosedLoop] = OrderedDict()
_LOOP_CACHE_SIZE = 8  # a grid over 5 horizons cycles through 5 loops per trial


def _closed_loop(spec: CampaignSpec, setting: TrialSetting, solver: str,
                 horizon: int | None = None, safety: str | None = None):
    rescaled = setting.height_m is not None or setting.mass_kg is not None
    key = (str(setting.subject_file), str(spec.scenario_file), solver, horizon)
    if not rescaled and key in _LOOPS:
        _LOOPS.move_to_end(key)
        return _LOOPS[key]
    subject = load_subject(setting.subject_file)
    if rescaled:
        subject = rescaled_subject(subject, setting.height_m, setting.mass_kg)
    scenario: Scenario = load_scenario(spec.scenario_file)
    if horizon is not None:  # a grid's N: its own OCP
        scenario = replace(scenario, controller=replace(scenario.controller, horizon=horizon))
    # A rescaled subject is used by one trial only: compiling its derivatives (~35 s) would
    # cost far more than the interpreted swing (~1 s) saves.
    # built on the form it runs first (the scenario's default may not suit its settings: discrete
    # with enforce = "nodes"); later variants switch form on the same loop
    loop = ClosedLoop(subject, scenario, solver=solver, safety=safety, compiled=not rescaled)
    if not rescaled:
        _LOOPS[key] = loop
        while len(_LOOPS) > _LOOP_CACHE_SIZE:
            _LOOPS.popitem(last=False)
    return loop


def _inject_fault(index: int, attempt: int) -> None:
    """Test hook: ``HNEURO_CAMPAIGN_FAULT="raise:3;raise-once:0,4;exit:5"`` makes trial 3 raise
    on every attempt, trials 0 and 4 on their first only, and trial 5 kill its worker process."""
    for directive in filter(None, os.environ.get(FAULT_ENV, "").split(";")):
        kind, _, which = directive.partition(":")
        if str(index) not in which.split(","):
            continue
        if kind == "raise" or (kind == "raise-once" and attempt == 1):
            raise RuntimeError(f"injected fault in trial {index} (attempt {attempt})")
        if kind == "exit":
            os._exit(17)


def run_trial(spec: CampaignSpec, variant: Variant, index: int, attempt: int = 1) -> dict:
    """Run one (variant, trial) swing and return its row (see :mod:`hneuro.campaign.table`).

    Raises whatever the swing raises (the campaign retries and then records it); a plant that
    diverged raises too, since its swing has no outcome to record.
    """
    _inject_fault(index, attempt)
    return run_setting(spec, variant, sample_trial(spec, index), attempt)


def run_setting(spec: CampaignSpec, variant: Variant, setting: TrialSetting,
                attempt: int = 1) -> dict:
    """:func:`run_trial` on given draws (``scripts/replicas.py`` perturbs a trial's)."""
    loop = _closed_loop(spec, setting, variant.solver, variant.horizon, variant.safety)
    loop.set_plant(setting.plant_mismatch(), fes_delay_s=setting.fes_delay_s,
                   sensing=setting.sensing(variant.full_state))
    center = path_point(loop.reference, setting.along_swing, setting.below_path_m)
    loop.set_obstacle(ObstacleShape.disc(center, setting.radius_m))
    result = loop.run(safety=variant.safety, fatigue_cbf=variant.fatigue_cbf,
                      gamma_obstacle=variant.gamma_obstacle,
                      observer_time_constant_s=variant.observer_time_constant_s,
                      rti_corrections=variant.rti_corrections,
                      disturbance=setting.disturbance(), progress=False)
    if result.summary["status"] != "ok":
        raise RuntimeError(result.summary["error"])
    return result_row(variant, setting, result.summary, attempt)
