"""The exact Hessian of the Lagrangian of Ipopt's lifted multiple-shooting NLP, block by block.

The NLP's Lagrangian σ f + λᵀ g is a sum of terms that each touch a few neighbouring variables:
one RK4 sub-step's continuity rows (its start state and the interval's input), one sub-step's
path rows (its end state, the input and, for a path constraint that takes it, the start state),
one interval's stage cost (x_k, u_k, x_{k+1}) and the terminal cost (x_N). The slacks enter
linearly and contribute nothing. Each term's Hessian is a small SX Function that is compiled to
C once (like the Jacobians of the Gauss–Newton NLP); the NLP's Hessian is their mapped values
scattered into one upper-triangular sparsity by a constant 0/1 matrix. This is how acados forms
an exact Hessian, and it is what makes it affordable here: casadi's own Hessian of the expanded
NLP ran ~150 ms per Ipopt iteration on the leg at N = 20 in the SX virtual machine.
"""

from __future__ import annotations

from typing import Any

import casadi as cs
import numpy as np

from .codegen import compile_function
from .description import OcpDescription
from .transcription import Transcription, substep_grid

# The sub-step's Hessian is ~1e5 SX instructions on the leg: gcc -O1 compiles it in 60-90 s
# (cached on disk; one per subject, shared by every form); -O3 would add minutes of compilation
# for a block that is about half of an Ipopt iteration (80 calls of ~0.15 ms at N = 20).
HESSIAN_FLAGS = ("-O1", "-march=native")


def _used_entries(fn: cs.Function, i: int) -> np.ndarray:
    """The entries of fn's input i that its outputs depend on (structurally)."""
    fn = fn if fn.is_a("SXFunction") else fn.expand()
    args = [cs.SX.sym(fn.name_in(k), fn.size1_in(k), fn.size2_in(k)) for k in range(fn.n_in())]
    J = cs.jacobian(cs.vertcat(*[cs.vec(o) for o in fn.call(args)]), args[i])
    return np.unique(np.asarray(J.sparsity().get_triplet()[1], dtype=int))


def _block_hessian(name: str, fn: cs.Function, wrt: list[int],
                   weights: tuple[str, int] | None, keep: dict[int, np.ndarray] | None = None
                   ) -> tuple[cs.Function, np.ndarray, np.ndarray]:
    """Hessian Function of weightsᵀ fn(...) (or ½‖fn‖² without weights) in the inputs ``wrt``.

    Its inputs are fn's inputs followed by the weights; its output is the full symmetric Hessian
    in the stacked ``wrt`` inputs. ``keep[i]``: input i reduced to these entries (the others
    zero), so a function of fewer inputs generates the same code as the one without them and
    shares its compiled object. Returns (function, rows, cols) of the output's structural
    nonzeros (casadi's column-major order).
    """
    fn = fn if fn.is_a("SXFunction") else fn.expand()
    args = [cs.SX.sym(fn.name_in(i), fn.size1_in(i), fn.size2_in(i)) for i in range(fn.n_in())]
    full = list(args)
    for i, idx in (keep or {}).items():
        args[i] = cs.SX.sym(fn.name_in(i), idx.size)
        full[i] = cs.SX.zeros(fn.size1_in(i))
        full[i][idx.tolist()] = args[i]
    out = fn(*full)
    if weights is None:
        lag = 0.5 * cs.sumsqr(out)
        lam = []
    else:
        lam = [cs.SX.sym(weights[0], weights[1])]
        lag = cs.dot(lam[0], out)
    H = cs.hessian(lag, cs.vertcat(*[args[i] for i in wrt]))[0]
    f = cs.Function(name, args + lam, [H])
    rows, cols = f.sparsity_out(0).get_triplet()
    return f, np.asarray(rows, dtype=int), np.asarray(cols, dtype=int)


