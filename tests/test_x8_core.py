"""The X8 core: state round trip, stepping, signs of the controls, prediction without disturbing the
live aircraft, and prediction equal to the flown trajectory."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_target_model.geodesy import GeodeticOrigin
from q2p_target_model.x8 import X8

from q2p_msgs_py import frames
from q2p_target_model import scenarios


@pytest.fixture(scope="module")
def x8():
    return X8.load()


@pytest.fixture(scope="module")
def trim(x8):
    return x8.trim(18.0, 200.0)


def test_level_trim_holds_over_the_envs_spawn_speeds(x8):
    """Every spawn airspeed the envs draw (16-20 m/s) trims, judged by the residual: at 19.7303...
    m/s the root finder once stopped at a residual of 6e-13 and called it no progress, and a reset
    of that seed failed."""
    for v in [19.730318657513134, *np.linspace(16.0, 20.0, 41)]:
        trim = x8.trim(float(v), 200.0)
        assert trim.residual < 1e-8, v
    with pytest.raises(RuntimeError, match="no X8 trim at 40"):
        x8.trim(40.0, 200.0)  # full throttle holds no level flight there


@pytest.mark.parametrize("origin", [GeodeticOrigin(), GeodeticOrigin(56.0, -3.2, 150.0)])
def test_state_round_trip_far_from_origin(origin):
    x8 = X8.load(origin=origin)
    x = np.array([3000.0, -4000.0, -350.0, 17.0, 0.8, 1.1, 0.4, -0.2, 2.5, 0.3, -0.1, 0.2])
    x8.set_state_ned(x, [0.1, -0.1, 0.3, 0.0])
    np.testing.assert_allclose(x8.state_ned(), x, atol=1e-9)
    assert x8.time_s == 0.0


def test_position_follows_the_integrated_world_velocity(x8, trim):
    """Positions in the origin's NED are consistent with the velocities (geodesy and JSBSim agree)."""
    x0 = trim.state_ned((1000.0, -500.0, -200.0), yaw_rad=0.7)
    x8.set_state_ned(x0, trim.controls)
    states = [x8.state_ned()] + [x8.step(trim.controls) for _ in range(600)]
    v_ned = frames.velocity_world_from_state_ned(np.array(states))
    integrated = x0[:3] + np.cumsum(0.5 * (v_ned[1:] + v_ned[:-1]), axis=0) * x8.dt_s
    np.testing.assert_allclose(np.array(states)[1:, :3], integrated, atol=0.01)


def _fly(x8, schedule, t_end_s):
    states = []
    for k in range(int(round(t_end_s / x8.dt_s))):
        states.append(x8.step(schedule.value_at(k * x8.dt_s)))
    return np.array(states)


def test_nose_up_elevator_gives_positive_q_and_a_climb(x8, trim):
    x8.set_state_ned(trim.state_ned(), trim.controls)
    schedule = scenarios.pitch_disturbance(trim, at_s=1.0, duration_s=0.2, fraction=0.5)
    states = _fly(x8, schedule, 3.0)
    t = (np.arange(len(states)) + 1) * x8.dt_s
    during = (t > 1.05) & (t <= 1.25)
    assert np.all(states[during, frames.RATE_Q] > 0.1)  # q > 0 FRD: nose up
    assert np.abs(states[t <= 1.0, frames.RATE_Q]).max() < 1e-3
    assert -states[-1, frames.DOWN] > 200.5  # climbed
    assert states[-1, frames.PITCH] > trim.pitch_rad + 0.05


