"""Can the platform fly a recorded flight? A flight log judged against the quad the MPC models (no ROS).

One judgement for `q2p-flightlog check`, its plot (`inspect --plot`) and the launcher's start check of
a `source: flight_log` target (target_check.py). Over the airborne part of the log (ground speed >
AIRBORNE_MPS), on its own sample grid (resampled uniformly at the median spacing when the spacing
varies), each criterion per sample:

- speed: the ground speed against the top level speed at the MPC's tilt bound (q2p_vehicle.steady);
- climb: the climb rate against the top climb at that ground speed (steady);
- thrust, tilt, body_rate: what the mimicry margin and the shield judge a reference by
  (q2p_vehicle.feasibility: the accelerations over its window, the thrust and tilt they need, the
  body rate the jerk needs), against feasibility.Limits of the vehicle;
- descent: the downward acceleration against g (no negative thrust: nothing pulls a quad down
  faster than gravity; feasibility.descent_term).

A time scale S judges the log as the replay flies it at `flight_log_time_scale` S: times x S,
velocities / S, and everything re-evaluated from those (thrust keeps its gravity: no formula scales
it). `within_scale` re-evaluates at each of TIME_SCALES and names the smallest at which every
criterion is within.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from q2p_msgs_py import frames
from q2p_vehicle import feasibility

AIRBORNE_MPS = 5.0  # ground speed above which a fixed-wing log is flying
TIME_SCALES = (1.0, 1.25, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)  # the replay scales within_scale tries
# Order of the criteria: the first moment beyond names the first of these when several start together.
CRITERIA = ("speed", "climb", "descent", "thrust", "tilt", "body_rate")
UNIFORM_TOLERANCE = 0.01  # relative spread of the sample spacing below which the log is used as is
MAX_EPISODES = 3  # worst episodes printed per criterion


@dataclass(frozen=True)
class Moment:
    """One episode beyond a limit: its span and its worst sample (log times, the criterion's units)."""

    start_s: float
    end_s: float
    time_s: float
    value: float
    limit: float

    @property
    def excess(self) -> float:
        return (self.value - self.limit) / max(abs(self.limit), 1e-9)


@dataclass(frozen=True)
class Criterion:
    name: str
    label: str  # what is compared
    unit: str
    beyond_share: float  # of the airborne samples
    beyond_s: float  # airborne time beyond (samples x spacing)
    worst_value: float  # at the sample nearest to (or furthest past) its limit
    worst_limit: float
    worst_time_s: float
    episodes: list[Moment]  # every one, in time order

    @property
    def worst_episodes(self) -> list[Moment]:
        """The MAX_EPISODES furthest past the limit, worst first."""
        return sorted(self.episodes, key=lambda m: -m.excess)[:MAX_EPISODES]

    @property
    def ok(self) -> bool:
        return not self.episodes

    def line(self) -> str:
        return (f"{self.name:<14} {100.0 * self.beyond_share:5.1f} % of the airborne time beyond ({self.beyond_s:.2f} s); "
                f"worst {self.worst_value:.4g} {self.unit} against {self.worst_limit:.4g} {self.unit} "
                f"at {self.worst_time_s:.2f} s ({self.label})")

    def episode_lines(self) -> list[str]:
        return [f"{'':14} {m.start_s:.2f}-{m.end_s:.2f} s: {m.value:.4g} {self.unit} at {m.time_s:.2f} s "
                f"(limit {m.limit:.4g} {self.unit})" for m in self.worst_episodes]


@dataclass
class LogJudgement:
    time_scale: float
    airborne_s: tuple[float, float] | None  # log times; None: never airborne, the whole log judged
    spacing_s: float  # of the evaluated grid, replay time
    window_s: float  # the accelerations' window, replay time (feasibility.WINDOW_S on this grid)
    resampled: bool
    top_speed_mps: float
    max_speed_mps: float
    max_speed_at_s: float
    faster_s: float  # time faster than the top speed (the raw samples, replay time)
    criteria: dict[str, Criterion] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.criteria.values())

    def first_beyond(self) -> tuple[str, Moment] | None:
        """(criterion, episode) that starts first (ties: CRITERIA order); None when within."""
        starts = [(min(m.start_s for m in c.episodes), CRITERIA.index(c.name), c) for c in self.criteria.values() if c.episodes]
        if not starts:
            return None
        _, _, c = min(starts, key=lambda x: x[:2])
        first = min(c.episodes, key=lambda m: m.start_s)
        return c.name, first

    def spans(self) -> list[tuple[float, float, str]]:
        """(start, end, criterion) of every episode, log times."""
        return sorted((m.start_s, m.end_s, c.name) for c in self.criteria.values() for m in c.episodes)


