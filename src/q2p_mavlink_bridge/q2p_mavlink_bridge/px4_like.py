"""A PX4-like vehicle: what the bridge talks to in rehearsal and tests, with no PX4 build needed.

No ROS import, no sockets (px4_like_node.py puts it on 127.0.0.1 UDP). It behaves as PX4 (v1.14+)
does for what the bridge uses, and no more:
- HEARTBEAT at 1 Hz as MAV_TYPE_QUADROTOR / MAV_AUTOPILOT_PX4, PX4 custom modes in custom_mode,
  MAV_MODE_FLAG_SAFETY_ARMED in base_mode when armed;
- COMMAND_LONG: MAV_CMD_DO_SET_MODE (OFFBOARD refused, TEMPORARILY_REJECTED, until setpoints have
  streamed for `offboard_stream_required_s` with no gap over `setpoint_gap_s`; POSCTL, AUTO.LOITER,
  AUTO.LAND accepted), MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_SET_MESSAGE_INTERVAL; COMMAND_ACK for
  each, MAV_RESULT_UNSUPPORTED for anything else;
- OFFBOARD left for `offboard_loss_mode` when setpoints stop for COM_OF_LOSS_T;
- SET_ATTITUDE_TARGET: body rates + collective thrust (attitude ignored) or attitude + thrust
  (rates ignored); normalized thrust t in [0, 1] gives total thrust t * 4 * T_max (PX4 with
  THR_MDL_FAC = 0 and a linear motor: hover thrust = QuadParams.hover_fraction);
- rate loop, mixer and position hold of px4_control.py on the q2p_vehicle dynamics (RK4);
- TIMESYNC answered as PX4 does (mavlink_timesync.cpp): a request (tc1 = 0) gets tc1 = the
  vehicle's boot time in ns, ts1 echoed;
- the streams PX4 sends on an onboard link by default (`mavlink start -m onboard`, what PX4 SITL runs
  on udp 14540 for the companion), at PX4's default onboard rates, as far as this vehicle has the
  data (below). Source: PX4-Autopilot src/modules/mavlink/mavlink_main.cpp, `streams_mode_onboard[]`
  (used by `configure_streams_to_default` for MAVLINK_MODE_ONBOARD), commit 002d0ab4fd6a:

  | message             | Hz  | here                                                              |
  | ------------------- | --- | ----------------------------------------------------------------- |
  | HEARTBEAT           | 1   | always (Mavlink::task_main), not in the table                     |
  | TIMESYNC            | 10  | a request: tc1 = 0, ts1 = boot time [ns] at sending               |
  | ATTITUDE            | 100 | Euler NED->FRD + body rates (what ground stations read attitude from) |
  | ATTITUDE_QUATERNION | 50  | the same as a quaternion                                          |
  | LOCAL_POSITION_NED  | 30  | position, world velocity                                          |
  | ODOMETRY            | 30  | LOCAL_NED / BODY_FRD, NaN covariances (`stream_odometry`)         |
  | GLOBAL_POSITION_INT | 50  | the local position about `origin_*` (PX4's map projection)        |
  | ALTITUDE            | 10  | AMSL, local, relative to home (the origin), clearance to the ground |
  | ATTITUDE_TARGET     | 10  | the attitude / rate / thrust setpoint the controller is flying    |
  | EXTENDED_SYS_STATE  | 5   | multicopter, on the ground or in the air                          |
  | SYS_STATUS          | 5   | sensors present and healthy, no battery (unknown values)          |
  | SYSTEM_TIME         | 1   | Unix time of the vehicle's start + its clock, boot time           |

  PX4's other onboard streams (HIGHRES_IMU, GPS_RAW_INT, ESC_*, BATTERY_STATUS, ESTIMATOR_STATUS,
  ...) describe hardware this vehicle does not simulate and are not sent. `telemetry_rate_hz` > 0
  sets ODOMETRY, ATTITUDE_QUATERNION and LOCAL_POSITION_NED to that rate instead (the bridge asks
  for 50 Hz with MAV_CMD_SET_MESSAGE_INTERVAL anyway, which PX4 and this vehicle accept).
  Every message's time (time_boot_ms, time_usec) is the vehicle's own clock since it started: the
  time the state it carries was integrated to (PX4's timestamp_sample), TIMESYNC the sending time.
Disarmed, the vehicle stands still where it is (as on a stand or on the ground): the rehearsal
starts it at `initial_position_ned` and the bridge arms it there.

Carried (`carry`): until it is armed in OFFBOARD and gets body-rate setpoints (the bridge's mimicry
setpoints; before it confirms engagement it sends level-hover attitude setpoints), the vehicle may be
slaved to an outside state
(the rehearsal gives it the X8 target's position, heading and world velocity, level attitude): the
stand-in for a pilot who has flown the quad alongside the X8 before handing over to the MPC, so
mimicry engages with both together, as the simulator's engage_from_target does. Between two carry
updates it moves on at constant velocity; once released it flies its own physics from that state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from q2p_msgs_py.params import param_field
from q2p_vehicle.dynamics import numeric_dynamics, rk4_step
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames

from . import px4_modes as modes
from .mavlink_io import mavlink
from .px4_control import Mixer, PositionHold, RateController, attitude_rate_setpoint

# SET_ATTITUDE_TARGET: this bit set = body rates + thrust, clear = attitude + thrust (the dialect's).
TYPE_MASK_ATTITUDE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
# PX4's default onboard-link rates [Hz] for what this vehicle sends (the module doc's table).
ONBOARD_STREAM_RATES_HZ = {
    "TIMESYNC": 10.0,
    "ATTITUDE": 100.0,
    "ATTITUDE_QUATERNION": 50.0,
    "LOCAL_POSITION_NED": 30.0,
    "ODOMETRY": 30.0,
    "GLOBAL_POSITION_INT": 50.0,
    "ALTITUDE": 10.0,
    "ATTITUDE_TARGET": 10.0,
    "EXTENDED_SYS_STATE": 5.0,
    "SYS_STATUS": 5.0,
    "SYSTEM_TIME": 1.0,
}
STREAM_IDS = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in ONBOARD_STREAM_RATES_HZ}
STREAMED_IDS = tuple(STREAM_IDS.values())
# The streams `telemetry_rate_hz` overrides: the bridge's state comes from them.
STATE_STREAMS = ("ODOMETRY", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED")
LAND_SINK_RATE_MPS = 0.7  # PX4's MPC_LAND_SPEED default
EARTH_RADIUS_M = 6371000.0  # PX4's CONSTANTS_RADIUS_OF_EARTH (its map projection)
# SYS_STATUS: what PX4 reports present, enabled and healthy on a flying multicopter with GPS.
SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)


def ned_to_global(p_ned, origin_lat_deg: float, origin_lon_deg: float, origin_alt_m: float):
    """(lat deg, lon deg, alt m AMSL) of a local NED position: PX4's MapProjection::reproject
    (azimuthal equidistant about the origin, spherical earth)."""
    lat0, lon0 = np.radians(origin_lat_deg), np.radians(origin_lon_deg)
    x_rad, y_rad = p_ned[0] / EARTH_RADIUS_M, p_ned[1] / EARTH_RADIUS_M
    c = float(np.hypot(x_rad, y_rad))
    if c == 0.0:
        lat, lon = lat0, lon0
    else:
        sin_c, cos_c = np.sin(c), np.cos(c)
        lat = np.arcsin(cos_c * np.sin(lat0) + x_rad * sin_c * np.cos(lat0) / c)
        lon = lon0 + np.arctan2(y_rad * sin_c, c * np.cos(lat0) * cos_c - x_rad * np.sin(lat0) * sin_c)
    return float(np.degrees(lat)), float(np.degrees(lon)), origin_alt_m - float(p_ned[2])


@dataclass
class Px4LikeConfig:
    # The fields with a param_field are px4_like_vehicle's ROS parameters as they are (the node adds
    # the link and the start state in map ENU): name, default, description and range live here once.
    system_id: int = param_field(1, "the vehicle's MAVLink system id", 1, 255)
    component_id: int = param_field(1, "the vehicle's MAVLink component id (1 = autopilot)", 1, 255)
    # 250 Hz, PX4's default rate-loop rate on most boards
    sim_dt_s: float = param_field(0.004, "physics and rate-loop step [s]", 0.0005, 0.05)
    telemetry_rate_hz: float = param_field(
        0.0, "ODOMETRY/ATTITUDE_QUATERNION/LOCAL_POSITION_NED rate [Hz]; 0 = PX4's onboard defaults "
        "(30/50/30, px4_like.py)", 0.0, 500.0
    )
    # False rehearses the LOCAL_POSITION_NED + attitude path
    stream_odometry: bool = param_field(
        True, "send ODOMETRY (false: only LOCAL_POSITION_NED + ATTITUDE_QUATERNION)"
    )
    offboard_stream_required_s: float = param_field(
        1.0, "setpoints needed before OFFBOARD is accepted [s]", 0.0, 60.0
    )
    # PX4 counts the offboard signal lost under 2 Hz
    setpoint_gap_s: float = param_field(0.5, "a longer gap restarts the setpoint stream count [s]", 0.01, 10.0)
    offboard_loss_timeout_s: float = param_field(
        1.0, "COM_OF_LOSS_T: setpoints stopped this long -> leave OFFBOARD [s]", 0.05, 60.0
    )
    # COM_OBL_RC_ACT default: position mode
    offboard_loss_mode: str = param_field(
        "position", "mode after an offboard loss (COM_OBL_RC_ACT)", choices=tuple(modes.FAILSAFE_MODES)
    )
    rate_gain_per_s: float = param_field(30.0, "rate-loop proportional gain [1/s]", 1.0, 500.0)
    rate_integral_per_s2: float = param_field(10.0, "rate-loop integral gain [1/s^2]", 0.0, 1000.0)
    # MC_ROLL_P / MC_PITCH_P default
    attitude_gain_per_s: float = param_field(6.5, "attitude-loop gain [1/s] (MC_ROLL_P)", 0.1, 50.0)
    # about MC_ROLLRATE_MAX 220 deg/s
    max_rate_radps: float = param_field(3.8, "body-rate limit [rad/s]", 0.1, 20.0)
    motor_time_constant_s: float = param_field(0.02, "first-order motor lag [s], 0 = none", 0.0, 1.0)
    initial_position_ned: tuple = (0.0, 0.0, -30.0)
    initial_yaw_rad: float = 0.0
    # Non-zero: the vehicle starts carried at this world velocity (constant, level) until released,
    # so a target that engages from the platform's first odometry starts flying alongside it.
    initial_velocity_ned: tuple = (0.0, 0.0, 0.0)
    start_armed: bool = param_field(False, "start armed (else disarmed, standing still where it is)")
    initial_mode: str = param_field("hold", "mode at start", choices=tuple(modes.FAILSAFE_MODES))
    ground_down_m: float = 0.0  # the ground, NED down; below it the vehicle cannot go
    # Where local (0, 0, 0) is on the earth, and home: PX4 SITL's default home (PX4_HOME_LAT/LON/ALT).
    origin_lat_deg: float = param_field(47.397742, "latitude of the local origin and home [deg]", -90.0, 90.0)
    origin_lon_deg: float = param_field(8.545594, "longitude of the local origin and home [deg]", -180.0, 180.0)
    origin_alt_m: float = param_field(488.0, "altitude AMSL of the local origin and home [m]", -500.0, 9000.0)
    # SYSTEM_TIME's Unix time at the vehicle's start [s]; fixed, so runs are reproducible.
    unix_time_at_boot_s: float = 1.7e9

    def __post_init__(self):
        if self.initial_mode not in modes.FAILSAFE_MODES or self.offboard_loss_mode not in modes.FAILSAFE_MODES:
            raise ValueError(f"modes must be one of {sorted(modes.FAILSAFE_MODES)}")


@dataclass
class VehicleStats:
    setpoints: int = 0
    rejected_setpoints: int = 0
    commands: dict = field(default_factory=dict)
    offboard_refusals: int = 0
    offboard_losses: int = 0


class Px4LikeVehicle:
    def __init__(self, config: Px4LikeConfig, quad: QuadParams, now_s: float = 0.0):
        self.config = config
        self.quad = quad
        self.stats = VehicleStats()
        self.x_ned = np.zeros(frames.STATE_SIZE)
        self.x_ned[frames.POS] = config.initial_position_ned
        self.x_ned[frames.YAW] = config.initial_yaw_rad
        self.motors = np.zeros(4)
        self.armed = bool(config.start_armed)
        self.main_mode, self.sub_mode = modes.FAILSAFE_MODES[config.initial_mode]
        self._boot_s = now_s
        self._sim_s = now_s
        self._mixer = Mixer(quad)
        self._rates = RateController(quad, config.rate_gain_per_s, config.rate_integral_per_s2)
        self._hold = PositionHold(quad)
        self._hold_p_ned = np.array(config.initial_position_ned, dtype=float)
        self._hold_yaw = float(config.initial_yaw_rad)
        self._setpoint = None  # (type_mask, q_wxyz, rates_frd, thrust_norm)
        self._stream_start_s: float | None = None
        self._last_setpoint_s: float | None = None
        self._next_heartbeat_s = now_s
        self._intervals = {STREAM_IDS[name]: 1.0 / hz for name, hz in ONBOARD_STREAM_RATES_HZ.items()}
        if config.telemetry_rate_hz > 0.0:
            for name in STATE_STREAMS:
                self._intervals[STREAM_IDS[name]] = 1.0 / config.telemetry_rate_hz
        if not config.stream_odometry:
            self._intervals[mavlink.MAVLINK_MSG_ID_ODOMETRY] = None
        self._next_send = {i: now_s for i in STREAMED_IDS}
        # What the controller flies, for ATTITUDE_TARGET: (type_mask, q_wxyz, rates FRD, thrust 0..1);
        # the mask and attitude as _control chose them (attitude ignored when flying rates).
        self._target_attitude = (TYPE_MASK_ATTITUDE_IGNORE, np.array([1.0, 0.0, 0.0, 0.0]))
        self._flown = (*self._target_attitude, np.zeros(3), 0.0)
        self.carried = False  # becomes True with the first carry(), False for good once released
        self.released = False
        if np.any(np.asarray(config.initial_velocity_ned, dtype=float) != 0.0):
            self.carry(config.initial_position_ned, config.initial_velocity_ned, config.initial_yaw_rad)

    # --- state the tests look at ----------------------------------------------------------------
    @property
    def mode_name(self) -> str:
        return modes.mode_name(self.main_mode, self.sub_mode)

    @property
    def in_offboard(self) -> bool:
        return self.main_mode == modes.MAIN_OFFBOARD

    def _boot_ns(self, t_s: float) -> int:
        """The vehicle's clock: ns since it started (PX4's hrt_absolute_time)."""
        return int(round(max(0.0, t_s - self._boot_s) * 1e9))

    @property
    def sample_time_s(self) -> float:
        """The vehicle-clock time [s since start] of the state it holds (its telemetry's stamps)."""
        return self._sim_s - self._boot_s

    def _stream_ok(self, now_s: float) -> bool:
        return self._last_setpoint_s is not None and now_s - self._last_setpoint_s <= self.config.setpoint_gap_s

    # --- inputs ---------------------------------------------------------------------------------
    def carry(self, p_ned, v_ned, yaw_rad: float) -> bool:
        """Places the vehicle (level, at rest in rotation) until it is released; False once released."""
        if self.released:
            return False
        self.carried = True
        x = np.zeros(frames.STATE_SIZE)
        x[frames.POS] = p_ned
        x[frames.YAW] = yaw_rad
        x[frames.VEL_BODY] = frames.euler_to_rotation(0.0, 0.0, yaw_rad).T @ np.asarray(v_ned, dtype=float)
        self.x_ned = x
        return True

    def handle(self, msg, now_s: float) -> list:
        """One received message; returns the replies (COMMAND_ACKs)."""
        kind = msg.get_type()
        if kind == "TIMESYNC":
            # PX4 (mavlink_timesync.cpp): a request is answered at once with its own clock in tc1;
            # an answer to its own requests (tc1 > 0) only feeds PX4's estimate of the peer's clock.
            if msg.tc1 == 0:
                return [mavlink.MAVLink_timesync_message(self._boot_ns(now_s), msg.ts1)]
            return []
        if kind == "SET_ATTITUDE_TARGET" and self._addressed(msg):
            self._on_setpoint(msg, now_s)
        elif kind == "COMMAND_LONG" and self._addressed(msg):
            result = self._on_command(msg, now_s)
            name = str(msg.command)
            self.stats.commands[name] = self.stats.commands.get(name, 0) + 1
            return [
                mavlink.MAVLink_command_ack_message(
                    msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                )
            ]
        return []

    def _addressed(self, msg) -> bool:
        return msg.target_system in (0, self.config.system_id) and msg.target_component in (
            0,
            self.config.component_id,
        )

    def _on_setpoint(self, msg, now_s: float) -> None:
        values = [*msg.q, msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate, msg.thrust]
        uses_attitude = not msg.type_mask & TYPE_MASK_ATTITUDE_IGNORE
        if not np.all(np.isfinite(values)) or not 0.0 <= msg.thrust <= 1.0 or (
            uses_attitude and not 0.5 < np.linalg.norm(msg.q) < 1.5
        ):
            self.stats.rejected_setpoints += 1
            return
        self.stats.setpoints += 1
        if not self._stream_ok(now_s):
            self._stream_start_s = now_s
        self._last_setpoint_s = now_s
        q = np.array(msg.q, dtype=float)
        self._setpoint = (msg.type_mask, q / np.linalg.norm(q) if uses_attitude else q,
                          np.array([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate]), msg.thrust)

    def _on_command(self, msg, now_s: float) -> int:
        if msg.command == mavlink.MAV_CMD_DO_SET_MODE:
            if not int(msg.param1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mavlink.MAV_RESULT_DENIED
            main, sub = int(msg.param2), int(msg.param3)
            if main == modes.MAIN_OFFBOARD:
                streamed = (
                    self._stream_ok(now_s)
                    and now_s - self._stream_start_s >= self.config.offboard_stream_required_s
                )
                if not streamed:
                    self.stats.offboard_refusals += 1
                    return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                self.enter_mode(main, 0)
                return mavlink.MAV_RESULT_ACCEPTED
            if (main, sub) in modes.FAILSAFE_MODES.values():
                self.enter_mode(main, sub)
                return mavlink.MAV_RESULT_ACCEPTED
            return mavlink.MAV_RESULT_DENIED
        if msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            arm = msg.param1 > 0.5
            if arm and self.in_offboard and not self._stream_ok(now_s):
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            if arm and not self.armed:
                self._rates.reset()
                self._hold_p_ned = self.x_ned[frames.POS].copy()
                self._hold_yaw = float(self.x_ned[frames.YAW])
            self.armed = arm
            return mavlink.MAV_RESULT_ACCEPTED
        if msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(msg.param1), float(msg.param2)
            if msg_id not in self._intervals:
                return mavlink.MAV_RESULT_DENIED
            if interval_us < 0:
                self._intervals[msg_id] = None
            elif interval_us > 0:
                self._intervals[msg_id] = interval_us * 1e-6
            return mavlink.MAV_RESULT_ACCEPTED
        return mavlink.MAV_RESULT_UNSUPPORTED

    @property
    def sim_time_s(self) -> float:
        """The time the vehicle is integrated to (the caller's clock) [s]."""
        return self._sim_s

    def enter_mode(self, main: int, sub: int) -> None:
        """The flight mode (main, sub) from now: what a command, a failsafe or the pilot's switch does."""
        if main != modes.MAIN_OFFBOARD and (main, sub) != (self.main_mode, self.sub_mode):
            # Hold where the mode was entered, as PX4's hold/position modes do.
            self._hold_p_ned = self.x_ned[frames.POS].copy()
            self._hold_yaw = float(self.x_ned[frames.YAW])
        self.main_mode, self.sub_mode = main, sub

    # --- time -----------------------------------------------------------------------------------
    def advance(self, now_s: float) -> list:
        """Integrates up to now_s and returns the messages due (heartbeat, telemetry)."""
        dt = self.config.sim_dt_s
        while self._sim_s + dt <= now_s + 1e-12:
            self._step(dt)
            self._sim_s += dt
        self._check_offboard_loss(now_s)
        return self._due_messages(now_s)

    def _check_offboard_loss(self, now_s: float) -> None:
        if self.in_offboard and (
            self._last_setpoint_s is None or now_s - self._last_setpoint_s > self.config.offboard_loss_timeout_s
        ):
            self.stats.offboard_losses += 1
            self.enter_mode(*modes.FAILSAFE_MODES[self.config.offboard_loss_mode])

    def _step(self, dt: float) -> None:
        if self.carried and not self.released:
            if self.armed and self.in_offboard and self._mimicry_setpoint():
                # Handed over: the motors are already at hover, as a flying vehicle's would be.
                self.released = True
                self.motors[:] = self.quad.hover_fraction
                self._rates.reset()
            else:
                rot = frames.euler_to_rotation(*self.x_ned[frames.EULER])
                self.x_ned[frames.POS] += rot @ self.x_ned[frames.VEL_BODY] * dt
                return
        if not self.armed:
            self.motors[:] = 0.0
            self._flown = (*self._target_attitude, np.zeros(3), 0.0)
            return
        x = self.x_ned
        rot = frames.euler_to_rotation(*x[frames.EULER])
        thrust_n, rate_sp = self._control(x, rot)
        self._flown = (*self._target_attitude, rate_sp, thrust_n / (4.0 * self.quad.max_thrust_per_motor_n))
        torque = self._rates.torque(rate_sp, x[frames.RATES_BODY], dt)
        u_cmd = self._mixer.motors(thrust_n, torque)
        tau = self.config.motor_time_constant_s
        self.motors += (u_cmd - self.motors) * (1.0 if tau <= 0 else dt / (dt + tau))
        x = rk4_step(lambda s, u: numeric_dynamics(s, u, self.quad), x, self.motors, dt)
        if x[frames.DOWN] > self.config.ground_down_m:
            # On the ground: stop there, level, no motion (a crude contact, enough for a land).
            x[frames.DOWN] = self.config.ground_down_m
            x[frames.VEL_U : frames.YAW] = 0.0  # body velocity, roll and pitch
            x[frames.RATES_BODY] = 0.0
            if self.main_mode == modes.MAIN_AUTO and self.sub_mode == modes.SUB_AUTO_LAND:
                self.armed = False
        x[frames.YAW] = frames.wrap_angle_rad(x[frames.YAW])
        self.x_ned = x

    def _mimicry_setpoint(self) -> bool:
        return self._setpoint is not None and bool(self._setpoint[0] & TYPE_MASK_ATTITUDE_IGNORE)

    def _control(self, x: np.ndarray, rot: np.ndarray) -> tuple[float, np.ndarray]:
        """(collective thrust N, body-rate setpoint FRD) for the current mode."""
        c = self.config
        if self.in_offboard and self._setpoint is not None:
            type_mask, q_wxyz, rates_frd, thrust_norm = self._setpoint
            thrust_n = thrust_norm * 4.0 * self.quad.max_thrust_per_motor_n
            if type_mask & TYPE_MASK_ATTITUDE_IGNORE:
                self._target_attitude = (TYPE_MASK_ATTITUDE_IGNORE, np.array([1.0, 0.0, 0.0, 0.0]))
                return thrust_n, np.clip(rates_frd, -c.max_rate_radps, c.max_rate_radps)
            self._target_attitude = (0, q_wxyz)
            rot_desired = frames.quat_to_rotation(q_wxyz)
            return thrust_n, attitude_rate_setpoint(rot, rot_desired, c.attitude_gain_per_s, c.max_rate_radps)
        sink = LAND_SINK_RATE_MPS if (self.main_mode, self.sub_mode) == modes.FAILSAFE_MODES["land"] else 0.0
        v_ned = rot @ x[frames.VEL_BODY]
        rot_desired, thrust_n = self._hold.command(
            x[frames.POS], v_ned, rot, self._hold_p_ned, self._hold_yaw, sink
        )
        self._target_attitude = (0, np.asarray(frames.euler_to_quat_wxyz(*frames.rotation_to_euler(rot_desired))))
        return thrust_n, attitude_rate_setpoint(rot, rot_desired, c.attitude_gain_per_s, c.max_rate_radps)

    # --- outputs --------------------------------------------------------------------------------
    def heartbeat(self):
        base_mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base_mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR,
            mavlink.MAV_AUTOPILOT_PX4,
            base_mode,
            modes.encode_custom_mode(self.main_mode, self.sub_mode),
            status,
            3,
        )

    def _due_messages(self, now_s: float) -> list:
        out = []
        if now_s >= self._next_heartbeat_s:
            out.append(self.heartbeat())
            self._next_heartbeat_s = max(self._next_heartbeat_s + 1.0, now_s - 0.5)
        for msg_id, interval in self._intervals.items():
            if interval is None or now_s < self._next_send[msg_id]:
                continue
            self._next_send[msg_id] = max(self._next_send[msg_id] + interval, now_s - interval)
            out.append(self._telemetry(msg_id, now_s))
        return out

    def _landed_state(self) -> int:
        on_ground = self.x_ned[frames.DOWN] >= self.config.ground_down_m - 1e-6 or (not self.armed and not self.carried)
        return mavlink.MAV_LANDED_STATE_ON_GROUND if on_ground else mavlink.MAV_LANDED_STATE_IN_AIR

    def _telemetry(self, msg_id: int, now_s: float):
        """One streamed message: the state as integrated to _sim_s, stamped with that time."""
        c, x = self.config, self.x_ned
        euler, rates = x[frames.EULER], x[frames.RATES_BODY]
        p, v_body = x[frames.POS], x[frames.VEL_BODY]
        sample_ns = self._boot_ns(self._sim_s)
        t_ms, t_us = (sample_ns // 1_000_000) & 0xFFFFFFFF, sample_ns // 1000
        if msg_id == mavlink.MAVLINK_MSG_ID_TIMESYNC:
            return mavlink.MAVLink_timesync_message(0, self._boot_ns(now_s))  # a request, as PX4's stream
        if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            return mavlink.MAVLink_attitude_message(t_ms, *euler, *rates)
        if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            return mavlink.MAVLink_attitude_quaternion_message(t_ms, *frames.euler_to_quat_wxyz(*euler), *rates)
        if msg_id == mavlink.MAVLINK_MSG_ID_ODOMETRY:
            nan21 = [float("nan")] * 21  # PX4 sends NaN covariances when unknown
            return mavlink.MAVLink_odometry_message(
                t_us, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
                *p, list(frames.euler_to_quat_wxyz(*euler)), *v_body, *rates, nan21, nan21, 0,
                mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100,
            )
        if msg_id == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            # No battery simulated: voltage UINT16_MAX, current and remaining -1 ("unknown").
            return mavlink.MAVLink_sys_status_message(SENSORS, SENSORS, SENSORS, 0, 0xFFFF, -1, -1, 0, 0, 0, 0, 0, 0)
        if msg_id == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED, self._landed_state())
        if msg_id == mavlink.MAVLINK_MSG_ID_SYSTEM_TIME:
            unix_us = int(round((c.unix_time_at_boot_s + now_s - self._boot_s) * 1e6))
            return mavlink.MAVLink_system_time_message(unix_us, (self._boot_ns(now_s) // 1_000_000) & 0xFFFFFFFF)
        if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET:
            type_mask, q, rate_sp, thrust = self._flown
            return mavlink.MAVLink_attitude_target_message(
                t_ms, type_mask, [float(v) for v in q], *(float(r) for r in rate_sp), float(thrust)
            )
        v_ned = frames.euler_to_rotation(*euler) @ v_body
        if msg_id == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return mavlink.MAVLink_local_position_ned_message(t_ms, *p, *v_ned)
        lat, lon, alt = ned_to_global(p, c.origin_lat_deg, c.origin_lon_deg, c.origin_alt_m)
        if msg_id == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            v_cm = [int(np.clip(round(v * 100.0), -32768, 32767)) for v in v_ned]
            hdg_cdeg = int(round(np.degrees(frames.wrap_angle_rad(euler[2])) * 100.0)) % 36000
            return mavlink.MAVLink_global_position_int_message(
                t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
                int(round(-p[2] * 1000.0)), *v_cm, hdg_cdeg,
            )
        # ALTITUDE: home is the origin, so local and relative altitudes are both -down.
        clearance_m = c.ground_down_m - float(p[2])
        return mavlink.MAVLink_altitude_message(
            t_us, alt, alt, -float(p[2]), -float(p[2]), c.origin_alt_m - c.ground_down_m, clearance_m
        )
