"""The recorded flight as target: the q2p CSV format, the ALFA converter, the Hermite reference."""

from __future__ import annotations

import gzip
import shutil

import numpy as np
import pytest
from q2p_target_model.flight_log import (
    ALFA_POWERED_END_S,
    FlightLog,
    FlightLogTrajectory,
    Placement,
    open_data_file,
    read_alfa,
    read_q2p_csv,
    write_q2p_csv,
)
from q2p_target_model.sources import FlightLogTarget

from q2p_msgs_py import frames


def _circle_log(n=41, radius=100.0, speed=20.0, with_attitude=True):
    """A level circle flown counter-clockwise seen from above (ENU), sampled at 4 Hz."""
    t = np.arange(n) * 0.25
    w = speed / radius
    p = np.stack([radius * np.cos(w * t), radius * np.sin(w * t), np.full(n, 80.0)], axis=1)
    v = np.stack([-speed * np.sin(w * t), speed * np.cos(w * t), np.zeros(n)], axis=1)
    q = None
    if with_attitude:
        yaw_enu = w * t + np.pi / 2
        roll_flu = np.full(n, -np.arctan(speed * w / 9.81))  # CCW (left) turn: left wing down
        roll, pitch, yaw = frames.euler_enu_flu_to_ned_frd(roll_flu, np.zeros(n), yaw_enu)
        q = frames.quat_ned_frd_to_enu_flu(frames.euler_to_quat_wxyz(roll, pitch, yaw))
    return FlightLog(t, p, v, q)


def test_hermite_spline_passes_the_samples_with_their_velocities():
    log = _circle_log()
    traj = FlightLogTrajectory(log, fit="hermite")
    x = traj.states_ned(log.time_s)
    np.testing.assert_allclose(x[:, frames.POS], frames.enu_to_ned_position(log.position_enu_m), atol=1e-9)
    v_world = frames.velocity_world_from_state_ned(x)
    np.testing.assert_allclose(v_world, frames.enu_to_ned_position(log.velocity_enu_mps), atol=1e-6)
    # Between samples the circle is followed closely (Hermite error ~ (w dt)^4 R).
    t_mid = log.time_s[:-1] + 0.125
    x_mid = traj.states_ned(t_mid)
    radius = np.hypot(x_mid[:, 0], x_mid[:, 1])
    assert np.abs(radius - 100.0).max() < 0.01


@pytest.mark.parametrize("attitude", ["data", "velocity"])
def test_attitude_and_body_rates_of_a_steady_turn(attitude):
    log = _circle_log()
    x = FlightLogTrajectory(log, attitude=attitude).states_ned(np.linspace(1.0, 9.0, 33))
    bank = np.arctan(20.0 * 0.2 / 9.81)
    # Counter-clockwise seen from above is a left turn in NED: negative roll, yaw rate -0.2 rad/s.
    np.testing.assert_allclose(x[:, frames.ROLL], -bank, atol=2e-3)
    np.testing.assert_allclose(x[:, frames.PITCH], 0.0, atol=1e-3)
    np.testing.assert_allclose(x[:, frames.VEL_U], 20.0, atol=0.01)
    np.testing.assert_allclose(x[:, 4:6], 0.0, atol=0.02)
    expected_rates = -0.2 * np.array([0.0, np.sin(-bank), np.cos(-bank)])  # p, q, r of a yaw rate
    np.testing.assert_allclose(x[:, frames.RATES_BODY], np.broadcast_to(expected_rates, (33, 3)), atol=2e-3)


def test_q2p_csv_round_trip_with_quaternion_euler_or_no_attitude(tmp_path):
    log = _circle_log()
    path = tmp_path / "circle.csv"
    write_q2p_csv(log, path, comment="a test circle")
    back = read_q2p_csv(path)
    np.testing.assert_allclose(back.position_enu_m, log.position_enu_m, rtol=1e-8)
    np.testing.assert_allclose(back.q_enu_flu_wxyz, log.q_enu_flu_wxyz, atol=1e-8)
    # Euler columns (ENU/FLU) give the same attitude.
    roll, pitch, yaw = frames.quat_to_euler(frames.quat_enu_flu_to_ned_frd(log.q_enu_flu_wxyz))
    r_f, p_f, y_f = frames.euler_ned_frd_to_enu_flu(roll, pitch, yaw)
    lines = ["time_s,east_m,north_m,up_m,v_east_mps,v_north_mps,v_up_mps,roll_rad,pitch_rad,yaw_rad"]
    for i in range(len(log.time_s)):
        lines.append(",".join(f"{v:.12g}" for v in [log.time_s[i], *log.position_enu_m[i], *log.velocity_enu_mps[i], r_f[i], p_f[i], y_f[i]]))
    euler_path = tmp_path / "euler.csv"
    euler_path.write_text("\n".join(lines) + "\n")
    np.testing.assert_allclose(read_q2p_csv(euler_path).q_enu_flu_wxyz, log.q_enu_flu_wxyz, atol=1e-9)
    bare = tmp_path / "bare.csv"
    bare.write_text("\n".join(line.rsplit(",", 3)[0] for line in lines) + "\n")
    assert read_q2p_csv(bare).q_enu_flu_wxyz is None


