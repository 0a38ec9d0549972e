"""The command change cost (command_change_weight): the first control's change from the
command flown now, weighed to damp the step-to-step jumps of the motors at the envelope's edge.
Off, the problem is the one before; on, the command flown is a parameter of the problem that the
controller sets from what it sent, whichever solver or fallback produced it."""

import dataclasses

import numpy as np
import pytest
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.ocp import Ocp
from q2p_mpc_node.solvers import make_solver
from q2p_vehicle.params import QuadParams
from vehicle_states import climb_reference, hover_state

VEHICLE = QuadParams()
WEIGHTS = (10.0,) * 3 + (0.0,) * 9




@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_a_bad_weight_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="command_change_weight"):
        MpcConfig(command_change_weight=bad)


def test_off_the_problem_has_no_command_block():
    ocp = Ocp(MpcConfig(codegen=False), VEHICLE)
    assert MpcConfig().command_change_weight == 0.0 and ocp.nc == 0
    assert ocp.np == 12 * (ocp.N + 2)
    p = ocp.parameters(np.zeros(12), np.zeros((ocp.N + 1, 12)), None, [0.9] * 4)  # ignored when off
    assert p.size == ocp.np


def test_on_the_command_flown_sits_between_the_reference_and_the_disturbance():
    cfg = MpcConfig(command_change_weight=2.0, estimate_disturbance=True, codegen=False)
    ocp = Ocp(cfg, VEHICLE)
    assert ocp.nc == 4 and ocp.np == 12 * (ocp.N + 2) + 4 + ocp.nd
    command = np.array([0.1, 0.2, 0.3, 0.4])
    disturbance = np.arange(ocp.nd) + 1.0
    p = ocp.parameters(np.zeros(12), np.zeros((ocp.N + 1, 12)), disturbance, command)
    start = 12 * (ocp.N + 2)
    np.testing.assert_array_equal(p[start:start + 4], command)
    np.testing.assert_array_equal(p[-ocp.nd:], disturbance)
    np.testing.assert_array_equal(ocp.command_now(None), ocp.u_hover)  # none yet: hover
    with pytest.raises(ValueError, match="not finite"):
        ocp.parameters(np.zeros(12), np.zeros((ocp.N + 1, 12)), None, [0.5, np.nan, 0.5, 0.5])


def _first_control(weight, command_flown, solver="rti"):
    cfg = MpcConfig(state_weights=WEIGHTS, command_change_weight=weight, solver=solver,
                    rti_iterations=50, codegen=False)
    s = make_solver(cfg, VEHICLE)
    x0 = hover_state()
    s.set_command_flown(command_flown)
    return s.solve(x0, climb_reference(s.ocp, x0)), s.ocp


@pytest.mark.parametrize("solver", ["rti", "ipopt"])
def test_the_first_control_is_pulled_to_the_command_flown(solver):
    """A climb asks for more than hover thrust at once: without the cost the first control jumps
    0.43 above hover; weighed, it stays nearer the command flown (hover), the more the heavier the
    weight (0.12 at weight 2, 0.002 at 200)."""
    steps = {}
    for weight in (0.0, 2.0, 200.0):
        solution, ocp = _first_control(weight, None, solver)
        assert solution.success
        steps[weight] = float(np.max(np.abs(solution.u_plan[0] - ocp.u_hover)))
    assert 0.2 < steps[0.0] < 0.5  # not saturated: the comparison is the cost's, not the bound's
    assert steps[2.0] < 0.5 * steps[0.0]
    assert steps[200.0] < 0.02 * steps[0.0]


def test_the_rti_and_ipopt_solve_the_same_problem():
    """The RTI carries the term in its tracking part (the reference's and the command's: a constant
    Jacobian), IPOPT in its cost: converged, they agree."""
    command = np.array([0.6, 0.4, 0.6, 0.4])
    rti, _ = _first_control(2.0, command, "rti")
    ipopt, _ = _first_control(2.0, command, "ipopt")
    np.testing.assert_allclose(rti.u_plan, ipopt.u_plan, atol=2e-4)


def test_the_controller_sets_what_it_sent_and_forgets_it_on_reset():
    cfg = MpcConfig(state_weights=WEIGHTS, command_change_weight=2.0, codegen=False)
    controller = SafeController(make_solver(cfg, VEHICLE))
    ocp = controller.ocp
    x0 = hover_state()
    solution = controller.step(x0, climb_reference(ocp, x0), 0.0)
    np.testing.assert_array_equal(controller.solver.command_flown, solution.u_plan[0])
    # A failed solve's fallback (the shifted last plan) is what went out: that is the command flown.
    fallback = controller.step(np.full(12, np.nan), climb_reference(ocp, x0), 0.05)
    assert fallback.fallback
    np.testing.assert_array_equal(controller.solver.command_flown, fallback.u_plan[0])
    controller.reset()
    np.testing.assert_array_equal(controller.solver.command_flown, ocp.u_hover)


def test_the_papers_numpy_slsqp_refuses_a_cost_it_does_not_have():
    cfg = MpcConfig(command_change_weight=1.0, solver="slsqp", codegen=False)
    with pytest.raises(ValueError, match="command_change_weight"):
        make_solver(cfg, VEHICLE)
    exact = dataclasses.replace(cfg, slsqp_backend="casadi_exact", slsqp_max_iter=30)
    s = make_solver(exact, VEHICLE)
    x0 = hover_state()
    assert s.solve(x0, climb_reference(s.ocp, x0)).success
