"""The multiple-shooting QP solved by HPIPM (through casadi's ``conic`` plugin): O(N) per QP.

The dense condensed QP costs O(N^2)-O(N^3) per step (condensing, and ProxQP's dense
factorization of the N(nu+ns)-dimensional Hessian); ProxQP's sparse backend, on the same
banded problem as this one, needed hundreds of iterations from N = 40. HPIPM is an interior
point method whose Newton systems are solved by a Riccati recursion over the stages, so its
work per iteration grows linearly with N — the solver acados uses.

Variables, per stage (HPIPM's order [x0 u0 x1 u1 ... xN]): z = [dx_0, (du_0, s_0), dx_1, ...,
(du_{N-1}, s_{N-1}), dx_N]. The L1 slacks s_k are stage *inputs* with the box s >= 0 and the
linear cost w·s (casadi's interface has no soft constraints of its own), so the NLP is exactly
the one the other backends solve. Constraints, per stage (casadi's required order): the gaps
A_k dx_k + B_k du_k - dx_{k+1} = -d_k, then the path rows lo - c <= Cx dx_k + Cu du_k + M s_k
<= hi - c. dx_0 = x0 - x̄_0 is known at feedback, so it is not a variable (HPIPM's stage 0 has
no state, ``nx[0] = 0``): its terms move to stage 0's gradient (H_ux dx_0) and to its rows'
bounds (A_0 dx_0, Cx_0 dx_0) — a few matrix-vector products at feedback. Fixed by an equal
lower and upper box instead, as before, it was a pair of inequalities on each of dx_0's 16
entries for the interior point method to approach: the default swing's QPs took 16 iterations
median against 14 without (experiments/tail_speed/notes.md).

No warm start: an interior point method gains little from one, and HPIPM's own cold start
solved the leg's QPs in 9-13 iterations (the Van der Pol toy's in 16-28).
"""

from __future__ import annotations

from typing import Any

import casadi as cs
import numpy as np
import scipy.sparse as sp

from .description import FloatArray
from .linearization import Linearization
from .qp_common import (
    HPIPM_ACCEPTABLE,
    HPIPM_SOLVED,
    CscPattern,
    QpOutcome,
    QpSettings,
    StagewiseQp,
)
from .transcription import Transcription

#: What casadi gives HPIPM for an infinite bound (its ``inf`` option; every state is boxed by
#: the interface). With its default, 1e8, HPIPM ran the toy OCP's QP to the iteration cap at
#: tolerances of 1e-8 and below; with 1e6 it converged to 1e-9. No step, slack or row of these
#: OCPs comes near 1e6.
HPIPM_INF = 1e6
#: HPIPM's KKT residual target. Its residuals are absolute, and the RTI QP's Gauss-Newton cost
#: is small near the plan (objective 1e-5 when the plan has converged), so at 1e-6 HPIPM stopped
#: at steps 5e-3 (median, in input units) from the QP's optimum on a leg's swing, where the
#: condensed ProxQP QP was 1e-6 from it, and the closed loops of the two solvers drifted apart
#: (one swing entered the disc by 0.32 mm on HPIPM and cleared by 0.88 mm on ProxQP).
#: At 1e-8: 7e-5 (1e-9: 5e-6), for 13 instead of 11 iterations (median). Tighter targets stall:
#: at 1e-9, 10 of a robust-relaxed swing's 70 QPs reached the iteration cap. Since dx_0 left the
#: QP (stage 0 without a state) 1e-9 still stalls now and then (in 40 swings of a walking session
#: one QP ran 119 iterations, 74 ms, against 25 at most at 1e-8), and 1e-8 lets forms_hpipm trial
#: 108, where the toe rides the disc, clear by 0.43 mm on HPIPM against 0.88 mm on ProxQP (both
#: clear; 1e-9: within 6 µm). Real time first: 1e-8.
HPIPM_TOL = 1e-8
#: The tightest KKT residual tolerance HPIPM is given (a tighter QpSettings.eps_abs is raised).
HPIPM_MIN_TOL = 1e-9
#: HPIPM's iteration cap (QpSettings.max_iter counts ProxQP's outer iterations, another unit).
#: The leg's QPs took 9-13 iterations at the 1e-6 target (13-15 at 1e-8 for discrete, a median of
#: 23-33 for robust-relaxed), up to 75 at γ₁ = 30 on the small subject, where a cap of 50 made 2-4
#: fallbacks per swing; 150 bounds a failing QP to ~0.1 s at N = 20.
HPIPM_MAX_ITER = 150


