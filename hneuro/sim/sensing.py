"""What the device measures of the true plant: joint angles and rates, late and noisy.

The controller sees q and q̇ of the plant as they were ``delay_s`` ago (the nearest plant sample
at or before that time: the delay is resolved to the plant's integration step; before the swing
began, the initial state), plus independent Gaussian noise of standard deviation ``q_noise_rad``
and ``dq_noise_rad_s`` per joint, drawn from a generator seeded by ``seed`` and reset with every
swing, so a run is reproducible. Activations and fatigue states are not measured (see
:mod:`hneuro.control.estimator`), unless ``full_state`` asks for the idealized loop.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from hneuro.io.scenario import SensingSpec
from hneuro.model.layout import NQ, Q, V


class Sensor:
    """Delayed, noisy joint measurements of one plant; built once, :meth:`reset` per swing."""

    def __init__(self, spec: SensingSpec, dt_plant: float):
        self.spec = spec
        self.lag = int(round(spec.delay_s / dt_plant))  # in plant samples
        self._history: deque[np.ndarray] = deque(maxlen=self.lag + 1)
        self._rng = np.random.default_rng(spec.seed)

    def reset(self, s0: np.ndarray) -> None:
        self._history.clear()
        self._history.extend([np.array(s0, float)] * (self.lag + 1))
        self._rng = np.random.default_rng(self.spec.seed)

    def record(self, samples: np.ndarray) -> None:
        """The plant's samples (n+1, 16) of one control step, the first being the last seen."""
        for s in samples[1:][-self.lag - 1:]:  # older ones would fall out of the window
            self._history.append(np.array(s, float))

    def measure(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q [rad], q̇ [rad/s], the whole delayed true state) as the device reports them."""
        late = self._history[0]
        q, dq = late[Q].copy(), late[V].copy()
        sp = self.spec
        if sp.q_noise_rad > 0.0:
            q += self._rng.normal(0.0, sp.q_noise_rad, NQ)
        if sp.dq_noise_rad_s > 0.0:
            dq += self._rng.normal(0.0, sp.dq_noise_rad_s, NQ)
        return q, dq, late
