"""make_solver(config, params) -> Solver: the solver named by config.solver, on the one Ocp."""

from __future__ import annotations

from .config import MpcConfig
from .ocp import Ocp, problem_key
from .solution import Solver


def make_solver(config: MpcConfig, params, dynamics=None, realtime: bool = False) -> Solver:
    """realtime: the solver runs on the wall clock (a divergence restarts it cold, rescue.py)."""
    ocp = shared_ocp(config, params) if dynamics is None else Ocp(config, params, dynamics)
    if config.solver == "rti":
        from .rti import RtiSolver

        return RtiSolver(ocp, realtime=realtime)
    if config.solver == "ipopt":
        from .ipopt_solver import IpoptSolver

        return IpoptSolver(ocp)
    from .slsqp import SlsqpSolver

    return SlsqpSolver(ocp)


_OCPS: dict[str, Ocp] = {}


def shared_ocp(config: MpcConfig, params) -> Ocp:
    """One Ocp per problem (config and vehicle) in a process, so that solvers on equal problems
    (an envelope sweep's cells, episodes, tests) share its built functions (Ocp.memo)."""
    key = problem_key(config, params)
    if key not in _OCPS:
        _OCPS[key] = Ocp(config, params)
    return _OCPS[key]
