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

from hneuro.campaign.spec import (
    CampaignSpec,
    TrialSetting,
    Variant,
    sample_trial,
    trial_scenario,
    trial_subject,
)
from hneuro.campaign.table import result_row
from hneuro.io.scenario import Scenario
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
    loop = _closed_loop(setting, scenario)
    loop.configure(scenario)
    result = loop.run(progress=False)
    if result.summary["status"] != "ok":
        raise RuntimeError(result.summary["error"])
    return result_row(spec, variant, setting, result.summary, attempt)
