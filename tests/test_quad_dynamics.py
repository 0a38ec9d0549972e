"""The platform dynamics core (no ROS): parameters, signs, hover, integrator orders, energy,
CasADi == numeric. Physics is checked against physics (closed forms, conserved quantities)."""

from __future__ import annotations

import math

import casadi
import numpy as np
import pytest
from q2p_vehicle.params import QuadParams
from scipy.optimize import fsolve

from q2p_msgs_py import frames
from q2p_vehicle import dynamics as dyn

PARAMS = QuadParams()


def _f(params=PARAMS, wind_ned=None):
    return lambda x, u: dyn.numeric_dynamics(x, u, params, wind_ned)


def _integrate(step, f, x0, u, dt, duration_s):
    x = np.array(x0, dtype=float)
    for _ in range(int(round(duration_s / dt))):
        x = step(f, x, u, dt)
    return x


def _random_state(rng, scale=1.0):
    """A generic state away from the pitch singularity."""
    spread = np.array([50, 50, 50, 10, 10, 10, 0.8, 0.8, math.pi, 2, 2, 2]) * scale
    return rng.uniform(-1.0, 1.0, 12) * spread


# --- parameters --------------------------------------------------------------------------------
def test_default_vehicle_thrust_to_weight_and_hover_fraction():
    assert PARAMS.thrust_to_weight == pytest.approx(2.0, abs=0.05)
    assert PARAMS.hover_fraction == pytest.approx(PARAMS.mass_kg * 9.81 / (4 * PARAMS.max_thrust_per_motor_n))
    assert PARAMS.hover_fraction == pytest.approx(0.5, abs=0.02)


def test_from_mapping_round_trip_and_unknown_key():
    custom = QuadParams.from_mapping({"mass_kg": 1.2, "inertia_kg_m2": [0.01, 0.02, 0.03]})
    assert custom.mass_kg == 1.2 and custom.inertia_kg_m2 == (0.01, 0.02, 0.03)
    assert QuadParams.from_mapping(custom.values()) == custom
    with pytest.raises(ValueError, match="mass_kgg"):
        QuadParams.from_mapping({"mass_kgg": 1.0})
    with pytest.raises(ValueError, match="mass_kg"):
        QuadParams(mass_kg=-1.0)


def _level_trim(params, speed_mps):
    """(pitch, thrust fraction) holding level flight north at speed_mps, from the equations."""

    def residual(z):
        pitch, fraction = z
        v_body = (speed_mps * math.cos(pitch), 0.0, speed_mps * math.sin(pitch))
        x = [0, 0, 0, *v_body, 0.0, pitch, 0.0, 0, 0, 0]
        xdot = dyn.numeric_dynamics(x, [fraction] * 4, params)
        return [xdot[frames.VEL_U], xdot[frames.VEL_W]]

    pitch, fraction = fsolve(residual, [-0.2, 0.5], xtol=1e-12)
    assert np.allclose(residual([pitch, fraction]), 0.0, atol=1e-9)
    return pitch, fraction


def test_default_vehicle_flies_18_mps_level_with_moderate_tilt():
    pitch, fraction = _level_trim(PARAMS, 18.0)
    tilt_deg = math.degrees(-pitch)
    # The numbers stated in params.py: 20.1 deg and u = 0.56.
    assert 15.0 <= tilt_deg <= 25.0
    assert tilt_deg == pytest.approx(20.1, abs=0.1)
    assert fraction == pytest.approx(0.56, abs=0.01)
    pitch_25, fraction_25 = _level_trim(PARAMS, 25.0)
    assert math.degrees(-pitch_25) == pytest.approx(27.0, abs=0.5)
    assert fraction_25 == pytest.approx(0.62, abs=0.01)


