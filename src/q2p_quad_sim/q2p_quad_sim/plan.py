"""The motor command plan the simulator follows. No ROS import.

A motor command (JointTrajectory, contract.MOTOR_JOINTS) is a plan: points at offsets times_s after
its stamp, zero-order hold. PlanFollower holds the newest good plan and answers "which u applies at
t": the point with the largest time <= t; before the first point, the first point; past the last
point, the last point (held, and counted). Before any plan, hover thrust.

Policy on values (documented choice): a value outside [0, 1] by at most `clip_tolerance` (solver
round-off at an active bound) is clipped and counted in `clipped_commands`; a value further out
rejects the whole message (out_of_range) and the last good plan stays. A plan stamped older than the
one held is rejected as stale (a re-send of the same stamp replaces it: the same content, idempotent).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from q2p_msgs_py.validation import NON_FINITE, OUT_OF_RANGE, STALE, MessageRejected
from q2p_msgs_py.wire import NS_PER_S

DEFAULT_CLIP_TOLERANCE = 0.01


@dataclass(frozen=True)
class MotorPlan:
    stamp_ns: int
    offsets_ns: np.ndarray  # (N,) int64, increasing, offsets after stamp_ns
    values: np.ndarray  # (N, 4) thrust fractions in [0, 1]

    @property
    def end_ns(self) -> int:
        """Absolute time of the last point."""
        return self.stamp_ns + int(self.offsets_ns[-1])

    def index_at(self, t_ns: int) -> int:
        i = int(np.searchsorted(self.offsets_ns, int(t_ns) - self.stamp_ns, side="right")) - 1
        return min(max(i, 0), len(self.offsets_ns) - 1)


def check_motor_values(values: np.ndarray, clip_tolerance: float) -> tuple[np.ndarray, bool]:
    """(values clipped into [0, 1], whether anything was clipped), or MessageRejected."""
    values = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(values)):
        i, j = (int(k) for k in np.argwhere(~np.isfinite(values))[0])
        raise MessageRejected(NON_FINITE, f"points[{i}].positions[{j}]", f"value {values[i, j]!r}")
    low, high = values < -clip_tolerance, values > 1.0 + clip_tolerance
    if np.any(low | high):
        i, j = (int(k) for k in np.argwhere(low | high)[0])
        raise MessageRejected(
            OUT_OF_RANGE,
            f"points[{i}].positions[{j}]",
            f"{values[i, j]:.6g} outside [0, 1] (tolerance {clip_tolerance})",
        )
    clipped = np.clip(values, 0.0, 1.0)
    return clipped, bool(np.any(clipped != values))


class PlanFollower:
    """Holds the newest good plan; command_at(t_ns) is the zero-order hold of it."""

    def __init__(self, hover_command: Sequence[float], clip_tolerance: float = DEFAULT_CLIP_TOLERANCE):
        self._hover = np.array(hover_command, dtype=float)
        self.clip_tolerance = float(clip_tolerance)
        self.plan: MotorPlan | None = None
        self.commands_accepted = 0
        self.clipped_commands = 0
        self.past_end_steps = 0  # integration steps that held the last point past the plan's end

    @property
    def stamp_ns(self) -> int | None:
        return None if self.plan is None else self.plan.stamp_ns

    def accept(self, stamp_ns: int, times_s: Sequence[float], values: np.ndarray) -> MotorPlan:
        """Takes a decoded command (convert.joint_trajectory_to_controls output); raises
        MessageRejected (the held plan is then unchanged)."""
        if self.plan is not None and stamp_ns < self.plan.stamp_ns:
            raise MessageRejected(
                STALE,
                "header.stamp",
                f"{stamp_ns} ns is older than the plan held ({self.plan.stamp_ns} ns)",
            )
        checked, clipped = check_motor_values(values, self.clip_tolerance)
        offsets_ns = np.array([round(float(t) * NS_PER_S) for t in times_s], dtype=np.int64)
        self.plan = MotorPlan(int(stamp_ns), offsets_ns, checked)
        self.commands_accepted += 1
        self.clipped_commands += int(clipped)
        return self.plan

    def command_at(self, t_ns: int) -> np.ndarray:
        """u for time t_ns (hover before any plan)."""
        if self.plan is None:
            return self._hover.copy()
        if t_ns > self.plan.end_ns:
            self.past_end_steps += 1
        return self.plan.values[self.plan.index_at(t_ns)].copy()

    def holding_last_point(self, t_ns: int) -> bool:
        return self.plan is not None and t_ns > self.plan.end_ns
