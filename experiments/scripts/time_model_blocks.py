"""Cost of the model's building blocks (issue 2): one plant step, one casadi M, h, J evaluation.

    .venv/bin/python experiments/scripts/time_model_blocks.py

A benchmark, not a test: prints medians over repeated calls on this machine.
"""

from __future__ import annotations

import time

import numpy as np

import hneuro
from hneuro.io.bundled import subject_path


def _median_us(f, n: int = 2000) -> float:
    f()
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(times))


def main() -> None:
    subject = hneuro.load_subject(subject_path("example"))
    system = hneuro.Neuroprosthesis(subject)
    leg = system.leg
    fns = leg.casadi()
    q, v = np.array([0.2, 0.7, 0.1]), np.array([1.0, -2.0, 0.5])
    print(f"casadi twin backend: {leg.casadi_backend}")
    for name, f in (("M", lambda: fns["M"](q)), ("h", lambda: fns["h"](q, v)),
                    ("J", lambda: fns["J"](q)), ("Jdot_v", lambda: fns["Jdot_v"](q, v))):
        print(f"casadi {name:<7} {_median_us(f):7.1f} µs per call")
    for name, f in (("M", lambda: leg.M(q)), ("h", lambda: leg.h(q, v)),
                    ("J", lambda: leg.J(q))):
        print(f"pinocchio {name:<4} {_median_us(f):7.1f} µs per call")
    plant = hneuro.Plant(system, hneuro.Disturbance())
    s0 = hneuro.pack_state(q, v, np.full(6, 0.2), [1.0, 1.0, 0.7, 0.7])
    u = np.array([0.3, 0.2, 0.1, -0.1, 0.2, 0.3])

    def step():
        plant.reset(s0)
        plant.step(u, 0.02)

    us = _median_us(step, 300)
    print(f"plant step (20 ms, RK4 at 1 ms, disturbed): {us / 1e3:.2f} ms "
          f"= {us / 20e3:.3f} of real time")


if __name__ == "__main__":
    main()
