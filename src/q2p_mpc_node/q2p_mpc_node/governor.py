"""Reference governor (issue 11): past the envelope's edge the MPC is shown a reference that puts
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

STOP_DISTANCE_M = 10.0
DEPTH_ALLOWANCE_M = 1.0  # the reference may be this far below the quad now (normal tracking: < 0.2 m)
LEASH_M = 3.0  # the horizontal distance to the reference the MPC is shown at most
THRUST_CEILING_FRACTION = 0.9
_D = 2  # NED down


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


class ReferenceGovernor:
    """Per control step: the reference the MPC is given."""

    def __init__(self, params, config):
        self.v_stop_mps = stopping_speed_mps(params)
        self.dt_s = config.dt_s
        self.reset()

    def reset(self) -> None:
        self.engaged = False
        self.shaped_steps = 0  # control steps whose reference was bounded (the run's total)

    def shaped(self, x0_ned, reference_ned, t_ns: int) -> np.ndarray:
        out, self.engaged = shape_reference(x0_ned, reference_ned, self.dt_s, self.v_stop_mps)
        self.shaped_steps += int(self.engaged)
        return out

    def status(self) -> dict:
        return {"reference_shaped": bool(self.engaged), "shaped_steps": int(self.shaped_steps)}