# --- geometry and signs --------------------------------------------------------------------------
def test_motor_layout_is_px4_quad_x():
    positions_frd, spins = dyn.motor_layout(PARAMS)
    a = PARAMS.arm_length_m / math.sqrt(2.0)
    # motor_0 front right, motor_1 rear left, motor_2 front left, motor_3 rear right (x fwd, y right)
    assert np.allclose(positions_frd, [[a, a], [-a, -a], [a, -a], [-a, a]])
    assert np.allclose(np.linalg.norm(positions_frd, axis=1), PARAMS.arm_length_m)
    assert list(spins) == [dyn.SPIN_CCW, dyn.SPIN_CCW, dyn.SPIN_CW, dyn.SPIN_CW]


def _accel(u, x=None):
    return dyn.numeric_dynamics(np.zeros(12) if x is None else x, u, PARAMS)


def test_front_pair_pitches_nose_up():
    h = PARAMS.hover_fraction
    xdot = _accel([h + 0.1, h, h + 0.1, h])  # motor_0 and motor_2 are the front pair
    assert xdot[frames.RATE_Q] > 0.0  # q: nose up in FRD
    assert abs(xdot[frames.RATE_P]) < 1e-12 and abs(xdot[frames.RATE_R]) < 1e-12
    arm_x = PARAMS.arm_length_m / math.sqrt(2.0)
    expected = 2 * 0.1 * PARAMS.max_thrust_per_motor_n * arm_x / PARAMS.inertia_kg_m2[1]
    assert xdot[frames.RATE_Q] == pytest.approx(expected, rel=1e-12)
    # Integrated: the pitch angle rises.
    x = _integrate(dyn.rk4_step, _f(), np.zeros(12), np.array([h + 0.05, h, h + 0.05, h]), 0.005, 0.2)
    assert x[frames.PITCH] > 0.0


def test_left_pair_rolls_right():
    h = PARAMS.hover_fraction
    xdot = _accel([h, h + 0.1, h + 0.1, h])  # motor_1 rear left and motor_2 front left
    assert xdot[frames.RATE_P] > 0.0  # p: right wing down in FRD
    assert abs(xdot[frames.RATE_Q]) < 1e-12
    x = _integrate(dyn.rk4_step, _f(), np.zeros(12), np.array([h, h + 0.05, h + 0.05, h]), 0.005, 0.2)
    assert x[frames.ROLL] > 0.0
    # Rolling right with more thrust tilts the thrust to the right: east velocity grows.
    x = _integrate(dyn.rk4_step, _f(), x, dyn.hover_command(PARAMS) * 1.05, 0.005, 0.5)
    assert dyn.numeric_dynamics(x, dyn.hover_command(PARAMS), PARAMS)[1] > 0.0


def test_yaw_torque_follows_rotor_directions():
    h = PARAMS.hover_fraction
    xdot = _accel([h + 0.1, h + 0.1, h, h])  # more on the CCW pair
    # A CCW rotor's reaction turns the airframe CW seen from above: +r in FRD (nose right).
    assert xdot[frames.RATE_R] > 0.0
    expected = 2 * 0.1 * PARAMS.max_thrust_per_motor_n * PARAMS.yaw_moment_per_thrust_m
    assert xdot[frames.RATE_R] == pytest.approx(expected / PARAMS.inertia_kg_m2[2], rel=1e-12)
    assert abs(xdot[frames.RATE_P]) < 1e-12 and abs(xdot[frames.RATE_Q]) < 1e-12  # diagonal pairs: no roll or pitch
    assert _accel([h, h, h + 0.1, h + 0.1])[11] < 0.0


def test_zero_thrust_is_free_fall_at_g_in_any_attitude():
    no_drag = QuadParams(linear_drag_n_per_mps=(0, 0, 0), angular_drag_nm_per_radps=(0, 0, 0))
    rng = np.random.default_rng(1)
    for _ in range(5):
        x0 = np.zeros(12)
        x0[frames.EULER] = rng.uniform(-1.0, 1.0, 3)
        x = _integrate(dyn.rk4_step, _f(no_drag), x0, np.zeros(4), 0.01, 1.0)
        assert np.allclose(x[frames.POS], [0.0, 0.0, 0.5 * 9.81], atol=1e-9)
        v_world = dyn.numeric_dynamics(x, np.zeros(4), no_drag)[0:3]
        assert np.allclose(v_world, [0.0, 0.0, 9.81], atol=1e-9)


