"""The hybrid neuroprosthesis as one dynamical system (do-mpc's "model").

State s (16) = [q (3) rad, q̇ (3) rad/s, a (6) activations, μ (4) fatigue of kf, ke, pf, df];
input u (6) normalized, ACTUATORS order. The nominal dynamics (d = 0):

    M(q) q̈ + h(q, q̇) + F(q, q̇) = b(q, q̇) μ a,    ȧ = (u − a)/T_act,    μ̇ = (2).

:class:`Neuroprosthesis` builds every casadi Function once: ``ode`` (symbolic twin, used by the
MPC) and ``rates`` (everything but the rigid-body solve, used with Pinocchio's ABA by the plant).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as cs
import numpy as np

from hneuro.io.names import FES_MUSCLES
from hneuro.io.subject import Subject
from hneuro.model.activation import activation_rate
from hneuro.model.actuation import activation_time_constants, actuator_bounds, b_matrix, full_mu
from hneuro.model.fatigue import fatigue_rate
from hneuro.model.layout import FES_INDEX, MU, NA, NS, A, Q, V
from hneuro.model.leg import Leg
from hneuro.model.muscles import passive_torque


@dataclass(frozen=True)
class FatigueParams:
    """Per FES muscle (kf, ke, pf, df): T_f, T_r [s], μ_min."""

    T_f: np.ndarray
    T_r: np.ndarray
    mu_min: np.ndarray


class Neuroprosthesis:
    """Leg + actuators + activation + fatigue of one subject; casadi Functions built once."""

    def __init__(self, subject: Subject, leg: Leg | None = None):
        self.subject = subject
        self.leg = leg or Leg.from_subject(subject)
        self.T_act = activation_time_constants(subject)
        self.u_min, self.u_max = actuator_bounds()
        m = subject.muscles
        self.fatigue = FatigueParams(
            T_f=np.array([m[g].T_f_s for g in FES_MUSCLES]),
            T_r=np.array([m[g].T_r_s for g in FES_MUSCLES]),
            mu_min=np.array([m[g].mu_min for g in FES_MUSCLES]),
        )

    # -------------------------------------------------------------- symbolic pieces
    def actuation_terms(self, q, v, a, mu4):
        """(Γ, F, b): active torque b μ a, passive torque F, and b itself (casadi)."""
        b = b_matrix(q, v, self.subject)
        gamma = b @ (full_mu(mu4) * a)
        return gamma, passive_torque(q, v, self.subject.passive), b

    def side_rates(self, s, u):
        """(net torque Γ − F, ȧ, μ̇) for state s and held input u (casadi)."""
        q, v, a, mu = s[Q], s[V], s[A], s[MU]
        gamma, F, _ = self.actuation_terms(q, v, a, mu)
        a_dot = activation_rate(a, u, cs.DM(self.T_act))
        mu_dot = fatigue_rate(mu, a[FES_INDEX.tolist()], cs.DM(self.fatigue.T_f),
                              cs.DM(self.fatigue.T_r), cs.DM(self.fatigue.mu_min))
        return gamma - F, a_dot, mu_dot

    @functools.cached_property
    def _functions(self) -> dict[str, cs.Function]:
        s = cs.SX.sym("s", NS)
        u = cs.SX.sym("u", NA)
        tau, a_dot, mu_dot = self.side_rates(s, u)
        fns = self.leg.casadi()
        M = fns["M"](s[Q])
        qdd = cs.solve(M, tau - fns["h"](s[Q], s[V]))
        ode = cs.vertcat(s[V], qdd, a_dot, mu_dot)
        q, v = cs.SX.sym("q", 3), cs.SX.sym("v", 3)
        return {
            "ode": cs.Function("ode", [s, u], [ode], ["s", "u"], ["s_dot"]),
            "rates": cs.Function("rates", [s, u], [tau, a_dot, mu_dot], ["s", "u"],
                                 ["tau", "a_dot", "mu_dot"]),
            "b": cs.Function("b", [q, v], [b_matrix(q, v, self.subject)], ["q", "v"], ["b"]),
            "F": cs.Function("F", [q, v], [passive_torque(q, v, self.subject.passive)],
                             ["q", "v"], ["F"]),
        }

    def function(self, name: str) -> cs.Function:
        """casadi Function ``ode`` (s, u) -> ṡ, ``rates``, ``b`` (q, v) or ``F`` (q, v)."""
        return self._functions[name]

    # -------------------------------------------------------------- numeric helpers
    def b(self, q, v) -> np.ndarray:
        """b(q, q̇) (3x6)."""
        return self._functions["b"](q, v).full()

    def passive(self, q, v) -> np.ndarray:
        """F(q, q̇) (3,) [N·m]."""
        return self._functions["F"](q, v).full().ravel()

    def clip_state(self, s: np.ndarray) -> np.ndarray:
        """Physical ranges: activations within their bounds, μ in [μ_min, 1] (in place)."""
        np.clip(s[A], self.u_min, self.u_max, out=s[A])
        np.clip(s[MU], self.fatigue.mu_min, 1.0, out=s[MU])
        return s
