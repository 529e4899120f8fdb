"""Generic numerical optimal control: OCP description, Ipopt multiple shooting, RTI with ProxQP.

Both solvers implement :class:`OcpSolver` (``reset`` / ``prepare`` / ``solve``), the one
interface a closed loop needs. Depends only on casadi, numpy, scipy, proxsuite and the standard
library; imports inside the package are relative, so it type-checks on its own (``mypy``).
"""

from .description import OcpDescription, rk4_step, simulate
from .ipopt import IpoptSolver
from .protocol import OcpSolver
from .result import OcpSolution, SolveStats
from .rti import RtiSolver

__all__ = [
    "IpoptSolver",
    "OcpDescription",
    "OcpSolver",
    "OcpSolution",
    "RtiSolver",
    "SolveStats",
    "rk4_step",
    "simulate",
]
