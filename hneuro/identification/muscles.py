"""The FES muscles from the stimulation and fatigue blocks: equation error, casadi and Ipopt.

With the rigid body identified, every sample gives the torque the muscles must have made,
Γ = M q̈ + h + F − τ_motor (knee and ankle rows). The model's is b(q, q̇) μ a per joint: ψ_g =
τ_max,g · shape_g(q, q̇) (the Anderson curves at the prior's c2..c6), a from the recorded
stimulation reaching the muscle ``delay`` late (exact first-order hold of ȧ = (u − a)/T_act,
also for a delay between samples), μ by (2) with a held over each sample (its exact solution).
The recursion runs from the first stimulation on (before it a = 0 and μ = 1 exactly) as one
casadi ``mapaccum``; Ipopt minimises the weighted squared error over the stimulation and fatigue
blocks' samples in the logarithms of the factors on the prior (all positive, well scaled). The
delay is a grid over whole samples (0 to :data:`MAX_DELAY_S`) with the fit at each, refined
between samples by a parabola through the best three costs, and fitted once more there.

Equation error, not output error: the rigid-body fit gives Γ per sample with small errors, so
no simulation of the leg (whose drift would need the rigid body's errors absorbed too) is
needed; on the synthetic persons the equation error's bias is below the tolerances.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as cs
import numpy as np

from hneuro.identification.signals import delayed
from hneuro.identification.stats import MUSCLE_LAG_S, Fit, newey_west
from hneuro.io.names import FES_MUSCLES
from hneuro.io.subject import Subject
from hneuro.model.muscles import MUSCLE_JOINTS, muscle_torque

MAX_DELAY_S = 0.08
FIELDS = ("tau_max_Nm", "T_act_s", "T_f_s", "T_r_s")
LOG_BOUND = np.log(20.0)  # each factor on the prior within 1/20 … 20


@dataclass(frozen=True)
class MuscleData:
    """What the fit needs: the shapes ψ_g/τ_max (n, 4) at the filtered q, q̇, the FES commands
    (n, 4), the muscle torque Γ (n, 2: knee, ankle), the residual rows (bool, n), the per-joint
    σ (2,) that weights them, and the sample interval dt [s]; ``dgamma`` (n, 2, p) dΓ/dπ_rigid
    and ``rigid_cov`` (p, p) the rigid-body estimate's covariance, whose error Γ carries into
    every muscle estimate (added to their covariance; None: not)."""

    shape: np.ndarray
    u: np.ndarray
    gamma: np.ndarray
    rows: np.ndarray
    sigma: np.ndarray
    dt: float
    window: int
    dgamma: np.ndarray | None = None
    rigid_cov: np.ndarray | None = None


def shapes(subject: Subject, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """shape_g(q, q̇) (n, 4): each muscle's torque at τ_max = 1, full activation, μ = 1."""
    qs, vs = cs.SX.sym("q", 3), cs.SX.sym("v", 3)
    out = [muscle_torque(g, qs, vs, dataclasses.replace(subject.muscles[g], tau_max_Nm=1.0))
           for g in FES_MUSCLES]
    f = cs.Function("shapes", [qs, vs], [cs.vertcat(*out)])
    return np.asarray(f.map(len(q))(q.T, v.T)).T


@dataclass(frozen=True)
class MuscleResult:
    fit: Fit
    delay_s: float
    delay_se_s: float
    subject: Subject
    residual_rms: np.ndarray  # knee, ankle [N·m]
    costs: dict[float, float]  # delay [s] → weighted cost


