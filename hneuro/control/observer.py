"""The model error the device can see, fed back into the prediction: offset-free MPC.

The controller's model is another person's leg (a weaker muscle, a heavier shank, an FES delay
the model does not have). What of that error shows in the measured joint rates is estimated as a
joint-acceleration bias d̂ (rad/s², per joint) and held over the horizon, added to the model's q̈
(``accel_bias`` in :class:`~hneuro.control.problem.ParamLayout`) — the disturbance model of
offset-free MPC (Pannocchia & Rawlings, AIChE J. 2003; Maeder, Borrelli & Morari, Automatica
2009). It is the paper's ω made smaller rather than only bounded: Theorem 1's margin covers what
d̂ leaves.

After each control step the model is run from what the controller believed at the step's start,
with the input it sent and its own d̂, and compared with the joint rates measured now:

    d̂ ← d̂ + (Δt/τ) · (q̇_measured − q̇_predicted)/Δt,

a first-order filter of the rate innovation with time constant τ
(``[controller] observer_time_constant_s``; the gain Δt/τ is capped at 1, a τ below Δt
trusting each step's innovation whole). The estimate from step k's measurement enters the plans
from step k + 1 on, through the preparation RTI does while the plant moves
(:meth:`hneuro.sim.closedloop.ClosedLoop.run`). The estimate is
clipped to ±:data:`BIAS_LIMIT_RAD_S2`: a sensor fault may bend the prediction, not break it. It
acts on the prediction only: the inputs sent stay within their bounds whatever d̂ is.
"""

from __future__ import annotations

import casadi as cs
import numpy as np

from hneuro.model.layout import NQ, V
from hneuro.solvers.buffered import BufferedFunction

# 4× the default swing's peak |q̈_d| (~54 rad/s²): more than any model error of mismatch.toml's
# ranges asks for, and a bound on what a faulty rate sensor can do to the prediction.
BIAS_LIMIT_RAD_S2 = 200.0


class AccelerationBiasObserver:
    """Estimate of the model's joint-acceleration error d̂ (NQ,) [rad/s²]; built once per model.

    ``integrator``: the OCP's interval on the actuator inputs, (x, u, p) -> (x_end, …)
    (:meth:`~hneuro.control.problem.MpcProblem.model_integrator`); ``bias``: the slice of p
    that carries d̂; ``dt``: the control step [s]; ``time_constant_s``: τ [s], 0 turns the
    observer off (d̂ stays 0).
    """

    def __init__(self, integrator: cs.Function, bias: slice, dt: float,
                 time_constant_s: float):
        # through numpy buffers: 0.1 ms a call, not 0.3 ms through DMs (experiments/tail_speed)
        self.F, self.bias, self.dt = BufferedFunction(integrator), bias, float(dt)
        self.set_time_constant(time_constant_s)
        self.reset()

    def set_time_constant(self, time_constant_s: float) -> None:
        """τ [s] of the next swings (0: off); nothing is rebuilt."""
        self.time_constant_s = float(time_constant_s)
        self.gain = min(1.0, self.dt / self.time_constant_s) if self.enabled else 0.0

    @property
    def enabled(self) -> bool:
        return self.time_constant_s > 0.0

    def reset(self) -> None:
        """Forget the estimate (before a new swing)."""
        self.d = np.zeros(NQ)
        self.d_inf = 0.0  # the largest |d̂| since [rad/s²]

    def update(self, s_prev: np.ndarray, u: np.ndarray, p: np.ndarray,
               s_now: np.ndarray) -> np.ndarray:
        """One control step: the believed state at its start s_prev (16,), the input sent u (6,),
        its parameter row p and the believed state now s_now (16,). Returns d̂ (NQ,) [rad/s²]."""
        if not self.enabled:
            return self.d
        p = np.array(p, float)
        p[self.bias] = self.d
        predicted = self.F(s_prev, u, p)[0].ravel()
        innovation = (np.asarray(s_now)[V] - predicted[V]) / self.dt
        if np.all(np.isfinite(innovation)):  # a non-finite measurement teaches nothing
            self.d = np.clip(self.d + self.gain * innovation, -BIAS_LIMIT_RAD_S2,
                             BIAS_LIMIT_RAD_S2)
            self.d_inf = max(self.d_inf, float(np.max(np.abs(self.d))))
        return self.d
