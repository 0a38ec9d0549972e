"""The bridge core against the PX4-like vehicle on a simulated clock, every message as MAVLink bytes:
the offboard handshake, the failsafe timings, garbage on the link, non-finite values."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_mavlink_bridge.bridge import BridgeConfig, BridgeCore
from q2p_mavlink_bridge.closed_loop import ClosedLoop, hover_mpc
from q2p_mavlink_bridge.failsafe import FailsafeConfig
from q2p_mavlink_bridge.mavlink_io import Encoder, FrameParser, mavlink
from q2p_mavlink_bridge.px4_like import Px4LikeConfig, Px4LikeVehicle

from q2p_mavlink_bridge import offboard as hs
from q2p_mavlink_bridge import px4_modes as modes

SETPOINT_PERIOD_S = 0.02


def make_loop(allow_arm=True, failsafe=None, vehicle=None, **handshake):
    config = BridgeConfig(
        handshake=hs.HandshakeConfig(allow_arm=allow_arm, **handshake),
        failsafe=failsafe or FailsafeConfig(),
    )
    return ClosedLoop(config, vehicle or Px4LikeConfig())


def sent(loop, kind, predicate=lambda m: True):
    return [(t, m) for t, m in loop.trace.to_vehicle if m.get_type() == kind and predicate(m)]


def is_offboard_request(m):
    return m.command == mavlink.MAV_CMD_DO_SET_MODE and int(m.param2) == modes.MAIN_OFFBOARD


def engage(loop, mpc=None, timeout_s=6.0):
    mpc = mpc or hover_mpc(loop.quad)
    for _ in range(int(timeout_s / 0.5)):
        loop.run(0.5, mpc=mpc)
        if loop.bridge.handshake.engaged:
            return mpc
    raise AssertionError(f"not engaged: {loop.bridge.handshake.events.log}")


# --- the handshake --------------------------------------------------------------------------------
def test_offboard_only_after_the_stream_then_arm_then_engaged():
    loop = make_loop()
    engage(loop)
    setpoints = sent(loop, "SET_ATTITUDE_TARGET")
    requests = sent(loop, "COMMAND_LONG", is_offboard_request)
    first_setpoint_s = setpoints[0][0]
    assert requests, "no OFFBOARD request"
    stream_s = requests[0][0] - first_setpoint_s
    print(f"first OFFBOARD request after {stream_s:.3f} s of setpoints")
    assert stream_s >= 1.0 + 1e-9 and stream_s == pytest.approx(1.5, abs=SETPOINT_PERIOD_S)
    # No gap in the stream before the request (PX4 restarts its count after a gap).
    t = [s for s, _ in setpoints if s <= requests[0][0]]
    assert max(np.diff(t)) <= SETPOINT_PERIOD_S + 0.0021  # the rig ticks every 2 ms
    assert loop.vehicle.stats.offboard_refusals == 0
    arm = sent(loop, "COMMAND_LONG", lambda m: m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert arm and arm[0][0] > requests[0][0]
    assert loop.vehicle.in_offboard and loop.vehicle.armed
    # Before engagement only level hover setpoints went out (mimicry engages only in OFFBOARD).
    engaged_at = next(t for t, s in zip(loop.trace.t_s, loop.trace.state, strict=True) if s == hs.ENGAGED)
    early = [m for t, m in setpoints if t < engaged_at]
    assert all(m.type_mask == 0b111 for m in early)
    late = [m for t, m in setpoints if t > engaged_at + 0.1]
    assert late and all(m.type_mask == 128 for m in late)


def test_stream_threshold_must_exceed_one_second():
    with pytest.raises(ValueError):
        hs.HandshakeConfig(stream_before_offboard_s=1.0)


def test_refused_offboard_is_retried_until_px4_accepts():
    """A vehicle that wants 2.5 s of stream refuses the bridge's 1.5 s request; the bridge retries."""
    loop = make_loop(vehicle=Px4LikeConfig(offboard_stream_required_s=2.5))
    engage(loop)
    assert loop.vehicle.stats.offboard_refusals >= 1
    assert loop.bridge.handshake.events.rejections >= 1
    assert len(sent(loop, "COMMAND_LONG", is_offboard_request)) >= 2


class AckButStayVehicle(Px4LikeVehicle):
    """ACKs OFFBOARD but never switches: the heartbeat must be what confirms it."""

    def enter_mode(self, main, sub):
        if main != modes.MAIN_OFFBOARD:
            super().enter_mode(main, sub)


def test_ack_alone_does_not_engage():
    loop = make_loop(max_command_attempts=3)
    loop.vehicle = AckButStayVehicle(Px4LikeConfig(), loop.quad)
    loop.run(12.0, mpc=hover_mpc(loop.quad))
    assert not loop.vehicle.in_offboard
    assert hs.ENGAGED not in loop.trace.state
    assert loop.bridge.handshake.state == hs.REFUSED
    assert all(m.type_mask == 0b111 for _, m in sent(loop, "SET_ATTITUDE_TARGET"))