class _Problem:
    """One Ipopt problem per (whole-sample lag, fraction): built once per lag structure."""

    def __init__(self, prior: Subject, data: MuscleData, free: np.ndarray):
        self.prior, self.data, self.free = prior, data, free
        first = np.flatnonzero(np.any(data.u > 0, axis=1))
        self.start = max(int(first[0]) - 1, 0) if first.size else 0
        self.n = len(data.u) - self.start
        p0 = np.array([[getattr(prior.muscles[g], f) for f in FIELDS] for g in FES_MUSCLES])
        self.p0 = p0  # (4, 4): muscle × FIELDS
        mu_min = np.array([prior.muscles[g].mu_min for g in FES_MUSCLES])
        x = cs.MX.sym("x", 16)  # log factors on the prior, muscle-major (4 muscles × FIELDS)
        later, late = cs.MX.sym("later", 4, self.n), cs.MX.sym("late", 4, self.n)
        frac = cs.MX.sym("frac")
        X = cs.reshape(x, 4, 4)  # (FIELDS, muscles)
        logp = X + cs.DM(np.log(p0.T))
        dyn = cs.vertcat(logp[1, :].T, logp[2, :].T, logp[3, :].T)  # log T_act, T_f, T_r
        sim = _step(self.data.dt, mu_min).mapaccum(self.n)
        z0 = cs.DM(np.concatenate([np.zeros(4), np.ones(4), np.zeros(16)]))
        Z = sim(z0, later, late, cs.repmat(cs.vertcat(dyn, frac), 1, self.n))
        Z = cs.horzcat(z0, Z[:, :-1])  # the state at each sample from start on
        keep = np.flatnonzero(data.rows[self.start:])
        self.keep = keep
        a, mu, sens = Z[:4, :], Z[4:8, :], Z[8:, :]
        m = self.n
        sh = cs.DM(data.shape[self.start:].T)
        tmax = cs.exp(logp[0, :].T) @ cs.DM.ones(1, m)
        # Γ was computed from filtered signals: filter the model's torque the same way (a
        # linear filter), else its smoothing reads as a slower activation
        G = cs.DM(_filter_matrix(self.n, data.window)[:, keep])
        torque = tmax * sh * a * mu  # (4, m)
        w = 1.0 / data.sigma
        sign = {"kf": 1.0, "ke": -1.0, "pf": 1.0, "df": -1.0}
        joint = {g: MUSCLE_JOINTS[g][0] - 1 for g in FES_MUSCLES}  # 0 knee, 1 ankle
        model = [cs.MX.zeros(1, m), cs.MX.zeros(1, m)]
        cols: list[list] = [[None] * 16, [None] * 16]
        zero = cs.MX.zeros(1, m)
        for i, g in enumerate(FES_MUSCLES):
            j = joint[g]
            model[j] = model[j] + sign[g] * torque[i, :]
            # d torque / d log(τ_max, T_act, T_f, T_r): sens rows per muscle are
            # [da/dlogT_act, dμ/dlogT_act, dμ/dlogT_f, dμ/dlogT_r]
            base = tmax[i, :] * sh[i, :]
            d = [torque[i, :], base * (sens[4 * i, :] * mu[i, :] + a[i, :] * sens[4 * i + 1, :]),
                 base * a[i, :] * sens[4 * i + 2, :], base * a[i, :] * sens[4 * i + 3, :]]
            for k in range(4):
                cols[j][4 * i + k] = w[j] * sign[g] * d[k]
                cols[1 - j][4 * i + k] = zero
        g_meas = cs.DM(data.gamma[self.start:][keep].T)
        r = cs.vertcat(*[w[j] * (model[j] @ G - g_meas[j, :]) for j in range(2)])  # (2, kept)
        cols = [[c @ G for c in cj] for cj in cols]
        # J (2·kept, 16), rows ordered as vec(r): sample-major, knee then ankle
        J = _interleave(cols, len(keep))
        self.residual = cs.Function("r", [x, later, late, frac], [r])
        self.jac = cs.Function("J", [x, later, late, frac], [J])
        # later, late, frac as one parameter vector, in the order inputs() packs them
        pars = cs.MX.sym("p", 8 * self.n + 1)
        unpack = [cs.reshape(pars[:4 * self.n], 4, self.n),
                  cs.reshape(pars[4 * self.n:8 * self.n], 4, self.n), pars[-1]]
        both = cs.Function("rJ", [x, later, late, frac], [cs.vec(r), J])
        r_p, J_p = both(x, *unpack)
        lam_f, lam_g = cs.MX.sym("lam_f"), cs.MX.sym("lam_g", 0, 1)
        # Gauss–Newton: the Hessian of ½|r|² without the residuals' curvature, and the
        # gradient Jᵀr, both from the forward sensitivities the recursion carries
        hess = cs.Function("hess_lag", [x, pars, lam_f, lam_g],
                           [cs.triu(lam_f * (J_p.T @ J_p))],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        f = 0.5 * cs.sumsqr(r_p)
        grad = cs.Function("grad_f", [x, pars], [f, J_p.T @ r_p], ["x", "p"], ["f", "grad"])
        nlp = {"x": x, "p": pars, "f": f}
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.max_iter": 100, "ipopt.tol": 1e-8, "hess_lag": hess, "grad_f": grad}
        self.solver = cs.nlpsol("muscles", "ipopt", nlp, opts)

    def inputs(self, delay_s: float) -> tuple[np.ndarray, np.ndarray, float]:
        dt = self.data.dt
        lag = int(np.floor(delay_s / dt + 1e-9))
        frac = delay_s / dt - lag
        late = delayed(self.data.u, lag)[self.start:].T
        later = delayed(self.data.u, lag + 1)[self.start:].T
        return later, late, frac

    def solve(self, delay_s: float, x0: np.ndarray) -> tuple[np.ndarray, float]:
        later, late, frac = self.inputs(delay_s)
        lb = np.where(self.free.ravel(), -LOG_BOUND, 0.0)
        ub = np.where(self.free.ravel(), LOG_BOUND, 0.0)
        p = np.concatenate([later.ravel(order="F"), late.ravel(order="F"), [frac]])
        sol = self.solver(x0=np.clip(x0, lb, ub), lbx=lb, ubx=ub, p=p)
        return np.asarray(sol["x"]).ravel(), float(sol["f"])


def _step(dt: float, mu_min: np.ndarray) -> cs.Function:
    """z_k+1 = step(z_k, later_k, late_k, [log T_act, log T_f, log T_r (4 each), frac]),
    z = [a (4), μ (4), per muscle da/dlogT_act, dμ/dlogT_act, dμ/dlogT_f, dμ/dlogT_r]: exact for
    a held input switching from ``later`` to ``late`` at frac·dt (the delay's fraction); μ with
    the mean activation held over the step (the exact solution of (2) for it)."""
    z = cs.SX.sym("z", 24)
    later, late = cs.SX.sym("later", 4), cs.SX.sym("late", 4)
    p = cs.SX.sym("p", 13)
    frac = p[12]
    out_a, out_mu, out_s = [], [], []
    for i in range(4):
        a, mu = z[i], z[4 + i]
        S = z[8 + 4 * i: 12 + 4 * i]
        lt = cs.vertcat(p[i], p[4 + i], p[8 + i])  # log T_act, log T_f, log T_r
        T_act, T_f, T_r = cs.exp(lt[0]), cs.exp(lt[1]), cs.exp(lt[2])
        e = cs.exp(-dt / T_act)
        e2 = cs.exp(-(1.0 - frac) * dt / T_act)
        a_next = e * a + (e2 - e) * later[i] + (1.0 - e2) * late[i]
        am = 0.5 * (a + a_next)
        rate = am / T_f + (1.0 - am) / T_r
        mu_inf = (float(mu_min[i]) * am / T_f + (1.0 - am) / T_r) / rate
        mu_next = mu_inf + (mu - mu_inf) * cs.exp(-rate * dt)
        # chain rule: d next/d log T = ∂/∂(a, μ) · (S_a, S_μ) + ∂/∂ log T
        da = cs.jacobian(a_next, a) * S[0] + cs.jacobian(a_next, lt[0])
        dmu_da, dmu_dmu = cs.jacobian(mu_next, a), cs.jacobian(mu_next, mu)
        dmu_danext = cs.jacobian(mu_next, cs.vertcat(lt))  # direct, a_next inlined
        dmu = dmu_da * S[0] * cs.DM([[1, 0, 0]]) + dmu_dmu * S[1:].T + dmu_danext
        out_a.append(a_next)
        out_mu.append(mu_next)
        out_s += [da, dmu[0], dmu[1], dmu[2]]
    return cs.Function("step", [z, later, late, p],
                       [cs.vertcat(*out_a, *out_mu, *out_s)])


def _filter_matrix(n: int, window: int):
    """G (n, n) sparse: y = x G is x Savitzky–Golay smoothed (the signals' filter; at the ends
    the window is clamped)."""
    from scipy.signal import savgol_coeffs
    from scipy.sparse import csc_matrix

    from hneuro.identification.signals import POLYORDER

    c = savgol_coeffs(window, POLYORDER)
    half = window // 2
    rows, cols, vals = [], [], []
    for k, ck in enumerate(c):  # y_j = Σ_k c_k x_(j + k − half)
        j = np.arange(n)
        i = np.clip(j + k - half, 0, n - 1)
        rows.append(i)
        cols.append(j)
        vals.append(np.full(n, ck))
    return csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))


