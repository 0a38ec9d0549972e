"""The MPC's first-order motor model (motor_time_constant_s): off, the problem as before;
on, the 12-state plus 4 achieved thrust fractions, x0's motor states estimated from the commands
sent, against QuadSim's thrust lag."""

import dataclasses
import math

import numpy as np
import pytest
from q2p_bench.common import build_sim, profile_config
from q2p_bench.motor_model import fly
from q2p_bench.scenarios import x8_scenarios
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.motor import MotorEstimator
from q2p_mpc_node.solvers import make_solver
from q2p_vehicle.params import QuadParams
from vehicle_states import hover_state

VEHICLE = QuadParams()
WEIGHTS = (10.0,) * 3 + (0.0,) * 9
TAU_S = 1.0 / 30.0



def test_off_the_problem_is_the_one_before_bit_for_bit():
    """motor_time_constant_s 0 (the default): 12-state OCP, and the sim profile's MPC from the 5 m
    offset against a 33 ms lag for 25 steps gives the numbers of the code before the option
    (the same loop: the last command, the last plan's sum, the sim's final state's sum)."""
    assert MpcConfig().motor_time_constant_s == 0.0
    cfg, vehicle = profile_config()
    # The command change cost and bound came after that code: off here, the problem is that one.
    cfg = dataclasses.replace(cfg, codegen=False, command_change_weight=0.0, max_command_rate_per_s=0.0)
    controller = SafeController(make_solver(cfg, vehicle))
    ocp = controller.ocp
    assert (ocp.nx, ocp.nx_ref, ocp.nm) == (12, 12, 0) and controller.motors is None
    assert ocp.np == 12 * (ocp.N + 2) + ocp.nd
    scenario = {s.name: s for s in x8_scenarios(2.0)}["offset_5m"]
    sim = build_sim(vehicle, {"lag_s": 0.033, "motor_model": "thrust"}, scenario.x0_ned)
    x = sim.state
    for k in range(25):
        t = 0.02 * k
        solution = controller.step(x, scenario.reference.horizon(t, cfg.nodes, cfg.dt_s), t)
        controller.prepare()
        x = sim.step(solution.u_plan[0], 0.02)
    assert solution.motor_plan is None and solution.x_plan.shape == (ocp.N + 1, 12)
    before = [0.9999999999999873, 0.9999999999999953, 0.9070482605981527, 0.9999999999999968]
    np.testing.assert_allclose(solution.u_plan[0], before, rtol=0, atol=1e-12)
    assert float(solution.x_plan.sum()) == pytest.approx(-3927.506905887097, rel=1e-12)
    assert float(x.sum()) == pytest.approx(-177.94585100700755, rel=1e-12)


@pytest.mark.parametrize("qp_direct", [True, False], ids=["hpipm_direct", "conic"])
def test_on_hover_holds_with_the_motor_states_at_hover(qp_direct):
    cfg = MpcConfig(state_weights=WEIGHTS, motor_time_constant_s=TAU_S, codegen=False, qp_direct=qp_direct)
    controller = SafeController(make_solver(cfg, VEHICLE))
    ocp = controller.ocp
    assert (ocp.nx, ocp.nx_ref, ocp.nm) == (16, 12, 4)
    assert ocp.np == 16 + 12 * (ocp.N + 1)
    x = hover_state()
    reference = np.tile(x, (ocp.N + 1, 1))
    for k in range(5):
        solution = controller.step(x, reference, 0.05 * k)
        controller.prepare()
        assert solution.success and not solution.fallback
    assert solution.x_plan.shape == (ocp.N + 1, 12) and solution.motor_plan.shape == (ocp.N + 1, 4)
    np.testing.assert_allclose(solution.u_plan, ocp.u_hover, atol=1e-6)
    np.testing.assert_allclose(solution.motor_plan, ocp.u_hover, atol=1e-6)
    np.testing.assert_allclose(solution.x_plan, reference, atol=1e-6)
    np.testing.assert_allclose(controller.motors.estimate, ocp.u_hover, atol=1e-9)


def test_the_plan_starts_from_the_motor_estimate_and_ipopt_solves_the_same_problem():
    """x0's motor states are the given estimate (low thrust): the plan's first motor state is it,
    and the motors are planned back up through the lag; IPOPT converges on the augmented problem."""
    rti_cfg = MpcConfig(state_weights=WEIGHTS, motor_time_constant_s=TAU_S, codegen=False)
    x = hover_state()
    low = np.full(4, 0.3)
    plans = {}
    for solver_name in ("rti", "ipopt"):
        solver = make_solver(dataclasses.replace(rti_cfg, solver=solver_name), VEHICLE)
        solver.set_motor_state(low)
        solution = solver.solve(x, np.tile(x, (solver.ocp.N + 1, 1)))
        assert solution.success, solution.status
        np.testing.assert_allclose(solution.motor_plan[0], low, atol=1e-9)
        # The motors lag the commands: the first command is above what they produce.
        assert np.all(solution.u_plan[0] > low + 0.1)
        plans[solver_name] = solution
    # The cold RTI is a converged Gauss-Newton SQP: the same optimum as IPOPT's.
    np.testing.assert_allclose(plans["rti"].u_plan, plans["ipopt"].u_plan, atol=2e-3)


def test_slsqp_refuses_the_motor_model():
    with pytest.raises(ValueError, match="motor"):
        make_solver(MpcConfig(solver="slsqp", motor_time_constant_s=TAU_S, codegen=False), VEHICLE)


