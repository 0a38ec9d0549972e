"""Command schedules: zero-order hold, windows with exact breakpoints, the disturbance builders,
files, and the climbing turn flown on the X8 core."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_target_model.x8 import X8

from q2p_msgs_py import frames
from q2p_target_model import scenarios

TRIM_U = np.array([0.0, 0.0666, 0.1226, 0.0])


def test_zero_order_hold_and_window_breakpoints():
    s = scenarios.pitch_disturbance(TRIM_U, at_s=5.0, duration_s=0.2, fraction=0.5)
    assert s.value_at(-1.0)[1] == pytest.approx(0.0666)
    assert s.value_at(4.999)[1] == pytest.approx(0.0666)
    assert s.value_at(5.0)[1] == -0.5  # nose up is negative elevator
    assert s.value_at(5.1999)[1] == -0.5
    assert s.value_at(5.2)[1] == pytest.approx(0.0666)
    np.testing.assert_array_equal(s.value_at(5.1)[[0, 2, 3]], TRIM_U[[0, 2, 3]])
    offsets, values = s.window(4.5, 1.0)
    np.testing.assert_allclose(offsets, [0.0, 0.5, 0.7, 1.0], atol=1e-12)
    np.testing.assert_allclose(values[:, 1], [0.0666, -0.5, 0.0666, 0.0666])
    # A window starting inside the pulse begins with the pulse value.
    offsets, values = s.window(5.1, 1.0)
    np.testing.assert_allclose(offsets, [0.0, 0.1, 1.0], atol=1e-12)
    assert values[0, 1] == -0.5
    # ZOH of a window reproduces the schedule at every instant of the horizon.
    from q2p_target_model.zoh import zoh_values

    offsets, values = s.window(4.93, 1.0)
    for t in np.linspace(0.0, 0.999, 97):
        np.testing.assert_array_equal(zoh_values(offsets, values, t), s.value_at(4.93 + t))


def test_roll_disturbance_is_negative_aileron():
    s = scenarios.roll_disturbance(TRIM_U, at_s=2.0, duration_s=0.3, fraction=0.4)
    assert s.value_at(2.1)[0] == -0.4 and s.value_at(2.1)[1] == pytest.approx(0.0666)
    assert s.value_at(2.3)[0] == 0.0
    assert scenarios.trim_hold(TRIM_U).value_at(123.0) == pytest.approx(TRIM_U)


def test_schedule_rejects_bad_points():
    with pytest.raises(ValueError):
        scenarios.CommandSchedule(np.array([0.0, 0.0]), np.zeros((2, 4)))
    with pytest.raises(ValueError):
        scenarios.CommandSchedule(np.array([0.0]), np.array([[np.nan, 0, 0, 0]]))


def test_yaml_piecewise_constant_with_trim_words(tmp_path):
    path = tmp_path / "pulse.yaml"
    path.write_text(
        "points:\n"
        "  - {t: 0.0, elevator: trim, throttle: trim}\n"
        "  - {t: 5.0, elevator: -0.5}\n"
        "  - {t: 5.2, elevator: trim, aileron: 0.1}\n"
    )
    s = scenarios.load_schedule(path, trim=TRIM_U)
    np.testing.assert_allclose(s.times_s, [0.0, 5.0, 5.2])
    np.testing.assert_allclose(s.values[1], [0.0, -0.5, 0.1226, 0.0])
    np.testing.assert_allclose(s.values[2], [0.1, 0.0666, 0.1226, 0.0])
    ref = scenarios.pitch_disturbance(TRIM_U)
    for t in (0.0, 5.0, 5.1, 5.2 - 1e-6):
        np.testing.assert_allclose(s.value_at(t), ref.value_at(t))


def test_yaml_sampled_and_csv(tmp_path):
    yml = tmp_path / "sampled.yml"
    yml.write_text("sample_period_s: 0.02\nstart_s: 1.0\nvalues: [[0, 0.1, 0.2, 0], [0.1, 0.1, 0.2, 0], [0.2, 0.1, 0.2, 0]]\n")
    s = scenarios.load_schedule(yml)
    np.testing.assert_allclose(s.times_s, [1.0, 1.02, 1.04])
    assert s.value_at(1.03)[0] == pytest.approx(0.1)
    csv = tmp_path / "seq.csv"
    csv.write_text("# a comment\nelevator,time_s,aileron,throttle,rudder\n0.1,0.0,0.0,0.2,0\n-0.2,1.5,0.3,0.2,0\n")
    s = scenarios.load_schedule(csv)
    np.testing.assert_allclose(s.values, [[0.0, 0.1, 0.2, 0.0], [0.3, -0.2, 0.2, 0.0]])
    np.testing.assert_allclose(s.times_s, [0.0, 1.5])


@pytest.mark.parametrize(
    "text, suffix",
    [
        ("points:\n  - {t: 0.0, elevator: 1.5}\n", ".yaml"),  # out of bounds: rejected, not clipped
        ("points:\n  - {t: 0.0, throttle: -0.1}\n", ".yaml"),
        ("points:\n  - {t: 0.0, elevator: trim}\n", ".yaml"),  # trim word without a trim
        ("points:\n  - {t: 0.0, flaps: 0.1}\n", ".yaml"),
        ("points:\n  - {t: 1.0}\n  - {t: 0.5}\n", ".yaml"),
        ("time_s,aileron,elevator,throttle\n0,0,0,0\n", ".csv"),  # a column missing
        ("x", ".txt"),
    ],
)
def test_bad_files_are_rejected(tmp_path, text, suffix):
    path = tmp_path / f"bad{suffix}"
    path.write_text(text)
    with pytest.raises(ValueError):
        scenarios.load_schedule(path)


@pytest.fixture(scope="module")
def x8():
    return X8.load()


def test_climbing_turn_policy_flies_a_steady_climbing_turn(x8):
    """From level trim, 60 s of the climbing-turn policy at 50 Hz: steady bank, climb rate and
    turn rate after the entry."""
    level = x8.trim(18.0, 200.0)
    turn = x8.trim(18.0, 200.0, bank_rad=np.radians(20), flight_path_rad=np.radians(3))
    policy = scenarios.ClimbingTurnPolicy(turn, level, start_s=0.0, duration_s=60.0)
    x8.set_state_ned(level.state_ned(), level.controls)
    states, x = [], x8.state_ned()
    for k in range(60 * 120):
        if k % 12 == 0:  # the policy runs every 0.1 s
            u = policy.value_at(k * x8.dt_s, x)
        x = x8.step(u)
        states.append(x)
    states = np.array(states)
    t = (np.arange(len(states)) + 1) * x8.dt_s
    steady = t > 20.0
    assert np.abs(states[steady, frames.ROLL] - turn.roll_rad).max() < 0.01
    climb_mps = -(states[-1, frames.DOWN] - states[steady][0, frames.DOWN]) / (t[-1] - t[steady][0])
    assert climb_mps == pytest.approx(18.0 * np.sin(np.radians(3)), rel=0.03)
    yaw = np.unwrap(states[steady, frames.YAW])
    assert (yaw[-1] - yaw[0]) / (t[-1] - t[steady][0]) == pytest.approx(turn.turn_rate_radps, rel=0.03)
    assert np.abs(np.linalg.norm(states[steady, frames.VEL_BODY], axis=1) - 18.0).max() < 0.5  # phugoid settling
    # Open loop, the same feed-forward does not hold the turn (the dutch roll is unstable).
    x8.set_state_ned(level.state_ned(), level.controls)
    open_loop = np.array([x8.step(turn.controls) for _ in range(40 * 120)])
    assert np.abs(open_loop[20 * 120 :, 6] - turn.roll_rad).max() > 0.1
    assert frames.STATE_SIZE == 12
