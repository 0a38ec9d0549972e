"""Reference governor: past the envelope's edge the MPC is shown a reference that puts
altitude first: it never asks a descent faster than the quad can stop from, and never more than
LEASH_M of horizontal distance.

No ROS, no CasADi. Why: a quad that follows a dive at the aircraft's rate cannot stop when the
aircraft pulls out. After a 1 s full-aileron pulse the X8 spirals down at 16-17 m/s and then pulls
up at near 2 g; the quad's net upward authority at thrust-to-weight 1.5 is 0.5 g, so a quad that
tracks the dive (it does, to 1 m, with the altitude weighted 10x) is still falling at 15 m/s when
the X8 is already climbing, and overshoots its altitude by 37-57 m (measured, 1 s full aileron,
T/W 1.5: position weights equal 57.7 m, altitude weighted 10x 37 m; the real-time iteration at
the bound then needs 50-150 rescues).

Two bounds, node by node, on the target's reference (N+1 nodes at T/N):
- descent: d_ref'(t_k) = min(d_ref(t_k), d_quad + DEPTH_ALLOWANCE_M + v_stop t_k)   (NED: d down),
  v_stop = sqrt(2 a_up STOP_DISTANCE_M), a_up = THRUST_CEILING_FRACTION x full thrust / m - g:
  from v_stop the quad stops within STOP_DISTANCE_M, its attitude control keeping the rest of the
  thrust (12.5 m/s at thrust-to-weight 2, 8.3 m/s at 1.5);
- leash: the whole horizon moved horizontally towards the quad so that its first node is at most
  LEASH_M away. The position-only cost weighs all axes alike, so a horizontal error of 20-60 m
  took the thrust a descent needed to stop (50-60 deg of tilt at full thrust); on the leash the
  horizontal part of the cost stays bounded, the altitude error comes first, and the quad still
  closes the distance (the leashed reference keeps the target's velocities: its shape is moved,
  not changed).
The timing is kept: node k is still the target at t + k dt. Inside the envelope nothing binds
(normal tracking errors are centimetres; the ALFA real flight descends at 3.6 m/s at most), and
the reference goes to the MPC as it is, bit for bit. Position only: the reference's velocities
and attitude are the target's (the MPC's cost weighs position only: config/sim.yaml).

Measured (1 s full-aileron and -elevator pulses at thrust-to-weight 1.5, the envelope's two lost
cells, in-process loop, lock-step): max error 61.4 -> 36.6 m and 128 -> 31.8 m, altitude departure
57.7 -> 30.1 m and 47 -> 24.9 m. Either bound alone did not hold: the descent bound alone 57.0 m,
the leash alone (2 m; the rescue then inline) 50.7 m and 99 m; the altitude weighted 10x (no
shaping) 58.9 m.

Tried first and dropped (measured, same case, the rescue inline): a point-mass reference with the quad's thrust
limits, altitude first, converging onto the target by a PD law: the altitude departure went from
57.7 to 36 m but the horizontal error from 61 to 75 m, and at thrust-to-weight 2 from 28 to 64 m.
"""

from __future__ import annotations

import math

import numpy as np

from q2p_msgs_py import frames

STOP_DISTANCE_M = 10.0
DEPTH_ALLOWANCE_M = 1.0  # the reference may be this far below the quad now (normal tracking: < 0.2 m)
LEASH_M = 3.0  # the horizontal distance to the reference the MPC is shown at most
THRUST_CEILING_FRACTION = 0.9
_D = frames.DOWN


def stopping_speed_mps(params, stop_distance_m: float = STOP_DISTANCE_M) -> float:
    """The descent rate from which the quad (QuadParams) stops within stop_distance_m."""
    a_up = THRUST_CEILING_FRACTION * 4.0 * params.max_thrust_per_motor_n / params.mass_kg - params.gravity_mps2
    return math.sqrt(2.0 * max(a_up, 0.0) * stop_distance_m)


def shape_reference(x0_ned, reference_ned, dt_s: float, v_stop_mps: float,
                    leash_m: float = LEASH_M) -> tuple[np.ndarray, bool]:
    """(reference, whether it was shaped): no node deeper below the quad than
    DEPTH_ALLOWANCE_M + v_stop t_k; the whole horizon moved horizontally towards the quad so that
    its first node is at most leash_m away (its shape, hence its velocities, kept)."""
    ref = np.asarray(reference_ned, dtype=float)
    x0 = np.asarray(x0_ned, dtype=float)
    floor = float(x0[_D]) + DEPTH_ALLOWANCE_M + v_stop_mps * dt_s * np.arange(len(ref))
    deeper = ref[:, _D] > floor
    offset = ref[0, :2] - x0[:2]
    distance = float(np.hypot(offset[0], offset[1]))
    far = distance > leash_m
    if not (far or np.any(deeper)):
        return ref, False
    out = ref.copy()
    out[deeper, _D] = floor[deeper]
    if far:
        out[:, :2] -= offset * (1.0 - leash_m / distance)
    return out, True


