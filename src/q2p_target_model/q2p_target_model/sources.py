"""Target sources (no ROS): what the target_model node steps, publishes and predicts.

One small interface, two implementations:
    engage(position_ned_m, yaw_rad, speed_mps | None)   put the target there at time 0
    advance_to(t_s) -> list of (t_step_s, x_ned)        step to the last step time <= t_s
    reference(t_s, offsets_s) -> states (m, 12)         predicted states at t_s + offsets
    state_ned(), time_s
- JsbsimTarget: the X8 core, flown with the policy's held command (zero-order hold over absolute
  time), the trim controls when that command is older than command_timeout_s.
- FlightLogTarget: a recorded flight replayed (commands are ignored).
Times are seconds since engagement. `starts_with_controller`: a replay is a schedule fixed in
advance, so its time 0 must be the instant the controller takes the platform over, or the platform
joins it somewhere in the middle of the flight (on ALFA 2.6 s in: the tightest turn, beyond a level
quad's reach); in real time the node holds such a source at its start until the first motor command
(docs/lockstep.md, "Real time"). The JSBSim X8 flies trim from its spawn, the platform carried
alongside it, and a policy steers it by the commands' own stamps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from q2p_msgs_py import frames

from .aircraft import load_aircraft
from .flight_log import FlightLogTrajectory, Placement
from .geodesy import GeodeticOrigin
from .jsbsim_fdm import CONTROL_LOWER, CONTROL_UPPER
from .lookahead import Lookahead
from .x8 import X8, X8Trim
from .zoh import TIME_EPS_S, zoh_values


@dataclass
class HeldCommand:
    """A policy command: points at absolute times stamp_s + offsets_s, zero-order hold."""

    stamp_s: float
    offsets_s: np.ndarray
    values: np.ndarray

    def value_at(self, t_s: float) -> np.ndarray:
        return zoh_values(self.stamp_s + self.offsets_s, self.values, t_s)


def clip_controls(values: np.ndarray) -> tuple[np.ndarray, int]:
    """Values clipped to the contract bounds, and how many were outside."""
    clipped = np.clip(values, CONTROL_LOWER, CONTROL_UPPER)
    return clipped, int(np.count_nonzero(clipped != values))


@dataclass
class CommandCounters:
    commands: int = 0
    clipped_commands: int = 0
    clipped_values: int = 0
    stale_holds: int = 0  # steps flown on trim because the command was older than the timeout
    extra: dict = field(default_factory=dict)


class _FlownSchedule:
    """The controls the live aircraft will fly at t (JsbsimTarget.controls_at), staleness judged at
    t_ref_s: what the predictor follows."""

    def __init__(self, target: JsbsimTarget, t_ref_s: float):
        self._target, self._t_ref_s = target, t_ref_s

    def value_at(self, t_s: float) -> np.ndarray:
        return self._target.controls_at(t_s, self._t_ref_s, count=False)

    def values_at(self, times_s: np.ndarray) -> np.ndarray:
        """value_at over an array of times, (n, 4), in one set of numpy calls (the predictor asks
        for every JSBSim step of the horizon: 120 Python calls per reference otherwise)."""
        return self._target.controls_over(np.asarray(times_s, dtype=float), self._t_ref_s)


class JsbsimTarget:
    name = "jsbsim"
    starts_with_controller = False

    def __init__(self, dt_s: float, airspeed_mps: float, altitude_asl_m: float,
                 command_timeout_s: float = 0.5, origin_lat_deg: float = 0.0, origin_lon_deg: float = 0.0,
                 actuator: dict | None = None, aircraft: str = "x8", predictor_reuse: bool = True):
        self.dt_s = float(dt_s)
        self.predictor_reuse = bool(predictor_reuse)  # carry the prediction on between ticks (lookahead.py)
        self.lookahead: Lookahead | None = None
        self.aircraft = str(aircraft)
        self.airspeed_mps = float(airspeed_mps)
        self.altitude_asl_m = float(altitude_asl_m)
        self.command_timeout_s = float(command_timeout_s)
        self._lat, self._lon, self._actuator = origin_lat_deg, origin_lon_deg, actuator
        self.x8: X8 | None = None
        self.trim: X8Trim | None = None
        self.command: HeldCommand | None = None  # the newest
        self.previous: HeldCommand | None = None  # the one before: it still rules before command.stamp_s
        self.counters = CommandCounters()
        self.holding_trim = False

    @property
    def engaged(self) -> bool:
        return self.x8 is not None

    def engage(self, position_ned_m, yaw_rad: float, speed_mps: float | None = None) -> np.ndarray:
        """Trimmed level flight at `position_ned_m`, heading yaw_rad, airspeed speed_mps (default the
        configured airspeed). The map origin is placed so that the spawn is altitude_asl_m above sea
        level: the atmosphere is that of the configured altitude wherever the map is."""
        position = np.asarray(position_ned_m, dtype=float)
        origin = GeodeticOrigin(self._lat, self._lon, self.altitude_asl_m + position[2])
        self.x8 = load_aircraft(self.aircraft, self.dt_s, origin, self._actuator)
        self.trim = self.x8.trim(self.airspeed_mps if speed_mps is None else speed_mps, self.altitude_asl_m)
        self.x8.set_state_ned(self.trim.state_ned(position, yaw_rad), self.trim.controls)
        self.lookahead = Lookahead(self.x8) if self.predictor_reuse else None
        self.command = self.previous = None
        return self.x8.state_ned()

    def reengage(self, position_ned_m, yaw_rad: float, speed_mps: float | None = None, flight_path_rad: float = 0.0) -> np.ndarray:
        """The aircraft moved to `position_ned_m` in trimmed flight, heading yaw_rad, airspeed
        speed_mps (default the configured one), on the flight path angle flight_path_rad (climb
        positive), its clock and held commands running on (reengage.py); returns its state.
        RuntimeError when it has no trim there (the aircraft stays as it was)."""
        position = np.asarray(position_ned_m, dtype=float)
        altitude_asl_m = self.x8.origin.alt_m - float(position[2])
        trim = self.x8.trim(self.airspeed_mps if speed_mps is None else speed_mps, altitude_asl_m,
                            flight_path_rad=flight_path_rad)
        self.x8.move_to(trim.state_ned(position, yaw_rad), trim.controls)
        self.trim = trim  # what it flies without a fresh command from now on
        return self.x8.state_ned()

    @property
    def time_s(self) -> float:
        return self.x8.time_s

    def state_ned(self) -> np.ndarray:
        return self.x8.state_ned()

    def set_command(self, stamp_s: float, offsets_s: np.ndarray, values: np.ndarray) -> int:
        """Holds a (validated, finite) command; returns how many values were clipped."""
        clipped, n_clipped = clip_controls(np.asarray(values, dtype=float))
        if self.command is not None and stamp_s > self.command.stamp_s + TIME_EPS_S:
            self.previous = self.command
        self.command = HeldCommand(float(stamp_s), np.asarray(offsets_s, dtype=float), clipped)
        self.counters.commands += 1
        if n_clipped:
            self.counters.clipped_commands += 1
            self.counters.clipped_values += n_clipped
        return n_clipped

    def hold_values(self, values: np.ndarray) -> None:
        """The newest command's values replaced (its stamp and offsets kept, nothing counted): what
        the shield makes the X8 fly instead of the policy's."""
        c = self.command
        self.command = HeldCommand(c.stamp_s, c.offsets_s, np.asarray(values, dtype=float))

    def command_is_stale(self, t_s: float) -> bool:
        """Whether the newest command is older than command_timeout_s at t_s (the X8 flies trim)."""
        return self.command is None or t_s - self.command.stamp_s > self.command_timeout_s + TIME_EPS_S

    def controls_at(self, t_s: float, t_ref_s: float | None = None, count: bool = True) -> np.ndarray:
        """The controls at t_s: zero-order hold over the commands held, i.e. the newest command from
        its stamp on and the previous one before it (a command arriving early does not act before
        its stamp); trim before any command and when the ruling command is older than
        command_timeout_s at t_ref_s (default t_s: the age is judged at the instant flown)."""
        command = self.command
        if command is not None and t_s < command.stamp_s - TIME_EPS_S:
            command = self.previous
        age_at = t_s if t_ref_s is None else t_ref_s
        if command is None or age_at - command.stamp_s > self.command_timeout_s + TIME_EPS_S:
            if count and command is not None:
                self.counters.stale_holds += 1
            if count:
                self.holding_trim = command is not None
            return self.trim.controls.copy()
        if count:
            self.holding_trim = False
        return command.value_at(t_s)

    def controls_over(self, times_s: np.ndarray, t_ref_s: float) -> np.ndarray:
        """controls_at(t, t_ref_s, count=False) for each t of times_s (n,), as (n, 4): the same
        choice of command, staleness and zero-order hold, vectorised."""
        out = np.empty((times_s.size, len(CONTROL_LOWER)))
        newest = np.ones(times_s.size, dtype=bool)
        if self.command is not None:
            newest = times_s >= self.command.stamp_s - TIME_EPS_S
        for command, rows in ((self.command, newest), (self.previous, ~newest)):
            if not rows.any():
                continue
            if command is None or t_ref_s - command.stamp_s > self.command_timeout_s + TIME_EPS_S:
                out[rows] = self.trim.controls
            else:
                out[rows] = command.value_at(times_s[rows])
        return out

    def advance_to(self, t_s: float) -> list[tuple[float, np.ndarray]]:
        out = []
        while (self.x8.steps + 1) * self.dt_s <= t_s + TIME_EPS_S:
            u = self.controls_at(self.x8.time_s)
            out.append((self.x8.time_s + self.dt_s, self.x8.step(u)))
        return out

    def reference(self, t_s: float, offsets_s) -> np.ndarray:
        """Predicted states at t_s + offsets, from the aircraft's state at its last step <= t_s,
        flying the held command (its last value held past its end), or trim when that command is
        already stale at t_s."""
        lead_s = t_s - self.x8.time_s
        schedule = _FlownSchedule(self, t_s)
        predictor = self.lookahead if self.lookahead is not None else self.x8
        return predictor.predict_at(schedule, lead_s + np.asarray(offsets_s, dtype=float))


