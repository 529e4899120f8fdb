"""Generic numerical optimal control: OCP description, Ipopt multiple shooting, RTI with ProxQP.

Depends only on casadi, numpy, scipy, proxsuite and the standard library.
"""

from hneuro.solvers.description import OcpDescription, rk4_step, simulate
from hneuro.solvers.ipopt import IpoptSolver
from hneuro.solvers.result import OcpSolution, SolveStats
from hneuro.solvers.rti import RtiSolver

__all__ = [
    "IpoptSolver",
    "OcpDescription",
    "OcpSolution",
    "RtiSolver",
    "SolveStats",
    "rk4_step",
    "simulate",
]