# Heading (when the MPC weighs yaw): the aircraft's yaw is followed while its attitude is one a
# quad's heading can sensibly copy; towards a knife-edge bank or a steep dive it fades out (Euler
# yaw swings there, and a quad that chases it spends the differential thrust its altitude needs).
HEADING_FADE_ROLL_RAD = (math.radians(35.0), math.radians(60.0))  # full weight below, none above
HEADING_FADE_PITCH_RAD = (math.radians(30.0), math.radians(50.0))
HEADING_ERROR_MAX_RAD = math.radians(20.0)
QUAD_FADE_TILT_RAD = (math.radians(35.0), math.radians(55.0))
_ROLL, _PITCH, _YAW = frames.ROLL, frames.PITCH, frames.YAW


def _fade(angle_rad, band) -> np.ndarray:
    start, end = band
    return np.clip((end - np.abs(angle_rad)) / (end - start), 0.0, 1.0)


def fade_heading(x0_ned, reference_ned) -> tuple[np.ndarray, bool]:
    """(reference, whether its heading was faded): node k's yaw increment on the reference is
    scaled by a fade of node k's roll and pitch (1 in the mild band, 0 beyond it) and of the quad's
    own tilt now, starting from the quad's yaw pulled towards node 0's by node 0's fade, at most
    HEADING_ERROR_MAX_RAD away; the increments of a knife-edge or a dive are not passed on, the
    quad holds its heading through them. All fades 1 and a small heading error: the reference as
    it is, bit for bit."""
    ref = np.asarray(reference_ned, dtype=float)
    x0 = np.asarray(x0_ned, dtype=float)
    fade = _fade(ref[:, _ROLL], HEADING_FADE_ROLL_RAD) * _fade(ref[:, _PITCH], HEADING_FADE_PITCH_RAD)
    fade = fade * float(_fade(x0[_ROLL], QUAD_FADE_TILT_RAD) * _fade(x0[_PITCH], QUAD_FADE_TILT_RAD))
    yaw = ref[:, _YAW]
    yaw0_quad = float(x0[_YAW])
    error0 = float(np.angle(np.exp(1j * (yaw[0] - yaw0_quad))))
    if np.all(fade == 1.0) and abs(error0) <= HEADING_ERROR_MAX_RAD:
        return ref, False
    steps = np.angle(np.exp(1j * np.diff(yaw)))
    start = yaw0_quad + float(np.clip(fade[0] * error0, -HEADING_ERROR_MAX_RAD, HEADING_ERROR_MAX_RAD))
    out = ref.copy()
    out[:, _YAW] = start + np.concatenate([[0.0], np.cumsum(fade[1:] * steps)])
    return out, True


class ReferenceGovernor:
    """Per control step: the reference the MPC is given (the position bounds when configured,
    reference_governor; the heading fade when the MPC weighs yaw)."""

    @staticmethod
    def shapes(config) -> bool:
        """Whether a governor has anything to do for this MPC configuration."""
        return bool(config.reference_governor) or float(config.state_weights[_YAW]) > 0.0

    def __init__(self, params, config):
        self.v_stop_mps = stopping_speed_mps(params)
        self.dt_s = config.dt_s
        self.bound_position = bool(config.reference_governor)
        self.fades_heading = float(config.state_weights[_YAW]) > 0.0
        self.reset()

    def reset(self) -> None:
        self.engaged = False
        self.shaped_steps = 0  # control steps whose reference was bounded (the run's total)
        self.heading_faded = False
        self.heading_faded_steps = 0

    def shaped(self, x0_ned, reference_ned, t_ns: int) -> np.ndarray:
        out = reference_ned
        if self.bound_position:
            out, self.engaged = shape_reference(x0_ned, out, self.dt_s, self.v_stop_mps)
            self.shaped_steps += int(self.engaged)
        if self.fades_heading:
            out, self.heading_faded = fade_heading(x0_ned, out)
            self.heading_faded_steps += int(self.heading_faded)
        return out

    def status(self) -> dict:
        out = {"reference_shaped": bool(self.engaged), "shaped_steps": int(self.shaped_steps)}
        if self.fades_heading:
            out.update(heading_faded=bool(self.heading_faded), heading_faded_steps=int(self.heading_faded_steps))
        return out
