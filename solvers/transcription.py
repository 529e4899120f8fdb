"""Shared multiple-shooting building blocks used by both the Ipopt and the RTI solver.

Path-constraint rows. For one interval, ``c_sub`` (nc*n_sub,) stacks the path constraint at the
sub-step states s = j/n_sub, j = 1..n_sub, sub-step major: ``c_sub[(j-1)*nc + i]``. Each
interval contributes ``m_rows`` solver rows, selected statically:

* hard row i (at least one finite bound):  lc_i <= c            <= uc_i
* soft row i, finite lc_i:                 lc_i <= c + s_i      (+inf above)
* soft row i, finite uc_i:                        c - s_i       <= uc_i

so that a soft row reads lc - s <= c <= uc + s with one slack s_i >= 0 shared by the sub-steps.
Rows with both bounds infinite are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as cs
import numpy as np

from hneuro.solvers.description import OcpDescription, rk4_step, rk4_substep


@dataclass(frozen=True)
class RowMap:
    """Static map from per-interval solver rows to sub-step constraint values and slacks.

    src (m,): index into c_sub; slack (m,): soft-slack column or -1; sign (m,): +1 (c + s),
    -1 (c - s) or 0 (hard); lo, hi (m,): row bounds (may be +-inf).
    """

    src: np.ndarray
    slack: np.ndarray
    sign: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @property
    def m(self) -> int:
        return int(self.src.size)


def build_row_map(desc: OcpDescription) -> RowMap:
    soft_col = np.cumsum(desc.soft) - 1  # column of soft row i in the slack vector
    src, slack, sign, lo, hi = [], [], [], [], []
    for j in range(desc.n_sub):
        for i in range(desc.nc):
            idx = j * desc.nc + i
            l, u = desc.lc[i], desc.uc[i]
            if desc.soft[i]:
                if np.isfinite(l):
                    src.append(idx), slack.append(soft_col[i]), sign.append(1.0)
                    lo.append(l), hi.append(np.inf)
                if np.isfinite(u):
                    src.append(idx), slack.append(soft_col[i]), sign.append(-1.0)
                    lo.append(-np.inf), hi.append(u)
            elif np.isfinite(l) or np.isfinite(u):
                src.append(idx), slack.append(-1), sign.append(0.0)
                lo.append(l), hi.append(u)
    return RowMap(
        np.asarray(src, int),
        np.asarray(slack, int),
        np.asarray(sign, float),
        np.asarray(lo, float),
        np.asarray(hi, float),
    )


class Transcription:
    """Casadi Functions of one interval (x, u, p) built once from an :class:`OcpDescription`.

    Attributes (all expanded SX Functions):
      F:       (x, u, p) -> (x_end, X_sub)       RK4 integrator
      r_stage: (x, u, p) -> r[nr]                stage residual through x_end = F(x, u, p)
      c_sub:   (x, u, p) -> c_sub[nc*n_sub]      path constraint at the sub-step states
      cost:    (X[nx,N+1], U[nu,N], S[ns,N], P[np,N]) -> scalar total cost (columns are time)
    """

    def __init__(self, desc: OcpDescription) -> None:
        self.desc = desc
        self.rows = build_row_map(desc)
        d = desc
        self.F = rk4_step(d)
        self.substep = rk4_substep(d)
        x, u, p = cs.SX.sym("x", d.nx), cs.SX.sym("u", d.nu), cs.SX.sym("p", d.np_)
        x_end, X_sub = self.F(x, u, p)
        r = d.stage_residual(x, u, p, x_end)
        self.r_stage = cs.Function("r_stage", [x, u, p], [r]).expand()
        if d.nc:
            c = [
                d.path_constraint(X_sub[:, j - 1], u, p, j / d.n_sub) for j in range(1, d.n_sub + 1)
            ]
            c_sub = cs.vertcat(*c)
        else:
            c_sub = cs.SX(0, 1)
        self.c_sub = cs.Function("c_sub", [x, u, p], [c_sub]).expand()
        N, ns = d.N, d.n_soft
        Xs, Us = cs.SX.sym("X", d.nx, N + 1), cs.SX.sym("U", d.nu, N)
        Ss, Ps = cs.SX.sym("S", ns, N), cs.SX.sym("P", d.np_, N)
        R = self.r_stage.map(N)(Xs[:, :N], Us, Ps)
        rN = d.terminal_residual(Xs[:, N], Ps[:, N - 1])
        J = 0.5 * cs.sumsqr(R) + 0.5 * cs.sumsqr(rN) + d.slack_weight * cs.sum1(cs.sum2(Ss))
        self.cost = cs.Function("cost", [Xs, Us, Ss, Ps], [J]).expand()
        self._c_map = self.c_sub.map(N)
        self._F_map = self.F.map(N)

    # ---- numpy helpers (no graph construction) ------------------------------------------
    def total_cost(self, X: np.ndarray, U: np.ndarray, S: np.ndarray, P: np.ndarray) -> float:
        """Cost of a trajectory; X (N+1, nx), U (N, nu), S (N, n_soft), P (N, np)."""
        return float(self.cost(X.T, U.T, S.reshape(self.desc.N, -1).T, P.T))

    def constraint_values(self, X: np.ndarray, U: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Path constraint at all sub-steps: (N, n_sub, nc)."""
        d = self.desc
        if d.nc == 0:
            return np.zeros((d.N, d.n_sub, 0))
        c = self._c_map(X[:-1].T, U.T, P.T).full()  # (nc*n_sub, N)
        return c.T.reshape(d.N, d.n_sub, d.nc)

    def min_slacks(self, X: np.ndarray, U: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Smallest slacks (N, n_soft) making the soft rows of a given trajectory feasible."""
        d = self.desc
        if d.n_soft == 0:
            return np.zeros((d.N, 0))
        c = self.constraint_values(X, U, P)[:, :, d.soft]  # (N, n_sub, ns)
        lc, uc = d.lc[d.soft], d.uc[d.soft]
        viol = np.maximum(np.maximum(lc - c, c - uc), 0.0)
        return viol.max(axis=1)

    def integrate(self, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
        return self.F(x, u, p)[0].full().reshape(-1)


def shift_trajectory(
    X: np.ndarray, U: np.ndarray, S: np.ndarray, x_append: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Shift a plan by one interval for warm starting.

    Drops the first interval, repeats the last input and slack, appends ``x_append`` (usually
    the last node integrated one more interval). If ``x_append`` is not finite, the last node is
    repeated instead. Returns (X, U, S, guard_used).
    """
    x_append = np.asarray(x_append, dtype=float).reshape(-1)
    guard = not np.all(np.isfinite(x_append))
    if guard:
        x_append = X[-1]
    Xs = np.vstack([X[1:], x_append[None, :]])
    Us = np.vstack([U[1:], U[-1:]])
    Ss = np.vstack([S[1:], S[-1:]]) if S.shape[0] else S.copy()
    return Xs, Us, Ss, guard


def shift_blocks(v: np.ndarray, n_blocks: int) -> np.ndarray:
    """Split v into ``n_blocks`` equal per-interval blocks; drop the first, repeat the last."""
    v = np.asarray(v, dtype=float)
    if n_blocks <= 1 or v.size == 0:
        return v.copy()
    if v.size % n_blocks:
        raise ValueError(f"cannot split {v.size} entries into {n_blocks} equal blocks")
    blocks = v.reshape(n_blocks, -1)
    return np.vstack([blocks[1:], blocks[-1:]]).reshape(-1)
