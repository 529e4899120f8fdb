"""One campaign trial: the swing of one (variant, trial index), run on a reused loop.

A trial is a pure function of (spec, variant, index): :func:`hneuro.campaign.spec.sample_trial`
draws its conditions and :func:`~hneuro.campaign.spec.trial_scenario` makes them, with the
variant's settings, one scenario. A worker keeps a built :class:`ClosedLoop` per subject file
and scenario structure (:func:`~hneuro.sim.closedloop.structure_key`: the horizon, the solver,
…) and configures it with each trial's scenario; the plant's system of each person is kept for
the other variants of the same trial.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import replace

from hneuro.campaign.spec import (
    CampaignSpec,
    TrialSetting,
    Variant,
    sample_trial,
    trial_scenario,
    trial_subject,
)
from hneuro.campaign.table import result_row
from hneuro.io.mismatch import NO_MISMATCH, mismatched_subject
from hneuro.io.scenario import Scenario, override
from hneuro.io.subject import Subject
from hneuro.sim.closedloop import ClosedLoop, structure_key
from hneuro.solvers.codegen import waiting

FAULT_ENV = "HNEURO_CAMPAIGN_FAULT"  # test hook, see :func:`_inject_fault`

# Built loops, per worker process: a subject from a file is built (and compiled) once per
# scenario structure and reused by every trial that draws it.
_LOOPS: OrderedDict[tuple, ClosedLoop] = OrderedDict()
_LOOP_CACHE_SIZE = 8  # a grid over 5 horizons cycles through 5 loops per trial


def _closed_loop(setting: TrialSetting, scenario: Scenario) -> ClosedLoop:
    rescaled = setting.height_m is not None or setting.mass_kg is not None
    key = (str(setting.subject_file), structure_key(scenario))
    if not rescaled and key in _LOOPS:
        _LOOPS.move_to_end(key)
        return _LOOPS[key]
    # The derivatives take the subject's numbers as inputs: a rescaled subject, used by one
    # trial only, loads the same compiled objects as every other. A campaign runs long enough
    # to pay for the one compile, and a loop built uncompiled would stay so in the cache.
    with waiting():
        loop = ClosedLoop(trial_subject(setting), scenario)
    if not rescaled:
        _LOOPS[key] = loop
        while len(_LOOPS) > _LOOP_CACHE_SIZE:
            _LOOPS.popitem(last=False)
    return loop


def _model_loop(setting: TrialSetting, scenario: Scenario, model: str,
                nominal: ClosedLoop) -> ClosedLoop:
    """The loop whose controller's model of the trial's person is ``model``: ``oracle``, the
    person themself (the subject file times the trial's ``[mismatch]``); ``identified``, the
    subject file identified from a calibration run on the person (:func:`_identified`). The
    plant is the person in both. The obstacle stays where the ``nominal`` loop placed it on
    its desired path, so every model of a trial faces the same obstacle in the world (an
    oracle's longer leg would put it elsewhere on its own path); each model's landing point is
    its own leg's at the swing's last keyframe, as for any subject.
    A person heavier than the file may need more torque than the actuators have for the desired
    swing: the nominal controller drives them anyway, and so do these (no feasibility check).
    Built per trial, uncached: the derivatives take the subject's numbers as inputs, so a new
    model loads the compiled objects every other uses."""
    person = mismatched_subject(nominal.subject, scenario.mismatch)
    sc = scenario
    if nominal.obstacle is not None and scenario.obstacle.center_m is None:
        sc = override(sc, {"obstacle.center_m": [float(x) for x in nominal.obstacle.center]})
    sc = replace(sc, mismatch=NO_MISMATCH)  # the mismatch is in the person now
    with waiting():
        if model == "oracle":
            return ClosedLoop(person, sc, check_swing=False)
        return ClosedLoop(_identified(setting, scenario, nominal.subject), sc,
                          plant_subject=person, check_swing=False)


# Identified models, per worker: the variants of one trial (every safety form) share one
# calibration and identification.
_IDENTIFIED: OrderedDict[tuple, Subject] = OrderedDict()
_IDENTIFIED_CACHE_SIZE = 4


def _identified(setting: TrialSetting, scenario: Scenario, subject: Subject) -> Subject:
    """``subject`` identified from the default calibration protocol run on the trial's person
    (``scenario``'s ``[mismatch]``, FES delay and sensing; noise seeded by the trial's seed).
    Identification reads only ``subject`` and the recording."""
    # here, not at the top: a campaign without the identified model never loads them
    from hneuro.identification import identify
    from hneuro.sim.calibration import calibrate

    key = (setting.index, str(setting.subject_file), setting.height_m, setting.mass_kg,
           repr(scenario.mismatch), scenario.fes_delay_s, repr(scenario.sensing))
    if key in _IDENTIFIED:
        _IDENTIFIED.move_to_end(key)
        return _IDENTIFIED[key]
    recording = calibrate(subject, scenario=scenario, seed=setting.sensing_seed,
                          progress=False)
    # the estimates alone drive the controller: their standard errors' filter check is skipped
    identified = identify(subject, recording, progress=False, filter_check=False).subject
    _IDENTIFIED[key] = identified
    while len(_IDENTIFIED) > _IDENTIFIED_CACHE_SIZE:
        _IDENTIFIED.popitem(last=False)
    return identified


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
    """:func:`run_trial` on given draws (``experiments/scripts/replicas.py`` perturbs a
    trial's)."""
    scenario = trial_scenario(spec, variant, setting)
    loop = nominal = _closed_loop(setting, scenario)
    loop.configure(scenario)
    if variant.model != "nominal":
        loop = _model_loop(setting, scenario, variant.model, nominal)
    result = loop.run(progress=False)
    if result.summary["status"] != "ok":
        raise RuntimeError(result.summary["error"])
    row = result_row(spec, variant, setting, result.summary, attempt)
    row["subject"] = nominal.subject.name  # the drawn subject, whoever the model is
    return row
