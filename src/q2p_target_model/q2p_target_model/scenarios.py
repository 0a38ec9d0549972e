"""Command schedules for the X8: what a scripted policy sends (no ROS).

A CommandSchedule is a zero-order hold of u = [ail, elev, tla, rud] (normalized, contract bounds)
over absolute time in seconds: the point with the largest time <= t applies, the first point
applies before it and the last one after it. `window(t0, horizon_s)` is what a policy publishes
at t0: offsets from t0 with the value at t0 first and every breakpoint inside the horizon at its
exact offset, closed by a point at the horizon.

Builders: trim_hold, pitch_disturbance, roll_disturbance, climbing_turn (from a turn trim of the
X8 core: `X8.trim(airspeed, altitude, bank_rad, flight_path_rad)`), files, and the classical
autopilot (autopilot.py: heading and altitude hold, or waypoints) as `AutopilotScenario`.

Open loop or state feedback: the published X8 has an unstable dutch roll (lambda ~ 0.23 +- 3.2j),
so a 60 s turn flown on trim controls alone does not stay steady. `ClimbingTurnPolicy` is the
climbing turn as a (tiny) policy: the turn trim as feed-forward plus aileron feedback on roll angle
and roll rate, evaluated at the window's start and held over it. Every schedule and policy has
`window(t0_s, horizon_s, x_ned=None)`; `needs_state` says whether x_ned is used.

File formats:

YAML (piecewise constant, or sampled):
    # piecewise constant: breakpoints; a value may be the word "trim" (the trim control of that
    # channel, needs `trim=` when loading); missing channels hold their previous value (trim first)
    points:
      - {t: 0.0, elevator: trim, throttle: trim}
      - {t: 5.0, elevator: -0.5}
      - {t: 5.2, elevator: trim}
    # or sampled: one row [ail, elev, tla, rud] every sample_period_s from start_s
    sample_period_s: 0.02
    start_s: 0.0
    values: [[0.0, 0.07, 0.12, 0.0], [0.0, 0.08, 0.12, 0.0]]
CSV: a header row `time_s,aileron,elevator,throttle,rudder` (any column order, `#` comments), one
breakpoint per row; a sampled sequence is simply one row per sample.
Times must increase strictly; values must lie within the bounds (a file is rejected, not clipped).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from q2p_msgs_py import frames

from .autopilot import AutopilotScenario, WaypointGuidance, X8Autopilot
from .jsbsim_fdm import CONTROL_LOWER, CONTROL_UPPER, N_CONTROLS
from .zoh import TIME_EPS_S, zoh_values

CHANNELS = ("aileron", "elevator", "throttle", "rudder")  # = contract.X8_CONTROL_JOINTS
AIL, ELEV, TLA, RUD = range(4)


@dataclass(frozen=True)
class CommandSchedule:
    times_s: np.ndarray  # (n,) strictly increasing absolute times
    values: np.ndarray  # (n, 4)
    needs_state = False

    def __post_init__(self):
        times = np.atleast_1d(np.asarray(self.times_s, dtype=float))
        values = np.asarray(self.values, dtype=float).reshape(len(times), N_CONTROLS)
        if len(times) == 0:
            raise ValueError("a schedule needs at least one point")
        if np.any(np.diff(times) <= 0.0):
            raise ValueError("schedule times must increase strictly")
        if not np.all(np.isfinite(values)) or not np.all(np.isfinite(times)):
            raise ValueError("schedule values and times must be finite")
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "values", values)

    def value_at(self, t_s: float) -> np.ndarray:
        return zoh_values(self.times_s, self.values, float(t_s)).copy()

    def window(self, t0_s: float, horizon_s: float, x_ned=None) -> tuple[np.ndarray, np.ndarray]:
        """(offsets_s (m,), values (m, 4)): the value at t0, each breakpoint in (t0, t0 + horizon)
        at its exact offset, and a closing point at the horizon. x_ned is ignored (open loop)."""
        inside = (self.times_s > t0_s + TIME_EPS_S) & (self.times_s < t0_s + horizon_s - TIME_EPS_S)
        offsets = np.concatenate([[0.0], self.times_s[inside] - t0_s, [horizon_s]])
        values = np.vstack([self.value_at(t0_s), self.values[inside], self.value_at(t0_s + horizon_s)])
        return offsets, values

    @property
    def end_s(self) -> float:
        return float(self.times_s[-1])


def constant(controls) -> CommandSchedule:
    return CommandSchedule(np.array([0.0]), np.asarray(controls, dtype=float)[None, :])


def trim_hold(trim) -> CommandSchedule:
    """Holds the trim controls (an X8Trim, or a (4,) control vector) for ever."""
    return constant(_controls_of(trim))


def _pulse(trim, channel: int, value: float, at_s: float, duration_s: float) -> CommandSchedule:
    base = _controls_of(trim)
    pulse = base.copy()
    pulse[channel] = value
    times = [0.0, at_s, at_s + duration_s] if at_s > 0.0 else [at_s, at_s + duration_s]
    values = [base, pulse, base] if at_s > 0.0 else [pulse, base]
    return CommandSchedule(np.array(times), np.array(values))


def pitch_disturbance(trim, at_s: float = 5.0, duration_s: float = 0.2, fraction: float = 0.5) -> CommandSchedule:
    """Trim, then `fraction` of full nose-up elevator (elevator command = -fraction: nose up is
    negative) for duration_s from at_s, then trim again."""
    return _pulse(trim, ELEV, -float(fraction), at_s, duration_s)


def roll_disturbance(trim, at_s: float = 5.0, duration_s: float = 0.2, fraction: float = 0.5) -> CommandSchedule:
    """Trim, then `fraction` of full left aileron (aileron command = -fraction) for duration_s."""
    return _pulse(trim, AIL, -float(fraction), at_s, duration_s)


def climbing_turn(turn_trim, duration_s: float = 60.0, start_s: float = 0.0, level_trim=None) -> CommandSchedule:
    """The controls of a steady climbing turn (`turn_trim` from X8.trim with a bank and a flight
    path angle) from start_s for duration_s; before and after, `level_trim` (default: the turn
    controls throughout)."""
    turn = _controls_of(turn_trim)
    if level_trim is None:
        return constant(turn)
    level = _controls_of(level_trim)
    times = [0.0, start_s, start_s + duration_s] if start_s > 0.0 else [start_s, start_s + duration_s]
    values = [level, turn, level] if start_s > 0.0 else [turn, level]
    return CommandSchedule(np.array(times), np.array(values))


@dataclass(frozen=True)
class ClimbingTurnPolicy:
    """A steady climbing turn held by state feedback: u = u_ff(t) + aileron correction
    k_roll (roll_ref(t) - roll) - k_roll_rate (p - p_ref(t)), gains per rad and per rad/s of the
    normalized aileron. roll_ref and p_ref are the turn trim's during [start, start + duration) and
    level (0) outside, where the feed-forward is `level_trim`."""

    turn_trim: object
    level_trim: object
    start_s: float = 0.0
    duration_s: float = 60.0
    k_roll: float = 1.0
    k_roll_rate: float = 0.2
    needs_state = True

    @property
    def feedforward(self) -> CommandSchedule:
        return climbing_turn(self.turn_trim, self.duration_s, self.start_s, self.level_trim)

    def in_turn(self, t_s: float) -> bool:
        return self.start_s - TIME_EPS_S <= t_s < self.start_s + self.duration_s - TIME_EPS_S

    def window(self, t0_s: float, horizon_s: float, x_ned=None) -> tuple[np.ndarray, np.ndarray]:
        offsets, values = self.feedforward.window(t0_s, horizon_s)
        if x_ned is not None:
            if self.in_turn(t0_s):
                roll_ref, p_ref = self.turn_trim.roll_rad, float(self.turn_trim.rates_frd_radps[0])
            else:
                roll_ref, p_ref = 0.0, 0.0
            correction = self.k_roll * (roll_ref - x_ned[frames.ROLL]) - self.k_roll_rate * (x_ned[frames.RATE_P] - p_ref)
            values = values.copy()
            values[:, AIL] = np.clip(values[:, AIL] + correction, CONTROL_LOWER[AIL], CONTROL_UPPER[AIL])
        return offsets, values

    def value_at(self, t_s: float, x_ned=None) -> np.ndarray:
        return self.window(t_s, 1.0, x_ned)[1][0]


def _controls_of(trim) -> np.ndarray:
    controls = getattr(trim, "controls", trim)
    return np.asarray(controls, dtype=float).reshape(N_CONTROLS).copy()


# --- the scenario player's computation (scenario_node.py and the in-process loop) -------------
SCENARIOS = ("trim_hold", "pitch_disturbance", "roll_disturbance", "climbing_turn", "autopilot", "autopilot_waypoints", "file")


def build_policy(p, x8):
    """(policy, level trim) from the scenario_player's parameter values `p`, trimmed on the X8 core
    `x8` at initial_airspeed_mps and initial_altitude_m (RuntimeError: no trim there; ValueError:
    no usable command file)."""
    trim = x8.trim(p["initial_airspeed_mps"], p["initial_altitude_m"])
    name = p["scenario"]
    if name == "trim_hold":
        return trim_hold(trim), trim
    if name == "pitch_disturbance":
        return pitch_disturbance(trim, p["disturbance_time_s"], p["disturbance_duration_s"], p["disturbance_fraction"]), trim
    if name == "roll_disturbance":
        return roll_disturbance(trim, p["disturbance_time_s"], p["disturbance_duration_s"], p["disturbance_fraction"]), trim
    if name == "climbing_turn":
        turn = x8.trim(
            p["initial_airspeed_mps"], p["initial_altitude_m"],
            np.radians(p["climbing_turn_bank_deg"]), np.radians(p["climbing_turn_flight_path_deg"]),
        )
        return ClimbingTurnPolicy(
            turn, trim, p["climbing_turn_start_s"], p["climbing_turn_duration_s"],
            p["climbing_turn_k_roll"], p["climbing_turn_k_roll_rate"],
        ), trim
    if name in ("autopilot", "autopilot_waypoints"):
        # Holds initial_airspeed_mps (the trims'): the player trims the X8 as the target does.
        autopilot = X8Autopilot.from_x8(x8, p["initial_airspeed_mps"], p["initial_altitude_m"], level=trim)
        if name == "autopilot":
            return AutopilotScenario(autopilot, np.radians(p["target_heading_deg"]), p["target_altitude_m"]), trim
        flat = np.asarray(p["waypoints_enu_m"], dtype=float)
        if flat.size < 3 or flat.size % 3:
            raise ValueError(f"parameter 'waypoints_enu_m' = {p['waypoints_enu_m']!r}: [e, n, u] triples, at least one")
        guidance = WaypointGuidance(flat.reshape(-1, 3), p["autopilot_acceptance_radius_m"], autopilot.turn_radius_m)
        return AutopilotScenario(autopilot, guidance=guidance), trim
    if not p["command_file"]:
        raise ValueError("parameter 'command_file' is required with scenario 'file'")
    try:
        return load_schedule(p["command_file"], trim), trim
    except (OSError, ValueError) as exc:
        raise ValueError(f"parameter 'command_file' = {p['command_file']!r}: {exc}") from exc


class PolicyPlayer:
    """A policy's command for node time t_ns: scenario time 0 is the first command asked for."""

    def __init__(self, policy, horizon_s: float):
        self.policy = policy
        self.horizon_s = float(horizon_s)
        self.start_ns: int | None = None

    def command(self, t_ns: int, x_ned=None) -> tuple[np.ndarray, np.ndarray]:
        """(offsets_s, values (m, 4)) of the window from t_ns; x_ned: the target's current state."""
        if self.start_ns is None:
            self.start_ns = int(t_ns)
        return self.policy.window((t_ns - self.start_ns) * 1e-9, self.horizon_s, x_ned)


