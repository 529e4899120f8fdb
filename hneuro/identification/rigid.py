"""The rigid body and the passive torque from the motor blocks: one bounded linear least squares.

In a motors block the stimulation is off, so (1) reads M q̈ + h + F = τ_motor. Pinocchio's
joint-torque regressor Y(q, q̇, q̈) makes the left side linear in the links' dynamic parameters
π (10 per link), and the template's links are affine in their body segment's mass (the COM sits
at a Winter fraction of the length, the inertia about it is m (ρL)², the exoskeleton's part is
known): π = π₀ + Σ_s (m_s − m_s⁰) Δ_s, with Δ_s taken from the template itself (the subject's leg
rebuilt with 1 kg more on s). F is linear in ``passive.scale``. Optionally each segment's
sagittal COM inertia is free as well (a column of Y), so that an inertia unlike m (ρL)² does not
bias the masses; it is reported, not written (no subject-file key).

Rows: every sample of every motors block, hip, knee and ankle (unactuated there: its torque is 0),
except those where a muscle may still be active (the activation from the recorded stimulation,
with a slow T_act and the longest delay, above :data:`ACTIVE`). Each joint's rows are weighted
by the inverse of its residual's standard deviation from a first, unweighted pass. Bounds keep
the solution physical (masses, COM inertias and the scale positive): ``scipy.optimize.lsq_linear``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as cs
import numpy as np
import pinocchio as pin
from scipy.optimize import lsq_linear

from hneuro.identification.signals import activation
from hneuro.identification.stats import Fit, newey_west
from hneuro.io import anthropometry as anth
from hneuro.io.names import SEGMENTS
from hneuro.io.recording import Recording
from hneuro.io.subject import Subject
from hneuro.model.leg import Leg
from hneuro.model.muscles import passive_torque

ACTIVE = 0.002  # a muscle activation above this excludes a sample from the rigid-body rows
SLOW_T_ACT = 3.0  # × the prior T_act, and the longest delay, for that test
MAX_DELAY_S = 0.08
LINK_OF = {"thigh": 0, "shank": 1, "foot": 2}  # the joint (hip, knee, ankle) moving each
IYY = 6  # in Pinocchio's dynamic parameters [m, mc (3), Ixx, Ixy, Iyy, Ixz, Iyz, Izz]


@dataclass(frozen=True)
class Samples:
    """The recording's filtered signals: q, q̇, q̈ (n, 3) and the motor torque (n, 3: hip, knee
    and 0 at the ankle), Y (n, 3, 10·links) the regressor, F₁ (n, 3) the passive torque at
    scale 1."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau_motor: np.ndarray
    Y: np.ndarray
    F1: np.ndarray