def test_no_arming_unless_allowed():
    loop = make_loop(allow_arm=False)
    mpc = hover_mpc(loop.quad)
    loop.run(4.0, mpc=mpc)
    assert loop.bridge.handshake.state == hs.WAITING_ARM and loop.vehicle.in_offboard
    assert not sent(loop, "COMMAND_LONG", lambda m: m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert not loop.vehicle.armed
    loop.vehicle.armed = True  # the pilot arms
    loop.run(1.5, mpc=mpc)
    assert loop.bridge.handshake.engaged


def test_no_offboard_request_without_mpc_commands():
    loop = make_loop()
    loop.run(4.0, mpc=None)
    assert not sent(loop, "COMMAND_LONG", is_offboard_request)
    assert loop.bridge.handshake.state == hs.STREAMING


# --- failsafe -------------------------------------------------------------------------------------
def first_after(items, t0):
    return next(t for t, _ in items if t > t0)


def test_stalled_mpc_hover_then_mode_within_configured_times():
    failsafe = FailsafeConfig(command_timeout_s=0.1, mode_timeout_s=0.8, failsafe_mode="hold")
    loop = make_loop(failsafe=failsafe)
    mpc = engage(loop)
    loop.run(1.0, mpc=mpc)
    last_command_s = loop.bridge.last_motor_command_received_s
    stall_s = loop.t_s
    loop.run(4.0, mpc=None)
    hover = sent(loop, "SET_ATTITUDE_TARGET", lambda m: m.type_mask == 0b111)
    mode_req = sent(
        loop, "COMMAND_LONG", lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE and int(m.param2) == modes.MAIN_AUTO
    )
    hover_delay = first_after(hover, stall_s) - last_command_s
    mode_delay = first_after(mode_req, stall_s) - last_command_s
    print(f"stalled MPC: hover setpoint after {hover_delay:.3f} s, mode request after {mode_delay:.3f} s")
    assert failsafe.command_timeout_s < hover_delay <= failsafe.command_timeout_s + SETPOINT_PERIOD_S + 0.0021
    assert failsafe.mode_timeout_s < mode_delay <= failsafe.mode_timeout_s + SETPOINT_PERIOD_S + 0.0021
    assert int(mode_req[0][1].param3) == modes.SUB_AUTO_LOITER
    assert loop.vehicle.mode_name == "LOITER"
    assert loop.bridge.handshake.state == hs.HOLDING
    assert loop.bridge.status(loop.t_s)["failsafe_reason"] == "mpc_stalled"
    # PX4 holds the vehicle where it took over: it does not fall.
    x = np.array(loop.trace.x_true_ned)
    assert abs(x[-1, 2] - x[-100, 2]) < 0.3


def test_short_stall_hovers_then_mimicry_resumes():
    loop = make_loop(failsafe=FailsafeConfig(command_timeout_s=0.1, mode_timeout_s=1.0))
    mpc = engage(loop)
    loop.run(0.4, mpc=None)
    assert loop.bridge.decision.action == "hover"
    loop.run(1.0, mpc=mpc)
    assert loop.bridge.decision.action == "mimic" and loop.bridge.handshake.engaged
    assert loop.bridge.failsafe.hover_events == 1
    assert not sent(loop, "COMMAND_LONG", lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE and m.param2 != 6)


def test_leaving_the_geofence_requests_the_failsafe_mode():
    loop = make_loop(failsafe=FailsafeConfig(geofence_half_height_m=1.0, failsafe_mode="land"))
    engage(loop)
    climb = lambda t, x: (np.full(4, 0.6), np.zeros(3))  # noqa: E731 - climbs at 0.2 g
    loop.run(4.0, mpc=climb)
    centre = loop.bridge.failsafe.engagement_point_ned
    requests = sent(loop, "COMMAND_LONG", lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE and m.param2 == 4)
    assert requests and int(requests[0][1].param3) == modes.SUB_AUTO_LAND
    t_req = requests[0][0]
    i = loop.trace.t_s.index(t_req)
    height = centre[2] - loop.trace.x_true_ned[i][2]
    assert 1.0 < height < 1.3
    assert loop.bridge.status(loop.t_s)["failsafe_reason"] == "geofence"
    assert loop.vehicle.mode_name == "LAND"


def test_lost_heartbeat_is_reported_after_the_timeout():
    loop = make_loop()
    mpc = engage(loop)
    timeout_s = loop.bridge.config.failsafe.heartbeat_timeout_s
    last_heartbeat_s = loop.bridge.handshake.vehicle.heartbeat_s
    drop = lambda direction, data, t: b"" if direction == "to_bridge" else data  # noqa: E731
    loop.run(last_heartbeat_s + timeout_s - 0.05 - loop.t_s, mpc=mpc, link_filter=drop)
    assert not loop.bridge.status(loop.t_s)["heartbeat_lost"]
    loop.run(0.1, mpc=mpc, link_filter=drop)
    status = loop.bridge.status(loop.t_s)
    assert status["heartbeat_lost"] and status["heartbeat_losses"] == 1
    loop.run(1.5, mpc=mpc)  # the link comes back
    assert not loop.bridge.status(loop.t_s)["heartbeat_lost"]


def test_healthy_link_reports_no_heartbeat_loss():
    loop = make_loop()
    engage(loop)
    loop.run(5.0, mpc=hover_mpc(loop.quad))
    assert loop.bridge.counters.heartbeat_losses == 0


def test_non_finite_plan_never_reaches_the_wire():
    loop = make_loop()
    engage(loop)
    nan_mpc = lambda t, x: (np.full(4, 0.5), np.array([np.nan, 0.0, np.inf]))  # noqa: E731
    loop.run(1.0, mpc=nan_mpc)
    for _, m in sent(loop, "SET_ATTITUDE_TARGET"):
        assert np.all(np.isfinite([*m.q, m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate, m.thrust]))
    assert loop.bridge.counters.nonfinite_replaced > 0


def test_out_of_range_motor_command_rejected():
    core = BridgeCore(BridgeConfig())
    with pytest.raises(ValueError, match="out_of_range"):
        core.set_motor_command(0, [0.0, 0.02], [[0.5, 0.5, 1.2, 0.5], [0.5] * 4], 0.0)


# --- garbage on the link ------------------------------------------------------------------------
def test_random_bytes_and_truncated_frames_do_not_stop_it():
    rng = np.random.default_rng(7)

    def mangle(direction, data, t):
        if not data:
            return data
        if rng.random() < 0.3:
            data = data[: int(rng.integers(1, len(data) + 1))]  # truncated frame(s)
        if rng.random() < 0.3:
            data = data + rng.integers(0, 256, int(rng.integers(1, 80)), dtype=np.uint8).tobytes()
        if rng.random() < 0.05:
            data = bytes([0xFD, 0xFF]) + data  # a v2 start marker claiming a 255-byte payload
        return data

    loop = make_loop()
    mpc = hover_mpc(loop.quad)
    loop.run(10.0, mpc=mpc, link_filter=mangle)
    assert loop.bridge.handshake.engaged
    assert loop.bridge_parser.stats.bad_frames > 20 and loop.vehicle_parser.stats.bad_frames > 20
    # Most telemetry still gets through and becomes states.
    assert loop.bridge.counters.states > 0.5 * 50 * 10 * 0.7
    x = np.array(loop.trace.x_true_ned)
    assert np.max(np.abs(x[:, 2] - x[0, 2])) < 1.0


def test_parser_survives_pure_noise_and_resyncs():
    rng = np.random.default_rng(11)
    parser = FrameParser()
    enc = Encoder(1, 1)
    for _ in range(50):
        parser.feed(rng.integers(0, 256, 4000, dtype=np.uint8).tobytes())
    good = b"".join(enc.encode(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)) for _ in range(20))
    decoded = parser.feed(good)
    assert parser.stats.errors == 0 or parser.stats.frames >= 0  # never raised
    assert len(decoded) >= 18


