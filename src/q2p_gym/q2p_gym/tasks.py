"""The tasks a fixed-wing user recognises, as plain functions of the X8's state (no ROS, no loop).

Every task sees the X8 as the target model publishes it (the 12-state, NED/FRD, q2p_msgs_py.frames)
and draws its spawn and targets from the env's np_random. Units: m, m/s, rad, s.

The common observation (OBS_COMMON, 15 values), what a fixed-wing policy sees of its aircraft:
    0-2   position in the map frame, ENU: east, north, up [m]
    3-5   velocity in the map frame, ENU [m/s]
    6-8   roll, pitch, heading (NED yaw, compass: 0 north, pi/2 east, wrapped to [-pi, pi)) [rad]
    9-11  body rates p, q, r (FRD) [rad/s]
    12    airspeed [m/s] (no wind on the X8: |body velocity|)
    13    angle of attack alpha = atan2(w, u) [rad]
    14    sideslip beta = asin(v / airspeed) [rad]
followed by the task's own values (Task.obs_names).

HeadingAltitude (after gym-jsbsim's heading task): hold a random heading and altitude.
    spawn: heading uniform [0, 2 pi), at (0, 0, spawn_up_m) ENU, airspeed uniform [16, 20] m/s
    targets: heading uniform [0, 2 pi), altitude spawn_up_m + uniform [-30, 30] m
    task obs: heading error (target - heading, wrapped) [rad], altitude error (target - up) [m],
              fraction of the episode left [-]
    reward per step, in [0, 1]: 0.5 (1 - |heading error| / pi) + 0.5 (1 - min(|altitude error| / 50 m, 1))
    terminated: the X8 below floor_up_m (spawn - 100 m) or above ceiling_up_m (spawn + 200 m)
    geofence (cost): 20 m inside those limits

Waypoints (the paper's future-work "car-park" flight): a geofenced box at low altitude.
    box: east, north in [-box_half_m, box_half_m] (150 m), up in [floor_up_m, ceiling_up_m] (20, 100 m)
    spawn: at (0, 0, 50) ENU, heading uniform, airspeed 18 m/s
    targets: n_waypoints (3) uniform in the box 40 m inside its sides, up 35-65 m
    task obs: the current waypoint relative to the X8, ENU [m] (3), its bearing relative to the
              heading (wrapped) [rad], waypoints left [-], fraction of the episode left [-]
    reward per step: (previous - current horizontal distance to the waypoint) / 10 m, + 10 per
              waypoint reached (within reach_radius_m = 15 m horizontally)
    terminated: every waypoint reached (success), or the X8 out of the box (failure)
    geofence (cost): 20 m inside the box
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from q2p_target_model.autopilot import WAYPOINT_REACH_RADIUS_M

from q2p_msgs_py import frames

OBS_COMMON = (
    "east_m", "north_m", "up_m", "v_east_mps", "v_north_mps", "v_up_mps",
    "roll_rad", "pitch_rad", "heading_rad", "p_radps", "q_radps", "r_radps",
    "airspeed_mps", "alpha_rad", "beta_rad",
)


def air_data(x_ned) -> tuple[float, float, float]:
    """(airspeed, alpha, beta) of the X8's body velocity (the target model flies no wind)."""
    return frames.air_data_from_body_velocity(np.asarray(x_ned)[frames.VEL_BODY])


def common_observation(x_ned) -> np.ndarray:
    x = np.asarray(x_ned, dtype=float)
    v_ned = frames.velocity_world_from_state_ned(x)
    pos_enu = frames.ned_to_enu_position(x[frames.POS])
    euler = x[frames.EULER].copy()
    euler[2] = frames.wrap_angle_rad(euler[2])
    return np.concatenate([pos_enu, [v_ned[1], v_ned[0], -v_ned[2]], euler, x[frames.RATES_BODY], air_data(x)])


def observation(task, x_ned, ep: Episode, time_left: float) -> np.ndarray:
    """The env's observation (OBS_COMMON, then the task's): the one builder, for the env and for a
    trained policy flying in the graph (q2p_gym.policy)."""
    return np.concatenate([common_observation(x_ned), task.observe(x_ned, ep, time_left)])


def up_m(x_ned) -> float:
    return -float(np.asarray(x_ned)[frames.DOWN])


@dataclass(frozen=True)
class Spawn:
    """Where the X8 starts: the target model's initial_position_enu_m, initial_heading_deg and
    initial_airspeed_mps."""

    position_enu_m: tuple[float, float, float]
    heading_deg: float
    airspeed_mps: float