def test_drag_opposes_air_relative_velocity():
    # Hovering in a 5 m/s north wind, the quad is pushed north (air moves north relative to it).
    xdot = dyn.numeric_dynamics(np.zeros(12), dyn.hover_command(PARAMS), PARAMS, wind_ned=[5, 0, 0])
    assert xdot[frames.VEL_U] == pytest.approx(PARAMS.linear_drag_n_per_mps[0] * 5 / PARAMS.mass_kg)
    # Moving with the wind: no drag.
    x = np.zeros(12)
    x[frames.VEL_U] = 5.0
    xdot = dyn.numeric_dynamics(x, dyn.hover_command(PARAMS), PARAMS, wind_ned=[5, 0, 0])
    assert abs(xdot[frames.VEL_U]) < 1e-12


# --- hover --------------------------------------------------------------------------------------
@pytest.mark.parametrize("step", [dyn.rk4_step, dyn.euler2_step])
def test_hover_holds_position_within_1mm_for_10s(step):
    x0 = np.zeros(12)
    x0[frames.POS] = [12.0, -7.0, -30.0]
    x0[frames.YAW] = 1.1  # any heading
    x = _integrate(step, _f(), x0, dyn.hover_command(PARAMS), 0.005, 10.0)
    assert np.max(np.abs(x[frames.POS] - x0[frames.POS])) < 1e-3
    assert np.max(np.abs(x[3:] - x0[3:])) < 1e-6


# --- integrators ---------------------------------------------------------------------------------
def _order_errors(step, dts, x0, u, duration_s):
    reference = _integrate(dyn.rk4_step, _f(), x0, u, 1e-4, duration_s)
    return [np.linalg.norm(_integrate(step, _f(), x0, u, dt, duration_s) - reference) for dt in dts]


def _observed_orders(errors):
    return [math.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]


X_ORDER = np.array([0, 0, -10, 3.0, -1.0, 0.5, 0.3, -0.2, 0.5, 1.0, -0.8, 0.6])
U_ORDER = np.array([0.55, 0.45, 0.6, 0.5])


def test_rk4_converges_at_fourth_order():
    errors = _order_errors(dyn.rk4_step, [0.04, 0.02, 0.01], X_ORDER, U_ORDER, 1.0)
    orders = _observed_orders(errors)
    assert all(3.6 < k < 4.4 for k in orders), (errors, orders)


def test_euler2_converges_at_first_order():
    errors = _order_errors(dyn.euler2_step, [0.004, 0.002, 0.001], X_ORDER, U_ORDER, 1.0)
    orders = _observed_orders(errors)
    assert all(0.85 < k < 1.15 for k in orders), (errors, orders)


def _mechanical_energy_j(x, params):
    """Kinetic (translation + rotation) plus potential (down is positive, so -m g d)."""
    v = x[frames.VEL_BODY]
    w = x[frames.RATES_BODY]
    inertia = np.array(params.inertia_kg_m2)
    return (
        0.5 * params.mass_kg * v @ v + 0.5 * w @ (inertia * w) - params.mass_kg * params.gravity_mps2 * x[frames.DOWN]
    )