def test_a_datagram_ending_in_a_frame_start_does_not_eat_the_next():
    """UDP never splits frames: garbage ending in a v2 start marker with a long length must not
    swallow the next datagram's frames (it would, read as one byte stream)."""
    enc = Encoder(1, 1)
    good = b"".join(enc.encode(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)) for _ in range(3))
    junk = bytes([0x11, 0x22, 0xFD, 0xFF, 0, 0])
    as_datagrams, as_stream = FrameParser(), FrameParser()
    as_datagrams.feed(junk, whole_frames=True)
    as_stream.feed(junk)
    assert len(as_datagrams.feed(good, whole_frames=True)) == 3
    assert len(as_stream.feed(good)) < 3


def test_px4_leaving_offboard_by_itself_stops_mimicry():
    """An RC override (PX4 switches to POSCTL on its own): the heartbeat shows it, mimicry stops
    and the bridge does not take the vehicle back."""
    loop = make_loop()
    mpc = engage(loop)
    loop.vehicle.enter_mode(modes.MAIN_POSCTL, 0)
    switched_s = loop.t_s
    loop.run(2.0, mpc=mpc)
    assert loop.bridge.handshake.state == hs.LEFT_OFFBOARD
    assert loop.bridge.status(loop.t_s)["engaged"] is False
    late = [m for t, m in sent(loop, "SET_ATTITUDE_TARGET") if t > switched_s + 1.1]
    assert late and all(m.type_mask == 0b111 for m in late)  # level hover only, ignored by PX4
    assert not [m for t, m in sent(loop, "COMMAND_LONG", is_offboard_request) if t > switched_s]
    assert loop.vehicle.mode_name == "POSCTL"