@pytest.mark.parametrize(
    "text",
    [
        "time_s,east_m,north_m,up_m,v_east_mps,v_north_mps\n0,0,0,0,0,0\n1,0,0,0,0,0\n",  # a column missing
        "time_s,east_m,north_m,up_m,v_east_mps,v_north_mps,v_up_mps\n0,0,0,0,0,0,0\n0,1,0,0,0,0,0\n",  # time
        "time_s,east_m,north_m,up_m,v_east_mps,v_north_mps,v_up_mps\n0,0,0,0,0,0,0\n1,nan,0,0,0,0,0\n",
    ],
)
def test_bad_csv_is_rejected(tmp_path, text):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError):
        read_q2p_csv(path)


def test_a_gzip_data_file_reads_as_the_plain_one(tmp_path):
    """X.csv and X.csv.gz give the same log; a directory holding only X.csv.gz serves X.csv."""
    log = _circle_log()
    plain = tmp_path / "plain" / "circle.csv"
    plain.parent.mkdir()
    write_q2p_csv(log, plain)
    packed_dir = tmp_path / "packed"
    packed_dir.mkdir()
    with open(plain, "rb") as src, gzip.open(packed_dir / "circle.csv.gz", "wb") as dst:
        shutil.copyfileobj(src, dst)
    for path in (packed_dir / "circle.csv.gz", packed_dir / "circle.csv"):
        with open_data_file(path) as handle:
            assert handle.read() == plain.read_bytes().decode()  # byte for byte (csv ends lines in \r\n)
        back = read_q2p_csv(path)
        np.testing.assert_array_equal(back.position_enu_m, read_q2p_csv(plain).position_enu_m)
    # The plain file wins when both are there (a user's edited copy, say).
    (packed_dir / "circle.csv").write_text("time_s\n")
    with open_data_file(packed_dir / "circle.csv") as handle:
        assert handle.read() == "time_s\n"
    with pytest.raises(FileNotFoundError, match=r"missing\.csv\.gz"):
        open_data_file(packed_dir / "missing.csv")


def test_alfa_reads_the_same_from_plain_and_compressed_files(alfa_dir, tmp_path):
    plain_dir = tmp_path / "alfa"
    plain_dir.mkdir()
    for name in ("mavros-local_position-odom.csv", "mavros-nav_info-velocity.csv"):
        with open_data_file(alfa_dir / name) as src, open(plain_dir / name, "w", newline="") as dst:
            shutil.copyfileobj(src, dst)
    a, b = read_alfa(alfa_dir), read_alfa(plain_dir)
    np.testing.assert_array_equal(a.time_s, b.time_s)
    np.testing.assert_array_equal(a.position_enu_m, b.position_enu_m)
    np.testing.assert_array_equal(a.stream_velocity_enu_mps, b.stream_velocity_enu_mps)


@pytest.fixture(scope="module")
def alfa(alfa_dir):
    return read_alfa(alfa_dir)


def test_alfa_conversion_is_the_flight_of_the_readme(alfa, alfa_dir):
    assert alfa.duration_s > ALFA_POWERED_END_S
    rate_hz = (len(alfa.time_s) - 1) / alfa.duration_s
    assert 3.5 < rate_hz < 4.5
    traj = FlightLogTrajectory(alfa, 0.0, ALFA_POWERED_END_S)
    x = traj.states_ned(np.arange(0.0, ALFA_POWERED_END_S, 0.1))
    ground_speed = np.linalg.norm(frames.velocity_world_from_state_ned(x)[:, :2], axis=1)
    assert 15.0 < np.median(ground_speed) < 19.0
    up = -x[:, frames.DOWN]
    assert up[0] == pytest.approx(35.6, abs=0.5) and up[:71].max() == pytest.approx(57.0, abs=1.5)
    assert np.degrees(x[:, frames.ROLL]).min() < -45.0 and np.degrees(x[:, frames.ROLL]).max() > 40.0
    heading_change = np.abs(np.diff(np.unwrap(x[:, frames.YAW]))).sum()
    assert np.degrees(heading_change) > 600.0


def test_alfa_positions_and_velocities_agree(alfa, alfa_dir):
    """The spline's derivative between the 4 Hz positions follows the 19 Hz measured velocity, and
    the velocity integrated over each 0.25 s interval is the position change (independent streams)."""
    from q2p_target_model.flight_log import _read_columns

    raw = _read_columns(alfa_dir / "mavros-nav_info-velocity.csv", ["field.header.stamp", "field.meas_x", "field.meas_y", "field.meas_z"])
    t0_ns = _read_columns(alfa_dir / "mavros-local_position-odom.csv", ["field.header.stamp"])[0, 0]
    t = (raw[:, 0] - t0_ns) * 1e-9
    keep = (t > 0.5) & (t < ALFA_POWERED_END_S)
    traj = FlightLogTrajectory(alfa, 0.0, ALFA_POWERED_END_S)
    v_spline = traj.velocity_ned(t[keep])
    error = np.linalg.norm(v_spline - raw[keep, 1:4], axis=1)
    # The data's own inconsistency, (p[i+1] - p[i]) / dt against the mean logged velocity, is
    # 1.2 m/s RMS: the spline, pinned to both, stays within that between the samples.
    assert np.median(error) < 1.0 and np.sqrt(np.mean(error**2)) < 1.5  # m/s, at ~17 m/s
    dp = np.diff(alfa.position_enu_m, axis=0)
    dt = np.diff(alfa.time_s)[:, None]
    v_mean = 0.5 * (alfa.velocity_enu_mps[1:] + alfa.velocity_enu_mps[:-1])
    powered = alfa.time_s[1:] < ALFA_POWERED_END_S
    assert np.median(np.linalg.norm(dp - v_mean * dt, axis=1)[powered]) < 0.3  # m per 0.25 s


