"""The MPC problem of Section IV as a solver-agnostic description (acados-style).

The paper's nominal error state x̄ = [e, r, e_x, μ̃] cannot be propagated alone (M̄_z, b̄_z and J
depend on the joint configuration, which the 2-D endpoint does not fix for a 3-joint leg), so the
OCP predicts the nominal joint-space state s = [q, q̇, a, μ] (16) and evaluates x̄ from (s, t).

Decision: the held input u_k ∈ [u_min, 1] — exactly the stimulation and motor limits. The paper's
continuous law (12), u = ā + T_act(ȧ_v + ν), needs ȧ_v, whose symbolic form dominated the graph
and made the exact Hessian cost seconds per solve (docs/design.md §5). A sampled controller holds u
over the step, so we decide u_k and recover ν_k = (e_x,k+1 − e_x,k)/Δt, the exact discrete form of
(13): same cost, a bijection between u and ν, no ȧ_v in the graph. Activations are integrated
with the rest of the state by the same RK4 sub-steps the plant uses (relative error of the
activation step ≈ (h/T_act)⁵/120: 8e-6 for the 20 ms motors at h = 5 ms, 1e-9 for FES).

Stage cost l Δt = Δt (x̄ᵀQx̄ + νᵀRν); terminal V = ½eᵀe + ½rᵀM̄_z r + ½e_xᵀe_x + ½μ̃ᵀμ̃, both as
least-squares residuals r with cost ½‖r‖² (so the terminal residual is [e, U r, e_x, μ̃], with
UᵀU = M̄_z). Path constraints at every sub-step: the three barrier rows (scaled: h₁ by
1/R², h₂, h₃ by 100), soft with exact L1 slacks. Joint ranges are not OCP rows: the reference is
physiological and Riener's passive moments stiffen steeply at the ends of the range; a row per
joint per sub-step tripled the QP's inequality count for constraints that never became active.

Per-interval parameters (:class:`ParamLayout`) carry the reference at both ends of the interval,
the obstacle, γ, the safety-form flags and the bias observer's estimate of the model's q̈ error
(:mod:`hneuro.control.observer`), so one built solver serves every variant and sweep.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as cs
import numpy as np

from hneuro.control.barriers import (
    barrier_row,
    fatigue_barrier,
    fatigue_robust_term,
    obstacle_barrier,
    obstacle_robust_term,
)
from hneuro.control.coordinates import error_coordinates, task_space_inertia_sqrt
from hneuro.io.names import ANKLE_MUSCLES
from hneuro.io.scenario import ControllerSettings
from hneuro.model.layout import MUSCLE, NA, NQ, NS, Q, V, activation_of, fatigue_of
from hneuro.model.system import Neuroprosthesis, SymbolicModel
from hneuro.solvers.description import OcpDescription, rk4_step

FATIGUE_ROW_SCALE = 100.0  # h₂, h₃ live on a 0.002 scale; bring their rows near unit size


class ParamLayout:
    """Names and slices of the per-interval parameter vector p (39 + the subject's numbers).

    The obstacle is (zc, radius ρ, shape P = [[p₁₁, p₁₂], [p₁₂, p₂₂]] stored as (p₁₁, p₁₂,
    p₂₂)): a disc has P = I (:mod:`hneuro.model.obstacle`); ``obstacle_on`` 0 turns its row
    into 1 ≥ 0, a swing without an obstacle. ``accel_bias`` (rad/s², per joint) is added to
    the model's q̈: the bias observer's estimate of the model error (0: the paper's model).
    ``subject`` (last, ``n_subject`` long): the model subject's numbers θ
    (:class:`~hneuro.model.numbers.SubjectNumbers`), the same on every interval: they are
    inputs, not constants, so one compiled OCP serves every subject of a structure."""

    FIELDS = (("zd0", 2), ("dzd0", 2), ("ad0", 6), ("zd1", 2), ("dzd1", 2), ("ad1", 6),
              ("zc", 2), ("radius", 1), ("gamma1", 1), ("gamma23", 1), ("beta", 1),
              ("rho", 1), ("fatigue_on", 1), ("mu0_pf", 1), ("mu0_df", 1), ("xi_decay", 1),
              ("discrete", 1), ("shape", 3), ("obstacle_on", 1), ("accel_bias", NQ))

    def __init__(self, n_subject: int = 0):
        self.slices: dict[str, slice] = {}
        i = 0
        for name, n in (*self.FIELDS, ("subject", n_subject)):
            self.slices[name] = slice(i, i + n)
            i += n
        self.size = i

    def split(self, p) -> dict:
        return {k: p[s] for k, s in self.slices.items()}


LAYOUT = ParamLayout()  # the fields' slices; a problem's own layout adds its subject block


def _hermite(p0, v0, p1, v1, s, dt):
    """Cubic Hermite value and time derivative at s ∈ [0, 1] over an interval of dt [s]."""
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, \
        s**3 - s**2
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    value = h00 * p0 + h10 * dt * v0 + h01 * p1 + h11 * dt * v1
    rate = (d00 * p0 + d10 * dt * v0 + d01 * p1 + d11 * dt * v1) / dt
    return value, rate


#: Upper bound of robust-relaxed's decay multipliers ω: far beyond any ω the rows need (h > 0
#: scales them), finite so that the QPs stay bounded.
OMEGA_MAX = 1e3
N_BARRIERS = 3  # obstacle, pf and df fatigue: the path rows, and robust-relaxed's ω per stage


@dataclass
class MpcProblem:
    """The built description plus the domain functions the controller and reports need.

    ``relaxed``: the OCP input is [u (6), ω (3)], robust-relaxed's decay multipliers appended to
    the actuator inputs; the controller sends only the first six.
    """

    description: OcpDescription
    layout: ParamLayout
    a_v: cs.Function  # (s, zd, dzd, ad) -> a_v (6,)
    settings: ControllerSettings
    relaxed: bool = False
    backed: bool = False

    def model_integrator(self) -> cs.Function:
        """The OCP's RK4 interval on the actuator inputs alone: (x, u (6), p) -> (x_end,
        X_sub), whatever decision variables beyond them the OCP has (ω do not move the leg)."""
        F = rk4_step(self.description)
        if not self.relaxed:
            return F
        x, u, p = cs.SX.sym("x", NS), cs.SX.sym("u", NA), cs.SX.sym("p", self.layout.size)
        x_end, X_sub = F(x, cs.vertcat(u, cs.DM.ones(N_BARRIERS)), p)
        return cs.Function("rk4", [x, u, p], [x_end, X_sub], ["x", "u", "p"],
                           ["x_end", "X_sub"])

    def predictor(self) -> cs.Function:
        """The model carried forward over a time h [s] up to an interval under a held
        actuator input: (x, u (6), p, h) -> x(h), RK4 in the OCP's number of sub-steps (so no
        coarser than its own; h = Δt is its interval) — latency compensation: where the leg
        will be when a command computed now takes effect."""
        desc = self.description
        n_sub = desc.n_sub
        x, u, p = cs.SX.sym("x", NS), cs.SX.sym("u", NA), cs.SX.sym("p", self.layout.size)
        h = cs.SX.sym("h")
        u_all = cs.vertcat(u, cs.DM.ones(N_BARRIERS)) if self.relaxed else u
        hs, xk = h / n_sub, x
        for _ in range(n_sub):
            k1 = desc.ode(xk, u_all, p, 0.0)
            k2 = desc.ode(xk + 0.5 * hs * k1, u_all, p, 0.0)
            k3 = desc.ode(xk + 0.5 * hs * k2, u_all, p, 0.0)
            k4 = desc.ode(xk + hs * k3, u_all, p, 0.0)
            xk = xk + (hs / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        return cs.Function("predict", [x, u, p, h], [xk], ["x", "u", "p", "h"],
                           ["x_h"]).expand()


@dataclass(frozen=True)
class OcpSymbols:
    """The casadi SX inputs every Function of one OCP shares (the same symbols in all of them).

    ``s``: the nominal state [q, q̇, a, μ] (NS = 16) at the interval's start, or at the sub-step
    for the path rows; ``u_all``: the decision [u (NA = 6), ω (``n_omega``)], with ``u`` the
    actuator inputs [-] and ``omega`` robust-relaxed's decay multipliers [-] its two parts;
    ``p``: the per-interval parameters (``layout``) and ``P`` their named slices;
    ``s_end``: the state at the interval's end; ``s_prev``: the state one sub-step earlier
    (the discrete form); ``frac``: normalized time inside the interval [-], in [0, 1].
    """

    s: cs.SX
    u_all: cs.SX
    u: cs.SX
    omega: cs.SX
    p: cs.SX
    s_end: cs.SX
    s_prev: cs.SX
    frac: cs.SX
    P: dict[str, cs.SX]


def ocp_symbols(n_omega: int, layout: ParamLayout) -> OcpSymbols:
    """Fresh symbols for an OCP with ``n_omega`` decay multipliers (0, or N_BARRIERS) and the
    parameters of ``layout``."""
    # Created in this order since the first OCP: the order names the inputs of every Function
    # and so belongs to the generated C that the codegen cache is keyed by.
    s = cs.SX.sym("s", NS)
    u_all = cs.SX.sym("u", NA + n_omega)
    p = cs.SX.sym("p", layout.size)
    return OcpSymbols(s=s, u_all=u_all, u=u_all[:NA], omega=u_all[NA:], p=p,
                      s_end=cs.SX.sym("s_end", NS), s_prev=cs.SX.sym("s_prev", NS),
                      frac=cs.SX.sym("frac"), P=layout.split(p))


class CoordinateMap:
    """The paper's error coordinates (:func:`error_coordinates`) of a state against a reference
    sample (z_d [m], ż_d [m/s], a_d [-]), with the problem's μ_d, α [1/s] and k₁ bound."""

    def __init__(self, model: SymbolicModel, settings: ControllerSettings, mu_d: cs.DM):
        self.model, self.settings, self.mu_d = model, settings, mu_d

    def __call__(self, state, zd, dzd, ad):
        c = self.settings
        return error_coordinates(self.model, state, zd, dzd, ad, self.mu_d, c.alpha, c.k1)


