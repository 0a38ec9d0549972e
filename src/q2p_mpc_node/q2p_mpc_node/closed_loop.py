"""One closed loop without ROS: a SafeController flying a platform core (q2p_quad_sim.QuadSim)
along a reference, one control step at a time (what the node graph does in lock-step)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .guard import SafeController
from .references import SampledTrajectory

SATURATION_MARGIN = 1e-3  # a motor within this of 0 or 1 counts as saturated
# Bang-bang chatter: a motor command jumping from below CHATTER_LOW to above CHATTER_HIGH (or back)
# between two consecutive control steps. A lost real-time iteration does it at most steps
# (10-30 % of all steps measured); a held one almost never (< 1 %).
CHATTER_LOW, CHATTER_HIGH = 0.05, 0.95


@dataclass
class ClosedLoopResult:
    times_s: np.ndarray  # (K+1,) state times
    states_ned: np.ndarray  # (K+1, 12) platform states
    reference_ned: np.ndarray  # (K+1, 12) reference at the same times
    commands: np.ndarray  # (K, 4) applied thrust fractions
    solve_times_s: np.ndarray  # (K,) wall time of each solve (what a deadline sees)
    iterations: np.ndarray  # (K,)
    fallbacks: list[str] = field(default_factory=list)  # (K,) "" when the solver's plan was used
    # (K,) CPU time of this thread per control step (solve + guard): the cost without the waits a
    # shared, loaded machine adds to the wall time.
    cpu_times_s: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def position_error_m(self) -> np.ndarray:
        return self.states_ned[:, :3] - self.reference_ned[:, :3]

    def rmse_m(self, start_s: float = 0.0) -> np.ndarray:
        """Per-axis (north, east, down) RMSE over times >= start_s."""
        mask = self.times_s >= start_s
        return np.sqrt(np.mean(self.position_error_m[mask] ** 2, axis=0))

    @property
    def saturated_fraction(self) -> float:
        sat = (self.commands <= SATURATION_MARGIN) | (self.commands >= 1.0 - SATURATION_MARGIN)
        return float(np.mean(sat)) if sat.size else 0.0

    @property
    def failures(self) -> int:
        return sum(1 for f in self.fallbacks if f)

    @property
    def chatter_fraction(self) -> float:
        """Share of control steps (after the first) at which any motor jumps between below
        CHATTER_LOW and above CHATTER_HIGH."""
        u = self.commands
        if len(u) < 2:
            return 0.0
        low, high = u < CHATTER_LOW, u > CHATTER_HIGH
        jump = (low[1:] & high[:-1]) | (high[1:] & low[:-1])
        return float(np.mean(np.any(jump, axis=1)))

    @property
    def tilt_rad(self) -> np.ndarray:
        """(K+1,) angle between the body z axis and the vertical: acos(cos(roll) cos(pitch))."""
        c = np.cos(self.states_ned[:, 6]) * np.cos(self.states_ned[:, 7])
        return np.arccos(np.clip(c, -1.0, 1.0))

    def recapture_time_s(self, after_s: float, within_m: float = 1.0) -> float:
        """Seconds from after_s until the position error stays below within_m to the end of the
        run (0 if it never left it, inf if it is not back by the end)."""
        err = np.linalg.norm(self.position_error_m, axis=1)
        idx = np.nonzero(self.times_s >= after_s)[0]
        outside = np.nonzero(err[idx] >= within_m)[0]
        if outside.size == 0:
            return 0.0
        if outside[-1] == idx.size - 1:
            return float("inf")
        return float(self.times_s[idx[outside[-1] + 1]] - after_s)


def run_closed_loop(
    controller: SafeController, sim, reference: SampledTrajectory, duration_s: float, t0_s: float = 0.0
) -> ClosedLoopResult:
    ocp = controller.ocp
    dt_s = ocp.dt_s
    steps = int(round(duration_s / dt_s))
    times = t0_s + dt_s * np.arange(steps + 1)
    states = [sim.state]
    commands, solve_times, iterations, fallbacks, cpu_times = [], [], [], [], []
    for k in range(steps):
        horizon = reference.horizon(times[k], ocp.N, dt_s)
        cpu_start = time.thread_time()
        solution = controller.step(states[-1], horizon)
        cpu_times.append(time.thread_time() - cpu_start)
        u = solution.u_plan[0]
        states.append(sim.step(u, dt_s))
        commands.append(u)
        solve_times.append(solution.solve_time_s)
        iterations.append(solution.iterations)
        fallbacks.append(solution.fallback)
    return ClosedLoopResult(
        times_s=times,
        states_ned=np.array(states),
        reference_ned=reference.at(times),
        commands=np.array(commands),
        solve_times_s=np.array(solve_times),
        iterations=np.array(iterations),
        fallbacks=fallbacks,
        cpu_times_s=np.array(cpu_times),
    )