def state_is_current(t_ns: int, state_stamp_ns: int | None, state_rate_hz: float) -> bool:
    """The target's odometry of tick t_ns is its last step at or before t_ns: stamped less than one
    step period before it. Stamps are rounded to ns, so the step before that one can be a period
    less 0.5 ns old (at 120 Hz, every 0.1 s tick: 8333333 ns, which "< 1e9 / 120" let through, and
    the feedback then used the older state or the newer one by the order messages arrived in):
    one period less 1 ns tells them apart."""
    return state_stamp_ns is not None and t_ns - state_stamp_ns < 1e9 / state_rate_hz - 1.0


# --- files --------------------------------------------------------------------------------------
def _check_bounds(values: np.ndarray, source: str) -> None:
    bad = (values < CONTROL_LOWER - 1e-12) | (values > CONTROL_UPPER + 1e-12) | ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(
            f"{source}: row {row} {CHANNELS[col]} = {values[row, col]} is outside "
            f"[{CONTROL_LOWER[col]}, {CONTROL_UPPER[col]}]"
        )


def load_schedule(path, trim=None) -> CommandSchedule:
    """A schedule from a .yaml/.yml or .csv file (format in the module doc)."""
    path = Path(path)
    if path.suffix.lower() in (".yaml", ".yml"):
        schedule = _load_yaml(path, trim)
    elif path.suffix.lower() == ".csv":
        schedule = _load_csv(path)
    else:
        raise ValueError(f"{path}: unknown command file type (use .yaml, .yml or .csv)")
    _check_bounds(schedule.values, str(path))
    return schedule


