"""A casadi Function called through preallocated numpy buffers (no DM in or out).

Calling a Function with numpy arguments converts each to a DM and each output back (and
``np.asarray`` of a sparse DM densifies it element by element): for the filter's transition,
whose Jacobian Φ (31 × 31) has 239 structural nonzeros, that was 0.21 ms a call against 0.06 ms
for the evaluation itself, and for the margins' 20 mapped Jacobians 2.45 ms against 1.2 ms
(experiments/tail_speed). :class:`BufferedFunction` keeps one casadi ``FunctionBuffer`` whose
inputs and outputs point at numpy arrays made once; a call copies the arguments in, evaluates,
and scatters each output's nonzeros into a dense array of the output's shape — the same values,
to the bit, as ``np.asarray`` of the DM the ordinary call returns.

For pure functions only (SX/MX graphs, compiled externals): a Function that keeps state in its
work memory between calls (casadi's ``conic`` solvers) must not share one buffer across calls
(:mod:`hneuro.solvers.qp_hpipm`).
"""

from __future__ import annotations

import casadi as cs
import numpy as np

from .description import FloatArray


class BufferedFunction:
    """``fn`` through one FunctionBuffer: ``f(*args)`` returns one dense array per output, of
    shape ``fn.size_out(i)`` in C order (as ``np.asarray`` of the DM gives it).

    The returned arrays are owned by the caller (fresh copies); the inputs are copied in, so
    the caller may pass views or reuse its arrays. Arguments are read in column-major order
    like casadi's (a 2-D argument of shape ``fn.size_in(i)``; a vector for a column).
    """

    def __init__(self, fn: cs.Function) -> None:
        self.fn = fn
        self._buf, self._trigger = fn.buffer()
        self._args = []
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise ValueError(f"{fn.name()}: input {fn.name_in(i)} is not dense")
            a = np.zeros(fn.nnz_in(i))
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
            self._args.append(a)
        self._nz, self._dense, self._where, self._shape = [], [], [], []
        for i in range(fn.n_out()):
            sp = fn.sparsity_out(i)
            nz = np.zeros(sp.nnz())
            self._buf.set_res(i, memoryview(nz))  # type: ignore[call-arg, arg-type]
            rows, cols = (np.asarray(v, dtype=np.intp) for v in sp.get_triplet())
            n1, n2 = sp.size1(), sp.size2()
            self._nz.append(nz)
            self._shape.append((n1, n2))
            # nonzero i sits at (rows[i], cols[i]): in the C-ordered dense array at r·n2 + c
            self._where.append(None if sp.is_dense() else rows * n2 + cols)
            self._dense.append(np.zeros(n1 * n2))

    def __call__(self, *args: FloatArray) -> list[FloatArray]:
        if len(args) != len(self._args):
            raise TypeError(f"{self.fn.name()} takes {len(self._args)} arguments, "
                            f"got {len(args)}")
        for i, (dst, a) in enumerate(zip(self._args, args, strict=True)):
            a = np.asarray(a, float)
            if a.size != dst.size:
                raise ValueError(f"{self.fn.name()}: argument {i} has {a.size} entries, "
                                 f"expected {dst.size}")
            dst[:] = a.ravel(order="F") if a.ndim > 1 else a.reshape(-1)
        self._trigger()
        out = []
        for nz, where, dense, (n1, n2) in zip(self._nz, self._where, self._dense, self._shape,
                                              strict=True):
            if where is None:  # dense: column-major nonzeros, reordered to C order
                out.append(nz.reshape(n2, n1).T.copy())  # a copy even where .T is a view
            else:
                dense[where] = nz
                out.append(dense.reshape(n1, n2).copy())
        return out
