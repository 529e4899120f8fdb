"""Small timing script for the module docstrings: ``python -m hneuro.solvers.toybench``.

Measures (1) Ipopt exact vs Gauss-Newton Hessian on the Van der Pol toy, (2) RTI sparse vs
condensed per-step feedback / QP solve times for N = 10, 20, 40 in closed loop, and (3) ProxQP
iterations warm vs cold.
"""

from __future__ import annotations

import numpy as np

from .description import FloatArray
from .ipopt import IpoptSolver
from .rti import RtiSolver
from .toys import van_der_pol

X0, P = np.array([1.5, 0.5]), np.array([1.0])


def bench_ipopt(reps: int = 20) -> None:
    """Cold-start Ipopt on the Van der Pol toy with each Hessian (times: the Ipopt call)."""
    d = van_der_pol()
    for h in ("exact", "gauss-newton"):
        s = IpoptSolver(d, hessian=h, tol=1e-10)
        times = []
        for _ in range(reps):
            s.reset()
            sol = s.solve(X0, P)
            times.append(sol.stats.extra["ipopt_time_s"])
        print(
            f"ipopt {h:13s} iters {sol.stats.iterations:3d}  median {np.median(times) * 1e3:.2f} ms"
            f"  cost {sol.cost:.10f}"
        )


def closed_loop(backend: str, N: int, warm: bool, steps: int = 30,
                x2_min: float | None = None) -> tuple[float, float, float, float, bool]:
    """RTI in closed loop on the toy: median preparation, feedback and QP time [s], mean QP
    iterations, and whether every step succeeded."""
    d = van_der_pol(N=N, x2_min=x2_min)
    rti = RtiSolver(d, backend=backend, warm_start=warm)
    rti.initialize(X0, P, sqp_iters=3)
    x: FloatArray = X0.copy()
    fb, qp, prep, it, ok = [], [], [], [], True
    for _ in range(steps):
        rti.prepare(P)
        sol = rti.feedback(x)
        ok &= sol.success
        fb.append(sol.stats.feedback_time_s)
        prep.append(sol.stats.preparation_time_s)
        qp.append(sol.stats.extra["qp_solve_time_s"])
        it.append(sol.stats.iterations)
        x = rti.tr.integrate(x, sol.U[0], P)
    return (float(np.median(prep)), float(np.median(fb)), float(np.median(qp)),
            float(np.mean(it)), ok)


def main() -> None:
    bench_ipopt()
    for N in (10, 20, 40):
        for b in ("sparse", "condensed"):
            for warm in (True, False):
                pr, fb, qp, it, ok = closed_loop(b, N, warm)
                print(
                    f"rti N={N:2d} {b:9s} warm={warm!s:5s} prep {pr * 1e3:6.2f} ms  feedback "
                    f"{fb * 1e3:6.2f} ms  qp {qp * 1e3:6.2f} ms  qp iters {it:7.1f}  all ok {ok}"
                )


if __name__ == "__main__":
    main()
