"""The t2p-MPC core without ROS: tracking physics, the paper's cost bias, bounds, warm start."""

from __future__ import annotations

import math

import numpy as np
import pytest
from q2p_mpc_node.closed_loop import run_closed_loop
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.ocp import Ocp
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim
from q2p_vehicle.params import QuadParams

from q2p_mpc_node import references

PARAMS = QuadParams()
# Interpreted CasADi in tests: no compile on a cold cache, same numbers as the compiled code.
FAST = dict(codegen=False)


def _fly(config: MpcConfig, reference, duration_s: float, offset_ned=(0.0, 0.0, 0.0)):
    controller = SafeController(make_solver(config, PARAMS))
    x0 = reference.at(0.0).copy()  # engagement: spawned at the target's position and velocity
    x0[:3] += offset_ned
    return run_closed_loop(controller, QuadSim(PARAMS, x0_ned=x0), reference, duration_s)


@pytest.fixture(scope="module")
def line():
    return references.straight_line(speed_mps=18.0, duration_s=20.0)


@pytest.fixture(scope="module")
def hover_cost_run(line):
    return _fly(MpcConfig(**FAST), line, 8.0)


@pytest.fixture(scope="module")
def paper_cost_run(line):
    return _fly(MpcConfig(thrust_cost="paper", **FAST), line, 8.0)


def _steady(result, last_s=2.0):
    mask = result.times_s >= result.times_s[-1] - last_s
    return result.position_error_m[mask], result.states_ned[mask], result.commands[mask[1:]]


def test_straight_line_steady_error_below_10_cm_with_hover_cost(hover_cost_run):
    err, _, _ = _steady(hover_cost_run)
    assert hover_cost_run.failures == 0
    assert np.max(np.linalg.norm(err, axis=1)) < 0.1
    # Steady means steady: the error no longer moves over the last 2 s.
    assert np.ptp(err, axis=0).max() < 1e-3


def test_straight_line_steady_state_is_the_drag_balance(hover_cost_run):
    """Physics, not the controller: level flight at V needs tan(tilt) = k_x V / (m g) and a body
    thrust of m g cos(tilt) + k_z V sin(tilt); the MPC must find exactly that trim."""
    _, states, commands = _steady(hover_cost_run)
    speed = 18.0
    kx, _, kz = PARAMS.linear_drag_n_per_mps
    tilt = math.atan(kx * speed / PARAMS.weight_n)
    thrust_n = PARAMS.weight_n * math.cos(tilt) + kz * speed * math.sin(tilt)
    assert np.mean(states[:, 7]) == pytest.approx(-tilt, abs=math.radians(0.2))  # nose down
    assert np.mean(commands) == pytest.approx(thrust_n / (4 * PARAMS.max_thrust_per_motor_n), abs=2e-3)
    assert np.max(np.abs(states[:, [6, 9, 10, 11]])) < 1e-3  # wings level, no rates


def test_paper_literal_thrust_cost_biases_altitude(hover_cost_run, paper_cost_run):
    """0.5 sum T_i^2 rewards planning to sink on less thrust, so the platform sits off the line in
    steady state (0.18 m with a zero-input cost); the hover-referenced cost removes most of it."""
    err_paper, _, _ = _steady(paper_cost_run)
    err_hover, _, _ = _steady(hover_cost_run)
    assert paper_cost_run.failures == 0
    bias_paper = abs(np.mean(err_paper[:, 2]))
    bias_hover = abs(np.mean(err_hover[:, 2]))
    assert 0.08 < bias_paper < 0.4
    assert bias_paper > 5.0 * bias_hover


def test_commands_within_bounds_and_saturating_from_5_m_offset(line):
    """5 m below the line at engagement: the climb saturates motors, the plan stays in [0, 1] and
    the platform converges without a fallback."""
    result = _fly(MpcConfig(**FAST), line, 10.0, offset_ned=(0.0, 0.0, 5.0))
    assert result.failures == 0
    assert np.all(result.commands >= 0.0) and np.all(result.commands <= 1.0)
    assert np.any(result.commands >= 1.0 - 1e-6)  # the bound was actually reached
    err, _, _ = _steady(result, last_s=1.0)
    assert np.max(np.linalg.norm(err, axis=1)) < 0.1


@pytest.mark.parametrize("offset_ned", [(5.0, 0.0, 0.0), (0.0, -5.0, 0.0), (0.0, 3.0, -4.0)])
def test_5_m_off_the_turn_converges_without_fallback(offset_ned):
    """From 5 m ahead, to the side, or above and to the side of a climbing turn: no failed solve,
    no divergence. (Back within 0.3 m, not 0.1: from some offsets the real-time iteration settles
    at up to 0.2 m where IPOPT reaches 0.04 m; see the package README, "Known limits".)"""
    turn = references.climbing_turn(duration_s=20.0)
    result = _fly(MpcConfig(**FAST), turn, 10.0, offset_ned=offset_ned)
    assert result.failures == 0
    assert np.linalg.norm(result.position_error_m[-1]) < 0.3


def test_climbing_turn_tracks_within_10_cm():
    turn = references.climbing_turn(duration_s=20.0)
    result = _fly(MpcConfig(**FAST), turn, 10.0)
    assert result.failures == 0
    assert np.max(np.abs(result.position_error_m[result.times_s > 4.0])) < 0.1


def _problem(offset_down_m=3.0):
    line = references.straight_line()
    x0 = line.at(0.0).copy()
    x0[2] += offset_down_m
    return line, x0


