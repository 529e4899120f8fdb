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
from hneuro.model.numbers import SubjectNumbers


@dataclass(frozen=True)
class FatigueParams:
    """Per FES muscle (kf, ke, pf, df): T_f, T_r [s], μ_min."""

    T_f: np.ndarray
    T_r: np.ndarray
    mu_min: np.ndarray


class Neuroprosthesis:
    """Leg + actuators + activation + fatigue of one subject; casadi Functions built once.

    The equations themselves live in :class:`SymbolicModel`, which takes the subject's numbers
    θ (:class:`~hneuro.model.numbers.SubjectNumbers`) as casadi values: this object's own
    Functions are that model at its numbers; the MPC builds it with θ among its parameters."""

    def __init__(self, subject: Subject, leg: Leg | None = None):
        self.subject = subject
        self.leg = leg or Leg.from_subject(subject)
        self.T_act = np.array(activation_time_constants(subject), float)
        self.u_min, self.u_max = actuator_bounds()
        m = subject.muscles
        self.fatigue = FatigueParams(
            T_f=np.array([m[g].T_f_s for g in FES_MUSCLES]),
            T_r=np.array([m[g].T_r_s for g in FES_MUSCLES]),
            mu_min=np.array([m[g].mu_min for g in FES_MUSCLES]),
        )
        self.numbers = SubjectNumbers.of(subject, self.leg)

    def symbolic(self, theta=None) -> SymbolicModel:
        """The equations with the subject's numbers ``theta`` (casadi SX, e.g. a slice of the
        OCP's parameters; default: this subject's own, as constants)."""
        return SymbolicModel(self, cs.DM(self.numbers.values) if theta is None else theta)

    @functools.cached_property
    def _functions(self) -> dict[str, cs.Function]:
        model = self.symbolic()
        s = cs.SX.sym("s", NS)
        u = cs.SX.sym("u", NA)
        tau, a_dot, mu_dot = model.side_rates(s, u)
        q, v = cs.SX.sym("q", 3), cs.SX.sym("v", 3)
        return {
            "ode": cs.Function("ode", [s, u], [model.ode(s, u)], ["s", "u"], ["s_dot"]),
            "rates": cs.Function("rates", [s, u], [tau, a_dot, mu_dot], ["s", "u"],
                                 ["tau", "a_dot", "mu_dot"]),
            "b": cs.Function("b", [q, v], [model.b(q, v)], ["q", "v"], ["b"]),
            "F": cs.Function("F", [q, v], [model.passive(q, v)], ["q", "v"], ["F"]),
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


class SymbolicModel:
    """The nominal dynamics (d = 0) in casadi, with the subject's numbers θ as values.

    ``theta`` numeric gives a graph with those numbers folded in; symbolic (SX) gives one whose
    generated C is the same for every subject of the structure. Methods take and return casadi
    expressions: the toe's ``fk`` [m] and ``J`` [m/rad], ``M`` [kg·m²], ``h`` [N·m], ``b``
    (3x6) [N·m], ``passive`` F [N·m], ``side_rates`` and ``ode``; ``T_act`` [s] and
    ``fatigue`` are θ's entries."""

    def __init__(self, system: Neuroprosthesis, theta):
        self._rigid, self.subject = system.numbers.split(system.subject, theta)
        self._leg = system.leg.casadi_parametric()
        m = self.subject.muscles
        self.T_act = cs.vertcat(*activation_time_constants(self.subject))
        self.fatigue = FatigueParams(
            T_f=cs.vertcat(*(m[g].T_f_s for g in FES_MUSCLES)),
            T_r=cs.vertcat(*(m[g].T_r_s for g in FES_MUSCLES)),
            mu_min=cs.vertcat(*(m[g].mu_min for g in FES_MUSCLES)),
        )
        self.u_min, self.u_max = system.u_min, system.u_max

    def M(self, q):
        return self._leg["M"](q, self._rigid)

    def h(self, q, v):
        return self._leg["h"](q, v, self._rigid)

    def fk(self, q):
        return self._leg["fk"](q, self._rigid)

    def J(self, q):
        return self._leg["J"](q, self._rigid)

    def b(self, q, v):
        return b_matrix(q, v, self.subject)

    def passive(self, q, v):
        return passive_torque(q, v, self.subject.passive)

    def actuation_terms(self, q, v, a, mu4):
        """(Γ, F, b): active torque b μ a, passive torque F, and b itself."""
        b = self.b(q, v)
        return b @ (full_mu(mu4) * a), self.passive(q, v), b

    def side_rates(self, s, u):
        """(net torque Γ − F, ȧ, μ̇) for state s and held input u."""
        q, v, a, mu = s[Q], s[V], s[A], s[MU]
        gamma, F, _ = self.actuation_terms(q, v, a, mu)
        a_dot = activation_rate(a, u, self.T_act)
        fat = self.fatigue
        mu_dot = fatigue_rate(mu, a[FES_INDEX.tolist()], fat.T_f, fat.T_r, fat.mu_min)
        return gamma - F, a_dot, mu_dot

    def ode(self, s, u):
        """ṡ = [q̇, M⁻¹(Γ − F − h), ȧ, μ̇]."""
        tau, a_dot, mu_dot = self.side_rates(s, u)
        qdd = cs.solve(self.M(s[Q]), tau - self.h(s[Q], s[V]))
        return cs.vertcat(s[V], qdd, a_dot, mu_dot)
