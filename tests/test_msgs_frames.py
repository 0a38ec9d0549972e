"""q2p_msgs_py.frames: NED/FRD <-> ENU/FLU, checked against geometry, not against itself."""

import numpy as np
import pytest

from q2p_msgs_py import frames


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-50.0, 50.0, size=(n, 12))
    x[:, 6] = rng.uniform(-np.pi, np.pi, n)
    x[:, 7] = rng.uniform(-1.5, 1.5, n)  # away from the Euler singularity at +-90 deg
    x[:, 8] = rng.uniform(-np.pi, np.pi, n)
    return x


def test_state_round_trip_1000_random_states():
    x_ned = random_states(1000)
    back = frames.state_enu_to_ned(frames.state_ned_to_enu(x_ned))
    diff = back - x_ned
    diff[:, 6:9] = frames.wrap_angle_rad(diff[:, 6:9])
    assert np.max(np.abs(diff)) < 1e-12


def test_level_north_is_yaw_plus_90_in_enu():
    roll, pitch, yaw = frames.euler_ned_frd_to_enu_flu(0.0, 0.0, 0.0)
    assert np.degrees(yaw) == pytest.approx(90.0)
    assert roll == 0.0 and pitch == 0.0
    # Heading east (NED yaw +90) is ENU yaw 0; heading west is +-180.
    assert frames.euler_ned_frd_to_enu_flu(0.0, 0.0, np.pi / 2)[2] == pytest.approx(0.0)
    assert abs(frames.euler_ned_frd_to_enu_flu(0.0, 0.0, -np.pi / 2)[2]) == pytest.approx(np.pi)


def test_position_axes():
    # 1 m north, 2 m east, 3 m down -> x east 2, y north 1, z up -3.
    assert np.allclose(frames.ned_to_enu_position([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])


def test_body_rates_frd_to_flu():
    p, q, r = 0.1, -0.2, 0.3
    assert np.allclose(frames.frd_to_flu_vector([p, q, r]), [p, -q, -r])
    x = np.zeros(12)
    x[9:12] = p, q, r
    assert np.allclose(frames.state_ned_to_enu(x)[9:12], [p, -q, -r])


def test_nose_up_is_negative_pitch_about_flu_y():
    # Nose up in FRD (theta > 0) points the FLU nose (x) upward in ENU.
    rot_ned = frames.euler_to_rotation(0.0, 0.3, 0.0)
    q = frames.quat_ned_frd_to_enu_flu(frames.euler_to_quat_wxyz(0.0, 0.3, 0.0))
    nose_enu = frames.quat_to_rotation(q) @ np.array([1.0, 0.0, 0.0])
    assert nose_enu[2] > 0.0  # up
    assert nose_enu[1] > 0.0  # still north
    nose_ned = rot_ned @ np.array([1.0, 0.0, 0.0])
    assert np.allclose(nose_enu, frames.ned_to_enu_position(nose_ned))


def test_quaternion_conversion_agrees_with_rotation_matrices():
    x = random_states(200, seed=1)
    t_enu_ned = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    t_frd_flu = np.diag([1.0, -1.0, -1.0])
    for roll, pitch, yaw in x[:, 6:9]:
        r_ned_frd = frames.euler_to_rotation(roll, pitch, yaw)
        r_enu_flu = t_enu_ned @ r_ned_frd @ t_frd_flu
        q = frames.quat_ned_frd_to_enu_flu(frames.euler_to_quat_wxyz(roll, pitch, yaw))
        assert np.allclose(frames.quat_to_rotation(q), r_enu_flu, atol=1e-12)
        # and the Euler shortcut describes the same rotation
        e = frames.euler_ned_frd_to_enu_flu(roll, pitch, yaw)
        assert np.allclose(frames.euler_to_rotation(*e), r_enu_flu, atol=1e-12)


def test_euler_quaternion_matrix_consistency():
    for roll, pitch, yaw in random_states(100, seed=2)[:, 6:9]:
        q = frames.euler_to_quat_wxyz(roll, pitch, yaw)
        assert np.allclose(frames.quat_to_rotation(q), frames.euler_to_rotation(roll, pitch, yaw), atol=1e-12)
        back = frames.quat_to_euler(q)
        assert np.allclose(frames.wrap_angle_rad(np.array(back) - [roll, pitch, yaw]), 0.0, atol=1e-9)


def test_world_velocity_of_pitched_aircraft_climbs():
    x = np.zeros(12)
    x[3] = 18.0
    x[7] = 0.1  # nose up
    v_ned = frames.velocity_world_from_state_ned(x)
    assert v_ned[2] < 0.0  # climbing: down velocity negative
    assert np.linalg.norm(v_ned) == pytest.approx(18.0)
