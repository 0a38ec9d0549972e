"""The bridge's core: MPC output -> SET_ATTITUDE_TARGET, autopilot telemetry -> 12-state, with the
offboard handshake and the failsafe. No ROS import and no I/O: messages in, messages out, so the
same code runs in the node and, against the PX4-like vehicle, in plain-pytest closed loops.

Why body rates + collective thrust stand in for the MPC's motor commands
-----------------------------------------------------------------------
PX4 (since v1.14) takes no direct motor commands over MAVLink. For a quad X the four motor
thrusts and (collective thrust, roll, pitch, yaw torque) are related by an invertible 4x4 matrix,
so the MPC's u = [T0..T3] is exactly a collective thrust plus three body torques. The collective
thrust is passed on through the thrust map (thrust_map.py). The torques are not passed on as such:
the MPC's plan says which body rates they produce, and PX4's rate loop (250 Hz and more, bandwidth
~20-30 rad/s) generates whatever torque makes the vehicle follow those rates. As long as the rate
loop is much faster than what the MPC plans (the X8 mimicry asks for rate changes over tenths of a
second), the vehicle flies the planned rates and thrust, which is what the MPC predicted its motors
would do; model errors in inertia or motor constants are even corrected by the rate loop.
What it costs:
- a lag: the rate loop's response (~1/bandwidth, 30-50 ms) sits between the plan and the vehicle.
  The rate setpoint is taken `rate_lookahead_s` ahead in the plan: the plan's first point is the
  measured state, so its rates are today's rates and a zero lookahead commands no change at all
  (measured: the rehearsal loop diverges); the rates at the end of the first control interval
  (T/N = 50 ms) are what the MPC's first motor command was meant to produce (closed_loop.py with the
  t2p-MPC: climbing turn max error 0.19 / 0.13 / 0.17 m at 20 / 50 / 100 ms lookahead);
- the MPC no longer sees single-motor saturation: PX4's mixer decides what gives way (collective
  thrust before roll/pitch), so the MPC's motor bounds are only an approximation of PX4's limits;
- the thrust depends on the thrust map's hover calibration (PX4 hover thrust, THR_MDL_FAC): a
  wrong hover value is a constant vertical force error the MPC has to close on position;
- the rates are the MPC's open-loop prediction: if the plan is stale, PX4 still tracks it, hence
  the failsafe on command age.

Plan timing. Rates are read from the plan by time since its stamp, so the stamp must be the time
of the state the plan starts from. mpc_node stamps its command and plan with the stamp of the
odometry it solved from (reading its reference at that time too), so the bridge reads both from
their stamp. Stamped with the solve time instead, a plan that starts from older odometry makes the
loop lag. Measured with closed_loop.py (t2p-MPC, climbing turn, MPC 50 Hz, 20 ms command latency):
max error 0.09 m with a fresh state, 0.46 m at 20 ms and 0.84 m at 40 ms staleness, pitch swings
to -53 deg, back to 0.09 m with the output stamped at the state's time; a 12 Hz MPC with a 40 ms
old state and 40 ms late answers tracks to 0.44 m stamped at the state's time, 1.9 m stamped at the
solve time (tests/test_mavlink_rehearsal_loop.py).

State stamps. With `stamp_source: autopilot` (the default) a state is stamped with the time the
autopilot sampled it, mapped to the bridge's clock (telemetry.py, AutopilotClock): the receive stamp
the caller gives minus how late the message was read beyond the smallest delay seen. A reader
thread starved for 100 ms that then reads a burst publishes the burst's states with the times they
were sampled at; stamped at the receive time (`stamp_source: receive`) they would all carry the
time of the late read, and anything that compares them with a moving reference at their stamps (the
MPC, the report's tracking error) would see an error of speed x lateness (1.8 m at 18 m/s and
100 ms) that the vehicle never had (tests/test_mavlink_time.py). Published stamps never go back
(a regression under `clock_reboot_s` is held at the last stamp and counted).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from q2p_msgs_py.params import ParamConfig, config_field, param_field
from q2p_msgs_py.validation import OUT_OF_RANGE, MessageRejected
from q2p_msgs_py.wire import NS_PER_S
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames

from . import offboard as hs
from . import px4_modes as modes
from .failsafe import HOVER, MIMIC, MODE, Decision, Failsafe, FailsafeConfig, finite_or_none
from .mavlink_io import mavlink
from .telemetry import AutopilotClock, TelemetryAssembler
from .thrust_map import ThrustMap, ThrustMapConfig

# SET_ATTITUDE_TARGET type masks, from the dialect's ATTITUDE_TARGET_TYPEMASK_* bits.
TYPE_MASK_RATES_AND_THRUST = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE  # body rates + thrust
TYPE_MASK_ATTITUDE_AND_THRUST = (  # body rates ignored: attitude + thrust
    mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
REQUESTED_STREAMS = (
    mavlink.MAVLINK_MSG_ID_ODOMETRY,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
)
STAMP_SOURCES = ("autopilot", "receive")
INTERVAL_RETRY_S = 2.0
INTERVAL_ATTEMPTS = 3


@dataclass(frozen=True)
class BridgeConfig(ParamConfig):
    """Every parameter mavlink_bridge_node declares (the link's and the core's), written once."""

    connection: str = param_field("udpin:127.0.0.1:14540", "MAVLink link: udpin:HOST:PORT, udpout:HOST:PORT, "
                                  "tcp:HOST:PORT or serial:/dev/DEVICE:BAUD")
    allow_remote_host: bool = param_field(False, "allow a non-loopback host in `connection` (the field link)")
    system_id: int = param_field(1, "this bridge's MAVLink system id", 1, 255)
    component_id: int = param_field(191, "this bridge's MAVLink component id (191 = onboard computer)", 1, 255)
    target_system: int = param_field(1, "the autopilot's system id", 1, 255)
    target_component: int = param_field(1, "the autopilot's component id", 1, 255)
    setpoint_rate_hz: float = param_field(50.0, "SET_ATTITUDE_TARGET rate [Hz] (PX4 needs > 2 Hz; >= 50 here)",
                                          50.0, 500.0)
    telemetry_rate_hz: float = param_field(50.0, "rate asked of the autopilot for ODOMETRY/ATTITUDE_QUATERNION/"
                                           "LOCAL_POSITION_NED [Hz]", 1.0, 500.0)
    poll_rate_hz: float = param_field(200.0, "how often a tcp/serial link is read [Hz] (UDP is read as datagrams "
                                      "arrive)", 10.0, 2000.0)
    heartbeat_rate_hz: float = param_field(1.0, "this bridge's HEARTBEAT rate [Hz]", 0.2, 10.0)
    status_rate_hz: float = param_field(2.0, "/q2p/bridge/status rate [Hz] (also sent on every state change)",
                                        0.1, 50.0)
    startup_heartbeat_timeout_s: float = param_field(15.0, "exit (code 3) if no autopilot HEARTBEAT arrives within "
                                                     "this [s]; 0 waits forever", 0.0, 3600.0)
    # One MPC node (T/N): must be > 0, see the module doc.
    rate_lookahead_s: float = param_field(0.05, "body rates are taken this far ahead in the MPC plan [s]; > 0, since "
                                          "the plan starts at the measured state (bridge.py)", 0.005, 0.5)
    attitude_gain_per_s: float = param_field(0.0, "rate correction towards the plan's attitude [1/s]; 0 = pure rates",
                                             0.0, 20.0)
    max_rate_radps: float = param_field(3.5, "body-rate setpoints are clipped to +- this [rad/s]", 0.1, 20.0)
    stamp_source: str = param_field("autopilot", "odometry stamps: the autopilot's sample time mapped to this clock, "
                                    "or the receive time (bridge.py, 'State stamps')", choices=STAMP_SOURCES)
    clock_window_s: float = param_field(2.0, "the autopilot clock offset is the minimum delay over this window [s]",
                                        0.1, 60.0)
    clock_reboot_s: float = 0.5  # the autopilot's clock going back by more: it rebooted
    thrust: ThrustMapConfig = config_field(ThrustMapConfig)
    handshake: hs.HandshakeConfig = config_field(hs.HandshakeConfig)
    failsafe: FailsafeConfig = config_field(FailsafeConfig)
    # The MPC's model of the vehicle: its hover fraction anchors the thrust map.
    vehicle: QuadParams = config_field(QuadParams)

    def __post_init__(self):
        if self.stamp_source not in STAMP_SOURCES:
            raise ValueError(f"stamp_source must be one of {STAMP_SOURCES}, not {self.stamp_source!r}")
        self.thrust_map  # noqa: B018 - built now, so a bad map is refused with the config

    @functools.cached_property
    def thrust_map(self) -> ThrustMap:
        return self.thrust.for_vehicle(self.vehicle.hover_fraction)


@dataclass
class _Trajectory:
    stamp_ns: int
    times_s: np.ndarray
    values: np.ndarray
    received_s: float


@dataclass
class Setpoint:
    type_mask: int
    q_wxyz: np.ndarray
    rates_frd_radps: np.ndarray
    thrust: float
    source: str  # "mpc", "hover"


@dataclass
class BridgeCounters:
    setpoints_sent: int = 0
    nonfinite_replaced: int = 0
    heartbeat_losses: int = 0
    autopilot_heartbeats: int = 0
    states: int = 0
    last_lateness_ms: float = 0.0  # how late the last state was read, beyond the smallest delay
    max_lateness_ms: float = 0.0
    stamps_held: int = 0  # states whose stamp would have gone back, published at the last one


def check_motor_values(values: np.ndarray) -> None:
    if np.any(values < 0.0) or np.any(values > 1.0):
        i, j = np.argwhere((values < 0.0) | (values > 1.0))[0]
        raise MessageRejected(OUT_OF_RANGE, f"points[{i}].positions[{j}]", f"{values[i, j]!r} not in [0, 1]")


class BridgeCore:
    def __init__(self, config: BridgeConfig):
        self.config = config
        self.handshake = hs.OffboardHandshake(config.handshake)
        self.failsafe = Failsafe(config.failsafe)
        self.telemetry = TelemetryAssembler()
        self.clock = AutopilotClock(config.clock_window_s, config.clock_reboot_s)
        self.last_state_stamp_ns: int | None = None  # the stamp of last_state_ned, to publish it with
        self.counters = BridgeCounters()
        self.decision = Decision(MIMIC)
        self.last_state_ned: np.ndarray | None = None
        self.last_setpoint: Setpoint | None = None
        self._motor: _Trajectory | None = None
        self._plan: _Trajectory | None = None
        self._heartbeat_lost = True
        self._interval_acked: set[int] = set()
        self._interval_sent: dict[int, tuple[float, int]] = {}

    # --- inputs ---------------------------------------------------------------------------------
    def set_motor_command(self, stamp_ns: int, times_s, values, now_s: float) -> None:
        """A motor command from the MPC (already read by convert); MessageRejected if out of range."""
        values = np.asarray(values, dtype=float)
        check_motor_values(values)
        self._motor = _Trajectory(int(stamp_ns), np.asarray(times_s, dtype=float), values, now_s)

    def set_plan(self, stamp_ns: int, times_s, states_ned, now_s: float) -> None:
        states = np.asarray(states_ned, dtype=float)
        self._plan = _Trajectory(int(stamp_ns), np.asarray(times_s, dtype=float), states, now_s)

    def on_message(self, msg, now_s: float, stamp_ns: int | None = None) -> np.ndarray | None:
        """One autopilot message received at `now_s` (the steady clock of the ages), `stamp_ns` on
        the clock of the published stamps; returns a fresh 12-state when telemetry completes one,
        to be published with `last_state_stamp_ns` (see the module doc, "State stamps"). Raises
        MessageRejected for telemetry that must not be used."""
        if msg.get_srcSystem() != self.config.target_system:
            return None
        receive_ns = int(round(now_s * NS_PER_S))
        sampled_ns = None
        if msg.get_srcComponent() == self.config.target_component:
            sampled_ns = self.clock.update(msg, receive_ns)
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() == self.config.target_component:
                self.counters.autopilot_heartbeats += 1
                self.handshake.on_heartbeat(msg.custom_mode, msg.base_mode, now_s)
            return None
        if kind == "COMMAND_ACK":
            if msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
                # The ack does not say which stream; any ACCEPTED one stops the retries.
                if msg.result == mavlink.MAV_RESULT_ACCEPTED:
                    self._interval_acked.update(REQUESTED_STREAMS)
            self.handshake.on_ack(msg.command, msg.result, now_s)
            return None
        x = self.telemetry.update(msg, now_s)
        if x is not None:
            self.last_state_ned = x
            self.counters.states += 1
            if stamp_ns is not None:
                stamp = self._state_stamp(int(stamp_ns), receive_ns, sampled_ns)
                self.last_state_stamp_ns = stamp
        return x

    def _state_stamp(self, stamp_ns: int, receive_ns: int, sampled_ns: int | None) -> int:
        c, n = self.config, self.counters
        late_ns = 0 if sampled_ns is None or c.stamp_source == "receive" else receive_ns - sampled_ns
        n.last_lateness_ms = late_ns * 1e-6
        n.max_lateness_ms = max(n.max_lateness_ms, n.last_lateness_ms)
        stamp = stamp_ns - late_ns
        last = self.last_state_stamp_ns
        if last is not None and last - c.clock_reboot_s * NS_PER_S < stamp < last:
            n.stamps_held += 1  # a better offset found: stamps do not go back (a clock jump may)
            stamp = last
        return stamp

    # --- the clock ------------------------------------------------------------------------------
    @property
    def last_motor_command_received_s(self) -> float | None:
        """When the newest motor command arrived (the caller's clock) [s]; None before the first."""
        return None if self._motor is None else self._motor.received_s

    def mpc_command_age_s(self, now_s: float) -> float:
        if self._motor is None or self._plan is None:
            return float("inf")
        return now_s - min(self._motor.received_s, self._plan.received_s)

    def tick(self, now_s: float, now_ns: int) -> list:
        """Called at the setpoint rate: returns the MAVLink messages to send now."""
        out = []
        fresh = self.mpc_command_age_s(now_s) <= self.config.failsafe.command_timeout_s
        self._watch_heartbeat(now_s)
        was_engaged = self.handshake.engaged
        request = self.handshake.tick(now_s, fresh)
        if self.handshake.engaged and not was_engaged:
            self.failsafe.engage(self.last_state_ned[frames.POS] if self.last_state_ned is not None else None)
        if self.handshake.engaged:
            position = None if self.last_state_ned is None else self.last_state_ned[frames.POS]
            age_s = self.mpc_command_age_s(now_s)
            last_command_s = now_s - age_s if np.isfinite(age_s) else None
            self.decision = self.failsafe.decide(now_s, last_command_s, position)
            if self.decision.action == MODE:
                self.handshake.request_failsafe_mode(self.config.failsafe.failsafe_mode, now_s)
                request = request or self.handshake.tick(now_s, fresh)
        if request is not None:
            out.append(self._command_long(request))
        out.extend(self._interval_requests(now_s))
        setpoint = self._setpoint(now_s, now_ns)
        self.last_setpoint = setpoint
        out.append(self._attitude_target(setpoint, now_s))
        self.counters.setpoints_sent += 1
        self.handshake.setpoint_sent(now_s)
        return out

    @property
    def flying_mpc_commands(self) -> bool:
        """The vehicle flies the MPC's setpoints (in OFFBOARD, mimicking: no hover failsafe). Its
        odometry otherwise is marked held (contract.PLATFORM_HELD_FRAME): no motion of the plans."""
        return self.handshake.engaged and self.decision.action == MIMIC

    def heartbeat(self):
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
        )

    # --- setpoints ------------------------------------------------------------------------------
    def _setpoint(self, now_s: float, now_ns: int) -> Setpoint:
        if self.handshake.engaged and self.decision.action == MIMIC:
            sp = self._mpc_setpoint(now_ns)
            if sp is not None:
                return sp
        return self._hover_setpoint()

    def _mpc_setpoint(self, now_ns: int) -> Setpoint | None:
        motor, plan = self._motor, self._plan
        offset_s = (now_ns - motor.stamp_ns) * 1e-9
        # Zero-order hold: the point with the largest time <= now (the first before the plan starts).
        i = max(0, int(np.searchsorted(motor.times_s, offset_s, side="right")) - 1)
        thrust = self.config.thrust_map.normalized_thrust(motor.values[i])
        plan_offset_s = (now_ns - plan.stamp_ns) * 1e-9 + self.config.rate_lookahead_s
        rates = np.array(
            [np.interp(plan_offset_s, plan.times_s, plan.values[:, k]) for k in range(9, 12)]
        )
        if self.config.attitude_gain_per_s > 0.0 and self.last_state_ned is not None:
            rates = rates + self._attitude_correction(plan, plan_offset_s)
        if finite_or_none([thrust, *rates]) is None:
            self.counters.nonfinite_replaced += 1
            return None
        limit = self.config.max_rate_radps
        return Setpoint(
            TYPE_MASK_RATES_AND_THRUST, np.array([1.0, 0.0, 0.0, 0.0]), np.clip(rates, -limit, limit), thrust, "mpc"
        )

    def _attitude_correction(self, plan: _Trajectory, offset_s: float) -> np.ndarray:
        """-K frames.attitude_error(R, R_d): turns the vehicle towards the plan's attitude, from the
        bridge's own telemetry (fresher than the state the MPC solved from)."""
        euler = plan.values[:, frames.EULER].copy()
        euler[:, 2] = np.unwrap(euler[:, 2])
        desired = [np.interp(offset_s, plan.times_s, euler[:, k]) for k in range(3)]
        rot_desired = frames.euler_to_rotation(*desired)
        rot = frames.euler_to_rotation(*self.last_state_ned[frames.EULER])
        return -self.config.attitude_gain_per_s * frames.attitude_error(rot, rot_desired)

    def _hover_setpoint(self) -> Setpoint:
        """Level at the current heading, hover thrust: always finite."""
        yaw = 0.0 if self.last_state_ned is None else float(self.last_state_ned[frames.YAW])
        if not np.isfinite(yaw):
            self.counters.nonfinite_replaced += 1
            yaw = 0.0
        q = frames.euler_to_quat_wxyz(0.0, 0.0, yaw)
        return Setpoint(TYPE_MASK_ATTITUDE_AND_THRUST, q, np.zeros(3), self.config.thrust_map.hover_thrust, "hover")

    # --- message building -----------------------------------------------------------------------
    def _attitude_target(self, sp: Setpoint, now_s: float):
        c = self.config
        return mavlink.MAVLink_set_attitude_target_message(
            int(now_s * 1000.0) & 0xFFFFFFFF, c.target_system, c.target_component, sp.type_mask,
            [float(v) for v in sp.q_wxyz], *(float(v) for v in sp.rates_frd_radps), float(sp.thrust),
        )

    def _command_long(self, request: hs.CommandRequest):
        c = self.config
        return mavlink.MAVLink_command_long_message(
            c.target_system, c.target_component, request.command, 0, *request.params
        )

    def _interval_requests(self, now_s: float) -> list:
        if self.handshake.vehicle.heartbeat_s is None:
            return []
        out = []
        interval_us = 1e6 / self.config.telemetry_rate_hz
        for msg_id in REQUESTED_STREAMS:
            if msg_id in self._interval_acked:
                continue
            sent_s, attempts = self._interval_sent.get(msg_id, (-1e9, 0))
            if attempts >= INTERVAL_ATTEMPTS or now_s - sent_s < INTERVAL_RETRY_S:
                continue
            self._interval_sent[msg_id] = (now_s, attempts + 1)
            request = hs.CommandRequest(
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), interval_us, 0.0, 0.0, 0.0, 0.0, 0.0)
            )
            out.append(self._command_long(request))
        return out

    def _watch_heartbeat(self, now_s: float) -> None:
        lost = self.failsafe.heartbeat_lost(now_s, self.handshake.vehicle.heartbeat_s)
        if lost and not self._heartbeat_lost and self.handshake.vehicle.heartbeat_s is not None:
            self.counters.heartbeat_losses += 1
        self._heartbeat_lost = lost

    # --- status ---------------------------------------------------------------------------------
    def status(self, now_s: float) -> dict:
        v = self.handshake.vehicle
        ev = self.handshake.events
        age = self.mpc_command_age_s(now_s)
        hb_age = -1.0 if v.heartbeat_s is None else now_s - v.heartbeat_s
        return {
            "state": self.handshake.state,
            "engaged": self.handshake.engaged,
            "autopilot_mode": modes.mode_name(v.main_mode, v.sub_mode),
            "armed": v.armed,
            "heartbeat_age_s": round(hb_age, 3),
            "heartbeat_lost": self._heartbeat_lost,
            "heartbeat_losses": self.counters.heartbeat_losses,
            "failsafe_action": self.decision.action if self.handshake.engaged else (
                MODE if self.handshake.state in (hs.FAILSAFE_MODE, hs.HOLDING) else "none"
            ),
            "failsafe_reason": self.failsafe.latched_reason or (
                self.decision.reason if self.decision.action == HOVER else ""
            ),
            "hover_events": self.failsafe.hover_events,
            "mpc_command_age_s": round(age, 3) if np.isfinite(age) else -1.0,
            "setpoints_sent": self.counters.setpoints_sent,
            "setpoint_source": "" if self.last_setpoint is None else self.last_setpoint.source,
            "thrust": 0.0 if self.last_setpoint is None else round(self.last_setpoint.thrust, 4),
            "stream_s": round(self.handshake.stream_age_s(now_s), 3),
            "stream_s_at_offboard_request": (
                -1.0 if ev.stream_s_at_first_request is None else round(ev.stream_s_at_first_request, 3)
            ),
            "offboard_requests": ev.offboard_requests,
            "arm_requests": ev.arm_requests,
            "mode_requests": ev.mode_requests,
            "command_rejections": ev.rejections,
            "nonfinite_replaced": self.counters.nonfinite_replaced,
            "telemetry_source": self.telemetry.source,
            "states": self.counters.states,
            "stamp_source": self.config.stamp_source,
            "telemetry_lateness_ms": round(self.counters.last_lateness_ms, 2),
            "telemetry_lateness_max_ms": round(self.counters.max_lateness_ms, 2),
            "stamps_held": self.counters.stamps_held,
            "autopilot_clock_resets": self.clock.resets,
        }
