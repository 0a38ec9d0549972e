"""One closed loop without ROS: a SafeController flying a platform core (q2p_quad_sim.QuadSim)
along a reference, one control step at a time (what the node graph does in lock-step). Also the
mpc node's per-solve computation (solve_at, plan_times_s, saturated_fraction), which the node and
the in-process loop (q2p_bringup.mimicry_loop) both call."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from q2p_msgs_py import frames

from . import rescue
from .guard import SafeController
from .references import SampledTrajectory

SATURATION_MARGIN = 1e-3  # a motor within this of 0 or 1 counts as saturated


def saturated_fraction(u_plan) -> float:
    """The share of motor values within SATURATION_MARGIN of 0 or 1."""
    u = np.asarray(u_plan, dtype=float)
    if not u.size:
        return 0.0
    return float(np.mean((u <= SATURATION_MARGIN) | (u >= 1.0 - SATURATION_MARGIN)))


def plan_times_s(config) -> np.ndarray:
    """Offsets of the plan's N+1 states (the command's N points are the first N)."""
    return config.dt_s * np.arange(config.nodes + 1)


def solve_at(controller: SafeController, inputs, t_ns: int):
    """One solve of the mpc node for time t_ns from its held inputs (an inputs.InputLatch): the
    held reference resampled at t_ns (InputLatch.horizon_at), from the held odometry. The feedback
    phase: the caller publishes its command, then calls controller.prepare() for the next step
    (without it, the next solve prepares first: the same numbers, a longer latency)."""
    cfg = controller.ocp.config
    reference = inputs.horizon_at(t_ns, cfg.nodes, cfg.dt_s)
    governor = getattr(controller, "governor", None)
    if governor is not None:
        reference = governor.shaped(inputs.state_ned, reference, t_ns)
    return controller.step(inputs.state_ned, reference, t_ns * 1e-9)


@dataclass
class ClosedLoopResult:
    times_s: np.ndarray  # (K+1,) state times
    states_ned: np.ndarray  # (K+1, 12) platform states
    reference_ned: np.ndarray  # (K+1, 12) reference at the same times
    commands: np.ndarray  # (K, 4) applied thrust fractions
    solve_times_s: np.ndarray  # (K,) wall time of each step's work, both phases (what a deadline sees)
    iterations: np.ndarray  # (K,)
    fallbacks: list[str] = field(default_factory=list)  # (K,) "" when the solver's plan was used
    # (K,) CPU time of this thread per control step (solve + guard): the cost without the waits a
    # shared, loaded machine adds to the wall time.
    cpu_times_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # (K,) state in -> command out: the feedback's wall time, and its CPU time (the step's before
    # the command was applied; cpu_times_s adds the preparation that follows it).
    feedback_times_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    feedback_cpu_times_s: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def position_error_m(self) -> np.ndarray:
        return self.states_ned[:, :3] - self.reference_ned[:, :3]

    def rmse_m(self, start_s: float = 0.0) -> np.ndarray:
        """Per-axis (north, east, down) RMSE over times >= start_s."""
        mask = self.times_s >= start_s
        return np.sqrt(np.mean(self.position_error_m[mask] ** 2, axis=0))

    @property
    def saturated_fraction(self) -> float:
        return saturated_fraction(self.commands)

    @property
    def failures(self) -> int:
        return sum(1 for f in self.fallbacks if f)

    @property
    def chatter_fraction(self) -> float:
        """Share of control steps (after the first) with a motor's bang-bang jump (rescue.py)."""
        return rescue.chatter_fraction(self.commands)

    @property
    def tilt_rad(self) -> np.ndarray:
        """(K+1,) angle between the body z axis and the vertical: acos(cos(roll) cos(pitch))."""
        c = np.cos(self.states_ned[:, frames.ROLL]) * np.cos(self.states_ned[:, frames.PITCH])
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
    controller: SafeController, sim, reference: SampledTrajectory, duration_s: float, t0_s: float = 0.0,
    control_period_s: float | None = None,
) -> ClosedLoopResult:
    """One solve per control period (default: the shooting interval T/N; the sim profile's graph
    solves at 50 Hz, 0.02 s), its first command held by the platform over the period."""
    ocp = controller.ocp
    dt_s = ocp.dt_s
    period_s = dt_s if control_period_s is None else float(control_period_s)
    steps = int(round(duration_s / period_s))
    times = t0_s + period_s * np.arange(steps + 1)
    states = [sim.state]
    commands, solve_times, iterations, fallbacks, cpu_times = [], [], [], [], []
    feedback_times, feedback_cpu = [], []
    for k in range(steps):
        horizon = reference.horizon(times[k], ocp.N, dt_s)
        cpu_start = time.thread_time()
        if getattr(controller, "governor", None) is not None:  # as solve_at does
            horizon = controller.governor.shaped(states[-1], horizon, int(round(times[k] * 1e9)))
        solution = controller.step(states[-1], horizon, times[k])
        cpu_feedback = time.thread_time()
        u = solution.u_plan[0]  # the command is out; the preparation of the next step follows
        controller.prepare()
        cpu_times.append(time.thread_time() - cpu_start)
        feedback_cpu.append(cpu_feedback - cpu_start)
        feedback_times.append(solution.feedback_time_s)
        states.append(sim.step(u, period_s))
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
        feedback_times_s=np.array(feedback_times),
        feedback_cpu_times_s=np.array(feedback_cpu),
    )
