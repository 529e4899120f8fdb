"""Sparse (non-condensed) multiple-shooting QP for ProxQP's sparse backend.

Variables, interleaved by interval (banded KKT): z = [dx_0, du_0, s_0, ..., dx_{N-1}, du_{N-1},
s_{N-1}, dx_N], slacks s_k absolute (>= 0), dx/du steps about the linearization point.
Equalities (N+1)*nx: dx_0 = x0 - x̄_0, dx_{k+1} - A_k dx_k - B_k du_k = d_k.
Inequalities per interval (m + nu + ns rows): path rows, u box (as rows: ProxQP's sparse QP
has no box option), s >= 0. H is passed upper triangular.
"""

from __future__ import annotations

import numpy as np
from proxsuite import proxqp

from .description import FloatArray
from .linearization import Linearization
from .qp_common import (
    CscPattern,
    ProxQp,
    QpOutcome,
    QpSettings,
    StagewiseQp,
    apply_settings,
    load_qp,
    run_qp,
)
from .transcription import Transcription, shift_blocks


class SparseQp(StagewiseQp):
    def __init__(self, tr: Transcription, settings: QpSettings, regularization: float) -> None:
        super().__init__(tr, settings, regularization, upper_hessian=True)  # ProxQP: upper
        d = tr.desc
        N, nx, nu, ns, m = d.N, d.nx, d.nu, d.n_soft, tr.rows.m
        n, ox, ou, os_ = self.n, self._ox, self._ou, self._os
        self.n_eq = (N + 1) * nx
        self.mi = mi = m + nu + ns
        self.n_in = N * mi
        k = np.arange(N)
        kk = np.arange(N + 1)
        self._A = CscPattern(
            (self.n_eq, n),
            [(kk * nx, kk * self.blk, nx, nx), ((k + 1) * nx, ox, nx, nx),
             ((k + 1) * nx, ou, nx, nu)],
        )
        self._C = CscPattern(
            (self.n_in, n),
            [
                (k * mi, ox, m, nx),
                (k * mi, ou, m, nu),
                (k * mi, os_, m, ns),
                (k * mi + m, ou, nu, nu),
                (k * mi + m + nu, os_, ns, ns),
            ],
        )
        self._Iu = np.broadcast_to(np.eye(nu), (N, nu, nu))
        self._Is = np.broadcast_to(np.eye(ns), (N, ns, ns))
        self._Ix = np.broadcast_to(np.eye(nx), (N + 1, nx, nx))
        self._dims = (n, self.n_eq, self.n_in)
        self.reset()
        self._b = np.zeros(self.n_eq)
        self._S = np.zeros((N, ns))
        self.warm = None  # (y, z) of the last good solve

    def _new_qp(self) -> ProxQp:
        qp = proxqp.sparse.QP(*self._dims)
        apply_settings(qp, self.settings)
        return qp

    def prepare(self, lin: Linearization, U: FloatArray, S: FloatArray) -> None:
        """Build H, g, A, C, l, u about (X̄, Ū, S̄) and hand them to ProxQP (b set later)."""
        d = self.tr.desc
        N, nx, ns = d.N, d.nx, d.n_soft
        H_blocks, gs, gN = self._cost(lin)
        H = self._H.assemble(H_blocks)
        g = np.concatenate([np.hstack([gs, np.tile(d.slack_weights, (N, 1))]).reshape(-1), gN])
        A = self._A.assemble([self._Ix, -lin.A, -lin.B])
        self._b = np.concatenate([np.zeros(nx), lin.d.reshape(-1)])
        C = self._C.assemble([lin.Cx, lin.Cu, self._M, self._Iu, self._Is])
        rows = self.tr.rows
        lo = np.hstack([rows.lo - lin.c, d.u_lb - U, np.zeros((N, ns))]).reshape(-1)
        hi = np.hstack([rows.hi - lin.c, d.u_ub - U, np.full((N, ns), np.inf)]).reshape(-1)
        kw = dict(H=H, g=g, A=A, b=self._b, C=C, l=lo, u=hi)
        self._initialized = load_qp(self.qp, kw, self._initialized, self.settings)
        self._S = S

    def solve(self, dx0: FloatArray) -> QpOutcome:
        """Set dx_0 = dx0 (nx,) and solve; warm start: zero step, S̄ slacks, previous duals."""
        self._b[: self.tr.desc.nx] = dx0
        self.qp.update(b=self._b, update_preconditioner=False)
        warm = None
        if self.settings.warm_start and self.warm is not None:
            x = np.zeros(self.n)
            d = self.tr.desc
            x[: d.N * self.blk].reshape(d.N, self.blk)[:, d.nx + d.nu :] = self._S
            warm = (x, *self.warm)
        return run_qp(self.qp, warm)

    def accept(self, out: QpOutcome) -> None:
        self.warm = (out.y, out.z)

    def shift_duals(self) -> None:
        if self.warm is not None:
            d = self.tr.desc
            self.warm = (shift_blocks(self.warm[0], d.N + 1), shift_blocks(self.warm[1], d.N))