@pytest.mark.parametrize("solver", ["rti", "ipopt"])
def test_warm_start_needs_fewer_iterations_than_cold(solver):
    """Solve step k, then step k+1 warm (shifted solution and multipliers) and cold (hover guess):
    same problem, the warm solve converges in fewer iterations. RTI is run as a full Gauss-Newton
    SQP here (rti_iterations large) so 'iterations to converge' is defined."""
    config = MpcConfig(solver=solver, rti_iterations=100, rti_cold_iterations=100, **FAST)
    warm, cold = make_solver(config, PARAMS), make_solver(config, PARAMS)
    line, x0 = _problem()
    first = warm.solve(x0, line.horizon(0.0, config.nodes, config.dt_s))
    x1 = first.x_plan[1]  # the model's own next state: an exact shift is a good warm start
    ref1 = line.horizon(config.dt_s, config.nodes, config.dt_s)
    warm_solution, cold_solution = warm.solve(x1, ref1), cold.solve(x1, ref1)
    assert warm_solution.success and cold_solution.success
    assert warm_solution.iterations < cold_solution.iterations
    assert warm_solution.cost == pytest.approx(cold_solution.cost, rel=1e-4)


def test_rti_ipopt_and_slsqp_solve_the_same_problem():
    """Converged, the three solvers reach the same optimum of the one OCP (SLSQP on its single-
    shooting form, to its looser tolerance)."""
    line, x0 = _problem(offset_down_m=1.0)
    base = MpcConfig(**FAST)
    reference = line.horizon(0.0, base.nodes, base.dt_s)
    costs = {}
    for name, extra in [
        ("rti", dict(rti_cold_iterations=300, rti_step_tol=1e-9)),
        ("ipopt", {}),
        ("slsqp", dict(slsqp_backend="casadi_exact", slsqp_ftol=1e-10, slsqp_max_iter=500)),
    ]:
        solution = make_solver(MpcConfig(solver=name, **extra, **FAST), PARAMS).solve(x0, reference)
        assert solution.success, (name, solution.status)
        costs[name] = solution.cost
    assert costs["rti"] == pytest.approx(costs["ipopt"], rel=1e-4)
    assert costs["slsqp"] == pytest.approx(costs["ipopt"], rel=1e-3)


def test_numpy_cost_of_the_paper_method_equals_the_ocp_cost():
    from q2p_mpc_node.slsqp import NumpyCost

    config = MpcConfig(state_weights=(1, 1, 1, 0.1, 0, 0, 0.5, 0.5, 0.5, 0, 0, 0), **FAST)
    ocp = Ocp(config, PARAMS)
    rng = np.random.default_rng(3)
    turn = references.climbing_turn()
    x0 = turn.at(5.0) + rng.normal(0.0, 0.3, 12)
    reference = turn.horizon(5.0, ocp.N, ocp.dt_s)
    reference[:, 8] += 2.0 * np.pi * (rng.random(ocp.N + 1) > 0.5)  # yaw errors wrap
    u = rng.uniform(0.0, 1.0, (ocp.N, ocp.nu))
    p = ocp.parameters(x0, reference)
    casadi_cost = float(ocp.single_shooting_cost(u.ravel(), p)[0])
    w = ocp.pack(ocp.simulate(x0, u), u)
    assert float(ocp.cost_fn(w, p)) == pytest.approx(casadi_cost, rel=1e-10)
    assert NumpyCost(ocp)(u.ravel(), x0, reference) == pytest.approx(casadi_cost, rel=1e-9)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="state_weights"):
        MpcConfig(state_weights=(1.0,) * 11)
    with pytest.raises(ValueError, match="solver"):
        MpcConfig(solver="acados")
    with pytest.raises(ValueError, match="max_tilt_rad"):
        MpcConfig(max_tilt_rad=2.0)
    with pytest.raises(ValueError, match="unknown"):
        MpcConfig.from_mapping({"horizon": 1.0})
    assert MpcConfig.from_mapping(MpcConfig().to_dict()) == MpcConfig()


def test_sampled_trajectory_interpolates_yaw_across_pi():
    times = np.array([0.0, 1.0])
    states = np.zeros((2, 12))
    states[:, 8] = [math.pi - 0.1, -math.pi + 0.1]
    mid = references.SampledTrajectory(times, states).at(0.5)
    assert abs(abs(mid[8]) - math.pi) < 1e-9  # through pi, not through 0


def test_rti_warm_start_is_unchanged_by_the_odometry_wrapping_yaw_at_pi():
    """Odometry wraps yaw into [-pi, pi); the warm start is continuous. A heading crossing +-pi
    (here a quad yawing through south) must give the same plans as the unwrapped state: the model
    and the cost are 2 pi-periodic in yaw. Without re-branching the measured yaw, the crossing
    put x_0 2 pi from the guess and the next plans saturated and flipped the quad."""
    config = MpcConfig(**FAST)
    continuous, wrapped = (SafeController(make_solver(config, PARAMS)) for _ in range(2))
    south = references.straight_line(speed_mps=18.0, heading_rad=math.pi, duration_s=5.0)
    x0 = south.at(0.0).copy()
    x0[8], x0[11] = math.pi - 0.03, 0.6  # yawing through pi within the first steps
    sim = QuadSim(PARAMS, x0_ned=x0)
    crossed = False
    for k in range(15):
        x = sim.state
        x_wrapped = x.copy()
        x_wrapped[8] = math.atan2(math.sin(x[8]), math.cos(x[8]))
        crossed |= x[8] > math.pi
        reference = south.horizon(k * config.dt_s, config.nodes, config.dt_s)
        a, b = continuous.step(x, reference), wrapped.step(x_wrapped, reference)
        assert not a.fallback and not b.fallback
        np.testing.assert_allclose(b.u_plan, a.u_plan, atol=1e-6)
        sim.step(a.u_plan[0], config.dt_s)
    assert crossed
