"""Pieces shared by the QP backends of the RTI solver (ProxQP dense and sparse, HPIPM)."""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from proxsuite import proxqp

from .description import FloatArray
from .linearization import Linearization
from .transcription import Transcription

#: A ProxQP problem object (``proxqp.dense.QP`` or ``proxqp.sparse.QP``; proxsuite is untyped).
ProxQp = Any
#: The status of a solved QP, per backend; every other status is a failed QP.
PROXQP_SOLVED = "PROXQP_SOLVED"
HPIPM_SOLVED = "HPIPM_SOLVED"
#: HPIPM stopped short of its residual target, at an iterate that meets ``QpSettings.eps_abs``
HPIPM_ACCEPTABLE = "HPIPM_ACCEPTABLE"
SOLVED = (PROXQP_SOLVED, HPIPM_SOLVED, HPIPM_ACCEPTABLE)


@dataclass
class QpSettings:
    """ProxQP settings: eps_abs absolute KKT tolerance, max_iter (outer, proximal-point
    iterations), max_iter_in (inner iterations per outer one), warm_start on/off,
    update_preconditioner (re-equilibrate when the matrices change every step).

    A QP's work is bounded by about max_iter × (max_iter_in + 1) inner iterations."""

    eps_abs: float = 1e-6
    eps_rel: float = 0.0
    max_iter: int = 1000
    max_iter_in: int = 1500
    warm_start: bool = True
    update_preconditioner: bool = True
    verbose: bool = False


@dataclass
class QpOutcome:
    """Raw result of one QP solve. x, y, z are in the backend's (possibly scaled) variables."""

    status: str
    x: FloatArray
    y: FloatArray
    z: FloatArray
    iterations: int
    solve_time_s: float

    @property
    def ok(self) -> bool:
        finite = all(np.all(np.isfinite(a)) for a in (self.x, self.y, self.z))
        return self.status in SOLVED and finite


@dataclass
class QpStep:
    """Step in OCP coordinates: dX (N+1,nx), dU (N,nu), S absolute slacks (N,n_soft)."""

    dX: FloatArray
    dU: FloatArray
    S: FloatArray


def apply_settings(qp: ProxQp, s: QpSettings) -> None:
    """Copy our settings onto a ProxQP object (timings on: the solve time is reported)."""
    qp.settings.eps_abs = s.eps_abs
    qp.settings.eps_rel = s.eps_rel
    qp.settings.max_iter = s.max_iter
    qp.settings.max_iter_in = s.max_iter_in
    qp.settings.verbose = s.verbose
    qp.settings.compute_timings = True


class ReusableQp(abc.ABC):
    """One solver object per QP backend (a ProxQP QP, or HPIPM's casadi Function), kept for the
    solver's life and re-initialized per problem. Subclasses set ``settings`` and build the
    object in ``_new_qp``."""

    settings: QpSettings
    qp: ProxQp
    _initialized: bool
    warm: tuple[FloatArray, FloatArray] | None  # duals of the last good solve (backend's own)

    def __init__(self, tr: Transcription, settings: QpSettings, regularization: float) -> None:
        """The QP of ``tr``'s OCP; ``regularization`` is added to the Hessian's diagonal."""
        self.tr, self.settings, self.reg = tr, settings, regularization

    @abc.abstractmethod
    def _new_qp(self) -> ProxQp:
        """A new solver object of the backend's dimensions."""

    @abc.abstractmethod
    def prepare(self, lin: Linearization, U: FloatArray, S: FloatArray) -> None:
        """Load the QP about the plan (X̄, Ū, S̄) linearized as ``lin``: all but dx_0."""

    @abc.abstractmethod
    def solve(self, dx0: FloatArray) -> QpOutcome:
        """Solve the prepared QP for the initial-state step dx0 (nx,)."""

    @abc.abstractmethod
    def accept(self, out: QpOutcome) -> None:
        """Keep what warm starts the next QP from a solve whose step was applied."""

    @abc.abstractmethod
    def shift_duals(self) -> None:
        """Shift the kept warm start by one interval, like the plan."""

    @abc.abstractmethod
    def step(self, out: QpOutcome, dx0: FloatArray) -> QpStep:
        """The solved QP's step in OCP coordinates."""

    def reset(self) -> None:
        """Forget every earlier problem: no warm start, and the next QP re-``init``s the ProxQP
        object, so its preconditioner comes from that QP (ProxQP keeps the first one it sees).

        The object itself is kept, so repeated problems on one solver agree to the bit; a new
        object lands at another address, where Eigen's vectorized kernels sum in another order
        (results then differ in the last bits, ~1e-12 relative).
        """
        if not hasattr(self, "qp"):
            self.qp = self._new_qp()
        self._initialized = False
        self.warm = None


