"""Is the quad still standing in for the aircraft? The MPC's online verdict, per solve.

No ROS import. A quad far from the aircraft it mimics is no stand-in for it, however well it flies:
what a learning policy sees of the aircraft's motion then is not what the quad does. Per solve,
from the measured state and the target's reference at the solve's time (the unshaped one):
  - the quad stops standing in when the position error passes STAND_IN_ERROR_M;
  - it stands in again once the error is back under RECAPTURED_M (the recapture bar of the
    envelope and the report).
Published in the mpc status (`standing_in`, `stand_in_error_m`, `stand_in_drops`,
`not_standing_in_s`: how long in a row it has not), recorded, and summed up in the report.
"""

from __future__ import annotations

import numpy as np

STAND_IN_ERROR_M = 10.0
RECAPTURED_M = 1.0


class StandInMonitor:
    def __init__(self, error_m: float = STAND_IN_ERROR_M, recaptured_m: float = RECAPTURED_M):
        self.error_limit_m = error_m
        self.recaptured_m = recaptured_m
        self.reset()

    def reset(self) -> None:
        self.standing_in = True
        self.drops = 0
        self.dropped_at_ns: int | None = None
        self.error_m = 0.0
        self._t_ns = 0

    def update(self, x0_ned, reference_now_ned, t_ns: int) -> dict:
        """The status after the solve at t_ns: x0 the measured state, reference_now the target's."""
        self.error_m = float(np.linalg.norm(np.asarray(x0_ned, float)[:3] - np.asarray(reference_now_ned, float)[:3]))
        self._t_ns = int(t_ns)
        if self.standing_in and not (self.error_m <= self.error_limit_m):  # NaN: not standing in
            self.standing_in, self.dropped_at_ns = False, int(t_ns)
            self.drops += 1
        elif not self.standing_in and self.error_m < self.recaptured_m:
            self.standing_in, self.dropped_at_ns = True, None
        return self.status()

    def status(self) -> dict:
        lost_s = 0.0 if self.dropped_at_ns is None else 1e-9 * (self._t_ns - self.dropped_at_ns)
        return {
            "standing_in": bool(self.standing_in),
            "stand_in_error_m": self.error_m,
            "stand_in_drops": int(self.drops),
            "not_standing_in_s": lost_s,
        }