def test_left_aileron_gives_negative_p_and_a_left_turn(x8, trim):
    """The X8 as published has an unstable dutch roll (see test_lateral_modes), so the heading
    oscillates after the pulse; the turn is judged by the mean heading and the track."""
    x8.set_state_ned(trim.state_ned(), trim.controls)
    schedule = scenarios.roll_disturbance(trim, at_s=1.0, duration_s=0.2, fraction=0.5)
    states = _fly(x8, schedule, 6.0)
    t = (np.arange(len(states)) + 1) * x8.dt_s
    during = (t > 1.05) & (t <= 1.25)
    assert np.all(states[during, frames.RATE_P] < -0.1)  # p < 0 FRD: left wing down
    assert states[t <= 1.5, frames.ROLL].min() < -0.2  # banked left
    assert frames.wrap_angle_rad(states[t > 2.5, frames.YAW]).mean() < -0.1  # heading decreased: a left turn
    assert states[-1, frames.EAST] < -5.0  # west of the straight northbound line


def test_lateral_modes_of_the_published_model(x8, trim):
    """Linearized about trim (finite differences of JSBSim's own accelerations): a fast roll
    subsidence, a slow stable spiral and an unstable dutch roll, lambda ~ 0.23 +- 3.2j (J13 = -0.9343
    as published; with +0.9343 it would be stable)."""
    from q2p_target_model.jsbsim_fdm import FullState, X8Fdm, actuator_steady_state

    fdm = X8Fdm()
    x0 = trim.state_ned()
    act = actuator_steady_state(trim.controls)

    def f(x):
        fdm.set_full_state(FullState(x, act, trim.controls))
        a = fdm.accelerations()
        phi, theta, (p, q, r) = x[frames.ROLL], x[frames.PITCH], x[frames.RATES_BODY]
        return np.array([a[1], a[3], a[5], p + np.tan(theta) * (q * np.sin(phi) + r * np.cos(phi))])

    columns = []
    for i in (4, 9, 11, 6):  # v, p, r, roll
        dx = np.zeros(12)
        dx[i] = 1e-5
        columns.append((f(x0 + dx) - f(x0 - dx)) / 2e-5)
    eig = np.linalg.eigvals(np.array(columns).T)
    dutch = eig[np.argmax(np.abs(eig.imag))]
    assert dutch.real == pytest.approx(0.23, abs=0.02) and abs(dutch.imag) == pytest.approx(3.22, abs=0.05)
    real = np.sort(eig[np.abs(eig.imag) < 1e-9].real)
    assert real[0] < -30.0 and -0.3 < real[1] < 0.0


@pytest.mark.parametrize("scenario", ["pitch", "roll", "turn"])
def test_prediction_matches_the_flown_trajectory(x8, trim, scenario):
    """The policy publishes a window of its schedule; the aircraft then flies exactly that: the
    1 s prediction made at t0 equals the flight from t0 to t0 + 1 s within 0.05 m (in fact ~1e-6)."""
    if scenario == "pitch":
        schedule = scenarios.pitch_disturbance(trim, at_s=4.9, duration_s=0.2)
    elif scenario == "roll":
        schedule = scenarios.roll_disturbance(trim, at_s=4.9, duration_s=0.2)
    else:
        schedule = scenarios.climbing_turn(x8.trim(18.0, 200.0, np.radians(20), np.radians(3)), 60.0, 4.7, trim)
    x8.set_state_ned(trim.state_ned(), trim.controls)
    t0_steps = 540  # 4.5 s
    _fly(x8, schedule, t0_steps * x8.dt_s)
    offsets, values = schedule.window(x8.time_s, 1.0)
    before = x8.full_state()
    times, predicted = x8.predict((offsets, values), 1.0, 0.05)
    after = x8.full_state()
    np.testing.assert_array_equal(before.x_ned, after.x_ned)  # the live aircraft is untouched
    assert len(times) == 21 and times[-1] == pytest.approx(1.0)
    flown = [x8.state_ned()]
    for k in range(120):
        x = x8.step(schedule.value_at((t0_steps + k) * x8.dt_s))
        if (k + 1) % 6 == 0:
            flown.append(x)
    flown = np.array(flown)
    error_m = np.linalg.norm(predicted[:, :3] - flown[:, :3], axis=1)
    assert error_m.max() < 0.05
    assert np.abs(predicted - flown).max() < 1e-3
    # The prediction was not trivial: the disturbance moved the aircraft off the trim line.
    assert np.abs(predicted[-1, 6:8] - predicted[0, 6:8]).max() > 0.02