class FlightLogTarget:
    name = "flight_log"
    starts_with_controller = True

    def __init__(self, trajectory: FlightLogTrajectory, dt_s: float):
        self.trajectory = trajectory
        self.dt_s = float(dt_s)
        self.steps = 0
        self._engaged = False
        self.counters = CommandCounters()
        self.holding_trim = False

    @property
    def engaged(self) -> bool:
        return self._engaged

    def engage(self, position_ned_m=None, yaw_rad: float | None = None, speed_mps: float | None = None) -> np.ndarray:
        """Places the log's start at position_ned_m (None: where it was flown), turned to yaw_rad
        (None: its own heading). The speed is the log's."""
        traj = self.trajectory
        yaw_log = traj.state_ned(traj.start_s)[frames.YAW]
        yaw_offset = 0.0 if yaw_rad is None else float(yaw_rad - yaw_log)
        traj.place(Placement(traj.start_s, None if position_ned_m is None else np.asarray(position_ned_m, float), yaw_offset))
        self.steps = 0
        self._engaged = True
        return self.state_ned()

    @property
    def time_s(self) -> float:
        return self.steps * self.dt_s

    @property
    def ended(self) -> bool:
        return self.trajectory.start_s + self.time_s >= self.trajectory.end_s

    def state_ned(self) -> np.ndarray:
        return self.trajectory.state_ned(self.trajectory.start_s + self.time_s)

    def set_command(self, stamp_s, offsets_s, values) -> int:
        self.counters.commands += 1  # counted, not flown: a recorded flight cannot be steered
        return 0

    def advance_to(self, t_s: float) -> list[tuple[float, np.ndarray]]:
        n_new = int(np.floor(t_s / self.dt_s + 1e-9)) - self.steps
        if n_new <= 0:
            return []
        times = (self.steps + 1 + np.arange(n_new)) * self.dt_s
        states = self.trajectory.states_ned(self.trajectory.start_s + times)
        self.steps += n_new
        return list(zip(times.tolist(), states, strict=True))

    def reference(self, t_s: float, offsets_s) -> np.ndarray:
        return self.trajectory.states_ned(self.trajectory.start_s + t_s + np.asarray(offsets_s, dtype=float))
