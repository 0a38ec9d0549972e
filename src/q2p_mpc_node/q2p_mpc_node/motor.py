"""The motor states of x0 (motor_time_constant_s > 0): not measured, so the controller estimates
them from what it commanded. No ROS import.

The MPC's motor model is dy/dt = (u - y) / tau per motor (ocp.py). Between two solves the platform
flew the plans that went out (zero-order hold by time, commands.CommandHistory: the same pieces the
disturbance estimator predicts with), so y at the new measurement time is that filter run exactly
over each piece: y <- u + (y - u) exp(-h / tau). Seeded at hover (a spawn in flight: QuadSim resets
its motors to hover as well) and reset with the controller.
"""

from __future__ import annotations

import math

import numpy as np

from .commands import CommandHistory


class MotorEstimator(CommandHistory):
    """update(t_s) -> y (4,): the achieved thrust fractions at t_s; commanded(t_s, u_plan) after
    each solve (the plan that went out)."""

    def __init__(self, time_constant_s: float, dt_s: float, hover_fraction: float, size: int = 4):
        if not time_constant_s > 0.0:
            raise ValueError(f"time_constant_s must be > 0, got {time_constant_s}")
        self.time_constant_s = float(time_constant_s)
        self.dt_s = float(dt_s)
        self._hover = np.full(size, float(hover_fraction))
        self.reset()

    @classmethod
    def from_ocp(cls, ocp) -> MotorEstimator:
        return cls(ocp.motor_time_constant_s, ocp.dt_s, ocp.u_hover, ocp.nm)

    def reset(self) -> None:
        self.estimate = self._hover.copy()
        self._t_s: float | None = None
        self.reset_commands()

    @property
    def last_time_s(self) -> float | None:
        return self._t_s

    def update(self, t_s: float) -> np.ndarray:
        """The estimate at t_s: the filter of what was flown since the last update (unchanged
        before the first command, after a forgotten one, or for a time that goes back)."""
        t_s = float(t_s)
        if self._t_s is not None and self._plan is not None and t_s > self._t_s:
            y = self.estimate
            for u, h in self._segments(self._t_s, t_s):
                y = u + (y - u) * math.exp(-h / self.time_constant_s)
            if np.all(np.isfinite(y)):
                self.estimate = np.clip(y, 0.0, 1.0)
        self._t_s = t_s
        return self.estimate.copy()
