"""Reference governor (issue 11): past the envelope's edge, the MPC is given a reference the quad
can fly, altitude first, that converges back onto the target's own.

No ROS, no CasADi. Why: the MPC's cost is position only, all axes alike, over a 1 s horizon. When
the X8 leaves the envelope (a 1 s full-aileron pulse at thrust-to-weight 1.5: a spiral dive at
16 m/s down and 28 m/s across, then a climb at 10 m/s) the real-time iteration chases the
horizontal error at 50-60 deg of roll and pitch with every motor at 1, so too little thrust is
left vertical, and the quad overshoots the target's altitude by 40-57 m (measured, max error 61 m;
the elevator pulse 128 m). No weight schedule is needed to put altitude first: the reference
itself is reshaped.

The shaped reference is the trajectory of a point mass with the quad's own thrust limits and drag,
started at the quad's measured position and velocity, that tracks the target's reference with a
PD law plus the reference's own acceleration (critically damped at GOVERNOR_OMEGA_RADPS, the
closing speed bounded by CLOSING_SPEED_MPS), over the
same nodes at the same times (the target's timing is kept: node k is still the target's state at
t + k dt, only the path to it is shaped). Its thrust vector per node is limited, vertical first:
  - specific thrust f (thrust / m, NED) = a - g + drag v / m, drag the vehicle's linear drag;
  - |f| <= f_max (THRUST_CEILING_FRACTION of the full thrust: the attitude control keeps its
    differential thrust), the vertical part >= f_min (THRUST_FLOOR_FRACTION: away from the
    zero-thrust trap of the real-time iteration);
  - the horizontal part keeps up to f_max sin(HORIZONTAL_RESERVE_RAD), the vertical part gets
    what it needs of the rest, the horizontal part what is left after it, tilt <= max_tilt_rad.
Altitude comes before horizontal position beyond a reserve of horizontal authority.

Engaged when the position error (measured state against the target's reference now) passes
ENGAGE_ERROR_M; released when the error is under RELEASE_ERROR_M and the shaped trajectory does
not touch a limit over the horizon (then it is the PD's path onto a target the quad can fly, and
the raw reference differs from it by less than RELEASE_ERROR_M). Inside the envelope it is not
engaged: the reference goes to the MPC untouched (normal tracking is bit-identical).

Its status (reference_shaped, shaped_steps, shaped_s, engagements) is in the mpc status; whether
the quad still stands in for the aircraft is standin.py's verdict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from q2p_msgs_py.frames import EULER, POS, VEL_BODY, euler_to_rotation, velocity_world_from_state_ned

ENGAGE_ERROR_M = 1.0
RELEASE_ERROR_M = 0.5
GOVERNOR_OMEGA_RADPS = 1.5  # natural frequency of the PD onto the target (critically damped)
THRUST_CEILING_FRACTION = 0.9
THRUST_FLOOR_FRACTION = 0.15
# The horizontal part keeps up to this tilt's share of the largest thrust whatever the vertical
# needs: with altitude strictly first, a target climbing away left the quad level, its horizontal
# error growing to 120 m (1 s full aileron at thrust-to-weight 1.5, measured).
HORIZONTAL_RESERVE_RAD = math.radians(30.0)
# The PD's closing speed onto the target (on top of the target's velocity) is bounded: a PD with
# a saturated acceleration and no such bound overshoots large errors.
CLOSING_SPEED_MPS = 8.0


@dataclass(frozen=True)
class GovernorLimits:
    gravity_mps2: float
    f_max_mps2: float  # largest specific thrust the shaped reference may use
    f_min_mps2: float  # smallest
    max_tilt_rad: float
    drag_per_s: np.ndarray  # (3,) linear drag / mass, world axes approximated by the body's (x, y, z)

    @classmethod
    def from_params(cls, params, max_tilt_rad: float) -> GovernorLimits:
        """params: QuadParams (the MPC's model)."""
        f_full = 4.0 * params.max_thrust_per_motor_n / params.mass_kg
        return cls(
            gravity_mps2=params.gravity_mps2,
            f_max_mps2=THRUST_CEILING_FRACTION * f_full,
            f_min_mps2=THRUST_FLOOR_FRACTION * f_full,
            max_tilt_rad=max_tilt_rad,
            drag_per_s=np.asarray(params.linear_drag_n_per_mps, dtype=float) / params.mass_kg,
        )


def limit_thrust(f_des: np.ndarray, limits: GovernorLimits) -> np.ndarray:
    """The specific thrust (NED, up is -z) closest to f_des within the limits: the horizontal part
    first up to the reserve tilt (HORIZONTAL_RESERVE_RAD of the largest thrust), then the vertical
    part, then the horizontal part what is left (within the tilt bound)."""
    f_max = limits.f_max_mps2
    h = np.asarray(f_des[:2], dtype=float)
    h_norm = float(np.hypot(h[0], h[1]))
    h_reserved = min(h_norm, f_max * math.sin(HORIZONTAL_RESERVE_RAD))
    up_max = math.sqrt(max(f_max**2 - h_reserved**2, 0.0))
    up = float(np.clip(-f_des[2], min(limits.f_min_mps2, up_max), up_max))
    h_max = min(math.sqrt(max(f_max**2 - up**2, 0.0)), up * math.tan(limits.max_tilt_rad))
    if h_norm > h_max:
        h = h * (h_max / h_norm)
    return np.array([h[0], h[1], -up])


def shaped_trajectory(x0_ned, reference_ned, dt_s: float, limits: GovernorLimits,
                      omega_radps: float = GOVERNOR_OMEGA_RADPS,
                      closing_speed_mps: float = CLOSING_SPEED_MPS) -> tuple[np.ndarray, np.ndarray, bool]:
    """(positions (N+1, 3), world velocities (N+1, 3), whether a limit was touched): the point mass
    from x0 tracking the reference's positions within the limits."""
    ref = np.asarray(reference_ned, dtype=float)
    v_ref = velocity_world_from_state_ned(ref)
    a_ref = np.zeros_like(v_ref)
    a_ref[:-1] = np.diff(v_ref, axis=0) / dt_s
    a_ref[-1] = a_ref[-2]
    kp, kd = omega_radps**2, 2.0 * omega_radps
    g = np.array([0.0, 0.0, limits.gravity_mps2])
    p = np.asarray(x0_ned, dtype=float)[POS].copy()
    v = velocity_world_from_state_ned(np.asarray(x0_ned, dtype=float))
    positions, velocities = [p.copy()], [v.copy()]
    touched = False
    for k in range(len(ref) - 1):
        closing = (kp / kd) * (ref[k, POS] - p)
        speed = float(np.linalg.norm(closing))
        if speed > closing_speed_mps:
            closing *= closing_speed_mps / speed
        a_des = a_ref[k] + kd * (v_ref[k] + closing - v)
        f_des = a_des - g + limits.drag_per_s * v
        f = limit_thrust(f_des, limits)
        touched |= bool(np.any(np.abs(f - f_des) > 1e-9))
        v = v + (f + g - limits.drag_per_s * v) * dt_s
        p = p + v * dt_s
        positions.append(p.copy())
        velocities.append(v.copy())
    return np.array(positions), np.array(velocities), touched


class ReferenceGovernor:
    """Per control step: the reference the MPC is given (shaped() or the target's own)."""

    def __init__(self, params, config):
        self.limits = GovernorLimits.from_params(params, config.max_tilt_rad)
        self.dt_s = config.dt_s
        self.reset()

    def reset(self) -> None:
        self.engaged = False
        self.shaped_steps = 0  # control steps shaped so far (the run's total)
        self.engaged_since_ns: int | None = None
        self.shaped_s = 0.0  # time engaged in a row
        self.engagements = 0

    def shaped(self, x0_ned, reference_ned, t_ns: int) -> np.ndarray:
        """The reference for the step at t_ns: the target's own, or (engaged) its shaped path."""
        x0 = np.asarray(x0_ned, dtype=float)
        ref = np.asarray(reference_ned, dtype=float)
        error_m = float(np.linalg.norm(ref[0, POS] - x0[POS]))
        if not self.engaged and error_m <= ENGAGE_ERROR_M:
            return ref
        positions, velocities, touched = shaped_trajectory(x0, ref, self.dt_s, self.limits)
        if self.engaged and error_m < RELEASE_ERROR_M and not touched:
            self.engaged, self.shaped_s, self.engaged_since_ns = False, 0.0, None
            return ref
        if not self.engaged:
            self.engaged, self.engaged_since_ns = True, int(t_ns)
            self.engagements += 1
        self.shaped_steps += 1
        self.shaped_s = 1e-9 * (int(t_ns) - self.engaged_since_ns)
        out = ref.copy()
        out[:, POS] = positions
        # Body velocities consistent with the shaped path (in the reference's attitude): a cost
        # with velocity weights sees the same path.
        rot = euler_to_rotation(ref[:, EULER][:, 0], ref[:, EULER][:, 1], ref[:, EULER][:, 2])
        out[:, VEL_BODY] = np.einsum("kji,kj->ki", rot, velocities)
        return out

    def status(self) -> dict:
        return {
            "reference_shaped": bool(self.engaged),
            "shaped_steps": int(self.shaped_steps),
            "shaped_s": float(self.shaped_s),
            "engagements": int(self.engagements),
        }
