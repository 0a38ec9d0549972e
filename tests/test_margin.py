"""The mimicry margin core (q2p_mpc_node.margin), no ROS: known references with known answers (the
kinematics without drag, then the drag a cruise costs), and the margin of a real solve."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.margin import COMPONENTS, MarginLimits, MarginMonitor, evaluate, reference_requirements
from q2p_mpc_node.solvers import make_solver
from q2p_vehicle.feasibility import NO_DRAG
from q2p_vehicle.params import QuadParams

PARAMS = QuadParams()  # 2 kg, thrust-to-weight 2: hover at u = 0.5
CONFIG = MpcConfig(codegen=False)
N, DT = CONFIG.nodes, CONFIG.dt_s
LIMITS = MarginLimits.from_params(PARAMS)
KINEMATIC = dataclasses.replace(LIMITS, drag=NO_DRAG)  # the requirements of the motion alone
T = DT * np.arange(N + 1)


def _reference(accel_ned) -> np.ndarray:
    """Level-attitude states (yaw 0, so the body velocity is the world one) whose velocity
    integrates accel_ned(t) (K, 3) from 18 m/s north, 200 m up."""
    x = np.zeros((N + 1, 12))
    a = np.asarray(accel_ned(T), dtype=float)
    v = np.array([18.0, 0.0, 0.0]) + np.vstack([np.zeros(3), np.cumsum(0.5 * (a[1:] + a[:-1]) * DT, axis=0)])
    x[:, 3:6] = v
    x[:, 0:3] = np.array([0.0, 0.0, -200.0]) + np.vstack([np.zeros(3), np.cumsum(0.5 * (v[1:] + v[:-1]) * DT, axis=0)])
    return x


def _hover_plan(reference):
    return reference.copy(), np.full((N, 4), PARAMS.hover_fraction)


def test_limits_come_from_the_vehicle():
    assert LIMITS.max_collective_thrust_n == pytest.approx(4 * PARAMS.max_thrust_per_motor_n)
    assert LIMITS.tilt_bound_rad == pytest.approx(math.radians(60.0))  # acos(1 / thrust-to-weight 2)
    weak = MarginLimits.from_params(QuadParams(max_thrust_per_motor_n=1.5 * PARAMS.weight_n / 4))
    assert weak.tilt_bound_rad == pytest.approx(math.acos(1 / 1.5))


def test_a_hover_reference_has_the_thrust_headroom_as_margin():
    ref = _reference(lambda t: np.zeros((t.size, 3)))
    x_plan, u_plan = _hover_plan(ref)
    m = evaluate(ref, x_plan, u_plan, DT, KINEMATIC)
    assert m.ref_thrust_n == pytest.approx(PARAMS.weight_n)
    assert m.ref_tilt_rad == pytest.approx(0.0, abs=1e-9) and m.ref_body_rate_radps == pytest.approx(0.0, abs=1e-9)
    assert m.components["ref_tilt"] == pytest.approx(1.0) and m.components["plan_end_error"] == pytest.approx(1.0)
    assert m.margin == pytest.approx(0.5) == pytest.approx(m.plan_thrust_headroom)
    assert m.limiting == "ref_thrust"
    status = m.as_status()
    assert status["mimicry_margin"] == m.margin and all(f"margin_{k}" in status for k in COMPONENTS)


def test_a_reference_demanding_3_g_cannot_be_flown():
    ref = _reference(lambda t: np.tile([0.0, 3 * 9.81, 0.0], (t.size, 1)))  # 3 g to the east
    m = evaluate(ref, *_hover_plan(ref), DT, KINEMATIC)
    # |f| = sqrt(3^2 + 1) g: 1.58 times the quad's 2 g; the thrust at atan(3) = 72 deg of tilt.
    assert m.ref_thrust_n == pytest.approx(PARAMS.mass_kg * math.sqrt(10) * 9.81, rel=1e-6)
    assert m.components["ref_thrust"] == pytest.approx(1 - math.sqrt(10) / 2, rel=1e-6)
    assert m.ref_tilt_rad == pytest.approx(math.atan(3.0), rel=1e-6)
    assert m.margin < 0.0


def test_a_climb_at_half_a_g_is_flyable():
    ref = _reference(lambda t: np.tile([0.0, 0.0, -0.5 * 9.81], (t.size, 1)))
    m = evaluate(ref, *_hover_plan(ref), DT, KINEMATIC)
    assert m.components["ref_thrust"] == pytest.approx(1 - 1.5 / 2, rel=1e-6)
    assert 0.0 < m.margin <= 0.25 + 1e-9


def test_a_jerk_that_needs_body_rates_above_the_bound_is_negative():
    """The thrust vector turning: a lateral acceleration of 3 m/s^2 whose direction rotates at
    3 rad/s needs |omega| ~ 3 * 3 / |f| rad/s (Mueller's |j| / f). Within thrust and tilt, it is
    the rate term that says no under a bound of 0.5 rad/s, and yes under the default 220 deg/s."""
    omega, a = 3.0, 3.0

    def accel(t):
        return np.stack([a * np.cos(omega * t), a * np.sin(omega * t), np.zeros_like(t)], axis=1)

    ref = _reference(accel)
    _, _, rate = reference_requirements(ref, DT, KINEMATIC)
    assert 0.5 < rate < a * omega / 9.81  # the 0.5 s window's average is below the instantaneous rate
    tight = dataclasses.replace(KINEMATIC, body_rate_max_radps=0.5)
    m = evaluate(ref, *_hover_plan(ref), DT, tight)
    assert m.components["ref_thrust"] > 0 and m.components["ref_tilt"] > 0
    assert m.components["ref_body_rate"] < 0 and m.margin < 0 and m.limiting == "ref_body_rate"
    assert evaluate(ref, *_hover_plan(ref), DT, KINEMATIC).components["ref_body_rate"] > 0.5


def test_a_cruise_needs_the_thrust_and_tilt_that_hold_its_drag():
    """Level at 18 m/s: the thrust holds the weight and the linear drag d v (the body's x along the
    motion, the thrust along its z), T = sqrt((m g)^2 + (d v)^2), tilted atan(d v / (m g)) forward."""
    ref = _reference(lambda t: np.zeros((t.size, 3)))
    m = evaluate(ref, *_hover_plan(ref), DT, LIMITS)
    drag_n = PARAMS.linear_drag_n_per_mps[0] * 18.0
    assert m.ref_thrust_n == pytest.approx(math.hypot(PARAMS.weight_n, drag_n), rel=1e-9)
    assert m.ref_tilt_rad == pytest.approx(math.atan2(drag_n, PARAMS.weight_n), rel=1e-9)
    assert m.components["ref_thrust"] == pytest.approx(1 - math.hypot(PARAMS.weight_n, drag_n) / LIMITS.max_collective_thrust_n)
    # Quadratic drag adds c v^2 along the motion.
    quad = dataclasses.replace(LIMITS, drag=dataclasses.replace(LIMITS.drag, quadratic_n_per_mps2=(0.01, 0.01, 0.01)))
    m_quad = evaluate(ref, *_hover_plan(ref), DT, quad)
    assert m_quad.ref_thrust_n == pytest.approx(math.hypot(PARAMS.weight_n, drag_n + 0.01 * 18.0**2), rel=1e-9)


def test_a_plan_that_ends_off_the_reference_has_no_margin():
    ref = _reference(lambda t: np.zeros((t.size, 3)))
    x_plan, u_plan = _hover_plan(ref)
    u_one = u_plan.copy()
    u_one[3, 2] = 1.0  # one motor at full thrust: attitude authority used up, not the thrust
    m = evaluate(ref, x_plan, u_one, DT, KINEMATIC)
    assert m.plan_thrust_headroom == 0.0 and m.plan_saturated_fraction == pytest.approx(1 / (4 * N))
    assert m.components["plan_thrust"] == pytest.approx(0.5 - 0.5 / 4) and m.margin > 0
    u_sat = u_plan.copy()
    u_sat[3, :] = 1.0  # the collective thrust at its bound: at the limit, not past it
    m = evaluate(ref, x_plan, u_sat, DT, KINEMATIC)
    assert m.components["plan_thrust"] == 0.0 and m.margin == pytest.approx(0.5)
    x_off = x_plan.copy()
    x_off[-1, 2] += 2.0  # ends 2 m below the reference
    m = evaluate(ref, x_off, u_plan, DT, KINEMATIC)
    assert m.plan_end_error_m == pytest.approx(2.0) and m.margin == pytest.approx(-1.0)
    x_tilt = x_plan.copy()
    x_tilt[5, 6] = math.radians(75.0)  # a planned roll past the 60 deg bound
    m = evaluate(ref, x_tilt, u_plan, DT, KINEMATIC)
    assert m.plan_tilt_margin_rad == pytest.approx(math.radians(-15.0)) and m.components["plan_tilt"] < 0
    assert m.margin == pytest.approx(0.5)  # a plan past its tilt bound is not a term: its end error is


def test_the_margin_of_a_real_solve_on_a_cruise_is_its_headroom():
    """The MPC (RTI) on the straight 18 m/s line: the reference is flyable, the plan unsaturated;
    the margin is the thrust headroom the reference leaves against gravity and drag, the thrust the
    plan flies (the MPC's model has the same drag: the judgement against the optimiser), its end on
    the reference."""
    from q2p_mpc_node.references import straight_line

    line = straight_line(speed_mps=18.0, altitude_m=200.0)
    controller = SafeController(make_solver(CONFIG, PARAMS))
    monitor = MarginMonitor(PARAMS, CONFIG)
    x = line.at(0.0)
    for k in range(5):
        horizon = line.horizon(k * DT, N, DT)
        solution = controller.step(x, horizon)
        x = solution.x_plan[1]
    m = monitor.evaluate(horizon, solution)
    assert m.limiting == "ref_thrust" and 0.4 < m.margin < 0.5
    # The thrust the plan flies once pitched into the cruise (its second half) is what the
    # reference was judged to need.
    collective_n = solution.u_plan.sum(axis=1) * PARAMS.max_thrust_per_motor_n
    assert collective_n[N // 2 :].mean() == pytest.approx(m.ref_thrust_n, rel=0.03)
    assert 0.3 < m.components["plan_thrust"] < m.components["ref_thrust"]  # a motor above the mean: attitude
    assert m.plan_end_error_m < 0.1 and m.components["plan_tilt"] > 0.5
