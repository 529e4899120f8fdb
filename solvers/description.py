"""Discrete-time optimal-control problem (OCP) description, RK4 integrator and rollout.

The OCP has N intervals of length ``dt``; node k carries the state x_k (nx,), interval k
carries the input u_k (nu,, held constant over the interval) and the parameter vector p_k (np,).
Arrays follow the "rows are time" convention: X is (N+1, nx), U is (N, nu), P is (N, np).

Terminal parameter convention: the terminal residual at node N is evaluated with the LAST
interval's parameters, ``P[N-1]`` (no separate terminal parameter vector).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, TypeAlias

import casadi as cs
import numpy as np
import numpy.typing as npt

#: Float arrays of this package (states, inputs, parameters, multipliers).
FloatArray: TypeAlias = npt.NDArray[np.float64]
BoolArray: TypeAlias = npt.NDArray[np.bool_]
IntArray: TypeAlias = npt.NDArray[np.int_]
#: An initial guess (X (N+1, nx), U (N, nu)) of a plan.
Guess: TypeAlias = tuple[FloatArray, FloatArray]


def _io_sizes(f: cs.Function) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    ins = [(f.size1_in(i), f.size2_in(i)) for i in range(f.n_in())]
    outs = [(f.size1_out(i), f.size2_out(i)) for i in range(f.n_out())]
    return ins, outs


def _check_function(
    name: str, f: cs.Function, expected_in: list[tuple[str, int]], n_out: int = 1
) -> int:
    """Check that ``f`` takes column vectors of the expected lengths; return its output length."""
    if not isinstance(f, cs.Function):
        raise ValueError(f"{name} must be a casadi.Function, got {type(f).__name__}")
    ins, outs = _io_sizes(f)
    if len(ins) != len(expected_in):
        names = ", ".join(n for n, _ in expected_in)
        raise ValueError(f"{name} must take {len(expected_in)} inputs ({names}), got {len(ins)}")
    for (arg, size), (r, c) in zip(expected_in, ins, strict=True):
        if c != 1 or r != size:
            raise ValueError(f"{name} input '{arg}' must be a ({size}x1) vector, got ({r}x{c})")
    if len(outs) < n_out:
        raise ValueError(f"{name} must have at least {n_out} output(s), got {len(outs)}")
    r, c = outs[0]
    if c != 1:
        raise ValueError(f"{name} must return a column vector, got ({r}x{c})")
    return int(r)


def _as_vector(name: str, v: npt.ArrayLike, n: int) -> FloatArray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got shape {np.shape(v)}")
    return a


@dataclass(frozen=True)
class OcpDescription:
    """Multiple-shooting OCP given by casadi Functions (see module docstring for shapes).

    ode(x[nx], u[nu], p[np], s[1]) -> xdot[nx]; s in [0, 1] is the normalized time in the interval.
    stage_residual(x, u, p, x_end) -> r[nr]; stage cost 0.5*||r||^2, x_end = F(x, u, p) is the
    integrated end state of the interval (so stage k depends on (x_k, u_k, p_k) only).
    terminal_residual(x, p) -> rN[nrN]; terminal cost 0.5*||rN||^2 with p = P[N-1].
    path_constraint(x, u, p, s[, x_prev]) -> c[nc], lc <= c <= uc at every RK4 sub-step state
    s = j/n_sub, j = 1..n_sub (node 0 is never constrained). The optional fifth input is the
    state one sub-step earlier (the interval's start node for j = 1), for conditions between
    consecutive samples such as discrete-time barrier functions. Rows with ``soft[i]`` get one
    nonnegative L1 slack per interval, cost ``slack_weight`` per unit (one number, or one per
    soft row, in the order of the rows).
    """

    ode: cs.Function
    dt: float
    N: int
    n_sub: int
    stage_residual: cs.Function
    terminal_residual: cs.Function
    u_lb: FloatArray
    u_ub: FloatArray
    path_constraint: cs.Function | None = None
    # Optional on input; arrays (nc,) after __post_init__, read them through path_bounds().
    lc: FloatArray | None = None
    uc: FloatArray | None = None
    soft: BoolArray | None = None
    slack_weight: float | FloatArray = 1e6
    # Derived sizes, filled by __post_init__.
    nx: int = field(init=False)
    nu: int = field(init=False)
    np_: int = field(init=False)
    nr: int = field(init=False)
    nr_terminal: int = field(init=False)
    nc: int = field(init=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.N, int | np.integer) and self.N >= 1):
            raise ValueError(f"N must be a positive integer, got {self.N!r}")
        if not (isinstance(self.n_sub, int | np.integer) and self.n_sub >= 1):
            raise ValueError(f"n_sub must be a positive integer, got {self.n_sub!r}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a positive finite float, got {self.dt!r}")
        if not isinstance(self.ode, cs.Function) or self.ode.n_in() != 4:
            raise ValueError("ode must be a casadi.Function (x, u, p, s) -> xdot")
        nx, nu, np_ = (self.ode.size1_in(i) for i in range(3))
        nxd = _check_function("ode", self.ode, [("x", nx), ("u", nu), ("p", np_), ("s", 1)])
        if nxd != nx:
            raise ValueError(f"ode returns {nxd} rows but x has {nx}")
        nr = _check_function(
            "stage_residual",
            self.stage_residual,
            [("x", nx), ("u", nu), ("p", np_), ("x_end", nx)],
        )
        nrN = _check_function("terminal_residual", self.terminal_residual, [("x", nx), ("p", np_)])
        u_lb = _as_vector("u_lb", self.u_lb, nu)
        u_ub = _as_vector("u_ub", self.u_ub, nu)
        if np.any(u_lb > u_ub):
            raise ValueError(f"u_lb must be <= u_ub elementwise, got {u_lb} > {u_ub}")
        if np.isnan(u_lb).any() or np.isnan(u_ub).any():
            raise ValueError("u_lb/u_ub must not contain NaN")
        set_ = object.__setattr__  # frozen dataclass: normalize fields once here
        set_(self, "u_lb", u_lb)
        set_(self, "u_ub", u_ub)
        nc = 0
        lc, uc = np.zeros(0), np.zeros(0)
        soft = np.zeros(0, bool)
        if self.path_constraint is not None:
            path_in = [("x", nx), ("u", nu), ("p", np_), ("s", 1)]
            if self.path_constraint.n_in() == 5:
                path_in.append(("x_prev", nx))
            nc = _check_function("path_constraint", self.path_constraint, path_in)
            bounds = []
            for bname in ("lc", "uc"):
                given = getattr(self, bname)
                if given is None:
                    raise ValueError(f"path_constraint given but {bname} is None")
                b = np.asarray(given, dtype=float).reshape(-1)
                if b.shape != (nc,):
                    raise ValueError(f"path_constraint returns {nc} rows but {bname} has {b.size}")
                if np.isnan(b).any():
                    raise ValueError(f"{bname} must not contain NaN")
                bounds.append(b)
            lc, uc = bounds
            if np.any(lc > uc):
                raise ValueError("lc must be <= uc elementwise")
            soft = np.zeros(nc, bool) if self.soft is None else np.asarray(self.soft, bool)
            if soft.reshape(-1).shape != (nc,):
                raise ValueError(f"path_constraint returns {nc} rows but soft has {soft.size}")
            soft = soft.reshape(-1)
        elif self.lc is not None or self.uc is not None or self.soft is not None:
            raise ValueError("lc/uc/soft given without a path_constraint")
        set_(self, "lc", lc)
        set_(self, "uc", uc)
        set_(self, "soft", soft)
        w = np.asarray(self.slack_weight, dtype=float)
        if w.ndim == 1 and w.shape != (int(soft.sum()),):
            raise ValueError(f"slack_weight has {w.size} entries for {int(soft.sum())} soft rows")
        if w.ndim > 1 or not (np.all(np.isfinite(w)) and np.all(w > 0)):
            raise ValueError(f"slack_weight must be positive and finite, got {self.slack_weight}")
        for name, val in (("nx", nx), ("nu", nu), ("np_", np_), ("nr", nr)):
            set_(self, name, int(val))
        set_(self, "nr_terminal", int(nrN))
        set_(self, "nc", int(nc))

    def path_bounds(self) -> tuple[FloatArray, FloatArray, BoolArray]:
        """(lc, uc, soft), each (nc,): the normalized path-row bounds and soft flags."""
        # __post_init__ replaced every None by an array; this narrows the declared Optional.
        assert self.lc is not None and self.uc is not None and self.soft is not None
        return self.lc, self.uc, self.soft

    @property
    def path_uses_prev(self) -> bool:
        """Whether the path constraint takes the previous sub-step's state as a fifth input."""
        return self.path_constraint is not None and self.path_constraint.n_in() == 5

    def path_at(self, x: Any, u: Any, p: Any, s: Any, x_prev: Any) -> Any:
        """The path constraint at sub-step state x (and, if it takes one, the previous x_prev);
        symbolic or numeric, mapped or not."""
        assert self.path_constraint is not None
        args = (x, u, p, s, x_prev) if self.path_uses_prev else (x, u, p, s)
        return self.path_constraint(*args)

    @property
    def slack_weights(self) -> FloatArray:
        """The L1 weight of each soft row's slack, (n_soft,)."""
        return np.broadcast_to(np.asarray(self.slack_weight, dtype=float), (self.n_soft,)).copy()

    def slack_cost(self, S: Any) -> Any:
        """Σ w_i S_i over slacks S (n_soft, N), symbolic; one weight is applied as a product
        with the sum, so a uniform weight keeps its exact arithmetic."""
        if np.ndim(self.slack_weight) == 0:
            return self.slack_weight * cs.sum1(cs.vec(S))
        return cs.sum2(cs.mtimes(cs.DM(self.slack_weights).T, S))

    @property
    def n_soft(self) -> int:
        """Number of soft path-constraint rows (= slacks per interval)."""
        return int(np.count_nonzero(self.path_bounds()[2]))

    def check_P(self, P: npt.ArrayLike) -> FloatArray:
        """Return P as a float (N, np) array; raise ValueError on a wrong shape."""
        a = np.asarray(P, dtype=float)
        if self.np_ == 0 and a.size == 0:
            return np.zeros((self.N, 0))
        if a.ndim == 1 and a.size == self.np_:
            a = np.tile(a, (self.N, 1))  # one parameter vector for all intervals
        if a.shape != (self.N, self.np_):
            raise ValueError(f"P must have shape (N, np) = ({self.N}, {self.np_}), got {a.shape}")
        return a

    def check_guess(self, guess: tuple[npt.ArrayLike, npt.ArrayLike]) -> Guess:
        """A user's initial guess ``(X (N+1, nx), U (N, nu))`` as float copies, U clipped to its
        bounds; raise ValueError on wrong shapes."""
        X, U = (np.array(a, dtype=float) for a in guess)
        if X.shape != (self.N + 1, self.nx) or U.shape != (self.N, self.nu):
            raise ValueError(f"guess must be (X {(self.N + 1, self.nx)}, U {(self.N, self.nu)}),"
                             f" got {X.shape}, {U.shape}")
        return X, np.clip(U, self.u_lb, self.u_ub)

    def check_x0(self, x0: npt.ArrayLike) -> FloatArray:
        """Return x0 as a float (nx,) array; raise ValueError on a wrong size."""
        x = np.asarray(x0, dtype=float).reshape(-1)
        if x.shape != (self.nx,):
            raise ValueError(f"x0 must have {self.nx} entries, got {x.size}")
        return x


def rk4_step(desc: OcpDescription) -> cs.Function:
    """RK4 over one interval with ``n_sub`` sub-steps of h = dt/n_sub [s].

    Returns the expanded SX Function (x[nx], u[nu], p[np]) -> (x_end[nx], X_sub[nx, n_sub]);
    column j-1 of X_sub is the state at normalized time s = j/n_sub (the last one equals x_end).
    """
    x = cs.SX.sym("x", desc.nx)
    u = cs.SX.sym("u", desc.nu)
    p = cs.SX.sym("p", desc.np_)
    h = desc.dt / desc.n_sub
    ds = 1.0 / desc.n_sub  # sub-step length in normalized time
    xk = x
    cols = []
    for j in range(desc.n_sub):
        s0 = j * ds
        k1 = desc.ode(xk, u, p, s0)
        k2 = desc.ode(xk + 0.5 * h * k1, u, p, s0 + 0.5 * ds)
        k3 = desc.ode(xk + 0.5 * h * k2, u, p, s0 + 0.5 * ds)
        k4 = desc.ode(xk + h * k3, u, p, s0 + ds)
        xk = xk + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        cols.append(xk)
    f = cs.Function("rk4", [x, u, p], [xk, cs.horzcat(*cols)], ["x", "u", "p"], ["x_end", "X_sub"])
    # expand() turns any MX inside the user's Functions into one flat SX graph (fast to evaluate).
    return f.expand()


def rk4_substep(desc: OcpDescription) -> cs.Function:
    """One RK4 sub-step of h = dt/n_sub: (x, u, p, s0) -> x_next, s0 the sub-step's start in
    normalized interval time. Composing ``n_sub`` of them from s0 = 0 reproduces :func:`rk4_step`
    exactly (same arithmetic)."""
    x = cs.SX.sym("x", desc.nx)
    u = cs.SX.sym("u", desc.nu)
    p = cs.SX.sym("p", desc.np_)
    s0 = cs.SX.sym("s0")
    h = desc.dt / desc.n_sub
    ds = 1.0 / desc.n_sub
    k1 = desc.ode(x, u, p, s0)
    k2 = desc.ode(x + 0.5 * h * k1, u, p, s0 + 0.5 * ds)
    k3 = desc.ode(x + 0.5 * h * k2, u, p, s0 + 0.5 * ds)
    k4 = desc.ode(x + h * k3, u, p, s0 + ds)
    x_next = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return cs.Function("rk4_sub", [x, u, p, s0], [x_next], ["x", "u", "p", "s0"],
                       ["x_next"]).expand()


def simulate(desc: OcpDescription, x0: npt.ArrayLike, U: npt.ArrayLike, P: npt.ArrayLike,
             integrator: cs.Function | None = None) -> FloatArray:
    """Roll out x_{k+1} = F(x_k, u_k, p_k) from x0; U (N', nu), P (N', np) -> X (N'+1, nx).

    ``integrator`` lets callers reuse a prebuilt ``rk4_step(desc)`` (it is built here otherwise).
    """
    F = rk4_step(desc) if integrator is None else integrator
    Ua = np.atleast_2d(np.asarray(U, dtype=float))
    Pa = np.asarray(P, dtype=float).reshape(Ua.shape[0], desc.np_)
    X = np.empty((Ua.shape[0] + 1, desc.nx))
    X[0] = desc.check_x0(x0)
    for k in range(Ua.shape[0]):
        X[k + 1] = np.asarray(F(X[k], Ua[k], Pa[k])[0]).reshape(-1)
    return X