def load_qp(qp: ProxQp, kw: dict[str, Any], initialized: bool, settings: QpSettings) -> bool:
    """``init`` a ProxQP object the first time, ``update`` it afterwards; returns True."""
    if not initialized:
        qp.init(**kw)
    else:
        qp.update(**kw, update_preconditioner=settings.update_preconditioner)
    return True


def run_qp(
    qp: ProxQp, warm: tuple[FloatArray, FloatArray | None, FloatArray] | None
) -> QpOutcome:
    """Solve an initialized ProxQP object, warm started from (x, y, z) if given."""
    if warm is not None:
        qp.settings.initial_guess = proxqp.InitialGuess.WARM_START
        qp.solve(*warm)
    else:
        qp.settings.initial_guess = proxqp.InitialGuess.NO_INITIAL_GUESS
        qp.solve()
    res = qp.results
    return QpOutcome(
        status=res.info.status.name,
        x=np.array(res.x),
        y=np.array(res.y),
        z=np.array(res.z),
        iterations=int(res.info.iter),
        solve_time_s=float(res.info.solve_time) * 1e-6,  # proxsuite reports microseconds
    )


#: One group of K equal dense blocks: (row0 (K,), col0 (K,), nrows, ncols).
Block = tuple[Sequence[int] | np.ndarray, Sequence[int] | np.ndarray, int, int]


class CscPattern:
    """Fixed CSC sparsity built once from dense blocks; ``assemble`` only permutes data.

    blocks: list of (row0 (K,), col0 (K,), nrows, ncols) -- K dense blocks of the same size.
    ``assemble(values)`` takes one array (K, nrows, ncols) per block group, in the same order.
    Keeping explicit zeros keeps the pattern identical between steps (ProxQP ``update``).
    """

    def __init__(self, shape: tuple[int, int], blocks: Sequence[Block],
                 upper_only: bool = False) -> None:
        row_parts, col_parts = [], []
        for r0, c0, nr, nc in blocks:
            r, c = np.asarray(r0), np.asarray(c0)
            ri = r[:, None, None] + np.arange(nr)[None, :, None] + 0 * np.arange(nc)[None, None, :]
            ci = c[:, None, None] + 0 * np.arange(nr)[None, :, None] + np.arange(nc)[None, None, :]
            row_parts.append(ri.reshape(-1))
            col_parts.append(ci.reshape(-1))
        rows = np.concatenate(row_parts) if row_parts else np.zeros(0, int)
        cols = np.concatenate(col_parts) if col_parts else np.zeros(0, int)
        keep = rows <= cols if upper_only else np.ones(rows.size, dtype=np.bool_)
        self._keep = np.flatnonzero(keep)
        rows, cols = rows[keep], cols[keep]
        order = np.lexsort((rows, cols))
        if rows.size and np.any((np.diff(rows[order]) == 0) & (np.diff(cols[order]) == 0)):
            raise ValueError("overlapping blocks in CSC pattern")
        self._order = order
        self.indices = rows[order].astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=shape[1]))])
        self.indptr = self.indptr.astype(np.int32)
        self.shape = shape

    def data(self, values: Sequence[FloatArray]) -> FloatArray:
        """The nonzeros, in CSC order, of one array per block group."""
        data = np.concatenate([np.asarray(v, float).reshape(-1) for v in values])
        out: FloatArray = data[self._keep][self._order]
        return out

    def assemble(self, values: Sequence[FloatArray]) -> Any:
        """The CSC matrix (scipy.sparse.csc_matrix) of one array per block group."""
        return sp.csc_matrix((self.data(values), self.indices, self.indptr), shape=self.shape)


