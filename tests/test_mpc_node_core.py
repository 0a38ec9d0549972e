"""The mpc node's core (MpcCore) without ROS: built from its configs, inputs held, a solve for a
time and its status; a reset is a fresh episode (no inputs, the controller cold)."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.core import MpcCore
from q2p_vehicle.params import QuadParams

from q2p_mpc_node import references


def _hold_line(core: MpcCore, t_ns: int, offset_down_m: float = 1.0) -> None:
    cfg = core.config
    line = references.straight_line()
    times_s = cfg.dt_s * np.arange(cfg.nodes + 1)
    core.inputs.set_reference(t_ns, times_s, line.horizon(t_ns * 1e-9, cfg.nodes, cfg.dt_s))
    x0 = line.at(t_ns * 1e-9)
    x0[2] += offset_down_m
    core.inputs.set_odometry(t_ns, x0)


def test_a_solve_from_held_inputs_gives_a_plan_and_its_status():
    core = MpcCore(MpcConfig(nodes=10, codegen=False), QuadParams())
    _hold_line(core, 0)
    solution = core.solve(0)
    assert solution.success and solution.u_plan.shape == (10, 4)
    assert np.all((solution.u_plan >= 0.0) & (solution.u_plan <= 1.0))
    status = core.status(0, solution)
    assert np.isfinite(status["mimicry_margin"]) and "rescues" in status
    core.prepare()
    _hold_line(core, 20_000_000)
    assert core.solve(20_000_000).success


def test_a_reset_is_a_fresh_episode():
    core = MpcCore(MpcConfig(nodes=10, codegen=False), QuadParams())
    _hold_line(core, 0)
    core.solve(0)
    assert core.controller.solver.warm_start is not None
    core.reset()
    assert core.controller.solver.warm_start is None
    assert core.inputs.reference_held is None and core.inputs.odometry_held is None
    with pytest.raises(RuntimeError, match="must be held first"):
        core.solve(0)
