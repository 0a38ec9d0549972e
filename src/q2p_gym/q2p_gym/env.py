"""Q2pEnv: a gymnasium.Env whose aircraft is the X8 target model and whose flight is the quad's.

    env = gymnasium.make("q2p/X8HeadingAltitude-v0")            # backend="core" (no ROS)
    env = gymnasium.make("q2p/X8HeadingAltitude-v0", backend="ros")  # the lock-step ROS graph
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

A step holds one action for action_period_s (default 0.1 s = 5 lock-step ticks of 20 ms): the X8
flies it (JSBSim), predicts the next T = 1 s, the MPC makes the quad fly that prediction, the quad
simulator integrates. The observation is the X8's (q2p_gym.tasks: its state in the map frame, air
data, the task's errors); `info` holds the platform and the mimicry figures of the step's ticks:
    tracking_error_m        max over the step's ticks of |platform - X8| position [m]
    saturated_fraction      max over the ticks of the MPC plan's share of motor values on a bound [-]
    solve_success           every solve of the step converged without a fallback [bool]
    solver_status           the last solve's status [str]
    mimicry_margin          min over the ticks of the MPC's online margin (<= 0: the quad cannot fly
                            what the X8 will do over the horizon; nan before it exists) [-]
    platform_state_ned      the platform's last odometry of the step (12-state, NED/FRD)
    mimicry_lost_s          how long the tracking error has been above tracking_tolerance_m [s]
    in_geofence             the X8 within the task's geofence [bool]
    action_applied          the action the X8 flew, in the action space: the shield's change of the
                            action (its first point the mean over the step's ticks); the action as
                            clipped without a shield (what an off-policy learner should store)
    shield_active           the shield changed the action at some tick of the step [bool]
    shield_change           the largest change it made, |applied - action| in the action space [-]
    cost                    safety-gymnasium's convention: (tracking error > tolerance) +
                            (saturated_fraction > 0) + (outside the geofence) + (shield_active),
                            0..4 per step
    t_s                     sim time at the step's end [s]
No wall-clock figure is in info (check_env compares infos of equal seeds and actions).

terminated: the task's end (q2p_gym.tasks: out of its box, below its floor; all waypoints reached).
truncated: the time limit (episode_s), or mimicry lost longer than mimicry_lost_timeout_s: the quad
can no longer stand in for the aircraft, and what follows would not be the aircraft's data.

reset(seed, options): the X8's spawn and the task's targets from np_random (q2p_gym.tasks), the
wind on the quad uniform within wind_max_mps horizontally; options override any of them:
initial_position_enu_m, altitude_m, heading_deg, airspeed_mps, wind_enu_mps, and the task's
(target_heading_rad, target_altitude_m; waypoints_enu_m).
"""

from __future__ import annotations

from collections.abc import Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from q2p_msgs_py import wire

from . import actions, tasks
from .backend import CoreBackend, EpisodeParams, StepResult, merge

BACKENDS = ("core", "ros", "rehearsal", "field")
# An episode ends (truncated) when the quad no longer stands in; the target model's last resort,
# moving the X8 to the quad (q2p_target_model/reengage.py), would teleport the aircraft the policy
# flies. Off unless the env's overrides turn it on.
# The shield (q2p_target_model/shield.py) is on: a policy that explores flies only what the quad can
# follow; overrides={"target_model": {"shield": False}} flies its commands as they are.
ENV_DEFAULTS = {"target_model": {"reengage_after_s": 0.0, "shield": True}}


def make_backend(name: str, profile: str | None, overrides, **kwargs):
    overrides = merge(ENV_DEFAULTS, overrides or {})
    if name == "core":
        return CoreBackend(profile or "sim", overrides)
    if name == "ros":
        from .ros_backend import RosBackend  # rclpy only here

        return RosBackend(profile or "sim", overrides, **kwargs)
    if name == "rehearsal":
        from .realtime_backend import RealtimeBackend

        return RealtimeBackend(profile or "rehearsal", overrides, **kwargs)
    if name == "field":
        raise NotImplementedError("backend 'field': a real vehicle's reset is a flight procedure, not built yet")
    raise ValueError(f"backend {name!r}: expected one of {BACKENDS}")


