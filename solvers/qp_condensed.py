"""Condensed, scaled dense QP for ProxQP's dense backend.

The state steps are eliminated: dX_k = E_k dx0 + G_k v + m_k with v = [du_0, s_0, ...,
du_{N-1}, s_{N-1}] (nv = N*(nu+ns)), so only the initial-state step dx0 enters at feedback
time, through g = g0 + Gx0 dx0 and the path-row bounds l0 - L dx0, u0 - L dx0.

Scaling (why: condensed QPs of stiff / unstable models are badly conditioned): variables
v = D v~ with D_i = 1/sqrt(H_ii) for input steps (unit Hessian diagonal; slacks keep D = 1 as
their Hessian is only the regularization), then every inequality row of C D is divided by its
2-norm. The u box and s >= 0 are appended as identity rows (bounds scaled by 1/D). ProxQP
0.8's native ``box_constraints`` were tried: its warm start accepts only the general-row duals
and, after a warm-started solve hit max_iter, the QP object failed every later solve.
"""

from __future__ import annotations

import numpy as np
from proxsuite import proxqp

from .description import FloatArray
from .linearization import Linearization
from .qp_common import (
    ProxQp,
    QpOutcome,
    QpSettings,
    QpStep,
    ReusableQp,
    apply_settings,
    load_qp,
    run_qp,
)
from .transcription import Transcription, shift_blocks


