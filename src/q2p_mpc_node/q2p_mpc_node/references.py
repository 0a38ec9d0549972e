"""Reference trajectories for the MPC as NED/FRD 12-states over time (no ROS).

`SampledTrajectory` holds states at increasing times and interpolates them (the node uses it to
resample a received reference to the solve time; the benchmark to slice a recorded X8 flight).
`straight_line` and `climbing_turn` are kinematic references (constant speed, level body or a
coordinated turn) used before / besides the X8 model; `velocity_reversal` one beyond the quad's
envelope (a hard turn: q2p_bench.mpc_edge, tests/test_mpc_edge.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from q2p_msgs_py import frames


@dataclass
class SampledTrajectory:
    times_s: np.ndarray  # (M,), strictly increasing
    states_ned: np.ndarray  # (M, 12)

    def __post_init__(self):
        self.times_s = np.asarray(self.times_s, dtype=float)
        self.states_ned = np.asarray(self.states_ned, dtype=float)
        if self.times_s.ndim != 1 or self.states_ned.shape != (self.times_s.size, frames.STATE_SIZE):
            raise ValueError(f"need times (M,) and states (M, 12), got {self.times_s.shape}, {self.states_ned.shape}")
        if self.times_s.size > 1 and np.any(np.diff(self.times_s) <= 0.0):
            raise ValueError("times must increase strictly")
        # Yaw is interpolated on its unwrapped track so a crossing of +-pi is not a full turn.
        self._unwrapped = self.states_ned.copy()
        self._unwrapped[:, frames.YAW] = np.unwrap(self.states_ned[:, frames.YAW])

    def at(self, t_s) -> np.ndarray:
        """States (..., 12) at times t_s, linear in between, held constant outside the samples."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        if t.shape == self.times_s.shape and np.array_equal(t, self.times_s):
            # At the samples themselves (a lock-step solve: its nodes are the reference's times),
            # np.interp returns each sample as it is: the same numbers without 12 searches.
            out = self._unwrapped.copy()
        else:
            out = np.empty((t.size, frames.STATE_SIZE))
            for i in range(frames.STATE_SIZE):
                out[:, i] = np.interp(t, self.times_s, self._unwrapped[:, i])
        out[:, frames.YAW] = (out[:, frames.YAW] + np.pi) % (2.0 * np.pi) - np.pi
        return out if np.ndim(t_s) else out[0]

    def horizon(self, t0_s: float, nodes: int, dt_s: float) -> np.ndarray:
        """The (nodes+1, 12) reference at t0, t0 + dt, ..., t0 + nodes*dt."""
        return self.at(t0_s + dt_s * np.arange(nodes + 1))

    @property
    def end_s(self) -> float:
        return float(self.times_s[-1])


def straight_line(
    speed_mps: float = 18.0,
    altitude_m: float = 100.0,
    heading_rad: float = 0.0,
    duration_s: float = 60.0,
    dt_s: float = 0.05,
    start_ned_m=(0.0, 0.0, None),
) -> SampledTrajectory:
    """Level flight at constant speed and heading (a wings-level X8 cruise)."""
    t = np.arange(0.0, duration_s + 1e-9, dt_s)
    x = np.zeros((t.size, frames.STATE_SIZE))
    n0, e0 = float(start_ned_m[0]), float(start_ned_m[1])
    x[:, frames.NORTH] = n0 + speed_mps * np.cos(heading_rad) * t
    x[:, frames.EAST] = e0 + speed_mps * np.sin(heading_rad) * t
    x[:, frames.DOWN] = -altitude_m
    x[:, frames.VEL_U] = speed_mps
    x[:, frames.YAW] = heading_rad
    return SampledTrajectory(t, x)


def climbing_turn(
    speed_mps: float = 18.0,
    turn_rate_radps: float = 0.2,
    climb_rate_mps: float = 2.0,
    altitude_m: float = 100.0,
    duration_s: float = 60.0,
    dt_s: float = 0.05,
    straight_s: float = 2.0,
) -> SampledTrajectory:
    """Level straight flight for `straight_s`, then a coordinated (bank = atan(V w / g)) constant-rate
    turn with a constant climb rate: a kinematic stand-in for the paper's climbing turn."""
    t = np.arange(0.0, duration_s + 1e-9, dt_s)
    x = np.zeros((t.size, frames.STATE_SIZE))
    tau = np.maximum(t - straight_s, 0.0)
    heading = turn_rate_radps * tau
    horizontal = np.sqrt(max(speed_mps**2 - climb_rate_mps**2, 1.0))
    # Heading integral of the horizontal velocity: straight part, then an arc.
    radius = horizontal / turn_rate_radps
    in_turn = t > straight_s
    x[:, frames.NORTH] = np.where(in_turn, horizontal * straight_s + radius * np.sin(heading), horizontal * t)
    x[:, frames.EAST] = np.where(in_turn, radius * (1.0 - np.cos(heading)), 0.0)
    x[:, frames.DOWN] = -altitude_m - np.where(in_turn, climb_rate_mps * tau, 0.0)
    gamma = np.where(in_turn, np.arcsin(climb_rate_mps / speed_mps), 0.0)
    bank = np.where(in_turn, np.arctan(horizontal * turn_rate_radps / frames.G_MPS2), 0.0)
    x[:, frames.VEL_U] = speed_mps
    x[:, frames.ROLL] = bank
    x[:, frames.PITCH] = gamma
    x[:, frames.YAW] = (heading + np.pi) % (2.0 * np.pi) - np.pi
    return SampledTrajectory(t, x)


def velocity_reversal(
    speed_mps: float = 20.0,
    turn_s: float = 2.0,
    at_s: float = 3.0,
    altitude_m: float = 200.0,
    duration_s: float = 17.0,
    dt_s: float = 0.01,
) -> SampledTrajectory:
    """Level flight north at speed_mps, a half circle to the east in turn_s from at_s, then level
    flight south: the velocity reverses by 2 speed_mps. At 20 m/s in 2 s the centripetal
    acceleration is pi * 20 / 2 = 31 m/s^2, three times what a thrust-to-weight-2 quad can make."""
    t = np.arange(0.0, duration_s + 1e-9, dt_s)
    x = np.zeros((t.size, frames.STATE_SIZE))
    rate = np.pi / turn_s
    radius = speed_mps / rate
    heading = np.clip(t - at_s, 0.0, turn_s) * rate
    after = t > at_s + turn_s
    north = np.where(t < at_s, speed_mps * t, speed_mps * at_s + radius * np.sin(heading))
    x[:, frames.NORTH] = np.where(after, speed_mps * at_s - speed_mps * (t - at_s - turn_s), north)
    x[:, frames.EAST] = np.where(after, 2.0 * radius, radius * (1.0 - np.cos(heading)))
    x[:, frames.DOWN] = -altitude_m
    x[:, frames.VEL_U] = speed_mps
    x[:, frames.YAW] = (heading + np.pi) % (2.0 * np.pi) - np.pi
    return SampledTrajectory(t, x)
