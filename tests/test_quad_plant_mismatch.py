"""The simulator as another quad: quadratic drag, rotor-speed lag, plant mismatch, gusts,
the offset engagement; each off by default and checked against its physics."""

import math

import numpy as np
import pytest
from q2p_quad_sim.config import QuadSimConfig
from q2p_quad_sim.gusts import DrydenGusts
from q2p_quad_sim.sim import (
    QuadSim,
    engage_state_from_target,
    lag_coefficient,
    plant_params,
    sim_from_config,
)
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames
from q2p_vehicle import dynamics


def _level(u_mps=0.0, v_mps=0.0, w_mps=0.0):
    x = np.zeros(12)
    x[frames.VEL_BODY] = (u_mps, v_mps, w_mps)
    return x


def test_quadratic_drag_is_minus_c_v_abs_v_per_axis_in_every_backend():
    c = (0.02, 0.03, 0.05)
    base, quad = QuadParams(), QuadParams(quadratic_drag_n_per_mps2=c)
    u = dynamics.hover_command(base)
    for vel in ((18.0, -3.0, 2.0), (-5.0, 4.0, -1.0)):
        x = _level(*vel)
        extra = dynamics.numeric_dynamics(x, u, quad) - dynamics.numeric_dynamics(x, u, base)
        expected = [-ci * vi * abs(vi) / base.mass_kg for ci, vi in zip(c, vel, strict=True)]
        np.testing.assert_allclose(extra[frames.VEL_BODY], expected, rtol=1e-12, atol=1e-14)
        assert np.all(extra[[i for i in range(12) if i not in range(3, 6)]] == 0.0)
        sym = np.asarray(dynamics.casadi_dynamics(quad)(x, u)).ravel()
        np.testing.assert_allclose(sym, dynamics.numeric_dynamics(x, u, quad), rtol=1e-12, atol=1e-12)


def test_quadratic_drag_acts_on_the_air_relative_velocity():
    quad = QuadParams(quadratic_drag_n_per_mps2=(0.05, 0.05, 0.05), linear_drag_n_per_mps=(0.0, 0.0, 0.0))
    x = _level(10.0)
    # Flying north at 10 m/s into a 10 m/s tail wind: no air speed, no drag.
    f = dynamics.numeric_dynamics(x, dynamics.hover_command(quad), quad, wind_ned=(10.0, 0.0, 0.0))
    assert f[frames.VEL_U] == pytest.approx(0.0, abs=1e-12)