def exact_hessian(desc: OcpDescription, tr: Transcription, compiled: bool) -> cs.Function:
    """casadi Ipopt's ``hess_lag`` (x, p, lam_f, lam_g) -> triu ∇²(σ f + λᵀ g) for the NLP of
    :class:`~hneuro.solvers.ipopt.IpoptSolver`: w = [vec X, vec U, vec S, vec Z], p = [x0, vec P],
    g = [X_0 - x0; sub-step continuity; path rows]. ``compiled``: the blocks go through gcc."""
    d = desc
    N, nx, nu, ns, npar, K = d.N, d.nx, d.nu, d.n_soft, d.np_, d.N * d.n_sub
    nsub = d.n_sub
    a, b, c = (N + 1) * nx, N * nu, N * ns
    nw, ng_dyn = a + b + c + N * (nsub - 1) * nx, nx + K * nx
    rows = tr.rows

    def split(v: Any) -> tuple[Any, Any, Any]:
        """X, U, Z of a vector in the NLP's layout: its symbols, or the indices of its entries."""
        return (cs.reshape(v[:a], nx, N + 1), cs.reshape(v[a:a + b], nu, N),
                cs.reshape(v[a + b + c:], nx, N * (nsub - 1)))

    w = cs.MX.sym("x", nw)
    p = cs.MX.sym("p", nx + N * npar)
    sigma = cs.MX.sym("lam_f")
    lam = cs.MX.sym("lam_g", ng_dyn + (rows.m * N if d.path_constraint is not None else 0))
    X, U, Z = split(w)
    P = cs.reshape(p[nx:], npar, N)
    grid = substep_grid(X, U, Z, P, nsub)
    # the same grid over the entries' indices: which variables each block's Hessian touches
    iX, iU, iZ = (np.asarray(m.full(), dtype=int) for m in split(cs.DM(np.arange(nw))))
    ig = substep_grid(cs.DM(iX), cs.DM(iU), cs.DM(iZ), cs.DM.zeros(1, N), nsub)
    start, end, u_of = (np.asarray(m.full(), dtype=int).T for m in (ig.start, ig.end, ig.u))

    def build(f: cs.Function) -> cs.Function:
        return compile_function(f, flags=HESSIAN_FLAGS) if compiled else f

    values: list[Any] = []  # mapped block Hessians' nonzeros, in order
    triplets: list[tuple[np.ndarray, np.ndarray]] = []  # (global rows, global cols) of each

    def add(f: cs.Function, r: np.ndarray, cc: np.ndarray, local: list[np.ndarray],
            inputs: list[Any], scale: Any = None) -> None:
        v = build(f).map(len(local))(*inputs).nz[:]
        values.append(v if scale is None else scale * v)
        idx = np.stack(local)  # (n, n_local) global index of each local variable
        triplets.append((idx[:, r].reshape(-1), idx[:, cc].reshape(-1)))

    # continuity rows: λ_jᵀ substep(start_j, u_j, p_j, s0_j), in the inputs that move the state
    # (robust-relaxed's ω do not: its dynamics' block is the other forms', compiled once)
    moves = _used_entries(tr.substep, 1)
    fd, r, cc = _block_hessian("hess_substep", tr.substep, [0, 1], ("lam", nx), {1: moves})
    Lam_d = cs.reshape(lam[nx:ng_dyn], nx, K)
    add(fd, r, cc, [np.concatenate([start[j], u_of[j][moves]]) for j in range(K)],
        [grid.start, grid.u[moves.tolist(), :], grid.p, grid.s_start, Lam_d])
    # path rows: each solver row reads one entry of the sub-step values c_sub (+ a slack)
    if d.path_constraint is not None and rows.m:
        prev = d.path_uses_prev
        wrt = [0, 1, 4] if prev else [0, 1]
        fp, r, cc = _block_hessian("hess_path", d.path_constraint, wrt, ("lam", d.nc))
        A = np.zeros((d.nc * nsub, rows.m))
        A[rows.src, np.arange(rows.m)] = 1.0
        Lam_c = cs.reshape(cs.mtimes(cs.DM(A), cs.reshape(lam[ng_dyn:], rows.m, N)), d.nc, K)
        local = [np.concatenate([end[j], u_of[j]] + ([start[j]] if prev else []))
                 for j in range(K)]
        add(fp, r, cc, local,
            [grid.end, grid.u, grid.p, grid.s_end] + ([grid.start] if prev else []) + [Lam_c])
    # cost: σ ½‖r(x_k, u_k, p_k, x_{k+1})‖² and σ ½‖r_N(x_N, p_{N-1})‖²
    fs, r, cc = _block_hessian("hess_stage", d.stage_residual, [0, 1, 3], None)
    add(fs, r, cc, [np.concatenate([iX[:, k], iU[:, k], iX[:, k + 1]]) for k in range(N)],
        [X[:, :N], U, P, X[:, 1:]], sigma)
    ft, r, cc = _block_hessian("hess_terminal", d.terminal_residual, [0], None)
    add(ft, r, cc, [iX[:, N]], [X[:, N], P[:, N - 1]], sigma)

    gr = np.concatenate([t[0] for t in triplets])
    gc = np.concatenate([t[1] for t in triplets])
    keep = np.flatnonzero(gr <= gc)  # each block is symmetric: its upper half covers it
    key = gc[keep] * nw + gr[keep]  # casadi's column-major nonzero order
    uniq, slot = np.unique(key, return_inverse=True)
    sp = cs.Sparsity.triplet(nw, nw, (uniq % nw).tolist(), (uniq // nw).tolist())
    v = cs.vertcat(*values)
    T = cs.DM(cs.Sparsity.triplet(uniq.size, v.numel(), slot.tolist(), keep.tolist()),
              np.ones(keep.size))
    H = cs.MX(sp, cs.mtimes(T, v))
    return cs.Function("nlp_hess_l", [w, p, sigma, lam], [H],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