@pytest.mark.parametrize("step, dt, tolerance", [(dyn.rk4_step, 0.005, 1e-8), (dyn.euler2_step, 0.001, 1e-2)])
def test_energy_conserved_without_drag_or_thrust(step, dt, tolerance):
    # Asymmetric inertia so the gyroscopic terms exchange energy between axes (a wrong sign there
    # would show up as a drift).
    params = QuadParams(
        inertia_kg_m2=(0.02, 0.035, 0.05), linear_drag_n_per_mps=(0, 0, 0), angular_drag_nm_per_radps=(0, 0, 0)
    )
    x = np.array([0, 0, 0, 4.0, -2.0, 1.0, 0.2, 0.1, 0.0, 1.0, -0.6, 0.8])
    f = _f(params)
    e0 = _mechanical_energy_j(x, params)
    worst = 0.0
    for _ in range(int(2.0 / dt)):
        x = step(f, x, np.zeros(4), dt)
        worst = max(worst, abs(_mechanical_energy_j(x, params) - e0) / abs(e0))
        assert abs(x[frames.PITCH]) < 1.3  # stays away from the Euler singularity over this run
    assert worst < tolerance
    # And it is not trivially conserved: the energy moved between kinetic and potential.
    assert abs(0.5 * params.mass_kg * x[frames.VEL_BODY] @ x[frames.VEL_BODY] - 0.5 * params.mass_kg * 21.0) > 1.0


def test_euler2_energy_error_shrinks_with_dt():
    # First order: halving dt halves the energy error (so the error is the integrator's, not a model
    # term doing work).
    params = QuadParams(linear_drag_n_per_mps=(0, 0, 0), angular_drag_nm_per_radps=(0, 0, 0))
    x0 = np.array([0, 0, 0, 4.0, -2.0, 1.0, 0.2, 0.1, 0.0, 1.0, -0.6, 0.8])
    errors = []
    for dt in (0.002, 0.001):
        x = _integrate(dyn.euler2_step, _f(params), x0, np.zeros(4), dt, 1.0)
        errors.append(abs(_mechanical_energy_j(x, params) - _mechanical_energy_j(x0, params)))
    assert 1.6 < errors[0] / errors[1] < 2.4


# --- CasADi == numeric --------------------------------------------------------------------------
def test_casadi_and_numeric_agree_on_random_states():
    f_sym = dyn.casadi_dynamics(PARAMS)
    assert f_sym.name() == "quad_dynamics"
    assert f_sym.size_in(0) == (12, 1) and f_sym.size_in(1) == (4, 1) and f_sym.size_out(0) == (12, 1)
    assert isinstance(f_sym.sx_in(0), casadi.SX)
    f_wind = dyn.casadi_dynamics(PARAMS, with_wind=True)
    rng = np.random.default_rng(7)
    for _ in range(200):
        x = _random_state(rng)
        u = rng.uniform(0.0, 1.0, 4)
        wind = rng.uniform(-8.0, 8.0, 3)
        numeric = dyn.numeric_dynamics(x, u, PARAMS)
        assert np.max(np.abs(np.array(f_sym(x, u)).ravel() - numeric)) < 1e-12
        numeric_wind = dyn.numeric_dynamics(x, u, PARAMS, wind)
        assert np.max(np.abs(np.array(f_wind(x, u, wind)).ravel() - numeric_wind)) < 1e-12
        batch = dyn.state_derivative(x[:, None], u[:, None], PARAMS, dyn.NUMPY_BACKEND)[:, 0]
        assert np.max(np.abs(batch - numeric)) < 1e-12


@pytest.mark.parametrize("step", [dyn.rk4_step, dyn.euler2_step])
def test_integrators_build_casadi_steps_that_match_numpy(step):
    f_sym = dyn.casadi_dynamics(PARAMS)
    for sym in (casadi.SX, casadi.MX):
        x = sym.sym("x", 12)
        u = sym.sym("u", 4)
        step_fn = casadi.Function("step", [x, u], [step(f_sym, x, u, 0.02)])
        rng = np.random.default_rng(3)
        for _ in range(20):
            x0 = _random_state(rng)
            u0 = rng.uniform(0.0, 1.0, 4)
            expected = step(_f(), x0, u0, 0.02)
            assert np.max(np.abs(np.array(step_fn(x0, u0)).ravel() - expected)) < 1e-11