def check_time_scale(time_scale: float, name: str = "time_scale") -> float:
    """A time scale: finite and > 0 (ValueError naming `name`)."""
    value = float(time_scale)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} = {time_scale!r} must be a finite number > 0 (1: as recorded, 2: half speed)")
    return value


def airborne_span(speed_mps) -> tuple[int, int] | None:
    """(first, last) index of the samples faster than AIRBORNE_MPS; None: none is."""
    flying = np.flatnonzero(np.asarray(speed_mps) > AIRBORNE_MPS)
    return None if len(flying) == 0 else (int(flying[0]), int(flying[-1]))


def _uniform(time_s, velocity_enu_mps) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """(times, ENU velocities, spacing, resampled): the samples themselves when evenly spaced, else
    interpolated linearly at their median spacing."""
    dt = np.diff(time_s)
    median = float(np.median(dt))
    if float(np.max(np.abs(dt - median))) <= UNIFORM_TOLERANCE * median:
        return time_s, velocity_enu_mps, median, False
    grid = time_s[0] + median * np.arange(int(math.floor((time_s[-1] - time_s[0]) / median + 1e-9)) + 1)
    v = np.stack([np.interp(grid, time_s, velocity_enu_mps[:, i]) for i in range(3)], axis=1)
    return grid, v, median, True


def _episodes(time_s, value, limit, beyond, merge_s: float, spacing_s: float) -> list[Moment]:
    """Runs of beyond samples, merged across gaps shorter than merge_s, in time order."""
    idx = np.flatnonzero(beyond)
    if len(idx) == 0:
        return []
    breaks = np.flatnonzero(np.diff(time_s[idx]) > merge_s + 0.5 * spacing_s)
    out = []
    for run in np.split(idx, breaks + 1):
        excess = (value[run] - limit[run]) / np.maximum(np.abs(limit[run]), 1e-9)
        k = int(run[int(np.argmax(excess))])
        out.append(Moment(float(time_s[run[0]]), float(time_s[run[-1]]), float(time_s[k]), float(value[k]),
                          float(limit[k])))
    return out


def _criterion(name, label, unit, time_s, value, limit, spacing_s, merge_s) -> Criterion:
    value = np.asarray(value, dtype=float)
    limit = np.broadcast_to(np.asarray(limit, dtype=float), value.shape)
    judged = np.isfinite(limit)  # a climb is not judged where the speed is already beyond
    beyond = judged & ~(value <= limit)  # a non-finite value is beyond
    if not np.any(judged):
        return Criterion(name, label, unit, 0.0, 0.0, math.nan, math.nan, math.nan, [])
    excess = np.where(judged, (value - limit) / np.maximum(np.abs(limit), 1e-9), -np.inf)
    excess = np.where(np.isnan(excess), np.inf, excess)
    worst = int(np.argmax(excess))
    n = max(int(np.sum(judged)), 1)
    return Criterion(name, label, unit, float(np.sum(beyond)) / n, float(np.sum(beyond)) * spacing_s,
                     float(value[worst]), float(limit[worst]), float(time_s[worst]),
                     _episodes(time_s, value, limit, beyond, merge_s, spacing_s))


