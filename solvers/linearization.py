"""Horizon-wide linearization of the multiple-shooting OCP (for Gauss-Newton SQP / RTI).

All Jacobian Functions are built once; one call of a ``Function.map(N)`` evaluates every
interval at once (no Python loop over k on the per-step path).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as cs
import numpy as np

from .buffered import BufferedFunction
from .codegen import compile_function
from .description import FloatArray
from .transcription import Transcription


@dataclass
class Linearization:
    """Linear model about (X̄, Ū, S̄); k = interval index, m = path rows per interval.

    A (N,nx,nx), B (N,nx,nu): dF/dx, dF/du; d (N,nx): defect F(x̄_k,ū_k,p_k) - x̄_{k+1}.
    r (N,nr), Jx (N,nr,nx), Ju (N,nr,nu): stage residual and Jacobians (through x_end).
    rN (nrN,), JN (nrN,nx): terminal residual and Jacobian.
    c (N,m), Cx (N,m,nx), Cu (N,m,nu): selected path-constraint rows at the sub-steps
    (values WITHOUT slack terms) and their Jacobians wrt (x_k, u_k) through the integrator.
    """

    A: FloatArray
    B: FloatArray
    d: FloatArray
    r: FloatArray
    Jx: FloatArray
    Ju: FloatArray
    rN: FloatArray
    JN: FloatArray
    c: FloatArray
    Cx: FloatArray
    Cu: FloatArray


# _BUFFER: casadi's stubs give FunctionBuffer.set_arg/set_res a third ``size`` argument that its
# binding rejects (it reads the size off the buffer), and numpy declares ndarray a Buffer only
# for Python >= 3.12.


def _blocks(M: FloatArray, N: int, rows: int, cols: int) -> FloatArray:
    """Mapped output (rows, cols*N) -> (N, rows, cols)."""
    return np.reshape(M, (rows, N, cols)).transpose(1, 0, 2).copy()


class Linearizer:
    """Builds the mapped Jacobian Functions of a :class:`Transcription` once."""

    def __init__(self, tr: Transcription, compiled: bool = True) -> None:
        self.tr = tr
        d = tr.desc
        nx, nu = d.nx, d.nu
        x, u, p = cs.SX.sym("x", nx), cs.SX.sym("u", nu), cs.SX.sym("p", d.np_)
        xn = cs.SX.sym("x_next", nx)
        # Sensitivities by the chain rule, one RK4 sub-step at a time: differentiating each
        # constraint and the residual through the whole integrator separately repeats the
        # integrator's derivative for every output (3x the instructions on the leg model).
        y, s0 = cs.SX.sym("y", nx), cs.SX.sym("s0")
        y_next = tr.substep(y, u, p, s0)
        jac_sub = cs.Function("jac_sub", [y, u, p, s0],
                              [y_next, cs.jacobian(y_next, y), cs.jacobian(y_next, u)])
        path = d.path_constraint
        if d.nc and path is not None:  # nc > 0 only with a path constraint
            y_prev = cs.SX.sym("y_prev", nx)
            cj = d.path_at(y, u, p, s0, y_prev)
            jac_path = cs.Function("jac_path", [y, u, p, s0, y_prev],
                                   [cj, cs.jacobian(cj, y), cs.jacobian(cj, u),
                                    cs.jacobian(cj, y_prev)])
        Sx, Su = cs.SX.eye(nx), cs.SX(nx, nu)
        yk = x
        cs_, cxs, cus = [], [], []
        for j in range(d.n_sub):
            y_before, Sx_before, Su_before = yk, Sx, Su
            yk, Fy, Fu = jac_sub(yk, u, p, j / d.n_sub)
            Sx, Su = Fy @ Sx, Fy @ Su + Fu
            if d.nc:
                c, Cy, Cu, Cp = jac_path(yk, u, p, (j + 1) / d.n_sub, y_before)
                cs_.append(c)
                cxs.append(Cy @ Sx + Cp @ Sx_before)
                cus.append(Cy @ Su + Cp @ Su_before + Cu)
        x_end = yk
        xe = cs.SX.sym("x_end", nx)
        rr = d.stage_residual(x, u, p, xe)
        jac_r = cs.Function("jac_r", [x, u, p, xe], [rr, cs.jacobian(rr, x), cs.jacobian(rr, u),
                                                     cs.jacobian(rr, xe)])
        r, Rx, Ru, Rxe = jac_r(x, u, p, x_end)
        sel = tr.rows.src.tolist()
        if tr.rows.m:
            c, Cx, Cu = (cs.vertcat(*a)[sel, :] for a in (cs_, cxs, cus))
        else:
            c, Cx, Cu = cs.SX(0, 1), cs.SX(0, nx), cs.SX(0, nu)
        outs = [Sx, Su, x_end - xn, r, Rx + Rxe @ Sx, Ru + Rxe @ Su, c, Cx, Cu]
        # densify so that the mapped outputs have fixed, full shapes
        outs = [cs.densify(o) for o in outs]
        stage = cs.Function("lin_stage", [x, u, p, xn], outs)
        if compiled:
            stage = compile_function(stage)
        self._stage = stage.map(d.N)
        # Evaluate into preallocated column-major numpy buffers: converting nine DM outputs to
        # numpy cost more than the compiled evaluation itself (1.0 vs 0.65 ms at N = 20).
        self._buf, self._trigger = self._stage.buffer()
        flat = [np.zeros(self._stage.nnz_out(i)) for i in range(self._stage.n_out())]
        for i, o in enumerate(flat):
            self._buf.set_res(i, memoryview(o))  # type: ignore[call-arg, arg-type]  # _BUFFER
        self._flat = flat  # the buffers casadi writes into; _out are 2-D column-major views
        self._out = [o.reshape((self._stage.size1_out(i), self._stage.size2_out(i)), order="F")
                     for i, o in enumerate(flat)]
        rN = d.terminal_residual(x, p)
        term = cs.Function("lin_term", [x, p],
                           [cs.densify(rN), cs.densify(cs.jacobian(rN, x))])
        # through buffers: the DM call took 0.11 ms a step, 10x its evaluation
        self._term = BufferedFunction(term.expand())

    def __call__(self, X: FloatArray, U: FloatArray, P: FloatArray) -> Linearization:
        """Linearize about X (N+1,nx), U (N,nu) with parameters P (N,np)."""
        d = self.tr.desc
        N, nx, nu, m, nr = d.N, d.nx, d.nu, self.tr.rows.m, d.nr
        args = [np.ravel(a, order="F") for a in (X[:-1].T, U.T, P.T, X[1:].T)]
        for i, a in enumerate(args):  # ``args`` keeps the inputs alive through the call
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]  # _BUFFER
        self._trigger()
        A, B, dd, r, Jx, Ju, c, Cx, Cu = self._out
        rN, JN = self._term(X[-1], P[-1])
        return Linearization(
            A=_blocks(A, N, nx, nx),
            B=_blocks(B, N, nx, nu),
            d=dd.T.copy(),
            r=r.T.reshape(N, nr).copy(),
            Jx=_blocks(Jx, N, nr, nx),
            Ju=_blocks(Ju, N, nr, nu),
            rN=rN.reshape(-1),
            JN=JN.reshape(d.nr_terminal, nx),
            c=c.T.reshape(N, m).copy(),
            Cx=_blocks(Cx, N, m, nx),
            Cu=_blocks(Cu, N, m, nu),
        )
