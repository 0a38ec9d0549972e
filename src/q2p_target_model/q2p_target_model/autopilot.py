"""A classical autopilot for the X8 (no ROS): heading and altitude hold, and waypoints by bearing.

The structure of ArduPlane's and PX4's fixed-wing controllers, in spirit:
    lateral:      heading error (wrapped) -> bank command (saturated) -> aileron from the roll
                  error and the roll rate (an inner roll loop); the rudder is zero (the X8 model
                  accepts it and does nothing with it)
    longitudinal: altitude error -> climb-rate command (saturated) -> flight-path command;
                  elevator from a pitch command (the trim pitch, the flight-path command, climb-rate
                  feedback, an integrator) against pitch and pitch rate, the trim's elevator as
                  feed-forward; throttle from the airspeed error and the commanded energy rate
                  (TECS-style: the throttle the X8's climbing trim needs per unit of flight path),
                  the trim's throttle as feed-forward, an integrator on the airspeed error
Feed-forwards come from the X8's own trims (`X8.trim`): level, a climb and a banked turn at the
target airspeed. Integrators (altitude, airspeed) are bounded and stop integrating while their
output is saturated (anti-windup). The bank and pitch commands are slewed (rate-limited): a step
of either makes the X8 move faster than the quad can follow, and the shield refuses it.

    ap = X8Autopilot.from_x8(X8.load(), airspeed_mps=18.0, altitude_m=200.0)
    u = ap.controls(x_ned, heading_rad=1.0, altitude_m=210.0, dt_s=0.1)   # [ail, elev, tla, rud]

State: the 12-state, NED/FRD (q2p_msgs_py.frames). Headings are compass (NED yaw), altitudes map
up [m] (= -down). Controls are normalised, clipped to the contract's bounds (x8.py: positive
elevator = nose down, positive aileron = right wing down).

`WaypointGuidance` turns waypoints (map ENU) into those targets: the heading toward the current
one (`heading_to_waypoint_rad`: its bearing, straight on while it lies inside the full turn's
circle) and its altitude, the next one once within acceptance_radius_m horizontally.
`KeepIn` keeps the X8 inside a box (the waypoint task's), over the guidance: it predicts the full
turn each way the X8 could still fly from its state (the bank slew and the roll's lag included:
`escape_turn_clearance_m`) and, once the better one would come within a margin of the box side,
flies that one (the side with more room). `AutopilotScenario` is the autopilot as a scenario of the
scenario player (scenarios.py's window interface).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from q2p_msgs_py import frames

from .jsbsim_fdm import CONTROL_LOWER, CONTROL_UPPER, N_CONTROLS

# A waypoint counts as reached within this horizontal distance: the autopilot's and the gym's
# waypoint task's one value (q2p_gym.tasks reads it).
WAYPOINT_REACH_RADIUS_M = 15.0

AIL, ELEV, TLA, RUD = range(4)


@dataclass(frozen=True)
class AutopilotConfig:
    """Gains and limits (controls normalised: surfaces +-1 = +-30 deg, throttle 0-1)."""

    # Lateral.
    bank_per_heading_rad_per_rad: float = 2.0  # full bank from 17.5 deg of error: a close waypoint needs the turn at once
    bank_max_rad: float = np.radians(35.0)  # turn radius ~50 m at 18 m/s (the waypoint box is 300 m wide); within what the quad follows
    bank_rate_max_radps: float = np.radians(20.0)  # slews the bank command: a step the quad (and the shield) would refuse
    aileron_per_roll_rad: float = 1.0  # the climbing-turn policy's roll gain, which holds the unstable dutch roll
    aileron_per_roll_rate_radps: float = 0.2  # damps the roll loop (the climbing-turn policy's)
    # Longitudinal: altitude -> climb rate -> pitch -> elevator.
    climb_per_altitude_mps_per_m: float = 0.25  # a 4 s altitude time constant, slow beside the pitch loop
    climb_max_mps: float = 3.0  # ~10 deg of flight path at 18 m/s: within the X8's climb power
    pitch_per_climb_error_rad_per_mps: float = 0.03  # closes the climb rate the flight-path feed-forward leaves
    pitch_integral_per_m_s: float = 0.004  # [rad per m s] removes the steady altitude error (turns, airspeed off trim)
    pitch_integral_max_rad: float = np.radians(5.0)  # anti-windup bound of that integrator
    pitch_cmd_max_rad: float = np.radians(15.0)  # pitch command bound, above and below the trim pitch
    pitch_rate_max_radps: float = np.radians(4.0)  # slews the pitch command: an elevator step pitches faster than the quad follows
    elevator_per_pitch_rad: float = 1.5  # nose-down elevator per rad of pitch above the command
    elevator_per_pitch_rate_radps: float = 0.2  # damps the short period
    # Throttle: airspeed and energy rate.
    throttle_per_airspeed_mps: float = 0.05  # a 2 m/s error moves the throttle by a tenth
    throttle_integral_per_mps_s: float = 0.01  # removes the steady airspeed error (drag in turns)
    throttle_integral_max: float = 0.3  # anti-windup bound of that integrator
    # Waypoints.
    acceptance_radius_m: float = WAYPOINT_REACH_RADIUS_M
    keep_in_radius_turns: float = 1.1  # [turn radii] the escape turn's: the roll holds ~2 deg short of the command, the speed rises
    keep_in_margin_m: float = 8.0  # the escape turn's circle stays this far inside the box: roll lag, airspeed off trim
    climb_trim_flight_path_rad: float = np.radians(5.0)  # the climbing trim the energy feed-forward is scaled from


@dataclass
class X8Autopilot:
    """The control laws (see the module). `level`, `climb`, `turn`: X8Trims at the target airspeed
    (level; climbing at config.climb_trim_flight_path_rad; banked at config.bank_max_rad)."""

    level: object
    climb: object
    turn: object
    config: AutopilotConfig = field(default_factory=AutopilotConfig)
    airspeed_mps: float | None = None  # the airspeed to hold (default: the trims')

    def __post_init__(self):
        if self.airspeed_mps is None:
            self.airspeed_mps = float(self.level.airspeed_mps)
        self.reset()

    @classmethod
    def from_x8(cls, x8, airspeed_mps: float = 18.0, altitude_m: float = 200.0,
                config: AutopilotConfig | None = None, level=None) -> X8Autopilot:
        """The trims of `x8` (an X8 core) at the airspeed and altitude (above sea level); `level`:
        the level trim there if already computed (a trim repeated on the same X8 can differ in the
        last bits)."""
        config = config or AutopilotConfig()
        level = level if level is not None else x8.trim(airspeed_mps, altitude_m)
        climb = x8.trim(airspeed_mps, altitude_m, 0.0, config.climb_trim_flight_path_rad)
        turn = x8.trim(airspeed_mps, altitude_m, config.bank_max_rad, 0.0)
        return cls(level, climb, turn, config)

    def reset(self) -> None:
        """Integrators to zero, the slewed commands to the first state's attitude (a new flight)."""
        self.pitch_integral_rad = 0.0
        self.throttle_integral = 0.0
        self.bank_cmd_rad: float | None = None
        self.pitch_cmd_rad: float | None = None

    @staticmethod
    def _slew(previous: float | None, wanted: float, start: float, rate_max: float, dt_s: float) -> float:
        """wanted, moved from the previous command (the state's value at the first) by at most rate_max dt_s."""
        base = start if previous is None else previous
        return float(base + np.clip(wanted - base, -rate_max * dt_s, rate_max * dt_s))

    @property
    def turn_radius_m(self) -> float:
        """The radius of the bank_max turn at the target airspeed (the turn trim's V / turn rate)."""
        return float(self.turn.airspeed_mps / self.turn.turn_rate_radps)

    # --- the laws, each a pure function of the state and the command ------------------------
    def bank_command_rad(self, heading_error_rad: float) -> float:
        c = self.config
        e = float(frames.wrap_angle_rad(heading_error_rad))
        return float(np.clip(c.bank_per_heading_rad_per_rad * e, -c.bank_max_rad, c.bank_max_rad))

    def aileron(self, x_ned, bank_cmd_rad: float) -> float:
        c = self.config
        x = np.asarray(x_ned)
        # The banked turn's aileron (a right turn needs some right aileron) as feed-forward, scaled by the bank.
        ff = self.level.controls[AIL] + (self.turn.controls[AIL] - self.level.controls[AIL]) * bank_cmd_rad / self.turn.roll_rad
        u = ff + c.aileron_per_roll_rad * (bank_cmd_rad - x[frames.ROLL]) - c.aileron_per_roll_rate_radps * x[frames.RATE_P]
        return float(np.clip(u, CONTROL_LOWER[AIL], CONTROL_UPPER[AIL]))

    def climb_command_mps(self, altitude_error_m: float) -> float:
        c = self.config
        return float(np.clip(c.climb_per_altitude_mps_per_m * altitude_error_m, -c.climb_max_mps, c.climb_max_mps))

    def _turn_fraction(self, roll_rad: float) -> float:
        """The share of the bank_max turn's extra load (1/cos(bank) - 1) at this roll (0 level)."""
        full = 1.0 / np.cos(self.config.bank_max_rad) - 1.0
        return float(np.clip((1.0 / np.cos(np.clip(roll_rad, -1.2, 1.2)) - 1.0) / full, 0.0, 1.5))

    def pitch_command_rad(self, x_ned, climb_cmd_mps: float) -> float:
        c = self.config
        x = np.asarray(x_ned)
        speed = max(float(np.linalg.norm(x[frames.VEL_BODY])), 1.0)
        climb_mps = -float(frames.velocity_world_from_state_ned(x)[2])
        gamma_cmd_rad = float(np.arcsin(np.clip(climb_cmd_mps / speed, -1.0, 1.0)))
        turn_rad = self._turn_fraction(x[frames.ROLL]) * (self.turn.pitch_rad - self.level.pitch_rad)
        pitch = (self.level.pitch_rad + gamma_cmd_rad + turn_rad + self.pitch_integral_rad
                 + c.pitch_per_climb_error_rad_per_mps * (climb_cmd_mps - climb_mps))
        return float(np.clip(pitch, self.level.pitch_rad - c.pitch_cmd_max_rad, self.level.pitch_rad + c.pitch_cmd_max_rad))

    def elevator(self, x_ned, pitch_cmd_rad: float) -> float:
        c = self.config
        x = np.asarray(x_ned)
        ff = self.level.controls[ELEV] + self._turn_fraction(x[frames.ROLL]) * (self.turn.controls[ELEV] - self.level.controls[ELEV])
        u = ff + c.elevator_per_pitch_rad * (x[frames.PITCH] - pitch_cmd_rad) + c.elevator_per_pitch_rate_radps * x[frames.RATE_Q]
        return float(np.clip(u, CONTROL_LOWER[ELEV], CONTROL_UPPER[ELEV]))

    def throttle(self, x_ned, climb_cmd_mps: float) -> float:
        c = self.config
        x = np.asarray(x_ned)
        speed = float(np.linalg.norm(x[frames.VEL_BODY]))
        per_gamma = (self.climb.controls[TLA] - self.level.controls[TLA]) / np.sin(c.climb_trim_flight_path_rad)
        energy_ff = per_gamma * climb_cmd_mps / max(speed, 1.0)
        turn_ff = self._turn_fraction(x[frames.ROLL]) * (self.turn.controls[TLA] - self.level.controls[TLA])
        u = (self.level.controls[TLA] + energy_ff + turn_ff + self.throttle_integral
             + c.throttle_per_airspeed_mps * (self.airspeed_mps - speed))
        return float(np.clip(u, CONTROL_LOWER[TLA], CONTROL_UPPER[TLA]))

    # --- one evaluation -----------------------------------------------------------------------
    def controls(self, x_ned, heading_rad: float, altitude_m: float, dt_s: float = 0.0) -> np.ndarray:
        """[ail, elev, tla, rud] for the state and the targets; dt_s since the last evaluation
        advances the integrators and the command slews (0: they hold; the first call starts the slews at
        the state's attitude)."""
        c = self.config
        x = np.asarray(x_ned, dtype=float)
        alt_err_m = float(altitude_m) + float(x[frames.DOWN])
        speed_err_mps = self.airspeed_mps - float(np.linalg.norm(x[frames.VEL_BODY]))
        bank_cmd = self._slew(self.bank_cmd_rad, self.bank_command_rad(float(heading_rad) - x[frames.YAW]),
                              float(x[frames.ROLL]), c.bank_rate_max_radps, dt_s)
        climb_cmd = self.climb_command_mps(alt_err_m)
        pitch_cmd = self._slew(self.pitch_cmd_rad, self.pitch_command_rad(x, climb_cmd), float(x[frames.PITCH]),
                               c.pitch_rate_max_radps, dt_s)
        self.bank_cmd_rad, self.pitch_cmd_rad = bank_cmd, pitch_cmd
        u = np.zeros(N_CONTROLS)
        u[AIL] = self.aileron(x, bank_cmd)
        u[ELEV] = self.elevator(x, pitch_cmd)
        u[TLA] = self.throttle(x, climb_cmd)
        u[RUD] = 0.0
        if dt_s > 0.0:
            # Integrate only while the loop is unsaturated, or when the error drives the output back.
            pitch_bound = abs(pitch_cmd - self.level.pitch_rad) >= c.pitch_cmd_max_rad - 1e-9
            if abs(climb_cmd) < c.climb_max_mps and not pitch_bound:
                self.pitch_integral_rad = float(np.clip(self.pitch_integral_rad + c.pitch_integral_per_m_s * alt_err_m * dt_s,
                                                        -c.pitch_integral_max_rad, c.pitch_integral_max_rad))
            thr_saturated = (u[TLA] >= CONTROL_UPPER[TLA] and speed_err_mps > 0) or (u[TLA] <= CONTROL_LOWER[TLA] and speed_err_mps < 0)
            if not thr_saturated:
                self.throttle_integral = float(np.clip(self.throttle_integral + c.throttle_integral_per_mps_s * speed_err_mps * dt_s,
                                                       -c.throttle_integral_max, c.throttle_integral_max))
        return u


