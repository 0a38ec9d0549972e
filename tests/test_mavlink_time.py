"""The bridge stamps telemetry with the autopilot's own time (bridge.py "State stamps",
telemetry.py AutopilotClock): a starved reader thread that reads a burst late no longer pairs old
states with the time of the late read. ROS-free, on a simulated clock, through real MAVLink bytes."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_mavlink_bridge.bridge import BridgeConfig, BridgeCore
from q2p_mavlink_bridge.mavlink_io import Encoder, FrameParser, mavlink
from q2p_mavlink_bridge.px4_like import Px4LikeConfig, Px4LikeVehicle
from q2p_mavlink_bridge.telemetry import AutopilotClock, ClockOffset
from q2p_vehicle.params import QuadParams

NS = 1_000_000_000
SPEED_MPS = 18.0  # the X8's cruise: the reference moves north at it, and so does the vehicle
BRIDGE_MINUS_AUTOPILOT_S = 1000.0  # the two clocks have nothing in common


def reference_north_m(bridge_t_s: float) -> float:
    """Where the reference (and the carried vehicle) is at a bridge-clock time."""
    return SPEED_MPS * (bridge_t_s - BRIDGE_MINUS_AUTOPILOT_S)


def fly_with_starved_reader(stamp_source: str, stalls_s=((1.0, 1.1), (2.0, 2.1), (2.5, 2.6)), duration_s=3.0,
                            stream_odometry=True, reboot_at_s=None, seed=3, **bridge_config):
    """The vehicle carried north at SPEED_MPS sends its telemetry over a link with 1-3 ms delay; the
    bridge's reader reads every 1 ms except during `stalls_s`, after which it reads the burst.
    Returns [(receive_s, stamp_s, north_m)] per published state (bridge clock) and the core."""
    rng = np.random.default_rng(seed)
    quad = QuadParams()

    def booted(north_m):
        config = Px4LikeConfig(initial_position_ned=(north_m, 0.0, -30.0),
                               initial_velocity_ned=(SPEED_MPS, 0.0, 0.0), stream_odometry=stream_odometry)
        return Px4LikeVehicle(config, quad)  # its clock starts at 0

    vehicle, boot_t_s = booted(0.0), 0.0
    encoder, parser = Encoder(1, 1), FrameParser()
    core = BridgeCore(BridgeConfig(stamp_source=stamp_source, **bridge_config))
    in_flight = []  # (arrival on the bridge's clock, bytes)
    out = []
    step_s = 0.001
    for i in range(1, int(round(duration_s / step_s)) + 1):
        t_s = i * step_s  # since the first boot
        if reboot_at_s is not None and t_s >= reboot_at_s:
            # The autopilot restarts: its clock begins again at 0, the vehicle flies on from there.
            reboot_at_s = None
            vehicle, boot_t_s = booted(SPEED_MPS * t_s), t_s
        for m in vehicle.advance(t_s - boot_t_s):
            in_flight.append((BRIDGE_MINUS_AUTOPILOT_S + t_s + 0.001 + rng.uniform(0.0, 0.002), encoder.encode(m)))
        now_s = BRIDGE_MINUS_AUTOPILOT_S + t_s
        if any(a <= t_s < b for a, b in stalls_s):
            continue  # the reader thread is starved: nothing is read
        arrived = [d for a, d in in_flight if a <= now_s]
        in_flight = [(a, d) for a, d in in_flight if a > now_s]
        for data in arrived:
            for msg in parser.feed(data):
                x = core.on_message(msg, now_s, int(round(now_s * NS)))
                if x is not None:
                    out.append((now_s, core.last_state_stamp_ns / NS, float(x[0])))
    return out, core


def apparent_errors_m(states) -> np.ndarray:
    """|state - reference at the state's stamp|: the vehicle flies the reference exactly, so all of it
    is the stamp's error. The states sent at boot time 0 are left out: 0 means "no time" (the
    autopilot's clock is not up), so they are stamped on receipt."""
    return np.array([abs(north - reference_north_m(stamp_s)) for receive_s, stamp_s, north in states
                     if receive_s > BRIDGE_MINUS_AUTOPILOT_S + 0.01])


