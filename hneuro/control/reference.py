"""The swing-phase reference: desired joint path q_d(t), toe path z_d(t), activations a_d(t).

q_d is a C² cubic spline through physiological swing keyframes (docs/parameters.md: toe-off,
initial, mid and terminal swing) with zero velocity at both ends, held at the landing posture
after the swing. z_d = fk(q_d) with ż_d = J q̇_d and z̈_d = J q̈_d + J̇ q̇_d (Pinocchio). a_d(t)
is a bounded least-squares allocation of the inverse-dynamics torque τ_d = M q̈_d + h + F over
the six actuators (one small ProxQP per sample): an equality allocation is infeasible wherever
actuators saturate. The reference is checked for feasibility: where the allocation leaves more
than ``torque_tolerance`` unmet, :class:`ConfigError` explains which joint lacks how much torque.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import proxsuite
from scipy.interpolate import CubicSpline

from hneuro.io.errors import ConfigError
from hneuro.io.names import JOINTS
from hneuro.io.scenario import SwingSpec
from hneuro.model.system import Neuroprosthesis


@dataclass
class ReferenceSamples:
    """The reference on a time grid (rows = times)."""

    t: np.ndarray  # (n,) [s]
    q: np.ndarray  # (n, 3) [rad]
    dq: np.ndarray  # (n, 3) [rad/s]
    z: np.ndarray  # (n, 2) [m]
    dz: np.ndarray  # (n, 2) [m/s]
    ddz: np.ndarray  # (n, 2) [m/s²]
    tau: np.ndarray  # (n, 3) [N·m] inverse-dynamics torque
    a: np.ndarray  # (n, 6) bounded least-squares activations
    residual: np.ndarray  # (n, 3) [N·m] torque the allocation leaves unmet


class Reference:
    """Desired swing of one subject; evaluate anywhere with :meth:`sample`."""

    def __init__(self, system: Neuroprosthesis, spec: SwingSpec | None = None,
                 mu_d: np.ndarray | None = None, activation_penalty: float = 1e-3,
                 torque_scale_Nm: float = 10.0, file: str | Path | None = None):
        # ``file``: where the swing's settings come from, named by every error about them.
        self.system, self.file = system, file
        self.spec = spec = spec or SwingSpec()
        self.mu_d = np.ones(6) if mu_d is None else np.asarray(mu_d, float)  # (6,), motors 1
        frames = np.array(spec.keyframes_deg, dtype=float)
        if frames.ndim != 2 or frames.shape[1] != 4 or frames.shape[0] < 2:
            raise ValueError("keyframes need rows of (fraction, hip, knee, ankle)")
        times = frames[:, 0] * spec.duration_s
        q_frames = np.deg2rad(frames[:, 1:])
        if spec.landing_point_m is not None:
            q_frames[-1] = self._landing_posture(q_frames[-1], np.asarray(spec.landing_point_m))
        self._spline = CubicSpline(times, q_frames, bc_type="clamped")
        self._peak_qdd = float(np.abs(self._spline(times, 2)).max())
        self.duration = spec.duration_s
        self.landing_point = system.leg.fk(q_frames[-1])
        self._lam = activation_penalty
        self._w = 1.0 / torque_scale_Nm
        self._qp = proxsuite.proxqp.dense.QP(6, 0, 0, True)  # box-constrained, built once
        self._qp_ready = False

    def _landing_posture(self, q_end: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Hip and knee angles putting the toe at ``target`` (ankle kept), Gauss–Newton from
        the last keyframe, then from a flexed knee: near a straight knee the first start can
        converge to the hyperextended branch of the inverse kinematics."""
        leg = self.system.leg
        for knee_offset in (0.0, np.deg2rad(30.0)):
            q = q_end.copy()
            q[1] += knee_offset
            for _ in range(50):
                err = target - leg.fk(q)
                if np.linalg.norm(err) < 1e-10:
                    break
                Jhk = leg.J(q)[:, :2]
                q[:2] += np.linalg.solve(Jhk, err)
            if np.linalg.norm(target - leg.fk(q)) <= 1e-6 and 0.0 <= q[1] <= np.deg2rad(130):
                return q
        raise ConfigError(self.file, "swing.landing_point_m",
                          f"toe cannot reach {target.tolist()} m with the knee in its range")

    def joint(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, q̇_d, q̈_d) at times t [s] (array), held after the swing."""
        t = np.atleast_1d(np.asarray(t, float))
        tc = np.clip(t, 0.0, self.duration)
        moving = ((t >= 0.0) & (t <= self.duration))[:, None]
        return (self._spline(tc), self._spline(tc, 1) * moving, self._spline(tc, 2) * moving)

    def peak_acceleration(self) -> float:
        """The swing's largest |q̈_d| over time and joints [rad/s²]: the cubic spline's q̈ is
        piecewise linear, so its extremes lie on the knots (the keyframe times)."""
        return self._peak_qdd

    def _allocate(self, B: np.ndarray, tau: np.ndarray) -> np.ndarray:
        W = self._w * (B * self.mu_d)
        H = W.T @ W + self._lam * np.eye(6)
        g = -W.T @ (self._w * tau)
        qp = self._qp
        lo, hi = self.system.u_min, self.system.u_max
        if not self._qp_ready:
            qp.settings.eps_abs = 1e-10
            qp.init(H=H, g=g, l_box=lo, u_box=hi)
            self._qp_ready = True
        else:
            qp.update(H=H, g=g)
        qp.solve()
        return np.clip(qp.results.x, lo, hi)

    def sample(self, t) -> ReferenceSamples:
        """The reference at times ``t`` [s]."""
        t = np.atleast_1d(np.asarray(t, float))
        q, dq, ddq = self.joint(t)
        leg, sys = self.system.leg, self.system
        n = len(t)
        z, dz, ddz = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
        tau, a, res = np.empty((n, 3)), np.empty((n, 6)), np.empty((n, 3))
        for i in range(n):
            J = leg.J(q[i])
            z[i] = leg.fk(q[i])
            dz[i] = J @ dq[i]
            ddz[i] = J @ ddq[i] + leg.Jdot_v(q[i], dq[i])
            tau[i] = leg.M(q[i]) @ ddq[i] + leg.h(q[i], dq[i]) + sys.passive(q[i], dq[i])
            B = sys.b(q[i], dq[i])
            a[i] = self._allocate(B, tau[i])
            res[i] = tau[i] - (B * self.mu_d) @ a[i]
        return ReferenceSamples(t, q, dq, z, dz, ddz, tau, a, res)

    def check_feasible(self, dt: float = 0.01, torque_tolerance_Nm: float = 2.0
                       ) -> ReferenceSamples:
        """Raise ConfigError if the actuators cannot produce the desired swing's torque."""
        samples = self.sample(np.arange(0.0, self.duration + 1e-9, dt))
        worst = np.abs(samples.residual).max(axis=0)
        j = int(np.argmax(worst))
        if worst[j] > torque_tolerance_Nm:
            need = np.abs(samples.tau[:, j]).max()
            raise ConfigError(self.file, "swing.duration_s",
                              f"{self.system.subject.name}'s {self.duration:g} s swing needs up "
                              f"to {need:.1f} N·m at the {JOINTS[j]}; the actuators leave "
                              f"{worst[j]:.1f} N·m unmet — lengthen the swing or strengthen "
                              f"the actuators")
        return samples