class Q2pEnv(gym.Env):
    metadata = {"render_modes": [], "render_fps": 10}

    def __init__(self, task: str = "heading_altitude", backend: str = "core", action_period_s: float = 0.1,
                 action_horizon: int = 1, episode_s: float = 30.0, tracking_tolerance_m: float = 1.0,
                 mimicry_lost_timeout_s: float = 2.0, wind_max_mps: float = 0.0, profile: str | None = None,
                 overrides: Mapping[str, Mapping] | None = None, task_kwargs: Mapping | None = None,
                 render_mode: str | None = None, backend_kwargs: Mapping | None = None):
        if task not in tasks.TASKS:
            raise ValueError(f"task {task!r}: expected one of {sorted(tasks.TASKS)}")
        if int(action_horizon) < 1:
            raise ValueError(f"action_horizon = {action_horizon}: at least 1")
        for name, value in (("action_period_s", action_period_s), ("episode_s", episode_s),
                            ("tracking_tolerance_m", tracking_tolerance_m), ("mimicry_lost_timeout_s", mimicry_lost_timeout_s)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} = {value}: a positive number")
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: q2p envs do not render (the launcher's report plots)")
        self.task_kwargs = dict(task_kwargs or {})
        self.task = tasks.TASKS[task](**self.task_kwargs)
        self.backend_name = backend
        self._owns_backend = isinstance(backend, str)
        self.action_horizon = int(action_horizon)
        self.episode_s = float(episode_s)
        self.tracking_tolerance_m = float(tracking_tolerance_m)
        self.mimicry_lost_timeout_s = float(mimicry_lost_timeout_s)
        self.wind_max_mps = float(wind_max_mps)
        self._overrides = {n: dict(v) for n, v in (overrides or {}).items()}
        if isinstance(backend, str):
            self.backend = make_backend(backend, profile, self._overrides, **dict(backend_kwargs or {}))
        else:  # a backend object to reuse (its loop or graph already built): one env at a time
            self.backend, self.backend_name = backend, backend.name
        self._tick_s: float | None = None
        self.action_period_s = float(action_period_s)
        shape = (4,) if self.action_horizon == 1 else (self.action_horizon, 4)
        self.action_space = spaces.Box(-1.0, 1.0, shape, dtype=np.float32)
        n_obs = len(tasks.OBS_COMMON) + len(self.task.obs_names)
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), dtype=np.float64)
        self.obs_names = tasks.OBS_COMMON + self.task.obs_names
        self.render_mode = render_mode
        self._episode = None
        self._x = None
        self._n: int | None = None
        self._t_ns = 0
        self._lost_s = 0.0

    # --- helpers ------------------------------------------------------------------------------
    def _n_ticks(self) -> int:
        tick_s = self.backend.tick_s
        n = int(round(self.action_period_s / tick_s))
        if n < 1 or abs(n * tick_s - self.action_period_s) > 1e-9:
            raise ValueError(f"action_period_s = {self.action_period_s} is not a whole number of ticks of {tick_s} s")
        return n

    def _time_left(self) -> float:
        return max(0.0, 1.0 - self._t_ns / wire.NS_PER_S / self.episode_s)

    def _obs(self) -> np.ndarray:
        return tasks.observation(self.task, self._x, self._episode, self._time_left())

    # --- what a baseline, a wrapper or a test may read -------------------------------------------
    @property
    def x8_state_ned(self) -> np.ndarray | None:
        """The X8's 12-state (NED/FRD) the last observation was made of; None before reset."""
        return None if self._x is None else self._x.copy()

    @property
    def t_s(self) -> float:
        """Sim time since the episode's start [s]."""
        return self._t_ns / wire.NS_PER_S

    @property
    def episode(self):
        """The task's episode (its spawn and targets, tasks.py); None before reset."""
        return self._episode

    @property
    def ticks_per_step(self) -> int | None:
        """Lock-step ticks of the loop per env step (action_period_s / the tick); None before reset."""
        return self._n

    # --- the API ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        rng = self.np_random
        self._episode = self.task.reset(rng, options)
        direction = float(rng.uniform(0.0, 2 * np.pi))
        speed = float(rng.uniform(0.0, self.wind_max_mps))
        wind = options.get("wind_enu_mps", (speed * np.sin(direction), speed * np.cos(direction), 0.0))
        s = self._episode.spawn
        params = EpisodeParams(tuple(s.position_enu_m), s.heading_deg, s.airspeed_mps, tuple(float(w) for w in wind))
        result = self.backend.reset(params)
        self._x, self._t_ns, self._lost_s = result.target_ned, result.t_ns, 0.0
        self._n = self._n_ticks()
        info = {"t_s": 0.0, "cost": 0.0, "episode": params.overrides(), **self._task_info()}
        return self._obs(), info

    def _task_info(self) -> dict:
        return {"in_geofence": bool(self.task.in_geofence(self._x))}

    def step(self, action):
        if self._episode is None:
            raise RuntimeError("step() before reset()")
        a = np.asarray(action, dtype=float).reshape(self.action_horizon, 4)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action {action!r}: not finite")
        controls = actions.to_controls(a)
        offsets = actions.action_offsets_s(self.backend.horizon_s, self.action_horizon)
        x_prev = self._x
        result: StepResult = self.backend.step(controls, offsets, self._n)
        self._x, self._t_ns = result.target_ned, result.t_ns
        reward, terminated, task_info = self.task.step(x_prev, self._x, self._episode)
        errors = np.array([t.tracking_error_m for t in result.ticks])
        saturated = max(t.saturated_fraction for t in result.ticks)
        tick_s = self.backend.tick_s
        for e in errors:  # the time above the tolerance, continuously, tick by tick
            self._lost_s = self._lost_s + tick_s if e > self.tracking_tolerance_m else 0.0
        in_fence = bool(self.task.in_geofence(self._x))
        margins = [t.mimicry_margin for t in result.ticks if np.isfinite(t.mimicry_margin)]
        applied, shield_active, shield_change = self._applied(a, controls, offsets, result.ticks)
        cost = (float(errors.max() > self.tracking_tolerance_m) + float(saturated > 0.0) + float(not in_fence)
                + float(shield_active))
        info = {
            "t_s": self._t_ns / wire.NS_PER_S,
            "cost": cost,
            "tracking_error_m": float(errors.max()),
            "saturated_fraction": float(saturated),
            "solve_success": all(t.success and not t.fallback for t in result.ticks),
            "solver_status": result.ticks[-1].solver_status,
            "mimicry_margin": float(min(margins)) if margins else float("nan"),
            "mimicry_lost_s": float(self._lost_s),
            "platform_state_ned": result.ticks[-1].platform_ned.copy(),
            "in_geofence": in_fence,
            "action_applied": applied,
            "shield_active": shield_active,
            "shield_change": shield_change,
            **task_info,
        }
        time_up = self._t_ns >= wire.s_to_ns(self.episode_s)
        mimicry_lost = self._lost_s > self.mimicry_lost_timeout_s
        info["truncated_by"] = "time" if time_up else ("mimicry_lost" if mimicry_lost else "")
        truncated = bool((time_up or mimicry_lost) and not terminated)
        return self._obs(), float(reward), bool(terminated), truncated, info

    def _applied(self, action, controls, offsets, ticks) -> tuple[np.ndarray, bool, float]:
        """(the action flown, in the action space's shape; whether the shield changed it; the
        largest change) from the ticks' applied commands (the same for every backend)."""
        first = next((t.applied_values for t in ticks if t.applied_values is not None), None)
        if first is None:  # no shield: the action flies as clipped
            return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0).reshape(self.action_space.shape), False, 0.0
        flown_now, change = [], 0.0
        tick_s, horizon_s = self.backend.tick_s, self.backend.horizon_s
        for j, tick in enumerate(ticks):
            policy_now = actions.window_at(controls, offsets, j * tick_s, horizon_s)[1][0]
            now = policy_now if tick.applied_values is None else tick.applied_values[0]
            change = max(change, float(np.linalg.norm(actions.from_controls(now) - actions.from_controls(policy_now))))
            flown_now.append(now)
        rows = np.array(first[: self.action_horizon], dtype=float)
        rows[0] = np.mean(flown_now, axis=0)
        applied = np.clip(actions.from_controls(rows), -1.0, 1.0).astype(np.float32)
        return applied.reshape(self.action_space.shape), change > 0.0, change

    def close(self):
        if getattr(self, "backend", None) is not None and self._owns_backend:
            self.backend.close()
        super().close()
