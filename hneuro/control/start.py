"""Toe-off: the state a swing starts from, and the check that it starts safe.

Theorems 1 and 2 keep the state in C′ only if it starts there, so a toe inside the obstacle at
t₀, or μ_pf, μ_df below their floor μ₀ at t₀, is bad input (:class:`ConfigError`), not a run to
report. Checked before anything expensive is built, and again whenever the obstacle moves.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hneuro.control.reference import Reference, ReferenceSamples
from hneuro.io.errors import ConfigError
from hneuro.io.names import ANKLE_MUSCLES, FES_MUSCLES
from hneuro.io.scenario import Scenario
from hneuro.model.layout import Q, fatigue_of, pack_state
from hneuro.model.obstacle import ObstacleShape
from hneuro.model.system import Neuroprosthesis


def toe_off_state(system: Neuroprosthesis, g: ReferenceSamples,
                  mu_initial: dict[str, float]) -> np.ndarray:
    """On the reference at rest (its first sample ``g``), activations at the reference (within
    bounds), μ(t₀) = ``mu_initial``: the state (16,) a swing starts from."""
    lo, hi = system.u_min, system.u_max
    return pack_state(g.q[0], g.dq[0], np.clip(g.a[0], lo, hi),
                      [mu_initial[m] for m in FES_MUSCLES])


def check_safe_start(system: Neuroprosthesis, reference: Reference,
                     obstacle: ObstacleShape | None, scenario: Scenario,
                     file: str | Path | None) -> None:
    """Refuse a swing that starts outside the safe sets (errors name ``file``)."""
    s0 = toe_off_state(system, reference.sample([0.0]), scenario.fatigue.mu_initial)
    z0 = system.leg.fk(s0[Q])
    h1 = float(obstacle.barrier(z0)[0]) if obstacle is not None else 0.0
    if h1 < 0.0:
        key = "obstacle.center_m" if scenario.obstacle.center_m is not None else "obstacle"
        raise ConfigError(file, key,
                          f"the toe starts inside the obstacle (h1(t0) = {h1:.3g} m² < 0, "
                          f"{1e3 * obstacle.clearance(z0)[0]:+.1f} mm clearance); the "
                          f"barrier guarantee needs a safe start")
    mu0 = scenario.fatigue.mu0
    for m in ANKLE_MUSCLES:
        mu = float(fatigue_of(s0, m))
        if mu < mu0[m]:
            raise ConfigError(file, f"fatigue.mu_initial.{m}",
                              f"mu_{m}(t0) = {mu:g} lies below its floor mu0 = {mu0[m]:g}; "
                              f"the fatigue guarantee needs a safe start")
