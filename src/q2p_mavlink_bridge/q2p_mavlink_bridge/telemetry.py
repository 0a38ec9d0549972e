"""Autopilot telemetry -> the NED/FRD 12-state [n, e, d, u, v, w, roll, pitch, yaw, p, q, r].

No ROS import. Two sources, as the autopilot offers them:
- ODOMETRY (PX4 streams it): position in `frame_id`, velocity and rates in `child_frame_id`. Accepted
  position frame: MAV_FRAME_LOCAL_NED. Accepted velocity frames: MAV_FRAME_BODY_FRD (PX4's choice:
  used as is) and MAV_FRAME_LOCAL_NED (rotated into the body). Anything else (LOCAL_FRD, whose x is
  the vehicle's initial heading, not north) is rejected rather than misread.
- LOCAL_POSITION_NED (world NED position and velocity) with the latest ATTITUDE_QUATERNION or
  ATTITUDE received before it (as mavros does): a state is formed on every LOCAL_POSITION_NED.
While ODOMETRY keeps arriving the second source stays silent, so one state is published per update.

The autopilot's time (AutopilotClock): a state is stamped with the time the autopilot sampled it
(the message's `time_usec` / `time_boot_ms`, PX4's sample time on its boot clock), mapped to the
bridge's clock by the offset bridge - autopilot estimated as the minimum of (receive time -
autopilot time) over the last `window_s` of autopilot time. Every such difference is the clock
offset plus that message's delay (sampling -> send -> link -> read), and delays are >= 0, so the
minimum is the offset plus the smallest delay seen: a reader thread starved for 100 ms that then
reads a burst only adds large differences, which the minimum ignores, so the burst's states keep
the times they were sampled at instead of the time of the late read. The window lets the offset
follow the crystals' drift (20-50 ppm: 0.1 ms over 2 s). PX4's own TIMESYNC requests (tc1 = 0,
ts1 = its boot time in ns, 10 Hz on an onboard link) are samples as well; messages whose time is
not a sample or send time (HOME_POSITION: when home was set) are not (CLOCK_MESSAGES). The autopilot's clock
going back by more than `reboot_s` is a reboot (or time_boot_ms wrapping after 49 days): the
estimate starts again from the new clock. A `time_usec` that is Unix time rather than boot time
(MAVLink allows both) has an estimate of its own.
"""

from __future__ import annotations

from collections import deque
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


NS_PER_S = 1_000_000_000
# MAVLink's convention: a time_usec this large is Unix time (after 2001), smaller is time since boot.
UNIX_TIME_MIN_US = 1_000_000_000_000_000 // 1000  # 1e15 us = 31.7 years


# Messages whose time is when they were sampled or sent, so (receive - time) is a delay. Not, for
# example, HOME_POSITION or GPS_GLOBAL_ORIGIN, whose time_usec is when home / the origin was set.
CLOCK_MESSAGES = frozenset({
    "TIMESYNC", "SYSTEM_TIME", "ODOMETRY", "LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION",
    "GLOBAL_POSITION_INT", "ALTITUDE", "HIGHRES_IMU", "ATTITUDE_TARGET",
})


def autopilot_time(msg) -> tuple[str, int] | None:
    """(clock, time in ns) the autopilot stamped `msg` with, or None. clock: "boot" or "unix"."""
    kind = msg.get_type()
    if kind not in CLOCK_MESSAGES:
        return None
    if kind == "SYSTEM_TIME":
        return ("boot", int(msg.time_boot_ms) * 1_000_000) if msg.time_boot_ms else None
    if kind == "TIMESYNC":
        # A request of the autopilot's (tc1 = 0) carries its clock in ts1; its answer, in tc1.
        ns = msg.ts1 if msg.tc1 == 0 else msg.tc1
        return ("boot", int(ns)) if ns > 0 else None
    # 0 is "no time yet" (an autopilot still starting, a hand-made message): the receive time stands.
    usec = getattr(msg, "time_usec", None)
    if usec:
        return ("unix" if usec >= UNIX_TIME_MIN_US else "boot", int(usec) * 1000)
    ms = getattr(msg, "time_boot_ms", None)
    if ms:
        return "boot", int(ms) * 1_000_000
    return None


class ClockOffset:
    """bridge clock - autopilot clock [ns], as the windowed minimum of (receive - autopilot time)."""

    def __init__(self, window_s: float = 2.0, reboot_s: float = 0.5):
        self.window_ns = int(window_s * NS_PER_S)
        self.reboot_ns = int(reboot_s * NS_PER_S)
        # (autopilot_ns, offset_ns) with offsets increasing from the front: the front is the minimum
        # (a sliding-window minimum; a sample larger than a newer one can never be the minimum again).
        self._samples: deque = deque()
        self._newest_ns: int | None = None
        self.resets = 0

    @property
    def offset_ns(self) -> int | None:
        return self._samples[0][1] if self._samples else None

    def update(self, autopilot_ns: int, receive_ns: int) -> int:
        """Adds a sample; returns the bridge-clock time of `autopilot_ns` (<= receive_ns)."""
        if self._newest_ns is not None and autopilot_ns < self._newest_ns - self.reboot_ns:
            self._samples.clear()  # the autopilot's clock went back: it rebooted
            self._newest_ns = None
            self.resets += 1
        offset = receive_ns - autopilot_ns
        while self._samples and self._samples[-1][1] >= offset:
            self._samples.pop()
        self._samples.append((autopilot_ns, offset))
        self._newest_ns = autopilot_ns if self._newest_ns is None else max(self._newest_ns, autopilot_ns)
        while len(self._samples) > 1 and self._samples[0][0] < self._newest_ns - self.window_ns:
            self._samples.popleft()
        return autopilot_ns + self._samples[0][1]


class AutopilotClock:
    """Maps the autopilot's message times to the bridge's clock, one ClockOffset per clock."""

    def __init__(self, window_s: float = 2.0, reboot_s: float = 0.5):
        self._window_s, self._reboot_s = window_s, reboot_s
        self.offsets: dict[str, ClockOffset] = {}

    @property
    def resets(self) -> int:
        return sum(o.resets for o in self.offsets.values())

    def update(self, msg, receive_ns: int) -> int | None:
        """The bridge-clock time `msg` was stamped at by the autopilot, None if it has no time."""
        stamped = autopilot_time(msg)
        if stamped is None:
            return None
        clock, ns = stamped
        offset = self.offsets.get(clock)
        if offset is None:
            offset = self.offsets[clock] = ClockOffset(self._window_s, self._reboot_s)
        return offset.update(ns, receive_ns)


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
