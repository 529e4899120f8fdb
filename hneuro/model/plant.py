"""The true plant (do-mpc's "simulator"): Pinocchio forward dynamics plus disturbance.

:meth:`Plant.step` holds an input over one control step and integrates the state with classical
RK4 at ``dt_int`` (1 ms by default, finer than any control step), recording every integrator
sample so clearance can be checked at least every millisecond. Activations are kept within their
bounds and μ within [μ_min, 1] after every sub-step, as physics does.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import casadi as cs
import numpy as np

from hneuro.io.scenario import NO_DISTURBANCE, Disturbance
from hneuro.model.disturbance import DisturbanceSampler
from hneuro.model.layout import FES_INDEX, MU, NA, NS, STATE_NAMES, A, Q, V
from hneuro.model.system import Neuroprosthesis


class PlantDiverged(RuntimeError):
    """The integrated state became non-finite; ``t`` [s] and the last finite ``state``."""

    def __init__(self, t: float, state: np.ndarray, bad: list[str]):
        self.t, self.state, self.bad = t, state, bad
        super().__init__(f"plant state became non-finite at t = {t:.4f} s "
                         f"({', '.join(bad[:4])}{' …' if len(bad) > 4 else ''})")


@dataclass
class PlantStep:
    """What one control step produced: the final state and every integrator sample."""

    state: np.ndarray  # (16,)
    times: np.ndarray  # (n + 1,) [s], first = start of the step
    samples: np.ndarray  # (n + 1, 16)
    saturated: bool  # the input had to be clipped to its bounds


class _Rates:
    """The system's ``rates`` (s, u) → (net torque Γ − F, ȧ, μ̇) on numpy arrays, through
    casadi's buffer interface: the same Function evaluated, without converting arguments and
    results to casadi matrices — which cost 93 µs of its 95 µs per call, four calls per RK4
    step (the calibration's 3 minutes took 38 s). Not thread-safe: one per plant."""

    def __init__(self, system: Neuroprosthesis):
        s, u = cs.SX.sym("s", NS), cs.SX.sym("u", NA)
        flat = cs.Function("rates_flat", [s, u], [cs.vertcat(*system.function("rates")(s, u))])
        self._s, self._u = np.zeros(NS), np.zeros(NA)
        self._out = np.zeros(flat.size1_out(0))
        buf, self._eval = flat.buffer()
        buf.set_arg(0, memoryview(self._s))
        buf.set_arg(1, memoryview(self._u))
        buf.set_res(0, memoryview(self._out))
        self._buf = buf  # the buffers live as long as this object
        nq = Q.stop
        self._split = (slice(0, nq), slice(nq, nq + NA), slice(nq + NA, None))

    def __call__(self, s: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
        self._s[:] = s
        self._u[:] = u
        self._eval()
        out = self._out.copy()
        return tuple(out[k] for k in self._split)


class Plant:
    """Integrates the true hybrid-neuroprosthesis dynamics; reuses one Pinocchio Data."""

    def __init__(self, system: Neuroprosthesis, disturbance: Disturbance = NO_DISTURBANCE,
                 dt_int: float = 1e-3, fes_delay_s: float = 0.0):
        if not dt_int > 0:
            raise ValueError(f"dt_int must be positive, got {dt_int}")
        if not fes_delay_s >= 0:
            raise ValueError(f"fes_delay_s must be non-negative, got {fes_delay_s}")
        self.system = system
        self.leg = system.leg
        self.dt_int = dt_int
        # Electromechanical delay: an FES command reaches the muscle this many integration
        # steps late (the motors act at once). The queue holds the commands in flight.
        self.fes_lag = int(round(fes_delay_s / dt_int))
        self._in_flight: deque[np.ndarray] = deque()
        self.disturbance = DisturbanceSampler(disturbance)
        self._rates = _Rates(system)
        self.state = np.zeros(NS)
        self.t = 0.0

    def reset(self, state, t0: float = 0.0) -> None:
        s = np.array(state, dtype=float)
        if s.shape != (NS,) or not np.all(np.isfinite(s)):
            raise ValueError(f"plant state must be {NS} finite numbers")
        self.state = self.system.clip_state(s)
        self.t = float(t0)
        # Before t0 the muscles were driven at their initial activation (a steady start).
        self._in_flight = deque([self.state[A][FES_INDEX].copy()] * self.fes_lag)

    def derivative(self, t: float, s: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ṡ of the true plant at time t [s] (disturbance included)."""
        tau, a_dot, mu_dot = self._rates(s, u)
        q, v = s[Q], s[V]
        qdd = self.leg.forward_dynamics(q, v, tau)
        d = self.disturbance
        out = np.empty(NS)
        out[Q] = v
        out[V] = qdd + d.accel(t)
        out[A] = a_dot + d.activation(t)
        out[MU] = mu_dot + d.fatigue(t, FES_INDEX)
        return out

    def step(self, u, dt: float) -> PlantStep:
        """Hold input ``u`` (6,) for ``dt`` [s]. Non-finite input raises; out-of-range saturates.

        A non-finite state raises :class:`PlantDiverged`; the plant then holds the last finite
        state and its time."""
        u = np.asarray(u, dtype=float)
        if u.shape != (6,) or not np.all(np.isfinite(u)):
            raise ValueError(f"plant input must be 6 finite numbers, got {u}")
        sys = self.system
        u_sat = np.clip(u, sys.u_min, sys.u_max)
        n = max(1, int(round(dt / self.dt_int)))
        h = dt / n
        s = self.state.copy()
        t = self.t
        times = t + h * np.arange(n + 1)
        samples = np.empty((n + 1, NS))
        samples[0] = s
        f = self.derivative
        u_now = u_sat
        for i in range(n):
            if self.fes_lag:
                self._in_flight.append(u_sat[FES_INDEX])
                u_now = u_sat.copy()
                u_now[FES_INDEX] = self._in_flight.popleft()
            k1 = f(t, s, u_now)
            k2 = f(t + 0.5 * h, s + 0.5 * h * k1, u_now)
            k3 = f(t + 0.5 * h, s + 0.5 * h * k2, u_now)
            k4 = f(t + h, s + h * k3, u_now)
            s_new = sys.clip_state(s + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4))
            t = times[i + 1]
            if not np.all(np.isfinite(s_new)):  # stop here: the last finite state is kept
                self.state, self.t = s, float(times[i])
                raise PlantDiverged(float(t), s.copy(),
                                    [STATE_NAMES[j] for j in np.flatnonzero(~np.isfinite(s_new))])
            s = s_new
            samples[i + 1] = s
        self.state, self.t = s, float(times[-1])
        return PlantStep(s.copy(), times, samples, bool(np.any(u_sat != u)))
