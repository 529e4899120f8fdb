"""The person, estimated from the measured motion: an extended Kalman filter on the MPC's model.

The open-loop estimate (:mod:`hneuro.control.estimator`) runs the model from the inputs sent and
never looks at the leg; a weaker muscle or a heavier shank stays invisible to it. This filter
predicts with the same RK4 interval the OCP uses (its model, with the subject's numbers θ as an
input) and corrects with the measured q and q̇, estimating at once

- the state s = [q, q̇, a (6), μ (4)] (16), and
- ϑ (10): the logarithm of the person's numbers over the file's, for what varies most between
  people and within a session (:data:`PARAMETERS`): each FES muscle's peak torque τ_max, the
  leg links' masses (mass and inertia together: a heavier person), the passive torque's scale,
  and the ankle muscles' fatigue and recovery time constants T_f and T_r, on which how far μ
  falls and how fast it comes back depend (left out, T_r's ×0.5–2 made μ̂ wrong by ~0.002
  over one swing of rest-like recovery, with a σ_μ that did not know it).

θ(ϑ) = θ₀ · exp(W ϑ), W a 0/1 map from ϑ to θ's entries (:func:`parameter_map`), so the filter's
transition is one casadi Function of (z = [s, ϑ], u, p) that returns its own Jacobian Φ: built
and compiled once per model structure, like the OCP's. The parameters are constant but for a
slow random walk (``[estimator] parameter_drift_per_sqrt_s``); what the model leaves out of the
joint accelerations (FES delay, activation and inertia errors, the disturbance) is process noise
on q̈, and measurement noise is the scenario's ``[sensing]`` noise (with floors, an encoder's
resolution).

μ and τ_max enter the torque as a product, so one swing cannot tell a tired muscle from a weak
one; the filter knows that (its covariance keeps the product's direction uncertain), and the
margins (:mod:`hneuro.control.margins`) act on what it does not know rather than on a point
estimate. The prior is the subject file's numbers with the scenario's σ, or an identification's
standard errors (:func:`prior_std`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import casadi as cs
import numpy as np

from hneuro.control.kalman import ExtendedKalmanFilter
from hneuro.control.problem import ParamLayout
from hneuro.io.errors import ConfigError
from hneuro.io.names import ANKLE_MUSCLES, ESTIMATED_PARAMETERS, FES_MUSCLES
from hneuro.io.scenario import EstimatorSpec, SensingSpec
from hneuro.model.layout import FES_INDEX, MU, MUSCLE, NA, NQ, NS, A, Q, V
from hneuro.model.numbers import SubjectNumbers
from hneuro.model.rest import rest_activation, rest_fatigue
from hneuro.model.system import Neuroprosthesis

#: The estimated log-parameters, in ϑ's order.
PARAMETERS = ESTIMATED_PARAMETERS
N_PARAM = len(PARAMETERS)
N_FES = len(FES_MUSCLES)
#: z = [s (16), w (4): the FES commands as they reach the muscles, ϑ (10), ln τ_d]
W_CMD = slice(NS, NS + N_FES)
THETA = slice(W_CMD.stop, W_CMD.stop + N_PARAM)
LAG = THETA.stop
NZ = LAG + 1
LAG_FLOOR_S = 1e-6  # τ_d of a loop without FES delay: w lags u by 5e-5 of a step
#: ϑ is kept within ln(1/5) … ln(5): a person five times stronger than the file is a wrong file.
LOG_PARAMETER_LIMIT = float(np.log(5.0))
Q_NOISE_FLOOR_RAD = 1e-4  # an encoder's resolution (~0.006°): the filter never trusts q more
DQ_NOISE_FLOOR_RAD_S = 1e-3
_INERTIAL = ("mass", "ixx", "ixy", "ixz", "iyy", "iyz", "izz")
# θ's entry each parameter is reported against (the truth a campaign compares with)
_REPRESENTATIVE = {**{f"tau_max_{g}": f"muscles.{g}.tau_max_Nm" for g in FES_MUSCLES},
                   "passive": "passive.scale",
                   **{f"T_f_{g}": f"muscles.{g}.T_f_s" for g in ANKLE_MUSCLES},
                   **{f"T_r_{g}": f"muscles.{g}.T_r_s" for g in ANKLE_MUSCLES}}


def parameter_map(numbers: SubjectNumbers) -> np.ndarray:
    """W (θ's size, :data:`N_PARAM`): which of θ's entries each log-parameter scales."""
    W = np.zeros((numbers.size, N_PARAM))
    col = {name: i for i, name in enumerate(PARAMETERS)}
    for i, name in enumerate(numbers.names):
        parts = name.split(".")
        if parts[0] == "urdf" and parts[1] == "link" and parts[-1] in _INERTIAL:
            W[i, col["mass"]] = 1.0
        for p, entry in _REPRESENTATIVE.items():
            if name == entry:
                W[i, col[p]] = 1.0
    return W


def log_ratios(model: SubjectNumbers, person: SubjectNumbers) -> np.ndarray:
    """ϑ of ``person`` against ``model`` (:data:`PARAMETERS` order): the log of each
    representative number's ratio, and for ``mass`` that of the leg links' total mass."""
    def total_mass(n: SubjectNumbers) -> float:
        return sum(v for k, v in zip(n.names, n.values, strict=True)
                   if k.startswith("urdf.link.") and k.endswith(".mass"))
    index = {k: i for i, k in enumerate(model.names)}
    out = []
    for p in PARAMETERS:
        if p == "mass":
            out.append(np.log(total_mass(person) / total_mass(model)))
        else:
            i = index[_REPRESENTATIVE[p]]
            out.append(np.log(person.values[i] / model.values[i]))
    return np.array(out)


def transition_function(integrator: cs.Function, layout: ParamLayout, W: np.ndarray,
                        dt: float) -> cs.Function:
    """(z (NZ), u (NA), p) -> (z_next, Φ = ∂z_next/∂z): the OCP's interval with θ = θ₀ ·
    exp(W ϑ), θ₀ being the subject block of the parameter row p, and the stimulation reaching
    the muscles through a first-order lag w of time constant τ_d = exp(z[LAG]) (the FES
    delay's simplest model the filter can estimate): the muscles get w's mean over the step,
    held, as the OCP holds u. ϑ and τ_d are constant; ``dt`` [s] is the interval's length."""
    sub = layout.slices["subject"]
    if sub.stop != layout.size:
        raise ValueError("the subject's numbers must be the parameter row's last block")
    z, u, p = cs.SX.sym("z", NZ), cs.SX.sym("u", NA), cs.SX.sym("p", layout.size)
    x, w, th, tau_d = z[:NS], z[W_CMD], z[THETA], cs.exp(z[LAG])
    theta = p[sub] * cs.exp(cs.DM(W) @ th)
    fes = FES_INDEX.tolist()
    u_fes = u[fes]
    decay = cs.exp(-dt / tau_d)
    w_end = u_fes + (w - u_fes) * decay
    w_mean = u_fes + (w - u_fes) * tau_d / dt * (1.0 - decay)
    u_eff = cs.SX(u)
    for i, j in enumerate(fes):
        u_eff[j] = w_mean[i]
    x_end = integrator(x, u_eff, cs.vertcat(p[:sub.start], theta))[0]
    z_next = cs.vertcat(x_end, w_end, th, z[LAG])
    # Φ by reverse mode (one adjoint sweep per state the step moves): 90k instructions with
    # z_next against 287k by casadi's default choice, forward mode over z's 31 directions, so
    # 25 instead of 60 µs per Jacobian, ×21 per step with the margins (experiments/tail_speed).
    # The same derivative; its rounding differs in the last bits.
    Phi = cs.jacobian(z_next, z, {"helper_options": {"ad_weight": 1.0, "ad_weight_sp": 1.0}})
    return cs.Function("ekf_step", [z, u, p], [z_next, Phi],
                       ["z", "u", "p"], ["z_next", "Phi"])


def prior_std(spec: EstimatorSpec, numbers: SubjectNumbers) -> np.ndarray:
    """σ of ϑ's prior (:data:`PARAMETERS` order): the scenario's, except where
    ``spec.identification`` names an identification.json whose standard error of a
    parameter's number is finite (σ ≈ SE ÷ estimate, the log's first-order SE)."""
    std = np.array([*(spec.tau_max_log_std,) * len(FES_MUSCLES), spec.mass_log_std,
                    spec.passive_log_std, *(spec.T_f_log_std,) * len(ANKLE_MUSCLES),
                    *(spec.T_r_log_std,) * len(ANKLE_MUSCLES)])
    if not spec.identification:
        return std
    path = Path(spec.identification)
    try:
        rows = json.loads(path.read_text())["estimates"]
        by_key = {r["key"]: r for r in rows}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(path, "estimates", f"not an identification.json ({exc})") from None

    def relative_se(key: str) -> float | None:
        r = by_key.get(key)
        if not r or not r.get("identifiable") or not r.get("std_error") or not r.get("estimate"):
            return None
        return abs(float(r["std_error"]) / float(r["estimate"]))

    for i, p in enumerate(PARAMETERS):
        if p == "mass":  # the links together: the mean of the segments' relative errors
            found = [x for x in (relative_se(k) for k in by_key
                                 if k.startswith("segments.") and k.endswith(".mass_kg"))
                     if x is not None]
            se = float(np.mean(found)) if found else None
        else:
            se = relative_se(_REPRESENTATIVE[p])
        if se is not None:
            std[i] = se
    return std


@dataclass
class FilterState:
    """What a session carries between swings: the filter's mean z (NZ,) and covariance P."""

    z: np.ndarray
    P: np.ndarray


class PersonEstimator:
    """The EKF of one model (built once per loop): :meth:`configure` with a scenario,
    :meth:`reset` at each swing's start (with a session's carried :class:`FilterState`), then
    :meth:`update` with each measurement and :meth:`advance` with each input sent. ``a``,
    ``mu`` (the estimates the controller works from), ``theta`` (the model's numbers θ(ϑ̂))
    and their standard deviations."""

    def __init__(self, system: Neuroprosthesis, integrator: cs.Function, layout: ParamLayout,
                 dt: float, *, compiled: bool = True):
        self.system, self.layout, self.dt = system, layout, float(dt)
        self.theta0 = np.asarray(system.numbers.values, float)
        self.W = parameter_map(system.numbers)
        step = transition_function(integrator, layout, self.W, self.dt)
        if compiled:
            from hneuro.solvers.codegen import compile_function
            step = compile_function(step)
        self.step = step
        H = np.zeros((2 * NQ, NZ))
        H[:NQ, Q], H[NQ:, V] = np.eye(NQ), np.eye(NQ)
        lo, hi = np.full(NZ, -np.inf), np.full(NZ, np.inf)
        lo[A], hi[A] = system.u_min, system.u_max
        lo[MU], hi[MU] = system.fatigue.mu_min, 1.0
        lo[W_CMD], hi[W_CMD] = system.u_min[FES_INDEX], system.u_max[FES_INDEX]
        lo[THETA], hi[THETA] = -LOG_PARAMETER_LIMIT, LOG_PARAMETER_LIMIT
        lo[LAG], hi[LAG] = np.log(LAG_FLOOR_S), np.log(0.2)
        self.filter = ExtendedKalmanFilter(self.step, H, lambda z: np.clip(z, lo, hi))
        self._consider = np.ones(NZ, bool)  # learn = false: only q, q̇ are corrected
        self._consider[Q], self._consider[V] = False, False
        self.configure(EstimatorSpec(), SensingSpec())

    # ------------------------------------------------------------ settings
    def configure(self, spec: EstimatorSpec, sensing: SensingSpec) -> None:
        """The scenario's ``[estimator]`` and ``[sensing]`` (noise levels): the prior and the
        noise covariances; nothing is rebuilt."""
        self.spec, self.sensing = spec, sensing
        self.prior_std = prior_std(spec, self.system.numbers)
        sq = max(sensing.q_noise_rad, Q_NOISE_FLOOR_RAD)
        sv = max(sensing.dq_noise_rad_s, DQ_NOISE_FLOOR_RAD_S)
        self.R = np.diag([sq**2] * NQ + [sv**2] * NQ)
        Qn = np.zeros((NZ, NZ))
        acc, h = spec.accel_noise_rad_s2, self.dt
        for j in range(NQ):  # a q̈ held over the step: q gains h²/2, q̇ h of it
            qi, vi = Q.start + j, V.start + j
            Qn[qi, qi], Qn[vi, vi] = (acc * h * h / 2) ** 2, (acc * h) ** 2
            Qn[qi, vi] = Qn[vi, qi] = acc**2 * h**3 / 2
        Qn[A, A] = np.eye(NA) * (spec.activation_noise_per_s * h) ** 2
        Qn[THETA, THETA] = np.eye(N_PARAM) * spec.parameter_drift_per_sqrt_s**2 * h
        self.Q = Qn

    def lag_prior(self) -> tuple[float, float]:
        """(mean, σ) of ln τ_d: the scenario's FES delay (a floor for none)."""
        spec = self.spec
        if spec.fes_delay_s <= LAG_FLOOR_S:
            return float(np.log(LAG_FLOOR_S)), 0.0
        return float(np.log(spec.fes_delay_s)), spec.fes_delay_log_std

    # ------------------------------------------------------------ swings
    def reset(self, s0: np.ndarray, carried: FilterState | None = None) -> None:
        """Start a swing from the believed toe-off state ``s0`` (16,): the prior, or a
        session's filter after the rest before (``carried``; q, q̇ from ``s0``)."""
        if carried is not None:
            z0, P0 = carried.z.copy(), carried.P.copy()
            z0[:NS] = s0
        else:
            lag, lag_std = self.lag_prior()
            z0 = np.concatenate([s0, s0[A][FES_INDEX], np.zeros(N_PARAM), [lag]])
            P0 = np.zeros((NZ, NZ))
            P0[MU, MU] = np.eye(N_FES) * self.spec.mu_std**2
            P0[THETA, THETA] = np.diag(self.prior_std**2)
            P0[LAG, LAG] = lag_std**2
        P0[Q, :], P0[:, Q], P0[V, :], P0[:, V] = 0.0, 0.0, 0.0, 0.0
        P0[Q, Q] = self.R[:NQ, :NQ]
        P0[V, V] = self.R[NQ:, NQ:]
        self.filter.reset(z0, P0)

    def state(self) -> FilterState:
        """The filter as a session carries it into the next swing."""
        return FilterState(self.filter.z.copy(), self.filter.P.copy())

    def after_rest(self, state: FilterState, u_rest: np.ndarray, t: float) -> FilterState:
        """The filter after a session's rest of ``t`` [s] with ``u_rest`` (6,) held (the stance,
        :mod:`hneuro.model.rest`), nothing measured: a and μ follow the model at the estimated
        fatigue times, their deviations decay as the rest's own solution does (∂μ(t)/∂μ(0) =
        e^(−Λ(t)), ∂a(t)/∂a(0) = e^(−t/T_act)), the lagged commands reach u_rest and the
        parameters keep their estimate, their drift added."""
        z, P = state.z.copy(), state.P.copy()
        sys, fes = self.system, FES_INDEX
        fat = sys.fatigue
        T_f, T_r = fat.T_f.copy(), fat.T_r.copy()
        for g in ANKLE_MUSCLES:
            T_f[MUSCLE[g]] *= np.exp(z[THETA][PARAMETERS.index(f"T_f_{g}")])
            T_r[MUSCLE[g]] *= np.exp(z[THETA][PARAMETERS.index(f"T_r_{g}")])
        u_rest = np.asarray(u_rest, float)

        def mu_after(mu0):
            return rest_fatigue(mu0, z[A][fes], u_rest[fes], t, sys.T_act[fes], T_f, T_r,
                                fat.mu_min)

        mu_end = mu_after(z[MU])
        f = (mu_after(z[MU] + 1e-6) - mu_end) / 1e-6  # e^(−Λ(t)) per muscle
        g = np.exp(-t / sys.T_act)
        scale = np.ones(NZ)
        scale[MU], scale[A], scale[W_CMD] = f, g, 0.0
        P = P * scale[:, None] * scale[None, :]
        P[THETA, THETA] += np.eye(N_PARAM) * self.spec.parameter_drift_per_sqrt_s**2 * t
        z[A] = rest_activation(z[A], u_rest, t, sys.T_act)
        z[MU] = np.clip(mu_end, fat.mu_min, 1.0)
        z[W_CMD] = u_rest[fes]
        return FilterState(z, P)

    def row(self, p: np.ndarray) -> np.ndarray:
        """The filter's parameter row(s) from the controller's ``p`` (np,) or (n, np): the
        file's numbers θ₀ (the filter scales them by exp(W ϑ̂)) and no bias (the filter explains
        the error itself)."""
        row = np.array(p, float)
        row[..., self.layout.slices["subject"]] = self.theta0
        row[..., self.layout.slices["accel_bias"]] = 0.0
        return row

    def update(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Correct with the measured q [rad], q̇ [rad/s]."""
        self.filter.update(np.concatenate([q, dq]), self.R,
                           None if self.spec.learn else self._consider)

    def advance(self, u: np.ndarray, p: np.ndarray) -> None:
        """Predict one step Δt with the input sent ``u`` (6,) and the step's parameter row."""
        u = np.clip(np.asarray(u, float), self.system.u_min, self.system.u_max)
        self.filter.predict(self.Q, u, self.row(p))

    def plan_states(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """z at a plan's first n nodes (n, NZ): X (n + 1, NS), U (n, NA); the lagged commands
        w run forward from the estimate along U, ϑ̂ and τ̂_d held."""
        n = len(U)
        z = self.filter.z
        Z = np.tile(z, (n, 1))
        Z[:, :NS] = X[:n]
        decay = np.exp(-self.dt / np.exp(z[LAG]))
        w = z[W_CMD].copy()
        for j in range(n):
            Z[j, W_CMD] = w
            u = U[j, FES_INDEX]
            w = u + (w - u) * decay
        return Z

    def transitions(self, mapped, Z: np.ndarray, U: np.ndarray,
                    P: np.ndarray) -> np.ndarray:
        """Φ at each of n plan nodes through ``mapped`` (:attr:`step` mapped over n, built once
        by its caller: a casadi Function or a
        :class:`~hneuro.solvers.buffered.BufferedFunction` of one): Z (n, NZ), U (n, NA),
        P (n, np) -> (n, NZ, NZ)."""
        n = len(Z)
        _, Phi = mapped(Z.T, U.T, self.row(P).T)
        return np.asarray(Phi).reshape(NZ, n, NZ).transpose(1, 0, 2)

    # ------------------------------------------------------------ what it believes
    @property
    def a(self) -> np.ndarray:
        return self.filter.z[A].copy()

    @property
    def mu(self) -> np.ndarray:
        return self.filter.z[MU].copy()

    @property
    def mu_std(self) -> np.ndarray:
        return self.filter.std[MU]

    @property
    def log_parameters(self) -> np.ndarray:
        """ϑ̂ (:data:`PARAMETERS` order)."""
        return self.filter.z[THETA].copy()

    @property
    def log_parameter_std(self) -> np.ndarray:
        return self.filter.std[THETA]

    @property
    def fes_lag_s(self) -> float:
        """τ̂_d [s], the estimated lag of the stimulation."""
        return float(np.exp(self.filter.z[LAG]))

    @property
    def theta(self) -> np.ndarray:
        """The model's numbers at the estimate, θ₀ · exp(W ϑ̂)."""
        return self.theta0 * np.exp(self.W @ self.filter.z[THETA])

    @property
    def P(self) -> np.ndarray:
        return self.filter.P
