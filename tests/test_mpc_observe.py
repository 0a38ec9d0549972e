"""SafeController.observe: the estimators' part of a step done when the odometry arrives (a
lock-step MPC has it ~2 ms before the reference). A step after observe is the step without it, to
the bit. The node observing in lock-step is checked where the graph is compared with the
in-process loop (which does not observe early) tick by tick: tests/test_mimicry_loop.py."""

from __future__ import annotations

import numpy as np
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim
from q2p_vehicle.params import QuadParams

from q2p_vehicle import dynamics

VEHICLE = QuadParams()
DT_S = 0.05


def _controller():
    return SafeController(make_solver(MpcConfig(estimate_disturbance=True, codegen=False), VEHICLE))


def _fly(observe_first: bool, steps: int = 12):
    """A closed loop against a wind the model does not know; returns each step's plan and estimate."""
    controller = _controller()
    sim = QuadSim(VEHICLE, wind_ned_mps=(3.0, -2.0, 0.0), x0_ned=[0, 0, -10.0] + [0.0] * 9)
    reference = np.zeros((controller.ocp.N + 1, 12))
    reference[:, 2] = -10.0
    reference[:, 0] = np.linspace(0.0, 1.0, controller.ocp.N + 1)
    plans, estimates = [], []
    for k in range(steps):
        x0, t_s = sim.state, k * DT_S
        if observe_first:
            controller.observe(x0.copy(), t_s)
        solution = controller.step(x0, reference, t_s)
        plans.append(solution.u_plan.copy())
        estimates.append(controller.estimator.estimate.copy())
        sim.step(solution.u_plan[0], DT_S)
    return np.array(plans), np.array(estimates)


def test_a_step_after_observe_is_the_step_itself():
    plans, estimates = _fly(observe_first=False)
    assert np.abs(estimates[-1]).max() > 0.1  # the wind is being estimated: the estimator works
    observed_plans, observed_estimates = _fly(observe_first=True)
    np.testing.assert_array_equal(observed_plans, plans)
    np.testing.assert_array_equal(observed_estimates, estimates)


def test_without_estimators_observe_is_harmless():
    controller = SafeController(make_solver(MpcConfig(codegen=False), VEHICLE))
    assert controller.estimator is None and controller.motors is None
    reference = np.zeros((controller.ocp.N + 1, 12))
    reference[:, 2] = -10.0
    x0 = np.r_[0.0, 0.0, -10.0, np.zeros(9)]
    controller.observe(x0, 0.0)
    u = controller.step(x0, reference, 0.0).u_plan
    np.testing.assert_allclose(u[0], dynamics.hover_command(VEHICLE), atol=1e-3)