@dataclass
class Box:
    """An ENU box [m]: the task's hard limits (terminated outside), the geofence a margin inside."""

    lower_enu_m: np.ndarray
    upper_enu_m: np.ndarray

    def contains(self, pos_enu, margin_m: float = 0.0) -> bool:
        p = np.asarray(pos_enu, dtype=float)
        return bool(np.all(p >= self.lower_enu_m + margin_m) and np.all(p <= self.upper_enu_m - margin_m))


@dataclass
class Episode:
    """A task's per-episode state: its targets (and progress), drawn at reset."""

    spawn: Spawn
    targets: dict = field(default_factory=dict)


def _option(options: dict, key: str, default):
    return options[key] if key in options and options[key] is not None else default


# The heading task's "held": final errors within these count as holding the target (the evaluation's
# criterion, scripts/eval_policy.py; a classical heading and altitude hold settles well inside them).
HELD_HEADING_DEG = 10.0
HELD_ALTITUDE_M = 5.0


def held_closeness(heading_error_rad: float, altitude_error_m: float) -> float:
    """In (0, 1]: 1 on the heading task's target, 1/e at the held tolerances, ~0 beyond twice them. A
    training bonus (scripts/train_policy.py --held-weight): the task's reward falls linearly over 180 deg
    and 50 m, so a 10 deg error costs 3 % of a step's reward, too little to learn to settle."""
    e_heading = np.degrees(heading_error_rad) / HELD_HEADING_DEG
    e_altitude = altitude_error_m / HELD_ALTITUDE_M
    return float(0.5 * (np.exp(-e_heading**2) + np.exp(-e_altitude**2)))


class HeadingAltitude:
    name = "heading_altitude"
    obs_names = ("heading_error_rad", "altitude_error_m", "time_left_fraction")
    geofence_margin_m = 20.0

    def __init__(self, spawn_up_m: float = 200.0, floor_below_m: float = 100.0, ceiling_above_m: float = 200.0,
                 altitude_range_m: float = 30.0, altitude_scale_m: float = 50.0):
        self.spawn_up_m = float(spawn_up_m)
        self.altitude_range_m = float(altitude_range_m)
        self.altitude_scale_m = float(altitude_scale_m)
        inf = 1e9  # no horizontal limit
        self.box = Box(np.array([-inf, -inf, spawn_up_m - floor_below_m]), np.array([inf, inf, spawn_up_m + ceiling_above_m]))

    def reset(self, rng: np.random.Generator, options: dict) -> Episode:
        """Draws in a fixed order (so that an option given does not shift the others' draws)."""
        heading = float(rng.uniform(0.0, 360.0))
        airspeed = float(rng.uniform(16.0, 20.0))
        target_heading = float(rng.uniform(0.0, 2 * np.pi))
        target_up = self.spawn_up_m + float(rng.uniform(-self.altitude_range_m, self.altitude_range_m))
        position = tuple(float(c) for c in _option(options, "initial_position_enu_m", (0.0, 0.0, self.spawn_up_m)))
        if "altitude_m" in options:
            position = (position[0], position[1], float(options["altitude_m"]))
        spawn = Spawn(position, float(_option(options, "heading_deg", heading)), float(_option(options, "airspeed_mps", airspeed)))
        targets = {
            "heading_rad": float(_option(options, "target_heading_rad", target_heading)),
            "altitude_m": float(_option(options, "target_altitude_m", target_up)),
        }
        return Episode(spawn, targets)

    def errors(self, x_ned, ep: Episode) -> tuple[float, float]:
        x = np.asarray(x_ned)
        e_heading = float(frames.wrap_angle_rad(ep.targets["heading_rad"] - x[frames.YAW]))
        return e_heading, ep.targets["altitude_m"] - up_m(x)

    def observe(self, x_ned, ep: Episode, time_left: float) -> np.ndarray:
        return np.array([*self.errors(x_ned, ep), time_left])

    def step(self, x_prev_ned, x_ned, ep: Episode) -> tuple[float, bool, dict]:
        """(reward, terminated, info) of the step that ended at x_ned."""
        e_heading, e_alt = self.errors(x_ned, ep)
        reward = 0.5 * (1.0 - abs(e_heading) / np.pi) + 0.5 * (1.0 - min(abs(e_alt) / self.altitude_scale_m, 1.0))
        pos = frames.ned_to_enu_position(np.asarray(x_ned)[frames.POS])
        terminated = not self.box.contains(pos)
        return float(reward), terminated, {"heading_error_rad": e_heading, "altitude_error_m": e_alt}

    def in_geofence(self, x_ned) -> bool:
        return self.box.contains(frames.ned_to_enu_position(np.asarray(x_ned)[frames.POS]), self.geofence_margin_m)