def test_wrench_matrix_matches_the_equations_and_inverts():
    a = dyn.wrench_matrix(PARAMS)
    rng = np.random.default_rng(11)
    for _ in range(10):
        u = rng.uniform(0.0, 1.0, 4)
        wrench = a @ u
        assert np.allclose(wrench, dyn.body_wrench(u, PARAMS), atol=1e-12)
        assert np.allclose(dyn.motor_fractions_for_wrench(PARAMS, wrench[0], wrench[1:]), u)
    assert np.allclose(dyn.motor_fractions_for_wrench(PARAMS, PARAMS.weight_n, [0, 0, 0]), dyn.hover_command(PARAMS))


def test_casadi_step_is_the_integrator_over_dt():
    step = dyn.casadi_step(PARAMS, 0.02, "rk4", substeps=4)
    rng = np.random.default_rng(5)
    x0, u0 = _random_state(rng), rng.uniform(0.0, 1.0, 4)
    expected = _integrate(dyn.rk4_step, _f(), x0, u0, 0.005, 0.02)
    assert np.max(np.abs(np.array(step(x0, u0)).ravel() - expected)) < 1e-11


def test_vehicle_params_cover_every_field_and_yaml_loads(tmp_path):
    import dataclasses

    from q2p_vehicle.params import vehicle_params

    params = vehicle_params()
    assert [p.name for p in params] == [f.name for f in dataclasses.fields(QuadParams)]
    assert all(p.description for p in params)
    assert QuadParams.from_values({p.name: p.default for p in params}) == QuadParams()
    for p in params:
        if p.min is not None:
            assert p.min <= p.default <= p.max, p.name
    heavy = QuadParams(mass_kg=3.0)
    assert {p.name: p.default for p in vehicle_params(heavy)}["mass_kg"] == 3.0
    flat = tmp_path / "flat.yaml"
    flat.write_text("mass_kg: 1.5\nlinear_drag_n_per_mps: [0.3, 0.3, 0.5]\n")
    assert QuadParams.from_yaml(flat) == QuadParams(mass_kg=1.5, linear_drag_n_per_mps=(0.3, 0.3, 0.5))
    ros = tmp_path / "ros.yaml"
    ros.write_text("quad_sim:\n  ros__parameters:\n    mass_kg: 2.5\n    lockstep: true\n")
    assert QuadParams.from_yaml(ros, node_name="quad_sim").mass_kg == 2.5
    with pytest.raises(ValueError, match="mpc"):
        QuadParams.from_yaml(ros, node_name="mpc")


def test_kinematics_use_the_contract_rotation():
    # Position rates are the world velocity of q2p_msgs_py.frames (the convention the topics use).
    rng = np.random.default_rng(21)
    for _ in range(50):
        x = _random_state(rng)
        xdot = dyn.numeric_dynamics(x, rng.uniform(0, 1, 4), PARAMS)
        assert np.allclose(xdot[frames.POS], frames.velocity_world_from_state_ned(x), atol=1e-12)


def test_torque_free_rotation_conserves_world_angular_momentum():
    # No thrust, no damping: L_world = R(euler) I w is constant. This checks the gyroscopic term
    # and the Euler-rate map together (an error in either turns L).

    params = QuadParams(inertia_kg_m2=(0.02, 0.035, 0.05), angular_drag_nm_per_radps=(0, 0, 0))
    x = np.zeros(12)
    x[frames.EULER] = [0.2, -0.3, 0.4]
    x[frames.RATES_BODY] = [1.0, 1.5, -0.7]  # mostly about the intermediate axis: a tumbling motion

    def momentum(state):
        rot = frames.euler_to_rotation(*state[frames.EULER])
        return rot @ (np.array(params.inertia_kg_m2) * state[frames.RATES_BODY])

    l0 = momentum(x)
    worst = 0.0
    for _ in range(400):  # 2 s
        x = dyn.rk4_step(lambda s, u: dyn.numeric_dynamics(s, u, params), x, np.zeros(4), 0.005)
        worst = max(worst, np.linalg.norm(momentum(x) - l0) / np.linalg.norm(l0))
    assert worst < 1e-6
    assert np.linalg.norm(x[frames.RATES_BODY] - [1.0, 1.5, -0.7]) > 0.1  # the body rates did change