def ode_function(model: SymbolicModel, sym: OcpSymbols) -> cs.Function:
    """(x, u, p, s) -> ṡ: the model's ODE on the actuator inputs, plus the bias observer's
    estimate of its q̈ error [rad/s²] (parameter ``accel_bias``). ω and s do not enter: the
    OCP's ODE signature is the same for every structure."""
    bias = cs.vertcat(cs.DM.zeros(NQ), sym.P["accel_bias"], cs.DM.zeros(NS - 2 * NQ))
    return cs.Function("ode", [sym.s, sym.u_all, sym.p, sym.frac], [model.ode(sym.s, sym.u) + bias],
                       ["x", "u", "p", "s"], ["xdot"])


def stage_function(coords: CoordinateMap, settings: ControllerSettings,
                   sym: OcpSymbols) -> cs.Function:
    """(x, u, p, x_end) -> r with ½‖r‖² = l Δt: x̄ at the interval's start against the reference
    there, ν = (e_x,k+1 − e_x,k)/Δt [1/s] from e_x at both ends, and robust-relaxed's pull of ω
    towards 1 (empty without ω)."""
    c, P = settings, sym.P
    e0 = coords(sym.s, P["zd0"], P["dzd0"], P["ad0"])
    e1 = coords(sym.s_end, P["zd1"], P["dzd1"], P["ad1"])
    nu = (e1.e_x - e0.e_x) / c.dt_s
    w = np.sqrt(2.0 * c.dt_s)  # ½‖w·√q·x‖² = Δt q x²
    residual = cs.vertcat(w * np.sqrt(c.q_e) * e0.e, w * np.sqrt(c.q_r) * e0.r,
                          w * np.sqrt(c.q_ex) * e0.e_x, w * np.sqrt(c.q_mu) * e0.mu_tilde,
                          w * np.sqrt(c.r_nu) * nu,
                          w * np.sqrt(c.relaxed_weight) * (sym.omega - 1.0))
    return cs.Function("stage_residual", [sym.s, sym.u_all, sym.p, sym.s_end], [residual],
                       ["x", "u", "p", "x_end"], ["r"])