def judge_log(log, params, max_tilt_rad: float, time_scale: float = 1.0, start_s: float | None = None,
              end_s: float | None = None) -> LogJudgement | None:
    """The judgement of a FlightLog (log times [start_s, end_s]) as replayed at time_scale, against
    QuadParams `params` with the MPC's tilt bound max_tilt_rad; a log never airborne is judged whole
    (a quad flies that too); None when fewer than 2 samples are in the window."""
    from q2p_vehicle.steady import top_climb_mps, top_speed_mps

    scale = check_time_scale(time_scale)
    t_log = log.time_s
    keep = np.ones(len(t_log), dtype=bool)
    if start_s is not None:
        keep &= t_log >= start_s
    if end_s is not None and end_s >= 0.0:
        keep &= t_log <= end_s
    t_log, v_log = t_log[keep], log.velocity_enu_mps[keep]
    if len(t_log) < 2:
        return None
    air = airborne_span(np.hypot(v_log[:, 0], v_log[:, 1]))
    if air is None or air[1] - air[0] < 2:  # too short to judge an airborne part: the whole window
        air_s, sl = None, slice(None)
    else:
        sl = slice(air[0], air[1] + 1)
        air_s = (float(t_log[air[0]]), float(t_log[air[1]]))
    t_log, v_log = t_log[sl], v_log[sl]
    t_grid, v_grid, spacing_log, resampled = _uniform(t_log, v_log)
    # The replay at time scale S: its clock runs S times the log's, its velocities are / S.
    v = v_grid / scale
    spacing = spacing_log * scale
    speed, climb = np.hypot(v[:, 0], v[:, 1]), v[:, 2]
    limits = feasibility.Limits.of_vehicle(params.mass_kg, params.max_thrust_per_motor_n, params.gravity_mps2)
    merge = limits.window_s / scale  # in log time: episodes apart by less than a window are one

    top = top_speed_mps(params, max_tilt_rad)
    speeds = np.linspace(0.0, top, 25)  # top climb over speed, interpolated (it is smooth)
    top_climbs = np.array([top_climb_mps(params, max_tilt_rad, s) for s in speeds])
    climb_limit = np.where(speed <= top, np.interp(speed, speeds, top_climbs), np.nan)  # nan: beyond in speed

    # The motion's own requirements, drag left to the speed criterion (the top level speed): with
    # drag in the thrust term ALFA's launch reads 2.01 g against 2 g for one 0.24 s sample, within
    # this grid's resolution, and the shield and the MPC's margin judge the flight with drag online.
    series = feasibility.requirement_series(frames.enu_to_ned_position(v), spacing, limits.mass_kg,
                                            limits.gravity_mps2, limits.window_s)
    t_accel = t_grid[0] + series.accel_time_s / scale  # back on the log's clock
    t_rate = t_grid[0] + series.rate_time_s / scale
    terms = feasibility.terms(series.thrust_n, series.tilt_rad, series.body_rate_radps, limits)
    descent = feasibility.descent_term(series.accel_ned_mps2[:, 2], limits.gravity_mps2)
    # Values in the units the user reads: the limit is where the term is 0.
    limit_g = limits.max_collective_thrust_n / (limits.mass_kg * limits.gravity_mps2)
    c = {
        "speed": _criterion("speed", "ground speed against the top level speed", "m/s", t_grid, speed, top,
                            spacing, merge),
        "climb": _criterion("climb", "climb rate against the top climb at that speed", "m/s", t_grid, climb,
                            climb_limit, spacing, merge),
        "descent": _criterion("descent", "downward acceleration against g", "m/s^2", t_accel,
                              limits.gravity_mps2 * (1.0 - descent), limits.gravity_mps2, spacing, merge),
        "thrust": _criterion("thrust", "specific thrust against the thrust-to-weight", "g", t_accel,
                             limit_g * (1.0 - terms["thrust"]), limit_g, spacing, merge),
        "tilt": _criterion("tilt", "thrust tilt against acos(1 / thrust-to-weight)", "deg", t_accel,
                           np.degrees(limits.tilt_bound_rad * (1.0 - terms["tilt"])),
                           math.degrees(limits.tilt_bound_rad), spacing, merge),
        "body_rate": _criterion("body_rate", "body rate the jerk needs against the rate limit", "deg/s", t_rate,
                                np.degrees(limits.body_rate_max_radps * (1.0 - terms["body_rate"])),
                                math.degrees(limits.body_rate_max_radps), spacing, merge),
    }
    # The raw samples' time faster than the top speed (the former check's figure, replay time).
    raw_speed = np.hypot(v_log[:, 0], v_log[:, 1]) / scale
    dt = np.diff(t_log, append=t_log[-1]) * scale
    fastest = int(np.argmax(raw_speed))
    return LogJudgement(scale, air_s, spacing, series.window_samples * spacing, resampled, top,
                        float(raw_speed[fastest]), float(t_log[fastest]), float(dt[raw_speed > top].sum()), c)


def within_scale(log, params, max_tilt_rad: float, start_s: float | None = None, end_s: float | None = None,
                 scales=TIME_SCALES) -> float | None:
    """The smallest of `scales` at which every criterion is within (re-evaluated at each); None: none."""
    for scale in sorted(scales):
        judged = judge_log(log, params, max_tilt_rad, scale, start_s, end_s)
        if judged is not None and judged.ok:
            return scale
    return None


def describe(criterion: str, moment: Moment, judged: LogJudgement) -> str:
    """'10.50 s (thrust: up to 3.1 g at 11.05 s, 2 g at most)': where an episode beyond starts and its worst."""
    unit = judged.criteria[criterion].unit
    return (f"{moment.start_s:.2f} s ({criterion}: up to {moment.value:.4g} {unit} at {moment.time_s:.2f} s, "
            f"{moment.limit:.4g} {unit} at most)")


def scale_text(scale: float | None) -> str:
    return "none of " + ", ".join(f"{s:g}" for s in TIME_SCALES) if scale is None else f"{scale:g}"