def test_the_disturbance_adds_a_world_acceleration_and_a_body_angular_acceleration():
    p = QuadParams()
    x = _level(5.0)
    x[frames.YAW] = 0.5 * math.pi  # facing east: world east is body forward
    u = dynamics.hover_command(p)
    d = (0.0, 1.5, 0.0, 0.1, -0.2, 0.3)
    diff = dynamics.numeric_dynamics(x, u, p, disturbance=d) - dynamics.numeric_dynamics(x, u, p)
    np.testing.assert_allclose(diff[frames.VEL_BODY], (1.5, 0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(diff[frames.RATES_BODY], (0.1, -0.2, 0.3), atol=1e-12)
    sym = np.asarray(dynamics.casadi_dynamics(p, with_disturbance=True)(x, u, d)).ravel()
    np.testing.assert_allclose(sym, dynamics.numeric_dynamics(x, u, p, disturbance=d), rtol=1e-12, atol=1e-12)


def test_the_rotor_speed_lag_filters_sqrt_u_and_is_slower_down_than_the_thrust_lag():
    p = QuadParams()
    dt, lag = 0.005, 0.03
    a = lag_coefficient(dt, lag)
    rotor = QuadSim(p, motor_lag=True, motor_lag_s=lag, motor_model="rotor_speed")
    thrust = QuadSim(p, motor_lag=True, motor_lag_s=lag)
    hover = p.hover_fraction
    rotor.step(np.ones(4), dt)
    assert rotor.motor_output == pytest.approx(np.full(4, ((1 - a) * math.sqrt(hover) + a) ** 2), rel=1e-12)
    # A cut to zero: thrust ~ speed^2 falls as (1-a)^2k against the thrust lag's (1-a)^k.
    rotor.reset(), thrust.reset()
    for _ in range(10):
        rotor.step(np.zeros(4), dt)
        thrust.step(np.zeros(4), dt)
    assert rotor.motor_output[0] == pytest.approx(hover * (1 - a) ** 20, rel=1e-9)
    assert thrust.motor_output[0] == pytest.approx(hover * (1 - a) ** 10, rel=1e-9)
    with pytest.raises(ValueError, match="motor_model"):
        QuadSim(p, motor_model="esc")


def test_plant_params_scale_the_vehicle_and_default_to_it():
    v = QuadParams()
    assert plant_params(v) is v
    p = plant_params(v, mass_scale=1.2, inertia_scale=0.8, drag_scale=1.5, thrust_loss_fraction=0.1)
    assert p.mass_kg == pytest.approx(2.4)
    assert p.inertia_kg_m2 == pytest.approx(tuple(0.8 * i for i in v.inertia_kg_m2))
    assert p.linear_drag_n_per_mps == pytest.approx(tuple(1.5 * k for k in v.linear_drag_n_per_mps))
    assert p.max_thrust_per_motor_n == pytest.approx(0.9 * v.max_thrust_per_motor_n)
    # Hover of the heavier plant on weaker motors: 1.2 / 0.9 of the vehicle's.
    assert p.hover_fraction == pytest.approx(v.hover_fraction * 1.2 / 0.9)
    for kwargs, name in ((dict(mass_scale=0.0), "plant_mass_scale"), (dict(thrust_loss_fraction=1.0), "thrust_loss"),
                         (dict(drag_scale=float("nan")), "plant_drag_scale"), (dict(inertia_scale=-1), "inertia")):
        with pytest.raises(ValueError, match=name):
            plant_params(v, **kwargs)


def test_the_node_defaults_fly_the_vehicle_itself_bit_identically():
    p = QuadSimConfig()
    vehicle = p.vehicle
    sim = sim_from_config(p)
    assert sim.params is vehicle and sim.gusts is None and not sim.motor_lag
    old = QuadSim(vehicle, x0_ned=sim.state)
    u = np.array([0.6, 0.4, 0.55, 0.45])
    for _ in range(50):
        assert np.array_equal(sim.step(u, 0.005), old.step(u, 0.005))
    assert np.array_equal(p.engage_offset_ned_m, np.zeros(3))


def test_node_parameters_build_the_mismatched_plant():
    p = QuadSimConfig.from_values({"plant_mass_scale": 1.2, "thrust_loss_fraction": 0.1, "motor_lag": True,
                                   "motor_lag_model": "rotor_speed", "gust_std_mps": 2.0, "gust_seed": 7,
                                   "engage_offset_enu_m": [3.0, 0.0, -4.0]})
    sim = sim_from_config(p)
    assert sim.params.mass_kg == pytest.approx(2.4) and sim.motor_model == "rotor_speed"
    assert sim.gusts.std_mps == 2.0 and sim.gusts.seed == 7
    # ENU (east 3, up -4) is NED (north 0, east 3, down 4).
    np.testing.assert_allclose(p.engage_offset_ned_m, (0.0, 3.0, 4.0))
    x_target = _level(18.0)
    x_target[frames.POS] = (10.0, 20.0, -200.0)
    np.testing.assert_allclose(engage_state_from_target(x_target, p.engage_offset_ned_m)[frames.POS], (10.0, 23.0, -196.0))


def test_gusts_are_seeded_with_the_dryden_std_and_correlation_time():
    g = DrydenGusts(std_mps=2.0, length_m=90.0, seed=3)
    h, v = 0.05, 18.0  # tau = L / V = 5 s
    samples = np.array([g.step(h, v) for _ in range(40000)])
    assert np.std(samples) == pytest.approx(2.0, rel=0.1)
    lag = int(round(5.0 / h))
    x = samples[:, 0] - samples[:, 0].mean()
    rho = float(np.mean(x[:-lag] * x[lag:]) / np.var(x))
    assert rho == pytest.approx(math.exp(-1.0), abs=0.1)
    g2 = DrydenGusts(std_mps=2.0, length_m=90.0, seed=3)
    assert np.array_equal(g2.step(h, v), DrydenGusts(std_mps=2.0, length_m=90.0, seed=3).step(h, v))
    with pytest.raises(ValueError, match="gust_length_m"):
        DrydenGusts(1.0, 0.0)


def test_a_gusty_sim_feels_the_gust_and_repeats_after_reset():
    p = QuadParams()
    calm = QuadSim(p)
    gusty = QuadSim(p, gusts=DrydenGusts(3.0, 50.0, seed=1))
    u = dynamics.hover_command(p)
    a = [gusty.step(u, 0.005) for _ in range(200)]
    b = [calm.step(u, 0.005) for _ in range(200)]
    assert np.max(np.abs(np.array(a)[:, :3] - np.array(b)[:, :3])) > 0.01  # blown off the spot
    gusty.reset()
    assert np.array_equal([gusty.step(u, 0.005) for _ in range(200)], a)