def _interleave(cols: list[list], m: int):
    """J (2m, 16) from each column's per-joint rows (1, m), rows ordered as vec(r) of r (2, m):
    sample-major, knee then ankle."""
    return cs.horzcat(*[cs.vec(cs.vertcat(cols[0][k], cols[1][k])) for k in range(16)])


def _delay_search(prob: _Problem, x0: np.ndarray) -> tuple[float, float, dict, np.ndarray]:
    """(delay [s], its SE, cost per grid delay, the fit there): the grid over whole samples
    (the cost is unimodal in the delay: stop two past its minimum), refined between them."""
    dt = prob.data.dt
    costs: dict[float, float] = {}
    xs = {}
    best = 0.0
    for lag in range(int(round(MAX_DELAY_S / dt)) + 1):
        xs[lag], costs[lag * dt] = prob.solve(lag * dt, x0 if lag == 0 else xs[lag - 1])
        best = min(costs, key=lambda d: costs[d])
        if lag * dt >= best + 1.5 * dt and costs[lag * dt] > costs[best]:
            break
    delay, delay_se = _refine(costs, best, dt)
    x, _ = prob.solve(delay, xs[int(round(best / dt))])
    return delay, delay_se, costs, x


def _until(data: MuscleData, rows: np.ndarray) -> MuscleData:
    """``data`` up to the last of ``rows`` (bool, n), with only those rows in the fit."""
    end = int(np.flatnonzero(rows)[-1]) + 1
    return dataclasses.replace(
        data, shape=data.shape[:end], u=data.u[:end], gamma=data.gamma[:end],
        rows=(rows & data.rows)[:end],
        dgamma=None if data.dgamma is None else data.dgamma[:end])