def heading_to_waypoint_rad(x_ned, waypoint_enu_m, turn_radius_m: float = 0.0, acceptance_radius_m: float = 0.0) -> float:
    """The compass heading to fly toward a waypoint (map ENU): its bearing, or the present heading
    while the waypoint lies so deep inside the circle of a full turn toward it (radius
    turn_radius_m, centre abeam on the waypoint's side) that the turn passes it farther than
    acceptance_radius_m: a pursuit would orbit it for ever; straight on, it comes out of the circle."""
    x = np.asarray(x_ned)
    rel = np.asarray(waypoint_enu_m, dtype=float)[:2] - frames.ned_to_enu_position(x[frames.POS])[:2]
    bearing_rad = float(np.arctan2(rel[0], rel[1]))  # compass: atan2(east, north)
    error_rad = float(frames.wrap_angle_rad(bearing_rad - x[frames.YAW]))
    distance_m = float(np.hypot(*rel))
    along_m, cross_m = distance_m * np.cos(error_rad), distance_m * abs(np.sin(error_rad))
    from_centre_m = float(np.hypot(along_m, turn_radius_m - cross_m))
    if from_centre_m < turn_radius_m - acceptance_radius_m:
        return float(x[frames.YAW])
    return bearing_rad


def escape_turn_clearance_m(x_ned, direction: int, lower_enu_m, upper_enu_m, bank_max_rad: float,
                            bank_rate_radps: float, turn_radius_m: float, radius_airspeed_mps: float,
                            roll_lag_s: float = 0.0, dt_s: float = 0.1) -> float:
    """How far inside a horizontal box (map ENU bounds; up ignored) the full turn stays that starts now
    (direction +1 right, -1 left): the X8 holds its roll for roll_lag_s, rolls to direction * bank_max
    at bank_rate (flying on meanwhile, the turn rate by tan(roll) / tan(bank_max)), then circles;
    negative: the circle leaves the box by that much. turn_radius_m: the bank_max turn's radius at
    radius_airspeed_mps (it grows with the speed squared). The roll-in is what a late turn loses:
    ~40 m ahead at 18 m/s."""
    x = np.asarray(x_ned, dtype=float)
    speed_mps = max(float(np.linalg.norm(x[frames.VEL_BODY])), 1.0)
    radius_m = float(turn_radius_m) * (speed_mps / float(radius_airspeed_mps)) ** 2
    pos = frames.ned_to_enu_position(x[frames.POS])[:2].copy()
    roll_rad, yaw_rad = float(x[frames.ROLL]), float(x[frames.YAW])
    target_rad, lag_s = direction * bank_max_rad, float(roll_lag_s)
    while abs(target_rad - roll_rad) > 1e-9 or lag_s > 0.0:
        if lag_s > 0.0:
            lag_s -= dt_s
        else:
            roll_rad += float(np.clip(target_rad - roll_rad, -bank_rate_radps * dt_s, bank_rate_radps * dt_s))
        yaw_rad += speed_mps / radius_m * np.tan(roll_rad) / np.tan(bank_max_rad) * dt_s
        pos += speed_mps * dt_s * np.array([np.sin(yaw_rad), np.cos(yaw_rad)])  # east, north
    centre = pos + direction * radius_m * np.array([np.cos(yaw_rad), -np.sin(yaw_rad)])  # abeam on the turn's side
    lower, upper = np.asarray(lower_enu_m, dtype=float)[:2], np.asarray(upper_enu_m, dtype=float)[:2]
    return float(min(np.min(centre - lower), np.min(upper - centre)) - radius_m)