def test_alfa_attitude_matches_the_independent_nav_info_stream(alfa, alfa_dir):
    from q2p_target_model.flight_log import _read_columns

    t0_ns = _read_columns(alfa_dir / "mavros-local_position-odom.csv", ["field.header.stamp"])[0, 0]
    traj = FlightLogTrajectory(alfa, 0.0, ALFA_POWERED_END_S)
    for name, index in (("roll", 6), ("pitch", 7), ("yaw", 8)):
        raw = _read_columns(alfa_dir / f"mavros-nav_info-{name}.csv", ["field.header.stamp", "field.measured"])
        t = (raw[:, 0] - t0_ns) * 1e-9
        keep = (t > 0.5) & (t < ALFA_POWERED_END_S)
        ours = np.degrees(traj.states_ned(t[keep])[:, index])
        diff = frames.wrap_angle_rad(np.radians(ours - raw[keep, 1]))
        assert np.degrees(np.sqrt(np.mean(diff**2))) < 5.0, name


def test_flight_log_target_is_placed_and_replayed_at_its_rate(alfa):
    traj = FlightLogTrajectory(alfa, 10.0, ALFA_POWERED_END_S)
    own = traj.states_ned([10.0, 12.0])
    target = FlightLogTarget(traj, 1.0 / 120.0)
    x0 = target.engage(np.array([0.0, 0.0, -200.0]), np.radians(30.0))
    np.testing.assert_allclose(x0[frames.POS], [0.0, 0.0, -200.0], atol=1e-9)
    assert x0[frames.YAW] == pytest.approx(np.radians(30.0))
    steps = target.advance_to(2.0)
    assert len(steps) == 240 and steps[-1][0] == pytest.approx(2.0)
    x2 = steps[-1][1]
    # The placement is a rigid motion: same distance travelled, same climb, body states unchanged.
    assert np.linalg.norm(x2[0:2] - x0[0:2]) == pytest.approx(np.linalg.norm(own[1, 0:2] - own[0, 0:2]), abs=1e-9)
    assert x2[frames.DOWN] - x0[frames.DOWN] == pytest.approx(own[1, 2] - own[0, 2], abs=1e-9)
    np.testing.assert_allclose(x2[frames.VEL_BODY], own[1, 3:6], atol=1e-9)
    np.testing.assert_allclose(x2[frames.RATES_BODY], own[1, 9:12], atol=1e-9)
    ref = target.reference(2.0, np.arange(21) * 0.05)
    np.testing.assert_allclose(ref[0], x2, atol=1e-9)
    # Beyond the end of the log the reference continues at constant velocity.
    far = FlightLogTarget(FlightLogTrajectory(alfa, 100.0, 101.0), 0.01)
    far.engage(None, None)
    ref = far.reference(0.5, np.array([0.0, 0.5, 1.0]))
    v_end = far.trajectory.velocity_ned(101.0)[0]
    np.testing.assert_allclose(ref[2, frames.POS] - ref[1, frames.POS], 0.5 * v_end, atol=1e-9)
    assert Placement().anchor_time_s == 0.0


def test_alfa_converts_through_the_q2p_csv_format(alfa_dir, tmp_path):
    from q2p_target_model.flight_log import main

    out = tmp_path / "alfa.csv"
    assert main([str(alfa_dir), str(out), "--end-s", "116"]) == 0
    via_csv = read_q2p_csv(out)
    direct = read_alfa(alfa_dir).until(116.0)
    np.testing.assert_allclose(via_csv.time_s, direct.time_s, atol=1e-6)
    # The 19 Hz velocity stream travels as velocity-only rows.
    np.testing.assert_allclose(via_csv.stream_time_s, direct.stream_time_s, atol=1e-6)
    np.testing.assert_allclose(via_csv.stream_velocity_enu_mps, direct.stream_velocity_enu_mps, atol=1e-6)
    t = np.linspace(1.0, 115.0, 50)
    a = FlightLogTrajectory(via_csv).states_ned(t)
    b = FlightLogTrajectory(direct).states_ned(t)
    np.testing.assert_allclose(a[:, 0:3], b[:, 0:3], atol=1e-4)
    np.testing.assert_allclose(a[:, 3:9], b[:, 3:9], atol=1e-4)