def fit_muscles(prior: Subject, data: MuscleData, free: np.ndarray, *,
                rel_se_max: float = 0.25, pulses: np.ndarray | None = None,
                delay_s: float | None = None) -> MuscleResult:
    """``free`` (4 muscles × FIELDS, bool): what the recording can tell; the rest stays the
    prior's. Parameters whose relative SE exceeds ``rel_se_max`` are fixed at the prior and the
    fit repeated. ``pulses`` (bool, n): the stimulation blocks' samples, from which alone the
    delay is searched (their edges show it, and μ barely moves there: a quarter of the samples
    and half the unknowns of the whole fit, which then runs once at that delay); None: the
    search runs on the whole fit. ``delay_s``: no search, this delay (its SE then 0)."""
    free = free.copy()
    x = np.zeros(16)
    se = np.full(16, np.inf)
    costs: dict[float, float] = {}
    delay, delay_se = 0.0, float("inf")
    search = free.copy()
    search[:, 2:] = False
    searched = pulses is not None and pulses.any() and search.any()
    if delay_s is not None:
        delay, delay_se, searched = delay_s, 0.0, True
    elif searched:
        delay, delay_se, costs, x = _delay_search(_Problem(prior, _until(data, pulses), search),
                                                  x)
    for _ in range(3):
        if not free.any():
            break
        prob = _Problem(prior, data, free)
        if searched:
            x, _ = prob.solve(delay, x)
        else:
            delay, delay_se, costs, x = _delay_search(prob, x)
        se = _std_errors(prob, x, delay)
        weak = free.ravel() & ~(se <= rel_se_max)
        if not weak.any():
            break
        free &= ~weak.reshape(free.shape)
    values = prior_values(prior) * np.exp(x.reshape(4, 4))
    muscles = {g: dataclasses.replace(prior.muscles[g], **{f: float(values[i, k])
                                                          for k, f in enumerate(FIELDS)})
               for i, g in enumerate(FES_MUSCLES)}
    subject = dataclasses.replace(prior, muscles={**prior.muscles, **muscles})
    names = tuple(f"muscles.{g}.{f}" for g in FES_MUSCLES for f in FIELDS)
    rms = np.full(2, np.nan)
    if free.any():
        prob = _Problem(prior, data, free)
        later, late, frac = prob.inputs(delay)
        r = np.asarray(prob.residual(x, later, late, frac)) * data.sigma[:, None]
        rms = np.sqrt(np.mean(r**2, axis=1))
    fit = Fit(names, prior_values(prior).ravel(), values.ravel(),
              values.ravel() * se, free.ravel(), rows=int(data.rows.sum()))
    return MuscleResult(fit, delay, delay_se, subject, rms, costs)