@dataclass
class KeepIn:
    """Keeps the X8 inside a horizontal box (map ENU bounds; up ignored) by a full turn that takes
    priority over the guidance: once the better of the two escape turns (escape_turn_clearance_m, the
    roll-in included) would stay less than margin_m inside, it flies that turn (the guidance's
    direction when that one is nearly as good; the direction held while the escape lasts), and hands
    back to the guidance as soon as the better turn stays margin_m inside again. Checking the turn the
    X8 can still fly, not a point ahead, starts it in time whatever the angle to the side (a turn
    already banked the wrong way included), and picks the side with more room."""

    lower_enu_m: np.ndarray
    upper_enu_m: np.ndarray
    bank_max_rad: float
    bank_rate_radps: float
    turn_radius_m: float  # the bank_max turn's at radius_airspeed_mps (escape_turn_clearance_m)
    radius_airspeed_mps: float
    margin_m: float = 5.0  # [m] AutopilotConfig.keep_in_margin_m
    roll_lag_s: float = 0.5  # [s] the roll follows the slewed bank command this late
    tie_m: float = 5.0  # [m] the guidance's turn direction wins within this of the better clearance
    turn: int = 0  # the escape turn flown: +1 right, -1 left, 0 none

    def reset(self) -> None:
        self.turn = 0

    def heading_rad(self, x_ned, wanted_heading_rad: float) -> float:
        """wanted_heading_rad (compass), or a heading 90 deg to the escape turn's side while it flies."""
        x = np.asarray(x_ned)
        clear = {d: escape_turn_clearance_m(x, d, self.lower_enu_m, self.upper_enu_m, self.bank_max_rad,
                                            self.bank_rate_radps, self.turn_radius_m, self.radius_airspeed_mps,
                                            self.roll_lag_s) for d in (-1, 1)}
        if max(clear.values()) >= self.margin_m:
            self.turn = 0
        elif self.turn == 0:
            wanted = 1 if frames.wrap_angle_rad(wanted_heading_rad - x[frames.YAW]) >= 0.0 else -1
            self.turn = wanted if clear[wanted] >= max(clear.values()) - self.tie_m else -wanted
        if self.turn == 0:
            return float(wanted_heading_rad)
        return float(frames.wrap_angle_rad(x[frames.YAW] + self.turn * 0.5 * np.pi))