def test_prediction_with_schedule_object_and_off_grid_output_times(x8, trim):
    schedule = scenarios.pitch_disturbance(trim, at_s=0.3, duration_s=0.2)
    x8.set_state_ned(trim.state_ned(), trim.controls)
    times_a, states_a = x8.predict(schedule, 1.0, 1.0 / 120.0)
    times_b, states_b = x8.predict(schedule, 0.98, 0.07)  # 0.07 s is not a multiple of dt
    assert len(times_b) == 15
    for t, xb in zip(times_b, states_b, strict=True):
        k = t * 120.0
        lo, hi = int(np.floor(k + 1e-9)), int(np.ceil(k - 1e-9))
        expected = states_a[lo] + (k - lo) * (states_a[hi] - states_a[lo])
        np.testing.assert_allclose(xb, expected, atol=1e-9)


def test_prediction_is_deterministic_and_repeatable(x8, trim):
    x8.set_state_ned(trim.state_ned(), trim.controls)
    schedule = scenarios.roll_disturbance(trim, at_s=0.1)
    first = x8.predict(schedule, 1.0, 0.05)[1]
    x8.predict(scenarios.pitch_disturbance(trim, at_s=0.0), 1.0, 0.05)  # something else in between
    np.testing.assert_allclose(x8.predict(schedule, 1.0, 0.05)[1], first, rtol=0, atol=1e-12)


def test_steady_climbing_turn_trim(x8):
    turn = x8.trim(18.0, 200.0, bank_rad=np.radians(20), flight_path_rad=np.radians(3))
    assert turn.residual < 1e-8 and turn.turn_rate_radps > 0.1  # right bank, clockwise turn
    x8.set_state_ned(turn.state_ned(), turn.controls)
    states = np.array([x8.step(turn.controls) for _ in range(20 * 120)])
    climb_mps = -(states[-1, frames.DOWN] - states[0, frames.DOWN]) / (20.0 - x8.dt_s)
    assert climb_mps == pytest.approx(18.0 * np.sin(np.radians(3)), rel=0.02)
    assert np.abs(states[:, frames.ROLL] - np.radians(20)).max() < 0.01
    assert np.abs(np.linalg.norm(states[:, frames.VEL_BODY], axis=1) - 18.0).max() < 0.05


@pytest.mark.parametrize("origin", [GeodeticOrigin(), GeodeticOrigin(56.0, -3.2, 150.0), GeodeticOrigin(-70.0, 100.0, 0.0)])
def test_state_read_from_euler_properties_matches_jsbsim_ecef_rotation(origin):
    # x_ned() composes the attitude from JSBSim's local Euler angles and the geodetic latitude (no
    # numpy.matrix per read); JSBSim's own ECEF->body rotation must give the same state.
    import warnings


    x8 = X8.load(origin=origin)
    x8.set_state_ned([2500.0, -1800.0, -300.0, 17.0, 0.8, 1.1, 0.5, -0.3, 2.9, 0.3, -0.1, 0.2], [0.3, -0.2, 0.5, 0.0])
    fdm = x8.fdm
    for _ in range(20):
        x8.step([0.4, -0.3, 0.6, 0.0], 5)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # JSBSim returns a numpy.matrix
            tec2b = np.asarray(fdm.fdm.get_propagate().get_Tec2b())
        expected = frames.rotation_to_euler(fdm.frame.r_ned0_from_ecef @ tec2b.T)
        x = fdm.x_ned()
        np.testing.assert_allclose(frames.wrap_angle_rad(x[frames.EULER] - np.array(expected)), 0.0, atol=1e-12)
        lat, lon = fdm.get_property("position/lat-geod-rad"), fdm.get_property("position/long-gc-rad")
        h_m = fdm.get_property("position/h-sl-ft") * 0.3048
        np.testing.assert_allclose(x[frames.POS], fdm.frame.ned_from_geodetic(lat, lon, h_m), atol=1e-8)
