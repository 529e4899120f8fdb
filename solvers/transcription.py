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
from typing import Any

import casadi as cs
import numpy as np

from .buffered import BufferedFunction
from .description import FloatArray, Guess, IntArray, OcpDescription, rk4_step, rk4_substep


@dataclass(frozen=True)
class RowMap:
    """Static map from per-interval solver rows to sub-step constraint values and slacks.

    src (m,): index into c_sub; slack (m,): soft-slack column or -1; sign (m,): +1 (c + s),
    -1 (c - s) or 0 (hard); lo, hi (m,): row bounds (may be +-inf).
    """

    src: IntArray
    slack: IntArray
    sign: FloatArray
    lo: FloatArray
    hi: FloatArray

    @property
    def m(self) -> int:
        """Solver rows per interval."""
        return int(self.src.size)

    def slack_incidence(self, n_soft: int) -> FloatArray:
        """(m, n_soft): +1 where row i reads "c + s >= lc", -1 for "c - s <= uc", else 0."""
        M = np.zeros((self.m, n_soft))
        soft = self.slack >= 0
        M[np.flatnonzero(soft), self.slack[soft]] = self.sign[soft]
        return M


def build_row_map(desc: OcpDescription) -> RowMap:
    """The solver rows of one interval (see the module docstring)."""
    lc, uc, soft = desc.path_bounds()
    soft_col = np.cumsum(soft) - 1  # column of soft row i in the slack vector
    rows: list[tuple[int, int, float, float, float]] = []  # (src, slack, sign, lo, hi)
    for j in range(desc.n_sub):
        for i in range(desc.nc):
            idx = j * desc.nc + i
            l, u = float(lc[i]), float(uc[i])
            if soft[i]:
                if np.isfinite(l):
                    rows.append((idx, int(soft_col[i]), 1.0, l, np.inf))
                if np.isfinite(u):
                    rows.append((idx, int(soft_col[i]), -1.0, -np.inf, u))
            elif np.isfinite(l) or np.isfinite(u):
                rows.append((idx, -1, 0.0, l, u))
    table = np.array(rows, dtype=float).reshape(-1, 5)  # indices are small: exact as floats
    return RowMap(
        table[:, 0].astype(int),
        table[:, 1].astype(int),
        table[:, 2],
        table[:, 3],
        table[:, 4],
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
        self._F_buffered = BufferedFunction(self.F)  # integrate's, without DM conversions
        self.substep = rk4_substep(d)
        x, u, p = cs.SX.sym("x", d.nx), cs.SX.sym("u", d.nu), cs.SX.sym("p", d.np_)
        x_end, X_sub = self.F(x, u, p)
        r = d.stage_residual(x, u, p, x_end)
        self.r_stage = cs.Function("r_stage", [x, u, p], [r]).expand()
        path = d.path_constraint
        if d.nc and path is not None:  # nc > 0 only with a path constraint
            prev = [x] + [X_sub[:, j] for j in range(d.n_sub - 1)]
            c = [d.path_at(X_sub[:, j - 1], u, p, j / d.n_sub, prev[j - 1])
                 for j in range(1, d.n_sub + 1)]
            c_sub = cs.vertcat(*c)
        else:
            c_sub = cs.SX(0, 1)
        self.c_sub = cs.Function("c_sub", [x, u, p], [c_sub]).expand()
        N, ns = d.N, d.n_soft
        Xs, Us = cs.SX.sym("X", d.nx, N + 1), cs.SX.sym("U", d.nu, N)
        Ss, Ps = cs.SX.sym("S", ns, N), cs.SX.sym("P", d.np_, N)
        R = self.r_stage.map(N)(Xs[:, :N], Us, Ps)
        rN = d.terminal_residual(Xs[:, N], Ps[:, N - 1])
        J = 0.5 * cs.sumsqr(R) + 0.5 * cs.sumsqr(rN) + d.slack_cost(Ss)
        self.cost = cs.Function("cost", [Xs, Us, Ss, Ps], [J]).expand()
        self._c_map = self.c_sub.map(N)
        self._F_map = self.F.map(N)

    # ---- numpy helpers (no graph construction) ------------------------------------------
    def total_cost(self, X: FloatArray, U: FloatArray, S: FloatArray, P: FloatArray) -> float:
        """Cost of a trajectory; X (N+1, nx), U (N, nu), S (N, n_soft), P (N, np)."""
        return float(self.cost(X.T, U.T, S.reshape(self.desc.N, -1).T, P.T))

    def constraint_values(self, X: FloatArray, U: FloatArray, P: FloatArray) -> FloatArray:
        """Path constraint at all sub-steps: (N, n_sub, nc)."""
        d = self.desc
        if d.nc == 0:
            return np.zeros((d.N, d.n_sub, 0))
        c: FloatArray = self._c_map(X[:-1].T, U.T, P.T).full()  # (nc*n_sub, N)
        return c.T.reshape(d.N, d.n_sub, d.nc)

    def min_slacks(self, X: FloatArray, U: FloatArray, P: FloatArray) -> FloatArray:
        """Smallest slacks (N, n_soft) making the soft rows of a given trajectory feasible."""
        d = self.desc
        if d.n_soft == 0:
            return np.zeros((d.N, 0))
        lc_all, uc_all, soft = d.path_bounds()
        c = self.constraint_values(X, U, P)[:, :, soft]  # (N, n_sub, ns)
        lc, uc = lc_all[soft], uc_all[soft]
        viol = np.maximum(np.maximum(lc - c, c - uc), 0.0)
        worst: FloatArray = viol.max(axis=1)  # over the sub-steps
        return worst

    def integrate(self, x: FloatArray, u: FloatArray, p: FloatArray) -> FloatArray:
        """x_end (nx,) of one interval from x with input u and parameters p."""
        x_end: FloatArray = self._F_buffered(x, u, p)[0].reshape(-1)
        return x_end

    def first_plan(
        self, x0: FloatArray, P: FloatArray, guess: Guess | None
    ) -> tuple[FloatArray, FloatArray]:
        """(X, U) to start iterating from: ``guess`` checked, or a rollout with u = clip(0)
        (a constant state if that rollout is not finite: an unstable open loop)."""
        d = self.desc
        if guess is not None:
            return d.check_guess(guess)
        U = np.tile(np.clip(np.zeros(d.nu), d.u_lb, d.u_ub), (d.N, 1))
        X = np.empty((d.N + 1, d.nx))
        X[0] = x0
        for k in range(d.N):
            X[k + 1] = self.integrate(X[k], U[k], P[k])
        if not np.all(np.isfinite(X)):
            X = np.tile(x0, (d.N + 1, 1))
        return X, U


@dataclass(frozen=True)
class SubstepGrid:
    """The lifted NLP's sub-steps as symbolic columns j = k*n_sub + i (interval k, sub-step i):
    each one's start and end state (nodes X or lifted states Z), its interval's input and
    parameters, and its normalized start and end time in the interval."""

    start: Any
    end: Any
    u: Any
    p: Any
    s_start: Any
    s_end: Any


def substep_grid(X: Any, U: Any, Z: Any, P: Any, n_sub: int) -> SubstepGrid:
    """The :class:`SubstepGrid` of nodes X (nx, N+1), inputs U (nu, N), lifted sub-step states
    Z (nx, N*(n_sub-1), interval-major) and parameters P (np, N), symbolic (SX or MX)."""
    N = U.shape[1]
    starts, ends = [], []
    for k in range(N):
        zk = [Z[:, k * (n_sub - 1) + j] for j in range(n_sub - 1)]
        starts += [X[:, k]] + zk
        ends += zk + [X[:, k + 1]]
    def held(A: Any) -> Any:  # each interval's column, once per sub-step
        return A if n_sub == 1 else cs.horzcat(*[cs.repmat(A[:, k], 1, n_sub) for k in range(N)])
    return SubstepGrid(cs.horzcat(*starts), cs.horzcat(*ends), held(U), held(P),
                       cs.DM(np.tile(np.arange(n_sub) / n_sub, N)).T,
                       cs.DM(np.tile(np.arange(1, n_sub + 1) / n_sub, N)).T)


def shift_trajectory(
    X: FloatArray, U: FloatArray, S: FloatArray, x_append: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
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


def shift_blocks(v: FloatArray, n_blocks: int) -> FloatArray:
    """Split v into ``n_blocks`` equal per-interval blocks; drop the first, repeat the last."""
    v = np.asarray(v, dtype=float)
    if n_blocks <= 1 or v.size == 0:
        return v.copy()
    if v.size % n_blocks:
        raise ValueError(f"cannot split {v.size} entries into {n_blocks} equal blocks")
    blocks = v.reshape(n_blocks, -1)
    return np.vstack([blocks[1:], blocks[-1:]]).reshape(-1)