def prior_values(prior: Subject) -> np.ndarray:
    return np.array([[getattr(prior.muscles[g], f) for f in FIELDS] for g in FES_MUSCLES])


def _refine(costs: dict[float, float], best: float, dt: float) -> tuple[float, float]:
    """The delay between samples: the vertex of the parabola through the best grid cost and
    its neighbours; its SE from the curvature (cost ½ Σ r², r weighted to unit σ)."""
    lo, hi = best - dt, best + dt
    keys = sorted(costs)
    if not (any(abs(k - lo) < 1e-12 for k in keys) and any(abs(k - hi) < 1e-12 for k in keys)):
        return best, dt / np.sqrt(12.0)
    c0 = costs[min(keys, key=lambda k: abs(k - lo))]
    c1 = costs[best]
    c2 = costs[min(keys, key=lambda k: abs(k - hi))]
    curv = (c0 - 2 * c1 + c2) / dt**2
    if curv <= 0:
        return best, dt / np.sqrt(12.0)
    shift = float(np.clip(0.5 * dt * (c0 - c2) / (c0 - 2 * c1 + c2), -0.5 * dt, 0.5 * dt))
    return best + shift, max(float(np.sqrt(1.0 / curv)), dt / np.sqrt(12.0))


def _std_errors(prob: _Problem, x: np.ndarray, delay: float) -> np.ndarray:
    """SE of each log factor (Newey–West on the residuals' Jacobian); inf for a fixed one."""
    later, late, frac = prob.inputs(delay)
    r = np.asarray(prob.residual(x, later, late, frac))  # (2, m)
    J = np.asarray(prob.jac(x, later, late, frac))  # (2m, 16), column-major r
    m = r.shape[1]
    J3 = J.reshape(m, 2, 16)
    free = prob.free.ravel()
    se = np.full(16, np.inf)
    if free.any():
        # σ re-estimated from these residuals (the rigid-body fit's σ only set the weights)
        scale = np.sqrt(np.mean(r**2, axis=1))
        scale = np.where(scale > 0, scale, 1.0)
        cov = newey_west(J3[:, :, free] / scale[None, :, None], r.T / scale[None, :],
                         lag=int(round(MUSCLE_LAG_S / prob.data.dt)))
        d = prob.data
        if d.dgamma is not None and d.rigid_cov is not None:
            # the rigid body's error moves Γ, and the fit follows it: x̂ moves by
            # −(JᵀJ)⁻¹Jᵀ ∂r/∂π per unit of π (r = w(model − Γ), the weights the fit used)
            dg = d.dgamma[prob.start:][prob.keep] * (1.0 / d.sigma)[None, :, None]
            S = np.linalg.lstsq(J[:, free], dg.reshape(2 * m, -1), rcond=None)[0]
            cov = cov + S @ d.rigid_cov @ S.T
        se[free] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return se