def _load_yaml(path: Path, trim) -> CommandSchedule:
    import yaml

    data = yaml.safe_load(path.read_text()) or {}
    if "values" in data:
        values = np.asarray(data["values"], dtype=float)
        if values.ndim != 2 or values.shape[1] != N_CONTROLS:
            raise ValueError(f"{path}: 'values' must be rows of 4 [ail, elev, tla, rud]")
        period = float(data["sample_period_s"])
        if period <= 0.0:
            raise ValueError(f"{path}: sample_period_s must be positive")
        times = float(data.get("start_s", 0.0)) + period * np.arange(len(values))
        return CommandSchedule(times, values)
    points = data.get("points")
    if not points:
        raise ValueError(f"{path}: needs 'points' (piecewise constant) or 'values' (sampled)")
    current = _controls_of(trim) if trim is not None else np.array([0.0, 0.0, 0.0, 0.0])
    times, rows = [], []
    for i, point in enumerate(points):
        unknown = set(point) - set(CHANNELS) - {"t"}
        if unknown:
            raise ValueError(f"{path}: point {i} has unknown keys {sorted(unknown)}")
        row = current.copy()
        for c, name in enumerate(CHANNELS):
            if name not in point:
                continue
            value = point[name]
            if value == "trim":
                if trim is None:
                    raise ValueError(f"{path}: point {i} uses 'trim' but no trim was given")
                value = _controls_of(trim)[c]
            row[c] = float(value)
        times.append(float(point["t"]))
        rows.append(row)
        current = row
    return CommandSchedule(np.array(times), np.array(rows))


def _load_csv(path: Path) -> CommandSchedule:
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    reader = csv.DictReader(lines)
    header = [h.strip() for h in (reader.fieldnames or [])]
    missing = {"time_s", *CHANNELS} - set(header)
    if missing:
        raise ValueError(f"{path}: missing columns {sorted(missing)}")
    times, rows = [], []
    for record in reader:
        record = {k.strip(): v for k, v in record.items()}
        times.append(float(record["time_s"]))
        rows.append([float(record[c]) for c in CHANNELS])
    return CommandSchedule(np.array(times), np.array(rows))
