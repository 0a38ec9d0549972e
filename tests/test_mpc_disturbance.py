"""Offset-free tracking: the disturbance estimator on its own, its convergence to the
true disturbance in closed loop, and the steady error on the benchmark's X8 references under each
mismatch of the robustness grid."""

import math

import numpy as np
import pytest
from q2p_bench.scenarios import x8_scenarios
from q2p_mpc_node.closed_loop import run_closed_loop
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.disturbance import MAX_PREDICTION_S, DisturbanceEstimator
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.references import straight_line
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim, plant_params
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames
from q2p_vehicle import dynamics

WEIGHTS = (10.0,) * 3 + (0.0,) * 9  # the sim profile's position weight
VEHICLE = QuadParams()
STEADY_FROM_S = 15.0  # of the 20 s references: the pitch pulse (5 s) and the turn's entry (2 s) are over


def true_disturbance(plant: QuadParams, model: QuadParams, x, u, wind_ned=None) -> np.ndarray:
    """What the model misses at (x, u), as the estimator's d: R (dv_plant - dv_model) in NED and the
    body angular acceleration difference."""
    diff = dynamics.numeric_dynamics(x, u, plant, wind_ned) - dynamics.numeric_dynamics(x, u, model)
    rot = frames.euler_to_rotation(x[frames.ROLL], x[frames.PITCH], x[frames.YAW])
    return np.concatenate([rot @ diff[frames.VEL_BODY], diff[frames.RATES_BODY]])


def _controller(**cfg):
    return SafeController(make_solver(MpcConfig(state_weights=WEIGHTS, estimate_disturbance=True, **cfg), VEHICLE))


@pytest.fixture(scope="module")
def controller():
    return _controller()


@pytest.fixture(scope="module")
def x8():
    return {s.name: s for s in x8_scenarios(20.0)}


def test_off_by_default_the_problem_has_no_disturbance_block():
    ocp = make_solver(MpcConfig(), VEHICLE).ocp
    assert ocp.nd == 0 and SafeController(make_solver(MpcConfig(), VEHICLE)).estimator is None
    assert ocp.parameters(np.zeros(12), np.zeros((ocp.N + 1, 12))).size == ocp.np == 12 * (ocp.N + 2)


def test_the_estimator_finds_a_constant_force_from_open_loop_motion():
    """A plant 20 % heavier on the model's hover command sinks (g/6 at first, less as its drag
    builds up): the estimate is that missing acceleration, downward."""
    plant = plant_params(VEHICLE, mass_scale=1.2)
    est = DisturbanceEstimator(VEHICLE, MpcConfig(estimate_disturbance=True))
    sim = QuadSim(plant)
    u = np.tile(dynamics.hover_command(VEHICLE), (20, 1))
    for k in range(100):  # 2 s at 50 Hz
        est.update(0.02 * k, sim.state)
        est.commanded(0.02 * k, u)
        for _ in range(4):
            sim.step(u[0], 0.005)
    truth = true_disturbance(plant, VEHICLE, sim.state, u[0])
    assert truth[2] == pytest.approx(1.75, abs=0.05) and 1.75 > VEHICLE.gravity_mps2 * (1 - 1 / 1.2) - 0.01
    np.testing.assert_allclose(est.estimate, truth, atol=0.02)


def test_the_prediction_follows_the_plan_by_time_across_its_points():
    """A gap spanning two plan points applies each for its own interval (the platform's hold)."""
    est = DisturbanceEstimator(VEHICLE, MpcConfig(estimate_disturbance=True))
    u_plan = np.array([[0.9] * 4, [0.1] * 4] + [[0.5] * 4] * 18)
    x0 = np.zeros(12)
    est.update(0.0, x0)
    est.commanded(0.0, u_plan)
    x_pred, _ = est.predict(0.08)  # 50 ms of the first point, 30 ms of the second
    sim = QuadSim(VEHICLE, x0_ned=x0)
    for k in range(16):
        sim.step(u_plan[0] if k < 10 else u_plan[1], 0.005)
    np.testing.assert_allclose(x_pred, sim.state, atol=1e-7)


@pytest.mark.parametrize("t0_s", [1797725433.174835357, 1797725433.17483536 + 0.02 * 17])
def test_real_time_epoch_stamps_predict_as_time_zero_does(t0_s):
    """Real-time stamps are epoch seconds (a float step of 2.4e-7 s there): the prediction
    ends (it once looped for ever: the MPC hung) and is the one from t = 0 to float precision."""
    u_plan = np.array([[0.9] * 4, [0.1] * 4] + [[0.5] * 4] * 18)
    x0 = np.zeros(12)
    predictions = []
    for t_start in (0.0, t0_s):
        est = DisturbanceEstimator(VEHICLE, MpcConfig(estimate_disturbance=True))
        est.update(t_start, x0)
        est.commanded(t_start, u_plan)
        predictions.append(est.predict(t_start + 0.0312345)[0])
        for gap_s in (0.02, 0.0199999999, 0.0400000001, 0.4):  # on, just off and across plan points
            assert np.all(np.isfinite(est.predict(t_start + gap_s)[0]))
    np.testing.assert_allclose(predictions[1], predictions[0], atol=1e-5)