def terminal_function(model: SymbolicModel, coords: CoordinateMap,
                      sym: OcpSymbols) -> cs.Function:
    """(x, p) -> rN with ½‖rN‖² = V, the reference taken at the end of the last interval."""
    P = sym.P
    eN = coords(sym.s, P["zd1"], P["dzd1"], P["ad1"])
    U = task_space_inertia_sqrt(model, sym.s[Q], eN.J)
    # The solvers minimize ½‖residual‖², so this residual gives V itself (Section IV), not V/2.
    rN = cs.vertcat(eN.e, U @ eN.r, eN.e_x, eN.mu_tilde)
    return cs.Function("terminal_residual", [sym.s, sym.p], [rN], ["x", "p"], ["rN"])


def obstacle_shape(P: dict[str, cs.SX]) -> cs.SX:
    """The obstacle's shape matrix [[p₁₁, p₁₂], [p₁₂, p₂₂]] [-] from its three parameters."""
    p11, p12, p22 = P["shape"][0], P["shape"][1], P["shape"][2]
    return cs.vertcat(cs.horzcat(p11, p12), cs.horzcat(p12, p22))


def barrier_values(model: SymbolicModel, settings: ControllerSettings, sym: OcpSymbols,
                   shape: cs.SX, state, when) -> list[tuple]:
    """[(h, ḣ, ξ)] of the three barriers at ``state`` and normalized interval time ``when``:
    the obstacle's (h₁ [m²], ḣ₁ [m²/s], ξ₁ [m²/s]), then the pf and df fatigue's (hᵢ [-],
    ḣᵢ [1/s], ξᵢ [1/s]). The reference's velocity ż_d at ``when`` enters ξ₁ (Hermite)."""
    c, P = settings, sym.P
    fk, J = model.fk, model.J
    fat = model.fatigue
    _, dzd = _hermite(P["zd0"], P["dzd0"], P["zd1"], P["dzd1"], when, c.dt_s)
    z, dz = fk(state[Q]), J(state[Q]) @ state[V]
    # ε is structure, not a parameter: with ε = 0 the graph is the model toe's, unchanged
    h1, h1_dot = obstacle_barrier(z, dz, P["zc"], P["radius"], shape, c.length_uncertainty)
    out = [(h1, h1_dot, obstacle_robust_term(z, dzd - dz, P["zc"], shape))]
    _, _, mu_rate = model.side_rates(state, sym.u)
    for m in ANKLE_MUSCLES:
        i = MUSCLE[m]
        mu_m, a_m = fatigue_of(state, m), activation_of(state, m)
        h, h_dot = fatigue_barrier(mu_m, mu_rate[i], P[f"mu0_{m}"])
        xi = fatigue_robust_term(mu_m, a_m, fat.T_f[i], fat.T_r[i], fat.mu_min[i])
        out.append((h, h_dot, xi))
    return out


