"""Autopilot telemetry -> the NED/FRD 12-state [n, e, d, u, v, w, roll, pitch, yaw, p, q, r].

No ROS import. Two sources, as the autopilot offers them:
- ODOMETRY (PX4 streams it): position in `frame_id`, velocity and rates in `child_frame_id`. Accepted
  position frame: MAV_FRAME_LOCAL_NED. Accepted velocity frames: MAV_FRAME_BODY_FRD (PX4's choice:
  used as is) and MAV_FRAME_LOCAL_NED (rotated into the body). Anything else (LOCAL_FRD, whose x is
  the vehicle's initial heading, not north) is rejected rather than misread.
- LOCAL_POSITION_NED (world NED position and velocity) with the latest ATTITUDE_QUATERNION or
  ATTITUDE received before it (as mavros does): a state is formed on every LOCAL_POSITION_NED.
While ODOMETRY keeps arriving the second source stays silent, so one state is published per update.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from q2p_msgs_py.validation import FRAME_ID, OUT_OF_RANGE, MessageRejected, require_finite

from q2p_msgs_py import frames

from .mavlink_io import mavlink

# ODOMETRY older than this no longer silences the LOCAL_POSITION_NED path.
ODOMETRY_PREFERRED_FOR_S = 0.5


def _unit_quat(q_wxyz, field: str) -> np.ndarray:
    q = require_finite(q_wxyz, field)
    norm = float(np.linalg.norm(q))
    if not 0.5 < norm < 1.5:
        raise MessageRejected(OUT_OF_RANGE, field, f"quaternion norm {norm:.3g} is not ~1")
    return q / norm


@dataclass
class Attitude:
    """Attitude (ZYX Euler, NED->FRD) and body FRD rates."""

    euler_rad: np.ndarray  # roll, pitch, yaw
    rates_frd_radps: np.ndarray


def attitude_from_attitude_msg(msg) -> Attitude:
    euler = require_finite([msg.roll, msg.pitch, msg.yaw], "ATTITUDE.roll/pitch/yaw")
    rates = require_finite([msg.rollspeed, msg.pitchspeed, msg.yawspeed], "ATTITUDE.rates")
    return Attitude(euler, rates)


def attitude_from_quaternion_msg(msg) -> Attitude:
    q = _unit_quat([msg.q1, msg.q2, msg.q3, msg.q4], "ATTITUDE_QUATERNION.q")
    rates = require_finite([msg.rollspeed, msg.pitchspeed, msg.yawspeed], "ATTITUDE_QUATERNION.rates")
    return Attitude(np.array(frames.quat_to_euler(q)), rates)


def state_from_local_position(msg, attitude: Attitude) -> np.ndarray:
    """LOCAL_POSITION_NED + an attitude -> 12-state (the world velocity rotated into the body)."""
    p_ned = require_finite([msg.x, msg.y, msg.z], "LOCAL_POSITION_NED.x/y/z")
    v_ned = require_finite([msg.vx, msg.vy, msg.vz], "LOCAL_POSITION_NED.vx/vy/vz")
    rot = frames.euler_to_rotation(*attitude.euler_rad)
    x = np.empty(frames.STATE_SIZE)
    x[frames.POS] = p_ned
    x[frames.VEL_BODY] = rot.T @ v_ned
    x[frames.EULER] = attitude.euler_rad
    x[frames.RATES_BODY] = attitude.rates_frd_radps
    return x


def state_from_odometry(msg) -> np.ndarray:
    if msg.frame_id != mavlink.MAV_FRAME_LOCAL_NED:
        raise MessageRejected(FRAME_ID, "ODOMETRY.frame_id", f"{msg.frame_id}, expected MAV_FRAME_LOCAL_NED")
    if msg.child_frame_id not in (mavlink.MAV_FRAME_BODY_FRD, mavlink.MAV_FRAME_LOCAL_NED):
        raise MessageRejected(
            FRAME_ID,
            "ODOMETRY.child_frame_id",
            f"{msg.child_frame_id}, expected MAV_FRAME_BODY_FRD or MAV_FRAME_LOCAL_NED",
        )
    p_ned = require_finite([msg.x, msg.y, msg.z], "ODOMETRY.x/y/z")
    q = _unit_quat(msg.q, "ODOMETRY.q")
    v = require_finite([msg.vx, msg.vy, msg.vz], "ODOMETRY.vx/vy/vz")
    rates = require_finite([msg.rollspeed, msg.pitchspeed, msg.yawspeed], "ODOMETRY.rates")
    rot = frames.quat_to_rotation(q)
    x = np.empty(frames.STATE_SIZE)
    x[frames.POS] = p_ned
    x[frames.VEL_BODY] = v if msg.child_frame_id == mavlink.MAV_FRAME_BODY_FRD else rot.T @ v
    x[frames.EULER] = frames.rotation_to_euler(rot)
    x[frames.RATES_BODY] = rates
    return x


class TelemetryAssembler:
    """Feed every decoded message with its receive time; returns a 12-state when one is complete."""

    def __init__(self):
        self.attitude: Attitude | None = None
        self.last_odometry_s: float | None = None
        self.source = ""  # "odometry" or "local_position", whichever produced the last state

    def update(self, msg, now_s: float) -> np.ndarray | None:
        """Raises MessageRejected for a message that must not be used (the last good data stays)."""
        kind = msg.get_type()
        if kind == "ODOMETRY":
            x = state_from_odometry(msg)
            self.last_odometry_s = now_s
            self.source = "odometry"
            return x
        if kind == "ATTITUDE_QUATERNION":
            self.attitude = attitude_from_quaternion_msg(msg)
        elif kind == "ATTITUDE":
            self.attitude = attitude_from_attitude_msg(msg)
        elif kind == "LOCAL_POSITION_NED":
            odometry_fresh = (
                self.last_odometry_s is not None and now_s - self.last_odometry_s < ODOMETRY_PREFERRED_FOR_S
            )
            if self.attitude is None or odometry_fresh:
                return None
            self.source = "local_position"
            return state_from_local_position(msg, self.attitude)
        return None
