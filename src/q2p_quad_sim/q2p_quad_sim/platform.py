"""The simulated platform of one episode, ROS-free: the quad_sim node's core and the in-process
loop's (q2p_bringup.mimicry_loop), built from one QuadSimConfig.

    platform = Platform(cfg)                     # the vehicle at its spawn, on its ground
    platform.engage_at_target(x_target_ned)      # engage_from_target: at the target, level
    platform.follower.accept(stamp_ns, times_s, values)   # a motor plan (zero-order hold)
    platform.fly(t_ns, t_next_ns)                # integrates the held plan over the interval
    platform.sim.measured_state()                # the odometry (noise, if configured)

The node adds what only a process has: the lock-step clock (timing.py), wall timers, topics.
"""

from __future__ import annotations

import numpy as np

from q2p_msgs_py import wire
from q2p_vehicle import dynamics

from .config import QuadSimConfig
from .plan import PlanFollower
from .sim import engage_state_from_target, integrate_plan, place_ground, sim_from_config


class Platform:
    def __init__(self, cfg: QuadSimConfig):
        self.cfg = cfg
        self.sim = sim_from_config(cfg)
        place_ground(self.sim, cfg.ground_below_spawn_m)
        self.follower = PlanFollower(dynamics.hover_command(cfg.vehicle), cfg.command_clip_tolerance)
        self.dt_ns = wire.s_to_ns(cfg.sim_dt_s)

    def place(self, x_ned: np.ndarray) -> None:
        """The platform at x_ned (NED/FRD 12-state), its ground again ground_below_spawn_m below."""
        self.sim.reset(x_ned)
        place_ground(self.sim, self.cfg.ground_below_spawn_m)

    def engage_at_target(self, x_target_ned: np.ndarray) -> None:
        """engage_from_target: at the target's position (plus engage_offset_ned_m), heading and
        world velocity, level."""
        self.place(engage_state_from_target(x_target_ned, self.cfg.engage_offset_ned_m))

    def fly(self, t_from_ns: int, t_to_ns: int) -> int:
        """The held plan flown from t_from_ns to t_to_ns in sim_dt_s steps; returns t_to_ns."""
        return integrate_plan(self.sim, self.follower.command_at, t_from_ns, t_to_ns, self.dt_ns)