def barrier_rows(settings: ControllerSettings, sym: OcpSymbols, now: list[tuple],
                 before: list[tuple], *, relaxed: bool, backed: bool) -> cs.SX:
    """The scaled path rows g ≥ 0 of the three barriers (then, if ``backed``, their nominal
    rows), from their values ``now`` and one sub-step ``before`` (:func:`barrier_values`)."""
    c, P = settings, sym.P
    radius = P["radius"]
    h_s = c.dt_s / c.substeps  # spacing of the constrained samples [s]
    # Row scales (h₁ by 1/R², h₂, h₃ by 100), also robust-tunable's h_ref.
    h_refs = [radius**2, 1.0 / FATIGUE_ROW_SCALE, 1.0 / FATIGUE_ROW_SCALE]
    gammas = [P["gamma1"], P["gamma23"], P["gamma23"]]

    def scaled(i, g):  # a row switched off (obstacle_on or fatigue_on 0) becomes 1 ≥ 0
        if i == 0:
            return P["obstacle_on"] * (g / radius**2) + (1.0 - P["obstacle_on"])
        return P["fatigue_on"] * (FATIGUE_ROW_SCALE * g) + (1.0 - P["fatigue_on"])

    rows, backing = [], []
    for i, ((h, h_dot, xi), (h_prev, _, xi_prev)) in enumerate(zip(now, before, strict=True)):
        g = barrier_row(h, h_dot, xi, gammas[i], P["beta"], P["rho"],
                        omega=sym.omega[i] if relaxed else 1.0, xi_decay=P["xi_decay"],
                        h_ref=h_refs[i], discrete=P["discrete"], h_prev=h_prev,
                        xi_prev=xi_prev, h_s=h_s)
        rows.append(scaled(i, g))
        if backed:  # the nominal row beneath: β = 1, ρ = 0
            backing.append(scaled(i, barrier_row(h, h_dot, xi, gammas[i], 1.0, 0.0)))
    return cs.vertcat(*rows, *backing)