@dataclass
class WaypointGuidance:
    """Targets from waypoints (map ENU, (n, 3)): the heading toward the current waypoint
    (heading_to_waypoint_rad, turn_radius_m: the autopilot's) and its up; the next once the X8 is
    within acceptance_radius_m of it horizontally (the last is held)."""

    waypoints_enu_m: np.ndarray
    acceptance_radius_m: float = WAYPOINT_REACH_RADIUS_M
    turn_radius_m: float = 0.0
    index: int = 0

    def __post_init__(self):
        self.waypoints_enu_m = np.asarray(self.waypoints_enu_m, dtype=float).reshape(-1, 3)

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints_enu_m)

    def targets(self, x_ned) -> tuple[float, float]:
        """(heading_rad, altitude_m) toward the current waypoint, after advancing past any reached."""
        pos = frames.ned_to_enu_position(np.asarray(x_ned)[frames.POS])
        while not self.done and np.hypot(*(self.waypoints_enu_m[self.index, :2] - pos[:2])) <= self.acceptance_radius_m:
            self.index += 1
        wp = self.waypoints_enu_m[min(self.index, len(self.waypoints_enu_m) - 1)]
        return heading_to_waypoint_rad(x_ned, wp, self.turn_radius_m, self.acceptance_radius_m), float(wp[2])