def test_a_plan_that_did_not_go_out_predicts_nothing():
    """The real-time cold start converges unpublished while the platform is held: the measurement
    after it starts the prediction again (under the unsent plan the held platform read as a
    disturbance and the next iterate diverged)."""
    est = DisturbanceEstimator(VEHICLE, MpcConfig(estimate_disturbance=True))
    held = np.zeros(12)
    held[frames.VEL_U] = 18.0  # carried with the target: moving, but not by the model
    est.update(0.0, held)
    est.commanded(0.0, np.tile(dynamics.hover_command(VEHICLE), (20, 1)))
    est.forget_command()
    assert np.array_equal(est.update(0.015, held), np.zeros(6)) and est.updates == 0
    est.commanded(0.015, np.tile(dynamics.hover_command(VEHICLE), (20, 1)))
    est.update(0.035, held)
    assert est.updates == 1  # from the measurement after it on, it predicts again


def test_a_plan_published_late_is_predicted_from_its_publication():
    """Real time: the platform flies the previous plan until the new one reaches it (applied_from),
    and the prediction does the same: the platform simulated so is predicted exactly."""
    est = DisturbanceEstimator(VEHICLE, MpcConfig(estimate_disturbance=True))
    hover = dynamics.hover_command(VEHICLE)
    first, second = np.tile(hover * 1.2, (20, 1)), np.tile(hover * 0.8, (20, 1))
    x0 = np.zeros(12)
    est.update(0.0, x0)
    est.commanded(0.0, first)
    sim = QuadSim(VEHICLE, x0_ned=x0)
    for _ in range(4):
        sim.step(first[0], 0.005)
    est.update(0.02, sim.state)
    est.commanded(0.02, second)
    est.applied_from(0.03)  # 10 ms of feedback latency: the first plan flown until then
    for k in range(4):
        sim.step(first[0] if k < 2 else second[0], 0.005)
    x_pred, _ = est.predict(0.04)
    np.testing.assert_allclose(x_pred, sim.state, atol=1e-7)
    est.applied_from(0.02)  # at its stamp (as in lock-step): a different prediction
    assert np.max(np.abs(est.predict(0.04)[0] - sim.state)) > 1e-4


def test_bad_measurements_and_long_gaps_do_not_move_the_estimate():
    est = DisturbanceEstimator(VEHICLE, MpcConfig(estimate_disturbance=True))
    est.update(0.0, np.zeros(12))
    est.commanded(0.0, np.zeros((20, 4)))  # motors off: the quad falls, nothing unmodelled
    x = np.full(12, np.nan)
    assert np.array_equal(est.update(0.02, x), np.zeros(6))
    far = np.zeros(12)
    far[frames.VEL_W] = 50.0
    assert np.array_equal(est.update(MAX_PREDICTION_S + 1.0, far), np.zeros(6))  # a pause: no prediction
    assert est.updates == 0
    # And a wild one is held within the bounds.
    est.update(MAX_PREDICTION_S + 1.02, np.zeros(12) + np.eye(12)[frames.VEL_W] * 1e3)
    assert np.all(np.abs(est.estimate[:3]) <= est.config.disturbance_max_mps2)


@pytest.mark.parametrize(
    "name, plant, wind",
    [
        ("drag x1.5", dict(drag_scale=1.5), None),
        ("mass +20 %", dict(mass_scale=1.2), None),
        ("thrust -10 %", dict(thrust_loss_fraction=0.1), None),
        ("wind 5 m/s", {}, (0.0, 5.0, 0.0)),
    ],
)
def test_the_estimate_converges_to_the_true_disturbance_in_closed_loop(controller, name, plant, wind):
    plant_p = plant_params(VEHICLE, **plant)
    line = straight_line(speed_mps=18.0, duration_s=12.0)
    sim = QuadSim(plant_p, x0_ned=line.at(0.0), wind_ned_mps=wind or (0.0, 0.0, 0.0))
    controller.reset()
    result = run_closed_loop(controller, sim, line, 8.0)
    truth = true_disturbance(plant_p, VEHICLE, result.states_ned[-2], result.commands[-1], wind)
    est = controller.disturbance
    assert np.linalg.norm(truth[:3]) > 0.3, name  # a disturbance worth finding
    np.testing.assert_allclose(est[:3], truth[:3], atol=0.03, err_msg=name)
    np.testing.assert_allclose(est[3:], truth[3:], atol=0.02, err_msg=name)


