"""The bridge's failsafe: what to send when the MPC stalls, the vehicle leaves its box, or a value is
not finite. No ROS import. Times are seconds on one monotonic clock.

While mimicry is engaged (OFFBOARD, armed):
- MPC command older than `command_timeout_s`  -> a level hover setpoint (attitude level at the
  current heading, hover thrust); fresh commands again bring mimicry back;
- older than `mode_timeout_s`                 -> request `mode` (hold, position or land) from PX4,
  latched: the bridge does not take the vehicle back by itself;
- position outside the geofence box around the engagement point -> the same latched mode request
  (with hover setpoints until PX4 has left OFFBOARD);
- autopilot heartbeat older than `heartbeat_timeout_s` -> reported (PX4 itself owns what happens
  when its link is lost; the bridge keeps streaming so it can take the link back).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from q2p_msgs_py.params import ParamConfig, param_field

from .px4_modes import FAILSAFE_MODES

MIMIC = "mimic"
HOVER = "hover"
MODE = "mode"


@dataclass(frozen=True)
class FailsafeConfig(ParamConfig):
    command_timeout_s: float = param_field(0.1, "MPC command older than this -> level hover setpoint [s]", 0.005, 10.0)
    mode_timeout_s: float = param_field(1.0, "MPC command older than this -> request failsafe_mode [s]", 0.01, 60.0)
    # PX4 sends HEARTBEAT at 1 Hz, so 1.0 s would report a loss for every jittered heartbeat on a
    # healthy link; 1.5 s is one heartbeat missed by half a period.
    heartbeat_timeout_s: float = param_field(1.5, "autopilot heartbeat older than this is reported lost [s] (PX4 sends "
                                             "1 Hz)", 0.5, 60.0)
    geofence_half_width_m: float = param_field(100.0, "geofence box half-size north/east around the engagement point "
                                               "[m]", 1.0, 10000.0)
    geofence_half_height_m: float = param_field(30.0, "geofence box half-size down around the engagement point [m]",
                                                0.5, 10000.0)
    failsafe_mode: str = param_field("hold", "mode requested on a stalled MPC or a geofence breach",
                                     choices=tuple(FAILSAFE_MODES))

    def __post_init__(self):
        if self.failsafe_mode not in FAILSAFE_MODES:
            raise ValueError(f"failsafe mode {self.failsafe_mode!r} is not one of {sorted(FAILSAFE_MODES)}")
        if not 0.0 < self.command_timeout_s < self.mode_timeout_s:
            raise ValueError("need 0 < command_timeout_s < mode_timeout_s")


@dataclass(frozen=True)
class Decision:
    action: str  # MIMIC, HOVER or MODE
    reason: str = ""


class Failsafe:
    def __init__(self, config: FailsafeConfig):
        self.config = config
        self.engagement_point_ned: np.ndarray | None = None
        self.latched_reason = ""
        self.hover_events = 0
        self._hovering = False

    def engage(self, position_ned) -> None:
        """Mimicry starts here: the geofence box is centred on this point."""
        self.engagement_point_ned = None if position_ned is None else np.array(position_ned, dtype=float)
        self.latched_reason = ""
        self._hovering = False

    def outside_geofence(self, position_ned) -> bool:
        if self.engagement_point_ned is None:
            return False
        d = np.asarray(position_ned, dtype=float) - self.engagement_point_ned
        if not np.all(np.isfinite(d)):
            return True
        c = self.config
        return bool(max(abs(d[0]), abs(d[1])) > c.geofence_half_width_m or abs(d[2]) > c.geofence_half_height_m)

    def heartbeat_lost(self, now_s: float, last_heartbeat_s: float | None) -> bool:
        return last_heartbeat_s is None or now_s - last_heartbeat_s > self.config.heartbeat_timeout_s

    def decide(self, now_s: float, last_command_s: float | None, position_ned) -> Decision:
        """The action while engaged. MODE latches until `engage` is called again."""
        if self.latched_reason:
            return Decision(MODE, self.latched_reason)
        if position_ned is not None and self.outside_geofence(position_ned):
            self.latched_reason = "geofence"
            return Decision(MODE, self.latched_reason)
        age_s = math.inf if last_command_s is None else now_s - last_command_s
        if age_s > self.config.mode_timeout_s:
            self.latched_reason = "mpc_stalled"
            return Decision(MODE, self.latched_reason)
        if age_s > self.config.command_timeout_s:
            if not self._hovering:
                self.hover_events += 1
                self._hovering = True
            return Decision(HOVER, "mpc_late")
        self._hovering = False
        return Decision(MIMIC)


def finite_or_none(values) -> np.ndarray | None:
    arr = np.asarray(values, dtype=float)
    return arr if np.all(np.isfinite(arr)) else None
