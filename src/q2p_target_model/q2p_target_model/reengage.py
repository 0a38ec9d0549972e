"""Re-engaging the aircraft at the platform: the last resort, no ROS.

Past the envelope's edge the quad can be left far behind the aircraft it mimics (the X8 in a spiral
dive or a 2 g pull-up a thrust-to-weight-1.5 quad cannot fly), and nothing then bounds the error:
the MPC flies the platform safely after a target that has gone. When the platform has been
farther than `reengage_error_m` from the aircraft for `reengage_after_s` without a break, the
target model puts the aircraft back at the platform: at its position, in trimmed level flight,
heading along the platform's horizontal motion at that speed (the configured airspeed when the
platform is slower than an X8 flies: target.engagement_from_platform, as a spawn at the platform).
The aircraft's clock and the policy's commands run on; the prediction starts again from the new
state. It is reported as what it is, a re-engagement (the target's status: `reengagements`,
`last_reengage_s`; the envelope's cells): the flight after it is no longer the one the policy flew.

Decided at a tick t_k from the aircraft's state at t_k (its last step) and the platform's odometry
stamped t_k, before the reference of t_k: the same tick in the graph (lock-step: the target model
waits for that odometry) and in the in-process loop. Off (0 s) by default: a Gymnasium episode ends
instead when the quad no longer stands in (q2p_gym: `truncated`).
"""

from __future__ import annotations

import numpy as np

from q2p_msgs_py import wire


class ReengageMonitor:
    def __init__(self, error_m: float, after_s: float):
        self.error_m = float(error_m)
        self.after_ns = wire.s_to_ns(after_s)
        self.enabled = after_s > 0.0
        self.count = 0
        self.times_ns: list[int] = []
        self._far_since_ns: int | None = None

    def due(self, t_ns: int, aircraft_position_ned, platform_position_ned) -> bool:
        """Whether the aircraft is re-engaged at t_ns (then counted): the platform farther than
        error_m (NaN counts as far) at every tick since after_s ago."""
        if not self.enabled:
            return False
        error = float(np.linalg.norm(np.asarray(platform_position_ned, float) - np.asarray(aircraft_position_ned, float)))
        if error <= self.error_m:
            self._far_since_ns = None
            return False
        if self._far_since_ns is None:
            self._far_since_ns = int(t_ns)
        if int(t_ns) - self._far_since_ns < self.after_ns:
            return False
        self._far_since_ns = None
        self.count += 1
        self.times_ns.append(int(t_ns))
        return True

    def last_s(self, engage_ns: int | None) -> float | None:
        """Target time [s] of the last re-engagement (engage_ns: node time of target time 0); None: none."""
        return 1e-9 * (self.times_ns[-1] - (engage_ns or 0)) if self.times_ns else None
