"""The PX4-like vehicle: PX4's offboard rules, its modes, and its flight physics checked against the
equations (thrust balance, rate response), plus its telemetry read back through the bridge."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_mavlink_bridge.mavlink_io import Encoder, FrameParser, mavlink
from q2p_mavlink_bridge.px4_control import Mixer
from q2p_mavlink_bridge.px4_like import Px4LikeConfig, Px4LikeVehicle
from q2p_mavlink_bridge.telemetry import TelemetryAssembler
from q2p_vehicle.dynamics import body_wrench
from q2p_vehicle.params import QuadParams

from q2p_mavlink_bridge import px4_modes as modes
from q2p_msgs_py import frames

QUAD = QuadParams()
RATES_MASK = 128


def from_companion(msg):
    """msg as the vehicle receives it from the companion (system 1, component 191): its bytes."""
    (received,) = FrameParser().feed(Encoder(1, 191).encode(msg))
    return received


def setpoint(rates=(0.0, 0.0, 0.0), thrust=0.5, mask=RATES_MASK, q=(1.0, 0.0, 0.0, 0.0)):
    return from_companion(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, mask, list(q), *rates, thrust))


def command(cmd, *params):
    p = list(params) + [0.0] * (7 - len(params))
    return from_companion(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p))


def set_mode(main, sub=0):
    return command(mavlink.MAV_CMD_DO_SET_MODE, float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), main, sub)


def ack_result(replies):
    assert len(replies) == 1 and replies[0].get_type() == "COMMAND_ACK"
    return replies[0].result


def stream(vehicle, t0, t1, period=0.02, **kw):
    t = t0
    while t < t1 - 1e-9:
        vehicle.handle(setpoint(**kw), t)
        vehicle.advance(t)
        t = round(t + period, 9)
    return t


def offboard_armed_vehicle(**config):
    v = Px4LikeVehicle(Px4LikeConfig(**config), QUAD)
    t = stream(v, 0.0, 1.2, thrust=QUAD.hover_fraction)
    assert ack_result(v.handle(set_mode(modes.MAIN_OFFBOARD), t)) == mavlink.MAV_RESULT_ACCEPTED
    assert ack_result(v.handle(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), t)) == mavlink.MAV_RESULT_ACCEPTED
    return v, t


# --- PX4's rules ----------------------------------------------------------------------------------
def test_offboard_refused_until_one_second_of_setpoints():
    v = Px4LikeVehicle(Px4LikeConfig(), QUAD)
    assert ack_result(v.handle(set_mode(modes.MAIN_OFFBOARD), 0.0)) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    t = stream(v, 0.0, 0.9)
    assert ack_result(v.handle(set_mode(modes.MAIN_OFFBOARD), t)) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    # A gap longer than 0.5 s restarts the count.
    t = stream(v, t + 0.6, t + 0.6 + 0.9)
    assert ack_result(v.handle(set_mode(modes.MAIN_OFFBOARD), t)) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    t = stream(v, t, t + 0.2)
    assert ack_result(v.handle(set_mode(modes.MAIN_OFFBOARD), t)) == mavlink.MAV_RESULT_ACCEPTED
    assert v.in_offboard and v.stats.offboard_refusals == 3


def test_offboard_left_after_com_of_loss_t():
    v, t = offboard_armed_vehicle(offboard_loss_timeout_s=1.0, offboard_loss_mode="position")
    last = t
    v.advance(last + 0.95)
    assert v.in_offboard
    v.advance(last + 1.05)
    assert v.mode_name == "POSCTL" and v.stats.offboard_losses == 1


def test_heartbeat_carries_px4_custom_mode_and_armed_flag():
    v, t = offboard_armed_vehicle()
    hb = v.heartbeat()
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4 and hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert modes.decode_custom_mode(hb.custom_mode) == (modes.MAIN_OFFBOARD, 0)
    assert hb.custom_mode == 6 << 16
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert ack_result(v.handle(set_mode(modes.MAIN_AUTO, modes.SUB_AUTO_LOITER), t)) == mavlink.MAV_RESULT_ACCEPTED
    assert modes.decode_custom_mode(v.heartbeat().custom_mode) == (4, 3)


def test_unknown_command_unsupported_and_message_interval_applies():
    v = Px4LikeVehicle(Px4LikeConfig(telemetry_rate_hz=50.0), QUAD)
    assert ack_result(v.handle(command(mavlink.MAV_CMD_NAV_TAKEOFF), 0.0)) == mavlink.MAV_RESULT_UNSUPPORTED
    assert ack_result(
        v.handle(command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(mavlink.MAVLINK_MSG_ID_ODOMETRY), 1e5), 0.0)
    ) == mavlink.MAV_RESULT_ACCEPTED
    counts = {}
    for i in range(1, 1000):
        for m in v.advance(i * 0.001):
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts["ODOMETRY"] == pytest.approx(10, abs=1)
    assert counts["LOCAL_POSITION_NED"] == pytest.approx(50, abs=1)
    assert counts["HEARTBEAT"] == 1


def test_mode_numbers_and_names_are_pymavlinks():
    from pymavlink import mavutil

    for name, (_base, main, sub) in mavutil.px4_map.items():
        custom_mode = modes.encode_custom_mode(main, sub)
        assert modes.decode_custom_mode(custom_mode) == (main, sub)
        assert modes.mode_name(main, sub) == mavutil.interpret_px4_mode(0, custom_mode) == name
    assert modes.FAILSAFE_MODES == {"hold": (4, 3), "position": (3, 0), "land": (4, 6)}
    assert modes.mode_name(4, 1) == "UNKNOWN(main4.sub1)"  # AUTO.READY: pymavlink has no name


# --- physics --------------------------------------------------------------------------------------
def test_mixer_inverts_the_allocation():
    mixer = Mixer(QUAD)
    u = np.array([0.4, 0.6, 0.55, 0.45])
    wrench = np.array(body_wrench(u, QUAD))  # the dynamics' equations, not the matrix the mixer inverts
    assert np.allclose(mixer.motors(wrench[0], wrench[1:]), u)


def test_collective_thrust_accelerates_as_newton_says():
    """Offboard thrust t gives T = 4 t T_max; with linear drag, w(t) follows the 1-D ODE exactly."""
    v, t = offboard_armed_vehicle(motor_time_constant_s=0.0)
    thrust = 0.6
    v.x_ned[frames.VEL_BODY] = 0.0
    w0 = 0.0
    sim_start_s = v.sim_time_s  # the new thrust applies from the last integrated step on
    t_end = stream(v, t, t + 1.0, thrust=thrust)
    m, g, kz = QUAD.mass_kg, QUAD.gravity_mps2, QUAD.linear_drag_n_per_mps[2]
    a0 = g - thrust * 4.0 * QUAD.max_thrust_per_motor_n / m  # NED down acceleration at w = 0
    w_inf = a0 * m / kz
    elapsed = v.sim_time_s - sim_start_s
    w_expected = w_inf + (w0 - w_inf) * np.exp(-kz * elapsed / m)
    print(f"climb: w = {v.x_ned[frames.VEL_W]:.4f} m/s after {elapsed:.3f} s, analytic {w_expected:.4f}")
    assert v.x_ned[frames.VEL_W] == pytest.approx(w_expected, rel=0.01)
    assert abs(v.x_ned[frames.ROLL]) < 1e-6 and abs(v.x_ned[frames.PITCH]) < 1e-6
    assert t_end > t


def test_rate_step_is_tracked_by_the_rate_loop():
    v, t = offboard_armed_vehicle()
    roll_rate = 1.0
    t_step = t
    rates_seen, times = [], []
    while t < t_step + 0.4:
        v.handle(setpoint(rates=(roll_rate, 0.0, 0.0), thrust=QUAD.hover_fraction), t)
        v.advance(t)
        rates_seen.append(v.x_ned[frames.RATE_P])
        times.append(t - t_step)
        t = round(t + 0.004, 9)
    rates_seen, times = np.array(rates_seen), np.array(times)
    rise_s = times[np.argmax(rates_seen > 0.63 * roll_rate)]
    print(f"roll-rate step: 63 % after {rise_s * 1000:.0f} ms, final {rates_seen[-1]:.3f} rad/s")
    assert 0.02 < rise_s < 0.12  # the rate loop's time constant, 1/30 s, plus the motors' 20 ms
    assert rates_seen[-1] == pytest.approx(roll_rate, abs=0.03)
    # The attitude is the integral of the rate (roll only, small pitch/yaw coupling).
    assert v.x_ned[frames.ROLL] == pytest.approx(np.trapezoid(rates_seen, times), abs=0.02)


def test_hold_mode_keeps_position():
    v = Px4LikeVehicle(Px4LikeConfig(start_armed=True, initial_mode="hold"), QUAD)
    start = v.x_ned[frames.POS].copy()
    v.x_ned[frames.VEL_U] = 2.0  # a push forward
    for i in range(1, 2001):
        v.advance(i * 0.004)
    assert np.linalg.norm(v.x_ned[frames.POS] - start) < 0.3
    assert np.linalg.norm(v.x_ned[frames.VEL_BODY]) < 0.1


def test_disarmed_vehicle_stands_still():
    v = Px4LikeVehicle(Px4LikeConfig(), QUAD)
    start = v.x_ned.copy()
    v.advance(2.0)
    assert np.array_equal(v.x_ned, start)


# --- telemetry through bytes ------------------------------------------------------------------------
@pytest.mark.parametrize("odometry", [True, False])
def test_telemetry_decodes_to_the_vehicle_state(odometry):
    v, t = offboard_armed_vehicle(stream_odometry=odometry)
    t = stream(v, t, t + 0.5, rates=(0.3, -0.2, 0.4), thrust=0.55)
    encoder, parser, telemetry = Encoder(1, 1), FrameParser(), TelemetryAssembler()
    state = None
    for m in v.advance(t + 0.1):
        for decoded in parser.feed(encoder.encode(m)):
            x = telemetry.update(decoded, t)
            state = x if x is not None else state
    assert telemetry.source == ("odometry" if odometry else "local_position")
    assert state is not None
    assert np.allclose(state, v.x_ned, atol=1e-5)  # float32 on the wire


def test_carried_until_armed_in_offboard_then_own_physics():
    v = Px4LikeVehicle(Px4LikeConfig(), QUAD)
    v_ned = np.array([18.0, 0.0, 0.0])
    assert v.carry([0.0, 0.0, -100.0], v_ned, 0.0)
    t = stream(v, 0.0, 1.2, thrust=QUAD.hover_fraction)
    # Carried at constant velocity between updates, even though disarmed.
    assert v.x_ned[frames.NORTH] == pytest.approx(18.0 * v.sim_time_s, abs=1e-6)
    v.handle(set_mode(modes.MAIN_OFFBOARD), t)
    v.handle(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), t)
    north_at_release, sim_at_release = v.x_ned[frames.NORTH], v.sim_time_s
    t = stream(v, t, t + 0.5, thrust=QUAD.hover_fraction)
    assert v.released and not v.carry([0.0, 0.0, -100.0], v_ned, 0.0)
    # Level at hover thrust, only drag acts along north: u(t) = u0 exp(-k t / m).
    k_per_s = QUAD.linear_drag_n_per_mps[0] / QUAD.mass_kg
    elapsed = v.sim_time_s - sim_at_release
    expected_m = 18.0 / k_per_s * (1.0 - np.exp(-k_per_s * elapsed))
    assert v.x_ned[frames.NORTH] - north_at_release == pytest.approx(expected_m, rel=0.01)
    assert v.x_ned[frames.VEL_U] == pytest.approx(18.0 * np.exp(-k_per_s * elapsed), rel=0.01)


def test_hold_from_cruise_speed_brakes_without_losing_height():
    """The failsafe hold entered at the X8's 18 m/s: the vehicle stops and keeps its height."""
    v = Px4LikeVehicle(Px4LikeConfig(start_armed=True, initial_mode="hold"), QUAD)
    v.x_ned[frames.VEL_U] = 18.0
    v.enter_mode(modes.MAIN_POSCTL, 0)  # hold where the mode is entered
    start = v.x_ned[frames.POS].copy()
    heights = []
    for i in range(1, 2501):
        v.advance(i * 0.004)
        heights.append(v.x_ned[frames.DOWN])
    assert np.max(np.abs(np.array(heights) - start[2])) < 2.0
    assert np.linalg.norm(v.x_ned[frames.VEL_BODY]) < 0.5