@dataclass
class AutopilotScenario:
    """The autopilot as a scenario-player policy: at each window's start, the controls for the
    odometry x_ned, held over the window (as ClimbingTurnPolicy). Targets: a heading and altitude,
    or a WaypointGuidance. Without a state (x_ned None) it holds the level trim."""

    autopilot: X8Autopilot
    heading_rad: float = 0.0
    altitude_m: float = 200.0
    guidance: WaypointGuidance | None = None
    needs_state = True

    def __post_init__(self):
        self._t_prev_s = None

    def targets(self, x_ned) -> tuple[float, float]:
        return self.guidance.targets(x_ned) if self.guidance is not None else (self.heading_rad, self.altitude_m)

    def window(self, t0_s: float, horizon_s: float, x_ned=None) -> tuple[np.ndarray, np.ndarray]:
        if x_ned is None:
            u = self.autopilot.level.controls.copy()
        else:
            dt_s = 0.0 if self._t_prev_s is None else max(0.0, float(t0_s) - self._t_prev_s)
            self._t_prev_s = float(t0_s)
            u = self.autopilot.controls(x_ned, *self.targets(x_ned), dt_s)
        return np.array([0.0, float(horizon_s)]), np.vstack([u, u])

    def value_at(self, t_s: float, x_ned=None) -> np.ndarray:
        return self.window(t_s, 1.0, x_ned)[1][0]