class StagewiseQp(ReusableQp):
    """A QP that keeps the states (ProxQP sparse, HPIPM): the variables z = [dx_0, du_0, s_0,
    ..., dx_{N-1}, du_{N-1}, s_{N-1}, dx_N] in stage blocks of ``blk`` = nx + nu + n_soft, and
    what the backends share on them — the Gauss-Newton Hessian's block pattern and values, the
    slack incidence, the step. Subclasses add their constraints and solver."""

    def __init__(self, tr: Transcription, settings: QpSettings, regularization: float, *,
                 upper_hessian: bool = False) -> None:
        super().__init__(tr, settings, regularization)
        d = tr.desc
        N, nx, nu, ns, m = d.N, d.nx, d.nu, d.n_soft, tr.rows.m
        self.blk = blk = nx + nu + ns
        self.n = n = N * blk + nx
        k = np.arange(N)
        self._ox, self._ou, self._os = k * blk, k * blk + nx, k * blk + nx + nu  # block offsets
        self._H = CscPattern(
            (n, n), [(self._ox, self._ox, nx + nu, nx + nu), (self._os, self._os, ns, ns),
                     ([N * blk], [N * blk], nx, nx)], upper_only=upper_hessian)
        self._H_slack = np.broadcast_to(regularization * np.eye(ns), (N, ns, ns))
        # +1 for "c + s >= lc", -1 for "c - s <= uc", per interval
        self._M = np.broadcast_to(tr.rows.slack_incidence(ns), (N, m, ns))

    def _cost(self, lin: Linearization) -> tuple[list[FloatArray], FloatArray, FloatArray]:
        """The Gauss-Newton cost about the plan: the Hessian's block values for ``_H``, the
        stage gradients (N, nx+nu) over (dx_k, du_k) and the terminal one (nx,); the
        regularization on the diagonal (the slacks' linear cost is the subclass's)."""
        J = np.concatenate([lin.Jx, lin.Ju], axis=2)  # (N, nr, nx+nu)
        Jt = J.transpose(0, 2, 1)
        # batched matmul, not einsum: 0.24 -> 0.05 ms at N = 20 (experiments/tail_speed); the
        # sums run in BLAS's order, so the values differ from einsum's in the last bits
        # sums run in BLAS's order, so the values differ from einsum's in the last bits. A plan
        # where the model overflows gives non-finite blocks silently, as einsum did: the QP
        # then fails on them, the path such a plan takes (solvers.rti's halving, a fallback).
        with np.errstate(over="ignore", invalid="ignore"):
            Hs = Jt @ J + self.reg * np.eye(J.shape[2])
            HN = lin.JN.T @ lin.JN + self.reg * np.eye(lin.JN.shape[1])
            gs = (Jt @ lin.r[:, :, None])[:, :, 0]
            gN = lin.JN.T @ lin.rN
        return [Hs, self._H_slack, HN[None]], gs, gN

    def step(self, out: QpOutcome, dx0: FloatArray) -> QpStep:
        d = self.tr.desc
        N, nx, nu = d.N, d.nx, d.nu
        zz = out.x[: N * self.blk].reshape(N, self.blk)
        dX = np.vstack([zz[:, :nx], out.x[N * self.blk:][None, :]])
        return QpStep(dX=dX, dU=zz[:, nx: nx + nu].copy(), S=zz[:, nx + nu:].copy())
