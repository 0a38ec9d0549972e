"""The smoothing fit of a flight log (q2p_target_model.log_fit): noise and lag estimates against a
known synthetic flight, the fitted acceleration against the true one, and on ALFA against the
airplane's own bank angle (an independent stream)."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_target_model.fit_report import alfa_roll, fit_figures
from q2p_target_model.flight_log import (
    ALFA_POWERED_END_S,
    FlightLog,
    FlightLogTrajectory,
    read_alfa,
    read_q2p_csv,
    write_q2p_csv,
)

from q2p_msgs_py import frames
from q2p_target_model import log_fit

SPEED_MPS = 17.0
LAG_S = 0.06
SIGMA_P_M = np.array([0.15, 0.15, 0.03])
SIGMA_V_MPS = 0.02  # ALFA: 0.011-0.018 (second differences)


def _true_flight(t):
    """A level S-turn at 17 m/s: yaw rate up to 0.5 rad/s (bank atan(V w / g) = 41 deg), NED.
    Returns position, velocity, acceleration (each (n, 3)) by dense integration."""
    fine = np.arange(-1.0, 41.0, 0.001)
    w = 0.5 * np.sin(2.0 * np.pi * fine / 20.0) * np.exp(-(((fine - 20.0) / 12.0) ** 2))
    yaw = np.cumsum(w) * 0.001
    v = SPEED_MPS * np.stack([np.cos(yaw), np.sin(yaw), 0.02 * np.sin(fine / 3.0)], axis=1)
    a = np.stack([-v[:, 1] * w, v[:, 0] * w, 0.02 * SPEED_MPS / 3.0 * np.cos(fine / 3.0)], axis=1)
    p = np.cumsum(v, axis=0) * 0.001
    pick = lambda x: np.stack([np.interp(t, fine, x[:, i]) for i in range(3)], axis=1)  # noqa: E731
    return pick(p), pick(v), pick(a)


@pytest.fixture(scope="module")
def synthetic():
    """4 Hz positions at jittered times with noise, 19 Hz velocities stamped LAG_S late with white
    noise and a slow bias: the ALFA situation with known answers."""
    rng = np.random.default_rng(7)
    t_p = np.cumsum(rng.uniform(0.18, 0.30, 160))
    t_p = t_p[t_p < 40.0]
    t_v = np.cumsum(rng.uniform(0.03, 0.075, 900))
    t_v = t_v[t_v < 40.0]
    p_true, _, _ = _true_flight(t_p)
    _, v_at_sample, _ = _true_flight(t_v - LAG_S)
    bias = 0.2 * np.sin(2.0 * np.pi * t_v / 40.0)[:, None] * np.array([1.0, -1.0, 0.2])
    p = p_true + rng.normal(0.0, 1.0, p_true.shape) * SIGMA_P_M
    v = v_at_sample + bias + rng.normal(0.0, SIGMA_V_MPS, v_at_sample.shape)
    return t_p, p, t_v, v


def test_noise_and_lag_estimates_find_the_synthetic_truth(synthetic):
    t_p, p, t_v, v = synthetic
    noise = log_fit.estimate_noise(t_p, p, t_v, v)
    assert noise.velocity_lag_s == pytest.approx(LAG_S, abs=0.015)
    np.testing.assert_allclose(noise.velocity_sigma_mps, SIGMA_V_MPS, rtol=0.3)
    np.testing.assert_allclose(noise.position_sigma_m, SIGMA_P_M, rtol=0.4)


def test_fit_is_closer_to_the_truth_than_the_data_and_its_acceleration_is_physical(synthetic):
    t_p, p, t_v, v = synthetic
    noise = log_fit.estimate_noise(t_p, p, t_v, v)
    spline = log_fit.fit_smoothing_spline(t_p, p, t_v, v, noise)
    t = np.arange(1.0, 39.0, 0.02)
    p_true, v_true, a_true = _true_flight(t)
    position_error = np.sqrt(np.mean((spline(t) - p_true) ** 2, axis=0))
    assert np.all(position_error < 0.6 * SIGMA_P_M)  # averaging beats every single sample
    velocity_error = np.sqrt(np.mean(np.sum((spline.derivative(1)(t) - v_true) ** 2, axis=1)))
    # The raw stream, read at its stamps, is off by lag x acceleration, the bias and the noise.
    raw_error = np.sqrt(np.mean(np.sum((v - _true_flight(t_v)[1]) ** 2, axis=1)))
    assert velocity_error < 0.25 and velocity_error < 0.7 * raw_error  # m/s
    accel_error = np.sqrt(np.mean(np.sum((spline.derivative(2)(t) - a_true)[:, :2] ** 2, axis=1)))
    assert accel_error < 0.6  # m/s^2, of up to 8.5 m/s^2 of turn
    # The interpolating spline through the same noisy samples: the ~1 g of wiggle this fit removes.
    v_rows = np.stack([np.interp(t_p, t_v, v[:, i]) for i in range(3)], axis=1)
    log = FlightLog(t_p, frames.ned_to_enu_position(p), frames.ned_to_enu_position(v_rows))
    hermite = FlightLogTrajectory(log, fit="hermite")._spline
    hermite_error = np.sqrt(np.mean(np.sum((hermite.derivative(2)(t) - a_true)[:, :2] ** 2, axis=1)))
    assert hermite_error > 5.0 * accel_error


def test_without_a_stream_the_row_velocities_are_fitted_and_a_tiny_log_is_interpolated():
    t = np.arange(0.0, 10.0, 0.25)
    p_true, v_true, _ = _true_flight(t)
    log = FlightLog(t, frames.ned_to_enu_position(p_true), frames.ned_to_enu_position(v_true))
    traj = FlightLogTrajectory(log)
    assert traj.fit == "smooth" and traj.noise.velocity_lag_s == pytest.approx(0.0, abs=0.01)
    t_mid = np.arange(0.5, 9.5, 0.05)
    np.testing.assert_allclose(traj.states_ned(t_mid)[:, 0:3], _true_flight(t_mid)[0], atol=0.02)
    tiny = FlightLog(t[:3], log.position_enu_m[:3], log.velocity_enu_mps[:3])
    assert FlightLogTrajectory(tiny).fit == "hermite"
    with pytest.raises(ValueError):
        FlightLogTrajectory(log, fit="wiggly")


def test_csv_velocity_only_rows_are_the_velocity_stream(tmp_path, synthetic):
    t_p, p, t_v, v = synthetic
    v_rows = np.stack([np.interp(t_p, t_v, v[:, i]) for i in range(3)], axis=1)
    log = FlightLog(t_p, frames.ned_to_enu_position(p), frames.ned_to_enu_position(v_rows), None,
                    t_v, frames.ned_to_enu_position(v))
    path = tmp_path / "stream.csv"
    write_q2p_csv(log, path)
    text = path.read_text()
    assert ",,," in text  # velocity-only rows have empty position cells
    back = read_q2p_csv(path)
    np.testing.assert_allclose(back.time_s, t_p, atol=1e-6)
    np.testing.assert_allclose(back.stream_time_s, t_v, atol=1e-6)
    np.testing.assert_allclose(back.stream_velocity_enu_mps, log.stream_velocity_enu_mps, atol=1e-6)
    # A velocity-only row without a velocity is bad input.
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,east_m,north_m,up_m,v_east_mps,v_north_mps,v_up_mps\n"
                   "0,0,0,0,1,0,0\n0.1,,,,1,,0\n0.2,0,0,0,1,0,0\n0.3,,,,1,0,0\n0.4,,,,1,0,0\n")
    with pytest.raises(ValueError):
        read_q2p_csv(bad)


@pytest.fixture(scope="module")
def alfa_figures(alfa_dir):
    log = read_alfa(alfa_dir)
    roll_t, roll = alfa_roll(alfa_dir)
    return {fit: fit_figures(FlightLogTrajectory(log, 0.0, ALFA_POWERED_END_S, fit=fit), roll_t, roll)
            for fit in FlightLogTrajectory.FITS}


def test_alfa_fit_stays_within_the_data_noise(alfa_figures):
    smooth = alfa_figures["smooth"]
    # Position noise of the log: ~0.05-0.12 m horizontal (closure estimate), jumps to ~0.5 m.
    assert np.all(smooth["position_residual_rms_m"][:2] < 0.2)
    assert smooth["position_residual_rms_m"][2] < 0.1
    # Against the raw 19 Hz velocities (slow bias included): better than the Hermite spline's.
    assert np.all(smooth["velocity_residual_rms_mps"] < 0.4)
    assert np.all(smooth["velocity_residual_rms_mps"][:2] < 0.5 * alfa_figures["hermite"]["velocity_residual_rms_mps"][:2])


def test_alfa_acceleration_is_the_airplanes_bank(alfa_figures):
    smooth, hermite = alfa_figures["smooth"], alfa_figures["hermite"]
    # A level coordinated turn pulls g tan(bank) sideways: the logged roll says 4.2 m/s^2 RMS,
    # 14 m/s^2 at its 55 deg; the reference must be that airplane, not a flattened one.
    bank_rms = smooth["g_tan_bank_rms_mps2"]
    assert 0.85 * bank_rms < smooth["horizontal_accel_rms_mps2"] < 1.2 * bank_rms
    assert smooth["horizontal_accel_max_mps2"] < 1.25 * smooth["g_tan_bank_max_mps2"]
    assert smooth["lateral_accel_minus_g_tan_bank_rms_mps2"] < 1.5
    # Before: the interpolating spline's wiggle, > 1 g RMS.
    assert hermite["horizontal_accel_rms_mps2"] > 9.81
    assert hermite["lateral_accel_minus_g_tan_bank_rms_mps2"] > 3.0 * smooth["lateral_accel_minus_g_tan_bank_rms_mps2"]