def test_the_motor_estimate_is_the_first_order_filter_of_the_commands_by_time():
    est = MotorEstimator(TAU_S, 0.05, 0.5)
    np.testing.assert_array_equal(est.update(0.0), np.full(4, 0.5))  # seeded at hover
    u_plan = np.array([[0.9] * 4, [0.1] * 4] + [[0.5] * 4] * 18)
    est.commanded(0.0, u_plan)
    y = est.update(0.08)  # 50 ms of 0.9, then 30 ms of 0.1
    y_50 = 0.9 + (0.5 - 0.9) * math.exp(-0.05 / TAU_S)
    np.testing.assert_allclose(y, 0.1 + (y_50 - 0.1) * math.exp(-0.03 / TAU_S), atol=1e-12)
    est.forget_command()  # a plan that did not go out: nothing flown, the estimate held
    np.testing.assert_array_equal(est.update(0.1), y)
    est.reset()
    np.testing.assert_array_equal(est.estimate, np.full(4, 0.5))


def test_the_controller_resets_its_motor_estimate():
    cfg = MpcConfig(state_weights=WEIGHTS, motor_time_constant_s=TAU_S, codegen=False)
    controller = SafeController(make_solver(cfg, VEHICLE))
    x = hover_state()
    x[2] += 2.0  # 2 m below the reference (NED): thrust up
    reference = np.tile(hover_state(), (cfg.nodes + 1, 1))
    controller.step(x, reference, 0.0)
    controller.step(x, reference, 0.02)
    assert np.all(controller.solver.motor_state > controller.ocp.u_hover + 0.05)
    controller.reset()
    np.testing.assert_array_equal(controller.solver.motor_state, np.full(4, controller.ocp.u_hover))
    np.testing.assert_array_equal(controller.motors.estimate, np.full(4, controller.ocp.u_hover))


# The sim filters its thrust per 5 ms substep (backward Euler, a = h / (h + tau)), the estimate
# exactly (exp(-h / tau)) per command piece: measured 0.015 / 0.016 (33 / 50 ms) from the 5 m
# offset start.
MOTOR_ESTIMATE_BOUND = 0.03


@pytest.fixture(scope="module")
def offset_runs():
    """The sim profile's MPC (codegen: 1000 steps) from the 5 m offset, 20 s, at a lag, the motor
    model off and on (tau = the lag): flown when a test first asks (xdist may give the two lags'
    tests to two workers: each flies its own two)."""
    runs = {}

    def run(lag_s: float, motor_model: bool) -> dict:
        if (lag_s, motor_model) not in runs:
            runs[lag_s, motor_model] = fly("offset_5m", lag_s, lag_s if motor_model else 0.0, 20.0)
        return runs[lag_s, motor_model]

    return run


@pytest.mark.parametrize("lag_s", [1.0 / 30.0, 0.05], ids=["lag33ms", "lag50ms"])
def test_against_the_sims_thrust_lag_from_the_5m_offset(offset_runs, lag_s):
    """No failed solve, no divergence, the motor estimate on the sim's lagged thrust. Measured
    (python -m q2p_bench.motor_model): steady error (15-20 s) off 3.0 / 0.2 cm, on 7.5 / 9.2 cm (33 /
    50 ms): the one-iteration RTI's limit from this start (README, "Robustness"), which the model
    does not lift; max error from 5 s on off 0.136 / 0.125 m, on 0.156 / 0.199 m."""
    off, on = offset_runs(lag_s, False), offset_runs(lag_s, True)
    for run in (off, on):
        assert run["failed_solves"] == 0 and not run["diverged"], run
        assert run["max_error_m"] <= 5.0 + 1e-6  # the start's offset: no overshoot past it
        assert run["steady_error_m"] < 0.15 and run["max_error_after_5s_m"] < 0.25, run
    assert on["motor_estimate_max_error"] < MOTOR_ESTIMATE_BOUND
    assert off["motor_estimate_max_error"] is None


def test_the_estimator_predicts_with_the_motor_model_so_the_lag_is_no_disturbance():
    """Thrust stepped 0.8 <-> 1.3 x hover every 0.2 s against a 50 ms thrust lag, open loop: the
    estimator without the motor model reads the lag as a force of 1.1 m/s^2; with it, from the
    motor estimate, under 0.3 m/s^2 (measured 0.17: the sim's backward-Euler lag)."""
    from q2p_mpc_node.disturbance import DisturbanceEstimator
    from q2p_quad_sim.sim import QuadSim

    from q2p_vehicle import dynamics

    lag_s, worst = 0.05, {}
    for on in (False, True):
        cfg = MpcConfig(estimate_disturbance=True, motor_time_constant_s=lag_s if on else 0.0, codegen=False)
        est, motors = DisturbanceEstimator(VEHICLE, cfg), MotorEstimator(lag_s, cfg.dt_s, VEHICLE.hover_fraction)
        sim = QuadSim(VEHICLE, motor_lag=True, motor_lag_s=lag_s, x0_ned=hover_state(50.0))
        hover, worst[on] = dynamics.hover_command(VEHICLE), 0.0
        for k in range(100):
            t = 0.02 * k
            plan = np.tile(hover * (1.3 if (k // 10) % 2 else 0.8), (20, 1))
            y = motors.update(t)
            assert np.abs(y - sim.motor_output).max() < 0.02  # the sim's backward-Euler lag: 0.014
            d = est.update(t, sim.state, y if on else None)
            worst[on] = max(worst[on], float(np.abs(d[:3]).max()))
            est.commanded(t, plan)
            motors.commanded(t, plan)
            sim.step(plan[0], 0.02)
    assert worst[False] > 0.8 and worst[True] < 0.3
