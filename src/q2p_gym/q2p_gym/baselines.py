"""A classical baseline policy for the q2p envs: the X8 autopilot (q2p_target_model.autopilot).

    env = gymnasium.make("q2p/X8HeadingAltitude-v0")     # or "q2p/X8Waypoints-v0"
    policy = AutopilotPolicy(env)
    obs, info = env.reset(seed=0)
    policy.reset()
    obs, reward, terminated, truncated, info = env.step(policy(obs))

It reads everything from the observation (tasks.py): the X8's 12-state is rebuilt from the common
part (position, velocity via airspeed, alpha and beta, attitude, rates) and the targets from the
task's part: heading task, target heading = heading + heading error and target altitude = up +
altitude error; waypoints task, the current waypoint = position + its relative position (the task
itself moves on to the next one, at its reach radius). From the env it takes only its definition:
the task (its spawn altitude, for the trims; on waypoints its reach radius and its box: the
autopilot's KeepIn flies a full turn toward the side with more room, over the waypoint's heading,
once the better turn the X8 can still fly would come within keep_in_margin_m of the box side), the
action period (the integrators' step) and the action horizon (the action's
shape). The trims are the X8's at the target airspeed (default 18 m/s: the Waypoints spawn's, the
middle of the heading task's spawn range) and the task's spawn altitude.
"""

from __future__ import annotations

import numpy as np
from q2p_target_model.autopilot import (
    AutopilotConfig,
    KeepIn,
    X8Autopilot,
    heading_to_waypoint_rad,
)
from q2p_target_model.x8 import X8

from q2p_msgs_py import frames

from . import actions, tasks

_I = {name: i for i, name in enumerate(tasks.OBS_COMMON)}


def state_ned_from_observation(obs) -> np.ndarray:
    """The X8's 12-state (NED/FRD) from the common observation (tasks.common_observation's inverse;
    the body velocity from airspeed, alpha and beta)."""
    o = np.asarray(obs, dtype=float)
    speed, alpha, beta = o[_I["airspeed_mps"]], o[_I["alpha_rad"]], o[_I["beta_rad"]]
    v_body = frames.body_velocity_from_air_data(speed, alpha, beta)
    pos_ned = frames.enu_to_ned_position(o[[_I["east_m"], _I["north_m"], _I["up_m"]]])
    return np.concatenate([pos_ned, v_body, o[[_I["roll_rad"], _I["pitch_rad"], _I["heading_rad"]]],
                           o[[_I["p_radps"], _I["q_radps"], _I["r_radps"]]]])


def trim_action(env, airspeed_mps: float = 18.0, x8: X8 | None = None) -> np.ndarray:
    """The X8's level trim at airspeed_mps and the env's task's spawn altitude, as an env action:
    the "trim" baseline, and the centre of a residual learner's actions (scripts/train_policy.py)."""
    return actions.from_controls((x8 or X8.load()).trim(airspeed_mps, env.unwrapped.task.spawn_up_m).controls)


class AutopilotPolicy:
    """The X8 autopilot as a policy of a q2p env: obs -> action (the env's action space)."""

    def __init__(self, env, airspeed_mps: float = 18.0, config: AutopilotConfig | None = None, x8: X8 | None = None):
        base = env.unwrapped
        self.task = base.task
        self.names = tuple(base.obs_names)
        self.dt_s = float(base.action_period_s)
        self.action_shape = base.action_space.shape
        self.autopilot = X8Autopilot.from_x8(x8 or X8.load(), airspeed_mps, self.task.spawn_up_m, config)
        c = self.autopilot.config
        self.keep_in = KeepIn(self.task.box.lower_enu_m, self.task.box.upper_enu_m, c.bank_max_rad, c.bank_rate_max_radps,
                              c.keep_in_radius_turns * self.autopilot.turn_radius_m, self.autopilot.airspeed_mps,
                              c.keep_in_margin_m)
        self.reset()

    def reset(self) -> None:
        """A new episode: the integrators to zero (call after env.reset)."""
        self.autopilot.reset()
        self.keep_in.reset()
        self._first = True

    def targets(self, obs) -> tuple[float, float]:
        """(heading_rad, altitude_m) from the observation (see the module)."""
        o = dict(zip(self.names, np.asarray(obs, dtype=float), strict=True))
        if self.task.name == "heading_altitude":
            return o["heading_rad"] + o["heading_error_rad"], o["up_m"] + o["altitude_error_m"]
        if self.task.name == "waypoints":
            pos_enu = np.array([o["east_m"], o["north_m"], o["up_m"]])
            waypoint_enu = pos_enu + np.array([o["waypoint_east_m"], o["waypoint_north_m"], o["waypoint_up_m"]])
            x_ned = state_ned_from_observation(obs)
            wanted = heading_to_waypoint_rad(x_ned, waypoint_enu, self.autopilot.turn_radius_m, self.task.reach_radius_m)
            return self.keep_in.heading_rad(x_ned, wanted), float(waypoint_enu[2])
        raise ValueError(f"task {self.task.name!r}: the autopilot knows heading_altitude and waypoints")

    def controls(self, obs) -> np.ndarray:
        x_ned = state_ned_from_observation(obs)
        u = self.autopilot.controls(x_ned, *self.targets(obs), 0.0 if self._first else self.dt_s)
        self._first = False
        return u

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        """stable-baselines3's signature: (action, state)."""
        return self(obs), state

    def __call__(self, obs) -> np.ndarray:
        a = actions.from_controls(self.controls(obs)).astype(np.float32)
        return np.broadcast_to(a, self.action_shape).copy()
