"""A synthetic run with known answers, written as a real bag: for the report's tests and examples.

The target flies straight and level north at `speed_mps`; the platform is the target plus a known
offset; the motors sit at hover except during a known saturated interval. Messages are built with
q2p_msgs_py.convert and serialized by rclpy (no ROS graph), so the bag holds real wire bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from q2p_msgs_py.status import FaultCounts, MpcStatus, PlatformStatus, SolveStatus
from q2p_msgs_py.wire import NS_PER_S

from q2p_msgs_py import contract, convert, frames

from .bag import BagWriter


@dataclass
class SyntheticRun:
    duration_s: float = 12.0
    tick_s: float = 0.02
    target_rate_hz: float = 120.0
    speed_mps: float = 18.0
    altitude_m: float = 100.0
    offset_north_m: float = 0.05  # constant error in x
    z_amplitude_m: float = 0.1  # error in z: amplitude * sin(2 pi t / z_period_s)
    z_period_s: float = 2.0
    saturated_s: tuple[float, float] = (5.5, 10.0)
    solve_ms: float = 2.0
    deadline_misses: int = 3
    rejected_total: int = 2
    repeat_first_tick: int = 3  # quad_sim re-publishes t_0 until the loop runs

    def target_state(self, t_s: float) -> np.ndarray:
        x = np.zeros(frames.STATE_SIZE)
        x[frames.NORTH] = self.speed_mps * t_s
        x[frames.DOWN] = -self.altitude_m
        x[frames.VEL_U] = self.speed_mps
        return x

    def error_ned(self, t_s: float) -> np.ndarray:
        return np.array(
            [self.offset_north_m, 0.0, self.z_amplitude_m * np.sin(2 * np.pi * t_s / self.z_period_s)]
        )

    def motors(self, t_s: float) -> np.ndarray:
        a, b = self.saturated_s
        return np.array([1.0, 0.9, 1.0, 0.9]) if a <= t_s < b else np.full(4, 0.5)

    def ticks_ns(self) -> np.ndarray:
        n = int(round(self.duration_s / self.tick_s))
        return np.arange(n + 1, dtype=np.int64) * int(round(self.tick_s * NS_PER_S))

    def write(self, bag_dir: str | Path) -> BagWriter:
        from rclpy.serialization import serialize_message

        bag = BagWriter(bag_dir)
        wall = 1_700_000_000 * NS_PER_S
        ticks = self.ticks_ns()
        target_ns = np.arange(int(self.duration_s * self.target_rate_hz) + 1, dtype=np.int64)
        target_ns = (target_ns * NS_PER_S) // int(self.target_rate_hz)
        ti = 0
        for k, t_ns in enumerate(ticks):
            t_s = t_ns / NS_PER_S
            copies = self.repeat_first_tick if k == 0 else 1
            for _ in range(copies):
                wall += 1_000_000
                bag.write(contract.CLOCK.name, wall, serialize_message(convert.clock_message(int(t_ns))))
                x_p = self.target_state(t_s)
                x_p[frames.POS] += self.error_ned(t_s)
                bag.write(
                    contract.PLATFORM_ODOM.name,
                    wall,
                    serialize_message(convert.odometry_from_state_ned(x_p, int(t_ns))),
                )
            while ti < len(target_ns) and target_ns[ti] <= t_ns:
                odom = convert.odometry_from_state_ned(
                    self.target_state(target_ns[ti] / NS_PER_S), int(target_ns[ti]), contract.TARGET_BODY_FRAME
                )
                bag.write(contract.TARGET_ODOM.name, wall, serialize_message(odom))
                ti += 1
            times = np.arange(20) * 0.05
            cmd = convert.controls_to_joint_trajectory(
                times, np.tile(self.motors(t_s), (20, 1)), contract.MOTOR_JOINTS, int(t_ns)
            )
            bag.write(contract.MOTOR_COMMAND.name, wall, serialize_message(cmd))
            # The nodes' statuses as they type them (q2p_msgs_py.status), with the known counts.
            misses = self.deadline_misses if t_s >= self.duration_s / 2 else 0
            solve = SolveStatus(
                solver_status="Solve_Succeeded", iterations=1, success=True, fallback="",
                saturated_fraction=float(np.mean(self.motors(t_s) >= contract.MOTOR_UPPER)), solve_time_ms=self.solve_ms,
            )
            mpc = MpcStatus(solves=k + 1, solve=solve, failures=0,
                            counts=FaultCounts(deadline_misses=misses, rejected_total=0))
            status = convert.status_message("mpc", mpc.values(), int(t_ns))
            bag.write(contract.MPC_STATUS.name, wall, serialize_message(status))
            if k % 25 == 0:
                platform = PlatformStatus(sim_time_s=t_s, crashed=False, late_commands=0,
                                          counts=FaultCounts(deadline_misses=0, rejected_total=self.rejected_total))
                status = convert.status_message("quad_sim", platform.values(), int(t_ns))
                bag.write(contract.PLATFORM_STATUS.name, wall, serialize_message(status))
        return bag

