"""make_solver(config, params) -> Solver: the solver named by config.solver, on the one Ocp."""

from __future__ import annotations

from .config import MpcConfig
from .ocp import Ocp
from .solution import Solver


def make_solver(config: MpcConfig, params, dynamics=None, realtime: bool = False) -> Solver:
    """realtime: the solver runs on the wall clock (the RTI's rescue is capped in time)."""
    ocp = Ocp(config, params, dynamics)
    if config.solver == "rti":
        from .rti import RtiSolver

        return RtiSolver(ocp, realtime=realtime)
    if config.solver == "ipopt":
        from .ipopt_solver import IpoptSolver

        return IpoptSolver(ocp)
    from .slsqp import SlsqpSolver

    return SlsqpSolver(ocp)