class Waypoints:
    name = "waypoints"
    obs_names = ("waypoint_east_m", "waypoint_north_m", "waypoint_up_m", "waypoint_bearing_rad",
                 "waypoints_left", "time_left_fraction")
    geofence_margin_m = 20.0

    def __init__(self, box_half_m: float = 150.0, floor_up_m: float = 20.0, ceiling_up_m: float = 100.0,
                 spawn_up_m: float = 50.0, n_waypoints: int = 3, reach_radius_m: float = WAYPOINT_REACH_RADIUS_M,
                 progress_scale_m: float = 10.0, reach_reward: float = 10.0):
        self.box = Box(np.array([-box_half_m, -box_half_m, floor_up_m]), np.array([box_half_m, box_half_m, ceiling_up_m]))
        self.box_half_m = float(box_half_m)
        self.spawn_up_m = float(spawn_up_m)
        self.n_waypoints = int(n_waypoints)
        self.reach_radius_m = float(reach_radius_m)
        self.progress_scale_m = float(progress_scale_m)
        self.reach_reward = float(reach_reward)

    def reset(self, rng: np.random.Generator, options: dict) -> Episode:
        heading = float(rng.uniform(0.0, 360.0))
        inner = self.box_half_m - 40.0
        drawn = np.column_stack([rng.uniform(-inner, inner, (self.n_waypoints, 2)),
                                 rng.uniform(35.0, 65.0, self.n_waypoints)])
        waypoints = np.asarray(_option(options, "waypoints_enu_m", drawn), dtype=float).reshape(-1, 3)
        position = tuple(float(c) for c in _option(options, "initial_position_enu_m", (0.0, 0.0, self.spawn_up_m)))
        if "altitude_m" in options:
            position = (position[0], position[1], float(options["altitude_m"]))
        spawn = Spawn(position, float(_option(options, "heading_deg", heading)), float(_option(options, "airspeed_mps", 18.0)))
        return Episode(spawn, {"waypoints_enu_m": waypoints, "index": 0})

    def _current(self, ep: Episode) -> np.ndarray:
        wps = ep.targets["waypoints_enu_m"]
        return wps[min(ep.targets["index"], len(wps) - 1)]

    def _distance_m(self, x_ned, waypoint) -> float:
        pos = frames.ned_to_enu_position(np.asarray(x_ned)[frames.POS])
        return float(np.hypot(*(waypoint[:2] - pos[:2])))

    def observe(self, x_ned, ep: Episode, time_left: float) -> np.ndarray:
        x = np.asarray(x_ned)
        rel = self._current(ep) - frames.ned_to_enu_position(x[frames.POS])
        bearing = float(np.arctan2(rel[0], rel[1]))  # compass bearing of the waypoint: atan2(east, north)
        left = len(ep.targets["waypoints_enu_m"]) - ep.targets["index"]
        return np.array([*rel, frames.wrap_angle_rad(bearing - x[frames.YAW]), float(left), time_left])

    def step(self, x_prev_ned, x_ned, ep: Episode) -> tuple[float, bool, dict]:
        waypoint = self._current(ep)
        before, after = self._distance_m(x_prev_ned, waypoint), self._distance_m(x_ned, waypoint)
        reward = (before - after) / self.progress_scale_m
        reached = after <= self.reach_radius_m
        if reached:
            reward += self.reach_reward
            ep.targets["index"] += 1
        done = ep.targets["index"] >= len(ep.targets["waypoints_enu_m"])
        out = not self.box.contains(frames.ned_to_enu_position(np.asarray(x_ned)[frames.POS]))
        return float(reward), bool(done or out), {"waypoint_distance_m": after, "waypoints_reached": ep.targets["index"],
                                                  "success": bool(done)}

    def in_geofence(self, x_ned) -> bool:
        return self.box.contains(frames.ned_to_enu_position(np.asarray(x_ned)[frames.POS]), self.geofence_margin_m)


TASKS = {"heading_altitude": HeadingAltitude, "waypoints": Waypoints}
