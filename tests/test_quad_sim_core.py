"""The simulator core (no ROS): motor lag, wind, noise, the plan's zero-order hold, tick bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from q2p_msgs_py.validation import NON_FINITE, OUT_OF_RANGE, STALE, MessageRejected
from q2p_quad_sim.plan import PlanFollower
from q2p_quad_sim.sim import (
    DEFAULT_MOTOR_LAG_S,
    OdomNoise,
    QuadSim,
    integrate_plan,
    lag_coefficient,
    level_state_from_world_velocity,
)
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames
from q2p_quad_sim import timing
from q2p_vehicle import dynamics

PARAMS = QuadParams()
HOVER = dynamics.hover_command(PARAMS)
MS = 1_000_000


# --- motor lag -----------------------------------------------------------------------------------
def _lag_step_response(dt_s, duration_s):
    sim = QuadSim(PARAMS, motor_lag=True)
    sim.reset(motor_output=np.zeros(4))
    outputs = []
    for _ in range(int(round(duration_s / dt_s))):
        sim.step(np.ones(4), dt_s)
        outputs.append(sim.motor_output[0])
    return np.array(outputs)


def test_lag_step_response_reaches_63_percent_at_t_lag():
    assert DEFAULT_MOTOR_LAG_S == pytest.approx(1.0 / 30.0)
    target = 1.0 - math.exp(-1.0)
    # At the sim's 5 ms step the paper's discrete filter crosses 63.2% within one step of T_lag.
    dt = 0.005
    y = np.concatenate([[0.0], _lag_step_response(dt, 0.2)])
    t = dt * np.arange(len(y))
    crossing_s = float(np.interp(target, y, t))  # y is increasing
    assert abs(crossing_s - DEFAULT_MOTOR_LAG_S) <= dt
    # And as dt shrinks the filter converges to the continuous lag: 63.2% at T_lag exactly.
    for dt, tolerance in ((0.001, 0.01), (0.0001, 0.001)):
        y = _lag_step_response(dt, DEFAULT_MOTOR_LAG_S)
        n = int(round(DEFAULT_MOTOR_LAG_S / dt))
        assert y[n - 1] == pytest.approx(target, abs=tolerance)
    # The filter formula itself: y_1 = a.
    sim = QuadSim(PARAMS, motor_lag=True)
    sim.reset(motor_output=np.zeros(4))
    sim.step(np.ones(4), 0.005)
    assert lag_coefficient(0.005, 1 / 30) == pytest.approx(0.005 / (0.005 + 1 / 30))
    assert sim.motor_output[0] == pytest.approx(lag_coefficient(0.005, 1 / 30))


def test_lag_off_applies_the_command_at_once_and_lag_delays_the_response():
    up = HOVER + 0.1
    quick = QuadSim(PARAMS)
    lagged = QuadSim(PARAMS, motor_lag=True)
    for _ in range(10):
        quick.step(up, 0.005)
        lagged.step(up, 0.005)
    assert np.allclose(quick.motor_output, up)
    assert np.all(lagged.motor_output < up) and np.all(lagged.motor_output > HOVER)
    # Climbing (down decreasing), the lagged one less so.
    assert quick.state[frames.VEL_W] < lagged.state[frames.VEL_W] < 0.0


# --- wind --------------------------------------------------------------------------------------
def test_hover_in_wind_drifts_to_the_wind_velocity():
    wind_ned = np.array([3.0, -2.0, 0.0])
    sim = QuadSim(PARAMS, wind_ned_mps=wind_ned)
    for _ in range(int(30.0 / 0.01)):
        sim.step(HOVER, 0.01)
    v_world = dynamics.numeric_dynamics(sim.state, HOVER, PARAMS, wind_ned)[0:3]
    # Hover thrust, level: drag is the only horizontal force, so it carries the quad with the air
    # (time constant m / k = 5 s; after 30 s the residual is e^-6 of the wind).
    assert np.allclose(v_world[0:2], wind_ned[0:2], atol=0.02)
    assert abs(sim.state[frames.ROLL]) < 1e-9 and abs(sim.state[frames.PITCH]) < 1e-9


# --- noise --------------------------------------------------------------------------------------
def test_noise_is_seeded_and_only_on_the_published_state():
    noise = OdomNoise(position_m=0.1, velocity_mps=0.05, attitude_rad=0.01, rate_radps=0.02)
    a = QuadSim(PARAMS, noise=noise, seed=42)
    b = QuadSim(PARAMS, noise=noise, seed=42)
    c = QuadSim(PARAMS, noise=noise, seed=43)
    samples_a = np.array([a.measured_state() for _ in range(4000)])
    samples_b = np.array([b.measured_state() for _ in range(4000)])
    assert np.array_equal(samples_a, samples_b)
    assert not np.array_equal(samples_a[0], c.measured_state())
    assert np.array_equal(a.state, np.zeros(12))  # the true state is untouched
    std = samples_a.std(axis=0)
    assert np.allclose(std, noise.std_vector(), rtol=0.05)
    quiet = QuadSim(PARAMS)
    assert np.array_equal(quiet.measured_state(), quiet.state)


def test_level_spawn_keeps_world_velocity():
    x = level_state_from_world_velocity([10.0, 20.0, -50.0], math.radians(30.0), [15.0, 5.0, -1.0])
    v_world = dynamics.numeric_dynamics(x, HOVER, PARAMS)[0:3]
    assert np.allclose(v_world, [15.0, 5.0, -1.0], atol=1e-12)
    assert x[frames.ROLL] == 0.0 and x[frames.PITCH] == 0.0 and x[frames.YAW] == pytest.approx(math.radians(30.0))


def test_bad_sim_settings_raise():
    with pytest.raises(ValueError, match="integrator"):
        QuadSim(PARAMS, integrator="euler")
    with pytest.raises(ValueError, match="wind"):
        QuadSim(PARAMS, wind_ned_mps=[0.0, float("nan"), 0.0])


# --- the plan ----------------------------------------------------------------------------------
def _plan_values(n=5):
    return np.array([[0.1 * (i + 1)] * 4 for i in range(n)])


def test_plan_zero_order_hold_hover_before_and_hold_after():
    follower = PlanFollower(HOVER)
    assert np.allclose(follower.command_at(0), HOVER)
    follower.accept(100 * MS, [0.0, 0.05, 0.10, 0.15, 0.20], _plan_values())
    assert follower.command_at(90 * MS)[0] == pytest.approx(0.1)  # before the first point: the first
    assert follower.command_at(100 * MS)[0] == pytest.approx(0.1)
    assert follower.command_at(149 * MS)[0] == pytest.approx(0.1)
    assert follower.command_at(150 * MS)[0] == pytest.approx(0.2)  # time <= now applies
    assert follower.command_at(300 * MS - 1)[0] == pytest.approx(0.4)
    assert follower.past_end_steps == 0
    assert follower.command_at(300 * MS + 1)[0] == pytest.approx(0.5)  # past the end: the last, held
    assert follower.command_at(900 * MS)[0] == pytest.approx(0.5)
    assert follower.past_end_steps == 2
    assert follower.holding_last_point(301 * MS) and not follower.holding_last_point(300 * MS)


def test_plan_rejects_nan_out_of_range_and_stale_and_keeps_the_last_good_plan():
    follower = PlanFollower(HOVER, clip_tolerance=0.01)
    follower.accept(100 * MS, [0.0, 0.1], [[0.6] * 4, [0.7] * 4])
    bad = np.array([[0.6] * 4, [0.7, float("nan"), 0.7, 0.7]])
    with pytest.raises(MessageRejected) as info:
        follower.accept(120 * MS, [0.0, 0.1], bad)
    assert info.value.kind == NON_FINITE and info.value.field == "points[1].positions[1]"
    with pytest.raises(MessageRejected) as info:
        follower.accept(120 * MS, [0.0, 0.1], [[0.6] * 4, [1.2, 0.7, 0.7, 0.7]])
    assert info.value.kind == OUT_OF_RANGE
    with pytest.raises(MessageRejected) as info:
        follower.accept(80 * MS, [0.0, 0.1], [[0.6] * 4, [0.7] * 4])
    assert info.value.kind == STALE
    assert follower.stamp_ns == 100 * MS and follower.command_at(200 * MS)[0] == pytest.approx(0.7)
    # Within the tolerance: clipped and counted.
    follower.accept(120 * MS, [0.0], [[1.005, -0.004, 0.5, 0.5]])
    assert np.allclose(follower.command_at(120 * MS), [1.0, 0.0, 0.5, 0.5])
    assert follower.clipped_commands == 1 and follower.commands_accepted == 2


def test_integrate_plan_applies_each_point_for_its_interval():
    # With the lag off and u piecewise constant, integrating through a plan equals stepping each
    # interval with its own point.
    follower = PlanFollower(HOVER)
    values = np.array([HOVER + 0.05, HOVER - 0.02, HOVER + [0.01, -0.01, 0.01, -0.01]])
    follower.accept(0, [0.0, 0.02, 0.04], values)
    sim_a, sim_b = QuadSim(PARAMS), QuadSim(PARAMS)
    integrate_plan(sim_a, follower.command_at, 0, 80 * MS, 5 * MS)
    for i in range(16):
        sim_b.step(values[min(i // 4, 2)], 0.005)
    assert np.array_equal(sim_a.state, sim_b.state)


# --- tick bookkeeping -------------------------------------------------------------------------
def test_lockstep_loop_protocol():
    loop = timing.LockstepLoop(20 * MS, timeout_s=0.1, startup_timeout_s=2.0)
    loop.start(0.0)
    assert loop.poll(0.2) is None
    assert loop.poll(0.5) == timing.REPUBLISH
    assert loop.poll(0.9) is None and loop.poll(1.0) == timing.REPUBLISH
    assert loop.deadline_misses == 0  # no deadline before the first command
    assert loop.on_command(0) and loop.phase == timing.RUNNING
    assert loop.advance(1.0) == 20 * MS
    assert not loop.on_command(0)  # a re-send of t_0 is not t_1's input
    assert loop.poll(1.05) is None
    assert loop.poll(1.11) == timing.STEP and loop.deadline_misses == 1
    loop.advance(1.11)
    assert loop.on_command(40 * MS)
    late = timing.LockstepLoop(20 * MS, timeout_s=0.1, startup_timeout_s=2.0)
    late.start(0.0)
    assert late.poll(2.01) == timing.STARTUP_TIMEOUT and late.phase == timing.FAILED
    assert not late.on_command(0)


def test_lockstep_loop_stops_at_its_last_tick():
    """stop_at_ns (the launcher's run duration): the tick at or after it is the last; its command
    steps nothing, nor does a wait that runs out there (a miss, counted once), nor a later command."""
    loop = timing.LockstepLoop(20 * MS, timeout_s=0.1, startup_timeout_s=2.0, stop_at_ns=50 * MS)
    loop.start(0.0)
    assert loop.on_command(0)
    assert loop.advance(0.01) == 20 * MS and loop.on_command(20 * MS)
    assert loop.advance(0.02) == 40 * MS and loop.on_command(40 * MS)
    assert loop.advance(0.03) == 60 * MS  # the first tick at or after 50 ms: the last
    assert not loop.on_command(60 * MS) and loop.phase == timing.STOPPED
    assert loop.poll(10.0) is None and loop.deadline_misses == 0
    assert not loop.on_command(80 * MS)
    missed = timing.LockstepLoop(20 * MS, timeout_s=0.1, startup_timeout_s=2.0, stop_at_ns=20 * MS)
    missed.start(0.0)
    assert missed.on_command(0) and missed.advance(0.0) == 20 * MS
    assert missed.poll(0.2) is None and missed.phase == timing.STOPPED and missed.deadline_misses == 1
    assert missed.poll(5.0) is None and missed.deadline_misses == 1
    with pytest.raises(ValueError, match="stop_at_ns"):
        timing.LockstepLoop(20 * MS, timeout_s=0.1, startup_timeout_s=2.0, stop_at_ns=-1)


def test_late_command_counter():
    counter = timing.LateCommandCounter(20 * MS)
    counter.on_time(100 * MS)
    assert counter.late_commands == 0  # nothing before the first command
    counter.on_command(100 * MS)
    counter.on_time(120 * MS)  # a command arrived in the period
    counter.on_command(125 * MS)
    counter.on_time(140 * MS)
    assert counter.late_commands == 0
    counter.on_time(200 * MS)  # three periods without one
    assert counter.late_commands == 3


def test_watchdog_period_is_a_tenth_of_the_timeout_within_1_to_50_ms():
    """The lock-step watchdogs poll at the resolution of the wait they bound, not every 2 ms."""
    from q2p_runtime.node_utils import watchdog_period_s

    assert watchdog_period_s(10.0) == pytest.approx(0.05)
    assert watchdog_period_s(0.2) == pytest.approx(0.02)
    assert watchdog_period_s(0.0) == pytest.approx(0.001)