@pytest.mark.parametrize("stream_odometry", [True, False])
def test_a_starved_reader_makes_false_error_spikes_only_with_receive_stamps(stream_odometry):
    received, _ = fly_with_starved_reader("receive", stream_odometry=stream_odometry)
    sampled, core = fly_with_starved_reader("autopilot", stream_odometry=stream_odometry)
    err_received, err_sampled = apparent_errors_m(received), apparent_errors_m(sampled)
    print(f"odometry={stream_odometry}: apparent tracking error max {err_received.max():.3f} m with receive "
          f"stamps, {err_sampled.max():.3f} m with autopilot stamps; lateness max "
          f"{core.counters.max_lateness_ms:.1f} ms")
    assert len(received) == len(sampled) > 80  # 30 Hz for 3 s
    # Read 100 ms late, at 18 m/s: up to 1.8 m of error the vehicle never had.
    assert err_received.max() > 1.5
    # Stamped when sampled: what is left is the smallest link delay (1 ms, 18 mm) and time_boot_ms's
    # 1 ms resolution on the LOCAL_POSITION_NED path.
    assert err_sampled.max() < 0.06
    assert 95.0 < core.counters.max_lateness_ms < 105.0
    stamps = np.array([s for _, s, _ in sampled])
    receives = np.array([r for r, _, _ in sampled])
    assert np.all(np.diff(stamps) >= 0.0) and np.all(stamps <= receives + 1e-9)


def test_an_autopilot_reboot_restarts_the_clock_estimate():
    sampled, core = fly_with_starved_reader("autopilot", reboot_at_s=1.5)
    assert core.clock.resets == 1
    err = apparent_errors_m(sampled)
    # Not seen as a reboot, the old offset would map the new clock 1.5 s into the past.
    blind, _ = fly_with_starved_reader("autopilot", reboot_at_s=1.5, clock_reboot_s=1e6)
    err_blind = apparent_errors_m(blind)
    print(f"reboot at 1.5 s: apparent error max {err.max():.3f} m ({len(sampled)} states), "
          f"{err_blind.max():.1f} m if the reboot went unnoticed")
    assert err.max() < 0.06
    assert err_blind.max() > 10.0


# --- the offset estimator on its own ------------------------------------------------------------------
def test_offset_is_the_clock_offset_plus_the_smallest_delay_and_ignores_late_reads():
    rng = np.random.default_rng(7)
    clock = ClockOffset(window_s=2.0)
    offset_ns = 123_456_789_000
    for k in range(1, 3001):  # 3 s at 1 kHz
        ap_ns = k * 1_000_000
        delay_ns = 500_000 + int(rng.uniform(0, 3e6))
        if 1500 <= k < 1600:
            delay_ns += (1600 - k) * 1_000_000  # a 100 ms stall: read in a burst at k = 1600
        mapped = clock.update(ap_ns, ap_ns + offset_ns + delay_ns)
        assert mapped <= ap_ns + offset_ns + delay_ns  # never after it was received
    assert 0 <= clock.offset_ns - offset_ns < 520_000  # the smallest delay seen (>= 0.5 ms)
    assert clock.resets == 0  # late reads are not a reboot


def test_offset_follows_clock_drift_within_the_window():
    clock = ClockOffset(window_s=1.0)
    drift = 50e-6  # the autopilot 50 ppm slow: the offset grows, the oldest sample is the minimum
    worst_ns = 0
    for k in range(1, 20001):  # 20 s at 1 kHz, 1 ms delay each
        ap_ns = k * 1_000_000
        bridge_sampled_ns = int(ap_ns * (1.0 + drift)) + 5 * NS
        mapped = clock.update(ap_ns, bridge_sampled_ns + 1_000_000)
        worst_ns = max(worst_ns, abs(mapped - bridge_sampled_ns - 1_000_000))
    assert worst_ns < 60_000  # 50 ppm over a 1 s window: 50 us
    # Without a window the first offset would stay: 50 ppm x 20 s = 1 ms off at the end.
    stuck = ClockOffset(window_s=1e6)
    for k in range(1, 20001):
        ap_ns = k * 1_000_000
        stuck_mapped = stuck.update(ap_ns, int(ap_ns * (1.0 + drift)) + 5 * NS + 1_000_000)
    assert abs(stuck_mapped - (int(20000 * 1_000_000 * (1.0 + drift)) + 5 * NS + 1_000_000)) > 900_000