def _sparsity(p: CscPattern) -> cs.Sparsity:
    return cs.Sparsity(p.shape[0], p.shape[1], p.indptr.tolist(), p.indices.tolist())


def _without_leading(p: CscPattern, k: int, rows: bool) -> tuple[np.ndarray, CscPattern]:
    """The nonzeros of ``p`` outside its first ``k`` columns (and, with ``rows``, its first k
    rows): their positions in ``p``'s data (a mask) and their own pattern. CSC order is kept,
    so the reduced data is ``data[mask]``."""
    col = np.repeat(np.arange(p.shape[1]), np.diff(p.indptr))
    keep = col >= k
    if rows:
        keep &= p.indices >= k
    out = CscPattern.__new__(CscPattern)
    out.shape = (p.shape[0] - (k if rows else 0), p.shape[1] - k)
    out.indices = (p.indices[keep] - (k if rows else 0)).astype(np.int32)
    counts = np.bincount(col[keep] - k, minlength=out.shape[1])
    out.indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    return keep, out


class HpipmQp(StagewiseQp):
    """The RTI QP with HPIPM: built once per OCP (sparsity, structure), loaded per step."""

    def __init__(self, tr: Transcription, settings: QpSettings, regularization: float) -> None:
        super().__init__(tr, settings, regularization)  # casadi's conic: the full Hessian
        d = tr.desc
        N, nx, nu, ns, m = d.N, d.nx, d.nu, d.n_soft, tr.rows.m
        n, blk, ox, os_ = self.n, self.blk, self._ox, self._os
        rblk = nx + m  # constraint rows per stage: gaps, then path rows
        k = np.arange(N)
        self._A = CscPattern(
            (N * rblk, n),
            [
                (k * rblk, ox, nx, nx + nu),  # [A_k B_k]
                # -I on dx_{k+1}: diagonal entries only (casadi's interface requires it)
                ((k[:, None] * rblk + np.arange(nx)).ravel(),
                 (ox[:, None] + blk + np.arange(nx)).ravel(), 1, 1),
                (k * rblk + nx, ox, m, nx + nu),  # [Cx Cu]
                (k * rblk + nx, os_, m, ns),  # M
            ],
        )
        self._minusI = np.full(N * nx, -1.0)
        # the QP HPIPM sees: dx_0's columns (and H's rows) left out (module docstring)
        self._h_keep, self._Hr = _without_leading(self._H, nx, rows=True)
        self._a_keep, self._Ar = _without_leading(self._A, nx, rows=False)
        self._rblk = rblk
        # HPIPM's residuals stall near 1e-10 (the toy OCP's QP ran to the iteration cap at 1e-10
        # and converged in 18 iterations at 1e-9), so tighter tolerances are raised to 1e-9.
        # It aims at HPIPM_TOL; an iterate that ran out of iterations but meets eps_abs is used.
        tol = max(min(settings.eps_abs, HPIPM_TOL), HPIPM_MIN_TOL)
        self._accept_tol = max(settings.eps_abs, tol)
        self._opts: dict[str, Any] = {
            "N": N, "nx": [0] + [nx] * N, "nu": [nu + ns] * N + [0], "ng": [m] * N + [0],
            "inf": HPIPM_INF, "error_on_fail": False,
            "hpipm": {"mode": "robust", "iter_max": HPIPM_MAX_ITER,
                      "res_g_max": tol, "res_b_max": tol, "res_d_max": tol, "res_m_max": tol},
        }
        self.reset()
        # The QP goes in and out through preallocated numpy buffers: converting its ~10^5
        # nonzeros to casadi DMs cost 3-5 ms per matrix per step at N = 40, more than HPIPM's
        # solve. What never changes (the state and slack boxes, the slacks' linear cost) is
        # written once here; ``prepare`` writes the rest through the per-stage views of the
        # full QP's vectors (``_full``, over z with dx_0), ``solve`` the reduced ones from them.
        self._names_in, self._names_out = self.qp.name_in(), self.qp.name_out()
        self._in = {name: np.zeros(self.qp.nnz_in(i)) for i, name in enumerate(self._names_in)}
        self._out = {name: np.zeros(self.qp.nnz_out(i)) for i, name in enumerate(self._names_out)}
        self._full = {"g": np.zeros(n), "lbx": np.zeros(n), "ubx": np.zeros(n),
                      "lba": np.zeros(N * rblk), "uba": np.zeros(N * rblk)}
        self._g = self._full["g"][: N * blk].reshape(N, blk)
        self._lbx = self._full["lbx"][: N * blk].reshape(N, blk)
        self._ubx = self._full["ubx"][: N * blk].reshape(N, blk)
        self._g[:, nx + nu:] = d.slack_weights
        self._lbx[:, :nx], self._ubx[:, :nx] = -np.inf, np.inf  # free (dx_0: not a variable)
        self._lbx[:, nx + nu:], self._ubx[:, nx + nu:] = 0.0, np.inf
        self._full["lbx"][N * blk:], self._full["ubx"][N * blk:] = -np.inf, np.inf
        self._Hux0 = np.zeros((nu, nx))  # stage 0's cost coupling of du_0 with dx_0
        self._A0 = np.zeros((rblk, nx))  # stage 0's rows on dx_0: [A_0; Cx_0]
        self._valid = False

    def _new_qp(self) -> cs.Function:
        qp = {"h": _sparsity(self._Hr), "a": _sparsity(self._Ar)}
        return cs.conic("rti_qp", "hpipm", qp, self._opts)

    def prepare(self, lin: Linearization, U: FloatArray, S: FloatArray) -> None:
        """H, g, A and every bound but dx_0's about (X̄, Ū, S̄), into the solver's buffers."""
        d, q, f = self.tr.desc, self._in, self._full
        N, nx, nu = d.N, d.nx, d.nu
        H_blocks, gs, gN = self._cost(lin)
        q["h"][:] = self._H.data(H_blocks)[self._h_keep]
        self._Hux0[:] = H_blocks[0][0, nx:, :nx]
        self._g[:, : nx + nu] = gs
        f["g"][N * self.blk:] = gN
        AB = np.concatenate([lin.A, lin.B], axis=2)
        CxCu = np.concatenate([lin.Cx, lin.Cu], axis=2)
        q["a"][:] = self._A.data([AB, self._minusI, CxCu, self._M])[self._a_keep]
        self._A0[:nx], self._A0[nx:] = lin.A[0], lin.Cx[0]
        rows = self.tr.rows
        f["lba"][:] = np.hstack([-lin.d, rows.lo - lin.c]).reshape(-1)
        f["uba"][:] = np.hstack([-lin.d, rows.hi - lin.c]).reshape(-1)
        self._lbx[:, nx: nx + nu] = d.u_lb - U
        self._ubx[:, nx: nx + nu] = d.u_ub - U
        q["lbx"][:], q["ubx"][:] = f["lbx"][nx:], f["ubx"][nx:]
        self._valid = all(np.all(np.isfinite(a)) for a in (
            q["h"], f["g"], q["a"], self._Hux0, self._A0)) and not (
            np.any(np.isnan(f["lba"])) or np.any(np.isnan(f["uba"])))

    def solve(self, dx0: FloatArray) -> QpOutcome:
        """Solve for dx_0 = dx0 (nx,): its terms into stage 0's gradient and row bounds."""
        if not self._valid:
            nan = np.full(self.n, np.nan)
            return QpOutcome(status="non-finite QP data", x=nan, y=np.zeros(0),
                             z=np.zeros(0), iterations=0, solve_time_s=0.0)
        nx, nu, rblk = self.tr.desc.nx, self.tr.desc.nu, self._rblk
        q, f = self._in, self._full
        q["g"][:] = f["g"][nx:]
        q["g"][:nu] += self._Hux0 @ dx0
        shift = self._A0 @ dx0
        for b in ("lba", "uba"):
            q[b][:] = f[b]
            q[b][:rblk] -= shift
        st = self._evaluate()
        if st.get("success"):
            status = HPIPM_SOLVED
        elif self.kkt_residual() <= self._accept_tol:
            status = HPIPM_ACCEPTABLE
        else:
            status = str(st.get("return_status", "?"))
        return QpOutcome(
            status=status,
            x=np.concatenate([dx0, self._out["x"]]),  # the full z, dx_0 first
            y=self._out["lam_a"].copy(),
            z=self._out["lam_x"].copy(),
            iterations=int(st.get("iter_count", 0)),
            solve_time_s=float(st.get("t_wall_total", 0.0)),
        )

    def kkt_residual(self) -> float:
        """The largest KKT residual of the last solve's iterate (of the QP HPIPM solved, without
        dx_0), in HPIPM's absolute units:
        stationarity Hx + g + Aᵀλ_a + λ_x (casadi's signs: λ > 0 at an upper bound, < 0 at a
        lower one), bound violations, and complementarity λ × distance to its bound; inf if
        the iterate is not finite."""
        q, o = self._in, self._out
        x, la, lx = o["x"], o["lam_a"], o["lam_x"]
        if not all(np.all(np.isfinite(v)) for v in (x, la, lx)):
            return float("inf")
        H = sp.csc_matrix((q["h"], self._Hr.indices, self._Hr.indptr), shape=self._Hr.shape)
        A = sp.csc_matrix((q["a"], self._Ar.indices, self._Ar.indptr), shape=self._Ar.shape)
        Ax = A @ x
        parts = [np.abs(H @ x + q["g"] + A.T @ la + lx)]
        for v, lam, lo, hi in ((Ax, la, q["lba"], q["uba"]), (x, lx, q["lbx"], q["ubx"])):
            lo, hi = np.maximum(lo, -HPIPM_INF), np.minimum(hi, HPIPM_INF)
            parts += [lo - v, v - hi, np.maximum(lam, 0.0) * np.abs(hi - v),
                      np.maximum(-lam, 0.0) * np.abs(v - lo)]
        return float(max(np.max(p, initial=0.0) for p in parts))

    def _evaluate(self) -> dict[str, Any]:
        """One HPIPM solve from ``_in`` into ``_out``; returns casadi's stats.

        A casadi FunctionBuffer is made per solve (~10 µs): reusing one across solves gave
        results that differed from casadi's ordinary call by up to 1e-3 from the second solve
        on (its work memory keeps state between evaluations), and casadi's HPIPM interface adds
        x and λ into its outputs rather than writing them, so they are zeroed first.
        """
        buf, trigger = self.qp.buffer()
        for i, name in enumerate(self._names_in):
            buf.set_arg(i, memoryview(self._in[name]))  # type: ignore[arg-type]
        for i, name in enumerate(self._names_out):
            self._out[name][:] = 0.0
            buf.set_res(i, memoryview(self._out[name]))  # type: ignore[arg-type]
        trigger()
        stats: dict[str, Any] = buf.stats()
        return stats

    def accept(self, out: QpOutcome) -> None:
        """Nothing to keep: HPIPM starts cold (module docstring)."""

    def shift_duals(self) -> None:
        """Nothing to shift: no warm start."""