def path_function(model: SymbolicModel, settings: ControllerSettings, sym: OcpSymbols, *,
                  relaxed: bool, backed: bool) -> cs.Function:
    """(x, u, p, s, x_prev) -> c ≥ 0: the barrier rows at the sub-step time s = frac ∈ (0, 1].

    The discrete form also needs every row's h and ξ one sub-step earlier (x_prev). Every form
    pays for that evaluation, and it is not worth a structure of its own: with a 4-input path
    constraint for the other forms, RTI at N = 20 took 8.01 against 8.03 ms per step
    (robust-relaxed, HPIPM)."""
    c = settings
    shape = obstacle_shape(sym.P)
    now = barrier_values(model, c, sym, shape, sym.s, sym.frac)
    before = barrier_values(model, c, sym, shape, sym.s_prev, sym.frac - 1.0 / c.substeps)
    rows = barrier_rows(c, sym, now, before, relaxed=relaxed, backed=backed)
    if c.enforce == "nodes":  # a sub-step row becomes 1 ≥ 0: always met, no gradient
        rows = cs.if_else(sym.frac >= 1.0 - 1e-9, rows, cs.DM.ones(rows.numel()))
    return cs.Function("path_constraint", [sym.s, sym.u_all, sym.p, sym.frac, sym.s_prev],
                       [rows], ["x", "u", "p", "s", "x_prev"], ["c"])


def assemble_description(system: Neuroprosthesis, settings: ControllerSettings, *,
                         ode: cs.Function, stage: cs.Function, terminal: cs.Function,
                         path: cs.Function, n_omega: int, backed: bool) -> OcpDescription:
    """The :class:`OcpDescription` of the Functions with its bounds: u ∈ [u_min, u_max] [-],
    ω ∈ [0, OMEGA_MAX], every path row soft in [0, ∞) with an exact L1 slack."""
    c = settings
    n_rows = 2 * N_BARRIERS if backed else N_BARRIERS
    lc, uc = np.zeros(n_rows), np.full(n_rows, np.inf)
    weights = np.full(n_rows, c.slack_weight)
    if backed:  # the form's robust rows give way before the nominal ones
        weights[:N_BARRIERS] = c.robust_slack_weight
    u_lb = np.concatenate([system.u_min, np.zeros(n_omega)])
    u_ub = np.concatenate([system.u_max, np.full(n_omega, OMEGA_MAX)])
    return OcpDescription(
        ode=ode, dt=c.dt_s, N=c.horizon, n_sub=c.substeps, stage_residual=stage,
        terminal_residual=terminal, u_lb=u_lb, u_ub=u_ub, path_constraint=path,
        lc=lc, uc=uc, soft=np.ones(n_rows, bool),
        slack_weight=weights if backed else c.slack_weight,
    )


def virtual_input_function(coords: CoordinateMap, s: cs.SX) -> cs.Function:
    """(s, zd, dzd, ad) -> a_v (6,) [-], the paper's virtual input against one reference
    sample (reports and the controller's guesses; not part of the OCP)."""
    zs, dzs, ads = cs.SX.sym("zd", 2), cs.SX.sym("dzd", 2), cs.SX.sym("ad", 6)
    ec = coords(s, zs, dzs, ads)
    return cs.Function("a_v", [s, zs, dzs, ads], [ec.a_v], ["s", "zd", "dzd", "ad"], ["a_v"])


def build_problem(system: Neuroprosthesis, settings: ControllerSettings,
                  mu_d: np.ndarray, *, relaxed: bool = False, backed: bool = False
                  ) -> MpcProblem:
    """Build every casadi Function of the MPC once (``relaxed``: with robust-relaxed's ω;
    ``backed``: with the nominal rows beneath the form's, see :mod:`~hneuro.control.barriers`).
    ``mu_d`` (6,): the desired fatigue level of each actuator [-] (1 for the motors).
    """
    # The parts build their expressions in the order this function built them when it was one
    # body: the derivative functions are compiled to C (with FMA), so a reordered or reshaped
    # graph would change results at rounding level and miss the codegen cache.
    n_omega = N_BARRIERS if relaxed else 0
    layout = ParamLayout(system.numbers.size)
    sym = ocp_symbols(n_omega, layout)
    model = system.symbolic(sym.P["subject"])
    coords = CoordinateMap(model, settings, cs.DM(mu_d))
    description = assemble_description(
        system, settings, ode=ode_function(model, sym),
        stage=stage_function(coords, settings, sym),
        terminal=terminal_function(model, coords, sym),
        path=path_function(model, settings, sym, relaxed=relaxed, backed=backed),
        n_omega=n_omega, backed=backed)
    own = CoordinateMap(system.symbolic(), settings, cs.DM(mu_d))  # reports: the subject's own
    return MpcProblem(description=description, layout=layout,
                      a_v=virtual_input_function(own, sym.s), settings=settings,
                      relaxed=relaxed, backed=backed)