def test_reboot_is_a_clock_going_back_and_unix_time_has_its_own_estimate():
    clock = AutopilotClock(window_s=2.0, reboot_s=0.5)

    def attitude(ms):
        return mavlink.MAVLink_attitude_message(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def odometry(us):
        nan21 = [float("nan")] * 21
        return mavlink.MAVLink_odometry_message(us, 1, 12, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan21, nan21)

    assert clock.update(attitude(10_000), 50 * NS) == 50 * NS
    assert clock.update(attitude(10_100), 50 * NS + 150_000_000) == 50 * NS + 100_000_000  # read 50 ms late
    assert clock.update(attitude(9_800), 50 * NS + 160_000_000) == 50 * NS - 200_000_000  # out of order: kept
    assert clock.resets == 0
    # Rebooted: its clock reads 20 ms; the old offset would put this 10 s in the past.
    assert clock.update(attitude(20), 51 * NS) == 51 * NS
    assert clock.resets == 1
    # A Unix-time time_usec is another clock: it neither resets nor disturbs the boot clock's.
    unix_us = 1_700_000_000_000_000
    assert clock.update(odometry(unix_us), 51 * NS + 5_000_000) == 51 * NS + 5_000_000
    assert clock.update(attitude(30), 51 * NS + 12_000_000) == 51 * NS + 10_000_000
    assert clock.resets == 1 and set(clock.offsets) == {"boot", "unix"}
    # A message with no time (0: not yet known) gives none.
    assert clock.update(attitude(0), 52 * NS) is None


def test_published_stamps_never_go_back_when_a_better_offset_turns_up():
    """The first messages arrive late (the offset starts too large); when timely ones come, the
    offset drops, and a state's mapped time could fall before the last published one: held."""
    core = BridgeCore(BridgeConfig())
    q = [1.0, 0.0, 0.0, 0.0]
    nan21 = [float("nan")] * 21
    stamps = []
    for k in range(1, 41):
        ap_us = k * 10_000
        delay_s = 0.030 if k <= 5 else 0.001
        receive_s = 100.0 + ap_us * 1e-6 + delay_s
        sent = mavlink.MAVLink_odometry_message(ap_us, 1, 12, k, 0, 0, q, 0, 0, 0, 0, 0, 0, nan21, nan21)
        (msg,) = FrameParser().feed(Encoder(1, 1).encode(sent))  # as received from the autopilot
        assert core.on_message(msg, receive_s, int(round(receive_s * NS))) is not None
        stamps.append(core.last_state_stamp_ns)
    assert np.all(np.diff(stamps) >= 0)
    assert core.counters.stamps_held >= 1
    # Once timely messages set the offset, states are stamped 1 ms (the delay) after sampling.
    assert stamps[-1] == round((100.0 + 0.400 + 0.001) * NS)
    assert core.status(101.0)["autopilot_clock_resets"] == 0


def test_times_that_are_not_sample_times_are_not_clock_samples():
    """HOME_POSITION's time_usec is when home was set (minutes ago): not a delay, not a reboot."""
    clock = AutopilotClock()
    att = mavlink.MAVLink_attitude_message(600_000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert clock.update(att, 700 * NS) == 700 * NS
    home = mavlink.MAVLink_home_position_message(0, 0, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, time_usec=5_000_000)
    assert clock.update(home, 700 * NS + 1_000_000) is None
    assert clock.resets == 0
