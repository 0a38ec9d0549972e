"""CommandHistory: what the platform flew between two measurements, from the command plans the
controller sent (zero-order hold by time across plan points, the previous plan until the last one
was taken). The disturbance estimator and the motor estimate both predict with it. No ROS import."""

from __future__ import annotations

import numpy as np


class CommandHistory:
    """commanded(t_s, u_plan) after each solve; _segments(t_from, t_to) -> (u, h) pieces."""

    dt_s: float  # the command plan's point spacing (set by the subclass)

    def reset_commands(self) -> None:
        self._plan: tuple[float, np.ndarray] | None = None  # (stamp, u_plan) of the last command
        self._applied_from_s: float | None = None  # when the platform took it (None: at its stamp)
        self._previous: tuple[float, np.ndarray] | None = None  # the plan flown until then

    def commanded(self, t_s: float, u_plan) -> None:
        """The command plan sent at t_s (N points at the plan spacing, held by time)."""
        self._previous = self._plan
        self._plan = (float(t_s), np.asarray(u_plan, dtype=float).copy())
        self._applied_from_s = None

    def applied_from(self, t_s: float) -> None:
        """Real time: the platform took the last plan at t_s (its publication), not at its stamp:
        until then it flew the previous plan. Predicted under the new plan from its stamp, a
        feedback latency of 3-10 ms in which the two plans differ read as a disturbance of up to
        3 m/s^2 (real_flight in real time). Lock-step: the platform waits for it, never called."""
        self._applied_from_s = float(t_s)

    def forget_command(self) -> None:
        """The last plan did not go out (a real-time cold start converges unpublished while the
        platform is held): the next measurement starts a prediction, it is no innovation. Predicted
        under the unsent plan, the held platform read as a disturbance of several m/s^2, and the
        next real-time iterate diverged (real_flight in real time, 3 runs in 5)."""
        self._plan = self._previous = self._applied_from_s = None

    def _segments(self, t_from_s: float, t_to_s: float):
        """(u, h) pieces of what the platform flew over [t_from, t_to]: the previous plan until
        the last one was applied (applied_from), the last one from there."""
        switch_s = self._applied_from_s
        if switch_s is not None and self._previous is not None and switch_s > t_from_s:
            switch_s = min(switch_s, t_to_s)
            yield from self._plan_segments(self._previous, t_from_s, switch_s)
            t_from_s = switch_s
        yield from self._plan_segments(self._plan, t_from_s, t_to_s)

    def _plan_segments(self, plan, t_from_s: float, t_to_s: float):
        """(u, h) pieces of the zero-order hold of one plan over [t_from, t_to]. Worked in
        offsets from the plan's stamp, piece by piece of the plan: real-time stamps are epoch
        seconds (~1.8e9 s, a float step of 2.4e-7 s), where stepping a time forward by 1e-9 s
        does not move it (that loop never ended: the MPC hung in real time)."""
        stamp, u_plan = plan
        start_s, end_s = t_from_s - stamp, t_to_s - stamp
        last = len(u_plan) - 1
        first = min(max(int(np.floor(start_s / self.dt_s + 1e-9)), 0), last)
        for j in range(first, last + 1):
            lo = start_s if j == first else j * self.dt_s
            hi = end_s if j == last else min(end_s, (j + 1) * self.dt_s)
            if hi > lo:
                yield u_plan[j], hi - lo
            if hi >= end_s:
                return