def regressor(leg: Leg, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Y (n, 3, 10·links) with τ = Y π (Pinocchio, one Data reused)."""
    model, data = leg.model, leg.data
    out = np.empty((len(q), model.nv, 10 * (model.njoints - 1)))
    for k in range(len(q)):
        out[k] = pin.computeJointTorqueRegressor(model, data, q[k], v[k], a[k])
    return out


def dynamic_parameters(leg: Leg) -> np.ndarray:
    model = leg.model
    return np.concatenate([model.inertias[i].toDynamicParameters()
                           for i in range(1, model.njoints)])


def passive_unit(subject: Subject, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """F (n, 3) at ``passive.scale`` = 1 (zeros if the subject's passive torque is off)."""
    if not subject.passive.enabled:
        return np.zeros_like(q)
    qs, vs = cs.SX.sym("q", 3), cs.SX.sym("v", 3)
    f = cs.Function("F1", [qs, vs],
                    [passive_torque(qs, vs, dataclasses.replace(subject.passive, scale=1.0))])
    return np.asarray(f.map(len(q))(q.T, v.T)).T


def motor_torque(subject: Subject, rec: Recording) -> np.ndarray:
    """(n, 3) hip, knee motor torque [N·m] and 0 at the ankle: measured if the recording has it,
    else κ · a with a the motors' activation (exact first-order hold, motor_T_act_s)."""
    from hneuro.model.layout import MOTOR_INDEX

    out = np.zeros((len(rec.t), 3))
    if rec.motor_torque is not None:
        out[:, :2] = rec.motor_torque
        return out
    exo = subject.exoskeleton
    dt = 1.0 / rec.rate_hz
    a = activation(rec.u[:, MOTOR_INDEX], exo.motor_T_act_s, dt, a0=0.0)
    out[:, 0] = exo.hip_motor_Nm * a[:, 0]
    out[:, 1] = exo.knee_motor_Nm * a[:, 1]
    return out


def muscles_quiet(subject: Subject, rec: Recording) -> np.ndarray:
    """(n,) True where no muscle can be active (see :data:`ACTIVE`)."""
    from hneuro.model.layout import FES_INDEX

    dt = 1.0 / rec.rate_hz
    T = SLOW_T_ACT * np.array([subject.muscles[g].T_act_s for g in subject.muscles])
    u = rec.u[:, FES_INDEX]
    a = np.maximum(activation(u, T, dt, 0.0, a0=u[0]), activation(u, T, dt, MAX_DELAY_S, a0=u[0]))
    return np.asarray(np.all(a <= ACTIVE, axis=1) & np.all(u <= ACTIVE, axis=1))


def segment_inertia(subject: Subject, seg: str) -> float:
    """The body segment's sagittal inertia about its COM, m (ρL)² × inertia_scale [kg·m²]."""
    s = subject.segments[seg]
    return s.mass_kg * (anth.gyration_fraction(seg) * s.length_m) ** 2 * s.inertia_scale


@dataclass(frozen=True)
class RigidResult:
    """The rigid-body fit: ``fit`` (names, prior, estimate, SE, …), ``pi`` the links' identified
    dynamic parameters, ``scale`` the passive scale, ``subject`` the prior with the identified
    masses and scale, ``rows`` the number of samples used, ``residual_rms`` per joint [N·m],
    ``sigma`` per joint (the weights' inverse) [N·m], ``notes`` (general remarks), ``cov``
    the estimate's covariance (Newey–West; zero rows for fixed parameters) and ``directions``
    (p, 10·links): how π moves per unit of each parameter (the passive scale's row is zero: it
    moves F, :attr:`passive`)."""

    fit: Fit
    pi: np.ndarray
    scale: float
    subject: Subject
    rows: int
    residual_rms: np.ndarray
    sigma: np.ndarray
    notes: tuple[str, ...]
    cov: np.ndarray
    directions: np.ndarray
    passive: int | None  # the passive scale's index in fit.names

    def torque(self, s: Samples) -> np.ndarray:
        """M q̈ + h + F (n, 3) [N·m] with the identified numbers."""
        return np.einsum("nij,j->ni", s.Y, self.pi) + self.scale * s.F1

    def torque_jacobian(self, s: Samples) -> np.ndarray:
        """d torque / d parameter (n, 3, p) [N·m per unit]: the torque is linear in them."""
        D = np.einsum("nij,pj->nip", s.Y, self.directions)
        if self.passive is not None:
            D[:, :, self.passive] += s.F1
        return D


def fit_rigid(prior: Subject, leg: Leg, samples: Samples, rows: np.ndarray, *,
              inertia: bool = True, rel_se_max: float = 0.1) -> RigidResult:
    """The bounded weighted least squares on the samples ``rows`` (bool, n)."""
    template = prior.model is None
    pi0 = dynamic_parameters(leg)
    notes = []
    names, prior_vals, cols, lower, upper = [], [], [], [], []
    dirs: list[np.ndarray] = []  # per parameter, π's change per unit of it
    Y, F1 = samples.Y[rows], samples.F1[rows]
    deltas = _mass_directions(prior, pi0, inertia) if template else {}
    if template:
        for seg in SEGMENTS:
            m0 = prior.segments[seg].mass_kg
            names.append(f"segments.{seg}.mass_kg")
            prior_vals.append(m0)
            cols.append(Y @ deltas[seg])
            dirs.append(deltas[seg])
            lower.append(0.02 * m0)
            upper.append(50.0 * m0)
        pi0_shift = pi0.copy()
    else:
        notes.append("a [model] subject (its own URDF): the segment masses are not subject-file "
                     "keys, so the rigid body is the URDF's, not identified")
        pi0_shift = pi0
    if prior.passive.enabled:
        names.append("passive.scale")
        prior_vals.append(prior.passive.scale)
        cols.append(F1)
        dirs.append(np.zeros(len(pi0)))
        lower.append(1e-3)
        upper.append(10.0)
    if template and inertia:
        for seg in SEGMENTS:
            i0 = segment_inertia(prior, seg)
            e = np.zeros(len(pi0))
            e[10 * LINK_OF[seg] + IYY] = 1.0
            names.append(f"segments.{seg}.inertia_kgm2")
            prior_vals.append(i0)
            cols.append(Y @ e)
            dirs.append(e)
            lower.append(0.05 * i0)
            upper.append(20.0 * i0)
    prior_x = np.array(prior_vals)
    # τ = Y π₀ + Σ_i (x_i − x_i⁰) col_i (the passive scale too, F is linear in it)
    A = np.stack(cols, axis=-1) if cols else np.zeros((len(Y), 3, 0))
    base = Y @ pi0_shift
    if prior.passive.enabled:
        base = base + prior.passive.scale * F1
    b = samples.tau_motor[rows] - base + A @ prior_x
    free = np.ones(len(names), bool)
    sigma = np.ones(3)
    x = prior_x.copy()
    for _ in range(3):  # unweighted, weighted; once more if a parameter had to be fixed
        x = _solve(A, b, sigma, free, prior_x, np.array(lower), np.array(upper))
        r = b - A @ x
        sigma = np.maximum(np.sqrt(np.mean(r**2, axis=0)), 1e-6)
        x = _solve(A, b, sigma, free, prior_x, np.array(lower), np.array(upper))
        r = b - A @ x
        se = _std_errors(A, r, sigma, free)
        weak = free & ~(se <= rel_se_max * np.abs(x))
        if not weak.any():
            break
        free &= ~weak
    fit = Fit(tuple(names), prior_x, x, se, free, rows=int(rows.sum()))
    pi = pi0_shift.copy()
    if template:
        for seg in SEGMENTS:
            i = names.index(f"segments.{seg}.mass_kg")
            pi += (x[i] - prior_x[i]) * deltas[seg]
        if inertia:
            for seg in SEGMENTS:
                i = names.index(f"segments.{seg}.inertia_kgm2")
                pi[10 * LINK_OF[seg] + IYY] += x[i] - prior_x[i]
    scale = float(x[names.index("passive.scale")]) if prior.passive.enabled else 1.0
    subject = prior
    if template:
        segs = {s: dataclasses.replace(prior.segments[s],
                                       mass_kg=float(x[names.index(f"segments.{s}.mass_kg")]))
                for s in SEGMENTS}
        subject = dataclasses.replace(subject, segments=segs)
    if prior.passive.enabled:
        subject = dataclasses.replace(subject,
                                      passive=dataclasses.replace(prior.passive, scale=scale))
    r = b - A @ x
    return RigidResult(fit, pi, scale, subject, int(rows.sum()),
                       np.sqrt(np.mean(r**2, axis=0)), sigma, tuple(notes),
                       _covariance(A, r, sigma, free),
                       np.array(dirs).reshape(len(names), len(pi0)),
                       names.index("passive.scale") if prior.passive.enabled else None)


def _mass_directions(prior: Subject, pi0: np.ndarray, inertia: bool) -> dict[str, np.ndarray]:
    """Per segment, how the links' dynamic parameters change per kg of its body mass (the
    template rebuilt with 1 kg more); with the COM inertia a parameter of its own, without the
    change of m (ρL)² that the template ties to the mass."""
    out = {}
    for seg in SEGMENTS:
        s = prior.segments[seg]
        bigger = dataclasses.replace(prior, segments={
            **prior.segments, seg: dataclasses.replace(s, mass_kg=s.mass_kg + 1.0)})
        d = dynamic_parameters(Leg.from_subject(bigger)) - pi0
        if inertia:
            d[10 * LINK_OF[seg] + IYY] -= segment_inertia(bigger, seg) - segment_inertia(prior, seg)
        out[seg] = d
    return out


def _solve(A, b, sigma, free, prior_x, lower, upper) -> np.ndarray:
    x = prior_x.copy()
    if not free.any():
        return x
    Aw = (A / sigma[None, :, None]).reshape(-1, A.shape[-1])
    bw = (b / sigma[None, :]).ravel()
    bw = bw - Aw[:, ~free] @ prior_x[~free]
    res = lsq_linear(Aw[:, free], bw, bounds=(lower[free], upper[free]), method="bvls")
    x[free] = res.x
    return x


def _covariance(A, r, sigma, free) -> np.ndarray:
    """Covariance of the free parameters (Newey–West: the filtered residuals are correlated);
    zero rows and columns for fixed ones."""
    p = A.shape[-1]
    cov = np.zeros((p, p))
    if free.any():
        Aw = A[:, :, free] / sigma[None, :, None]
        rw = r / sigma[None, :]
        cov[np.ix_(free, free)] = newey_west(Aw, rw)
    return cov


def _std_errors(A, r, sigma, free) -> np.ndarray:
    """SE of each free parameter; inf for a fixed one."""
    se = np.full(A.shape[-1], np.inf)
    se[free] = np.sqrt(np.maximum(np.diag(_covariance(A, r, sigma, free))[free], 0.0))
    return se
