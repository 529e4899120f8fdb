"""Generic numerical optimal control: OCP description, Ipopt multiple shooting, RTI with ProxQP.

Depends only on casadi, numpy, scipy, proxsuite and the standard library.
"""

from .ipopt import IpoptSolver
from .ocp import OcpDescription, rk4_step, simulate
from .result import OcpSolution, SolveStats
from .rti import RtiSolver

__all__ = [
    "IpoptSolver",
    "OcpDescription",
    "OcpSolution",
    "RtiSolver",
    "SolveStats",
    "rk4_step",
    "simulate",
]