MISMATCHES = {
    "drag x1.5": (dict(drag_scale=1.5), None),
    "mass +20 %": (dict(mass_scale=1.2), None),
    "mass -20 %": (dict(mass_scale=0.8), None),
    "thrust -10 %": (dict(thrust_loss_fraction=0.1), None),
    "wind 5 m/s": ({}, (0.0, 5.0, 0.0)),
}


def steady_error_m(result, from_s=STEADY_FROM_S) -> float:
    err = np.linalg.norm(result.position_error_m, axis=1)[result.times_s >= from_s]
    return float(np.sqrt(np.mean(err**2)))


# Each mismatch on one of the two references (the other's are in `make bench-robust`): 5 runs.
@pytest.mark.parametrize("mismatch, reference", [
    ("drag x1.5", "climbing_turn"), ("mass +20 %", "pitch_disturbance"), ("mass -20 %", "climbing_turn"),
    ("thrust -10 %", "pitch_disturbance"), ("wind 5 m/s", "climbing_turn"),
])
def test_steady_error_is_within_2_cm_under_each_mismatch(controller, x8, mismatch, reference):
    plant, wind = MISMATCHES[mismatch]
    scenario = x8[reference]
    sim = QuadSim(plant_params(VEHICLE, **plant), x0_ned=scenario.x0_ned, wind_ned_mps=wind or (0.0, 0.0, 0.0))
    controller.reset()
    result = run_closed_loop(controller, sim, scenario.reference, 20.0)
    assert result.failures == 0
    assert steady_error_m(result) <= 0.02, (mismatch, reference, steady_error_m(result))


def test_without_the_estimator_the_same_mismatch_leaves_an_offset(x8):
    """The test above can fail: the paper's problem trails by many centimetres."""
    scenario = x8["climbing_turn"]
    ctrl = SafeController(make_solver(MpcConfig(state_weights=WEIGHTS), VEHICLE))
    sim = QuadSim(plant_params(VEHICLE, drag_scale=1.5), x0_ned=scenario.x0_ned)
    assert steady_error_m(run_closed_loop(ctrl, sim, scenario.reference, 20.0)) > 0.1


def test_with_no_mismatch_the_estimate_stays_near_zero(controller, x8):
    scenario = x8["climbing_turn"]
    controller.reset()
    result = run_closed_loop(controller, QuadSim(VEHICLE, x0_ned=scenario.x0_ned), scenario.reference, 6.0)
    assert np.max(np.abs(controller.disturbance)) < 0.01
    assert not math.isnan(steady_error_m(result, 4.0))


@pytest.fixture(scope="module")
def profile_controller():
    """The sim profile's MPC (config/sim.yaml through the launcher's merge) and its vehicle."""
    from q2p_bringup.mimicry_loop import node_params

    p = node_params("sim", "pitch_disturbance")["mpc"]
    config = MpcConfig.from_node_values(p)
    assert config.estimate_disturbance
    return SafeController(make_solver(config, QuadParams.from_values(p)))


@pytest.mark.parametrize("lag_s", [0.0, 0.01, 0.02, 1.0 / 30.0, 0.05])
def test_the_5_m_offset_start_with_motor_lag_has_no_failed_solve_at_50_hz(profile_controller, x8, lag_s):
    """From 5 m off with a rotor-speed lag the MPC does not model, in the sim profile's
    configuration at its 50 Hz: no failed solve, no divergence, back on the reference. Error at
    6 s: 0.09, 0.04, 0.04, 0.04 m up to 33 ms of lag; at 50 ms 0.12 m, a wobble of 0.08-0.12 m
    from 3 s on that the command change cost (config/sim.yaml, weight 2) brings (0.04 m without
    it)."""
    scenario = x8["offset_5m"]
    sim = QuadSim(VEHICLE, substeps=4, motor_lag=lag_s > 0.0, motor_lag_s=lag_s or 0.03, motor_model="rotor_speed",
                  x0_ned=scenario.x0_ned)
    profile_controller.reset()
    result = run_closed_loop(profile_controller, sim, scenario.reference, 6.0, control_period_s=0.02)
    err = np.linalg.norm(result.position_error_m, axis=1)
    assert result.failures == 0
    assert err.max() <= 5.0 + 1e-6 and err[-1] < (0.15 if lag_s >= 0.05 else 0.1), (err.max(), err[-1])