class CondensedQp(ReusableQp):
    def __init__(self, tr: Transcription, settings: QpSettings, regularization: float) -> None:
        super().__init__(tr, settings, regularization)
        d = tr.desc
        N, nu, ns, m = d.N, d.nu, d.n_soft, tr.rows.m
        self.blk = nu + ns
        self.nv = N * self.blk
        self.n_path = N * m
        self.n_in = N * m + self.nv  # path rows, then one identity row per variable (box)
        self._M = tr.rows.slack_incidence(ns)
        # column indices of du_k / s_k inside v
        k = np.arange(N)
        self._cu = (k * self.blk)[:, None] + np.arange(nu)[None, :]  # (N, nu)
        self._cs = (k * self.blk + nu)[:, None] + np.arange(ns)[None, :]  # (N, ns)
        self._dims = (self.nv, 0, self.n_in)
        self._valid = False
        self.reset()
        self._Ct = np.vstack([np.zeros((self.n_path, self.nv)), np.eye(self.nv)])
        self.warm = None  # unscaled (z_in, z_box)
        self._S = np.zeros((N, ns))

    def _new_qp(self) -> ProxQp:
        qp = proxqp.dense.QP(*self._dims)
        apply_settings(qp, self.settings)
        return qp

    def prepare(self, lin: Linearization, U: FloatArray, S: FloatArray) -> None:
        with np.errstate(over="ignore", invalid="ignore"):  # checked below: ``_valid``
            self._prepare(lin, U, S)

    def _prepare(self, lin: Linearization, U: FloatArray, S: FloatArray) -> None:
        d, reg, tr = self.tr.desc, self.reg, self.tr
        N, nx, m, nv = d.N, d.nx, tr.rows.m, self.nv
        # --- condensing: dX_k = E_k dx0 + G_k v + m_k
        E = np.empty((N + 1, nx, nx))
        G = np.zeros((N + 1, nx, nv))
        mm = np.zeros((N + 1, nx))
        E[0] = np.eye(nx)
        for k in range(N):  # O(N) small matmuls; the O(N^2) fill is inherent to condensing
            E[k + 1] = lin.A[k] @ E[k]
            G[k + 1] = lin.A[k] @ G[k]
            G[k + 1][:, self._cu[k]] += lin.B[k]
            mm[k + 1] = lin.A[k] @ mm[k] + lin.d[k]
        kidx = np.arange(N)[:, None, None]
        # --- residuals R = R0 + Rx dx0 + Rv v
        Rv_s = lin.Jx @ G[:N]  # (N, nr, nv)
        Rv_s[kidx, np.arange(d.nr)[None, :, None], self._cu[:, None, :]] += lin.Ju
        Rv = np.vstack([Rv_s.reshape(N * d.nr, nv), lin.JN @ G[N]])
        R0 = np.concatenate(
            [(lin.r + (lin.Jx @ mm[:N, :, None])[..., 0]).reshape(-1), lin.rN + lin.JN @ mm[N]]
        )
        Rx = np.vstack([(lin.Jx @ E[:N]).reshape(-1, nx), lin.JN @ E[N]])
        H = Rv.T @ Rv + reg * np.eye(nv)
        g0 = Rv.T @ R0
        g0[self._cs.reshape(-1)] += np.tile(d.slack_weights, N)
        self._Gx0 = Rv.T @ Rx  # (nv, nx)
        self._g0 = g0
        # --- path rows: lo - c <= Cx dX_k + Cu du_k + M s_k <= hi - c
        Cv = lin.Cx @ G[:N]  # (N, m, nv)
        ridx = np.arange(m)[None, :, None]
        Cv[kidx, ridx, self._cu[:, None, :]] += lin.Cu
        Cv[kidx, ridx, self._cs[:, None, :]] += self._M
        Cv = Cv.reshape(N * m, nv)
        off = lin.c + (lin.Cx @ mm[:N, :, None])[..., 0]  # (N, m)
        self._l0 = (tr.rows.lo - off).reshape(-1)
        self._u0 = (tr.rows.hi - off).reshape(-1)
        self._L = (lin.Cx @ E[:N]).reshape(N * m, nx)
        self._E, self._G, self._m = E, G, mm
        # --- scaling
        dg = np.diag(H).copy()
        D = np.ones(nv)
        cu = self._cu.reshape(-1)
        D[cu] = 1.0 / np.sqrt(np.maximum(dg[cu], 1e-12))
        CD = Cv * D[None, :]
        rn = np.linalg.norm(CD, axis=1)
        Rs = np.where(rn > 1e-12, 1.0 / np.maximum(rn, 1e-300), 1.0)
        self._D, self._Rs = D, Rs
        Ht = H * D[:, None] * D[None, :]
        Ct = CD * Rs[:, None]
        lb = np.zeros(nv)
        ub = np.full(nv, np.inf)
        lb[cu] = (d.u_lb - U).reshape(-1)
        ub[cu] = (d.u_ub - U).reshape(-1)
        with np.errstate(divide="ignore", invalid="ignore"):  # inf data: caught by _valid below
            self._lbox, self._ubox = lb / D, ub / D
        self._Ct[: self.n_path] = Ct  # the identity (box) rows below never change
        kw = dict(H=Ht, g=D * g0, A=None, b=None, C=self._Ct, l=None, u=None)
        kw["l"], kw["u"] = self._scaled_bounds(np.zeros(nx))
        self._S = S
        # A plan that has run away (huge states after a bad step) linearizes to inf/NaN; ProxQP
        # must never see that. The QP is then reported failed without a solve (a fallback).
        self._valid = (all(np.all(np.isfinite(a)) for a in (Ht, kw["g"], Ct, self._Gx0, self._L))
                       and not np.any(np.isnan(self._l0)) and not np.any(np.isnan(self._u0)))
        if self._valid:
            self._initialized = load_qp(self.qp, kw, self._initialized, self.settings)

    def _scaled_bounds(self, dx0: FloatArray) -> tuple[FloatArray, FloatArray]:
        shift = self._L @ dx0
        l = np.concatenate([self._Rs * (self._l0 - shift), self._lbox])
        u = np.concatenate([self._Rs * (self._u0 - shift), self._ubox])
        return l, u

    def solve(self, dx0: FloatArray) -> QpOutcome:
        if not self._valid:
            nan = np.full(self.nv, np.nan)
            return QpOutcome(status="non-finite QP data", x=nan, y=np.zeros(0),
                             z=np.full(self.n_in, np.nan), iterations=0, solve_time_s=0.0)
        l, u = self._scaled_bounds(dx0)
        g = self._D * (self._g0 + self._Gx0 @ dx0)
        self.qp.update(g=g, l=l, u=u, update_preconditioner=False)
        warm = None
        if self.settings.warm_start and self.warm is not None:
            v = np.zeros(self.nv)
            v[self._cs.reshape(-1)] = self._S.reshape(-1)
            z_in, z_box = self.warm
            # unscaled -> scaled duals: z~_in = z_in / R, z~_box = D z_box (module docstring)
            warm = (v / self._D, None, np.concatenate([z_in / self._Rs, self._D * z_box]))
        return run_qp(self.qp, warm)

    def accept(self, out: QpOutcome) -> None:
        z_in, z_box = out.z[: self.n_path], out.z[self.n_path :]
        self.warm = (z_in * self._Rs, z_box / self._D)

    def shift_duals(self) -> None:
        if self.warm is not None:
            N = self.tr.desc.N
            self.warm = (shift_blocks(self.warm[0], N), shift_blocks(self.warm[1], N))

    def step(self, out: QpOutcome, dx0: FloatArray) -> QpStep:
        d = self.tr.desc
        v = self._D * out.x
        dX = self._E @ dx0 + self._G @ v + self._m
        return QpStep(dX=dX, dU=v[self._cu], S=v[self._cs].reshape(d.N, d.n_soft))
