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
The timing is kept: node k is still the target at t + k dt.

Recapture (MpcConfig.recapture, on by default; off: the plain leash above). On the leash alone
the MPC is always shown a reference LEASH_M ahead moving at the target's speed, and closes a gap
only at the rate a 3 m error produces (about 6 m/s). Past the leash, while the target's own path
leaves thrust to close with (RECAPTURE_TARGET_SHARE: between figures, not in them, where the
leash stays as it was), the horizontal part of the shown reference is instead an intercept the
quad can fly from its state (intercept_offsets): node 0 on the quad (RECAPTURE_LEAD_M) with its
horizontal velocity; then, node by node, the velocity relative to the target turns towards the
speed from which the quad still brakes to rest on the target's predicted path, as far as the
horizontal thrust per mass allows (the target's acceleration, the change and the linear drag
together within RECAPTURE_ACCEL_FRACTION of g tan of the tilt at which the thrust ceiling still
holds altitude: no horizontal demand takes thrust the altitude needs), and the total speed stays
within RECAPTURE_SPEED_FRACTION of the top speed at the MPC's tilt bound
(q2p_vehicle.steady.top_speed_mps). Positions are the trapezoid integral of those velocities (the
two consistent; the body velocities the world ones in the node's attitude), the altitude the
target's under the descent bound (altitude first, as before). Re-planned from the quad's state at
every step, and landing on the target at rest relative to it; at the hand-over to the plain
reference inside LEASH_M the quad is still closing (at about sqrt(2 a LEASH_M)), and the MPC, shown
the target 3 m ahead, plans the rest of that braking itself.

Measured (sim profile, 50 m behind a 20 m/s line at its speed, q2p_bench.recapture): a lead of
1.5 m instead of 0 overshot the target by 12 m (the MPC chases a point it cannot brake from); a
planned 0.3 s reaction before the braking only made it slower; the horizontal thrust at the MPC's
soft tilt bound (46 deg) instead of the thrust ceiling's (56 deg at thrust-to-weight 2) was slower
than the plain leash out of the 40 m/s velocity reversal (the MPC tilts to 64 deg there); without
RECAPTURE_TARGET_SHARE the intercept also took over inside the aileron pulses, which the leash
holds better (chatter 0.7 -> 2.0 % with the yaw weighted).
Also tried: 0.85 of the thrust, or a braking planned at 0.6-0.8 of it: 2-10 % slower, and as many
rescues. A gap that opens near the target with the quad at its speed (under RECAPTURE_MIN_GAP_M,
within RECAPTURE_MATCHED_SPEED_MPS) stays the plain leash's until it closes: from 10 m behind at
the target's speed the intercept cost an RTI rescue (a tick over its deadline) after the hand-over,
and the leash is as fast there. Left: after a hard recapture the quad may end turned in yaw (the
cost leaves yaw free) with a steady error of 0.1-0.2 m instead of millimetres.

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
from dataclasses import dataclass

import numpy as np
from q2p_vehicle.feasibility import Limits

from q2p_msgs_py import frames

STOP_DISTANCE_M = 10.0
DEPTH_ALLOWANCE_M = 1.0  # the reference may be this far below the quad now (normal tracking: < 0.2 m)
LEASH_M = 3.0  # the horizontal distance to the reference the MPC is shown at most
THRUST_CEILING_FRACTION = 0.9
# Of the top speed at the tilt bound: there the drag takes all the tilt, none is left to turn or brake.
RECAPTURE_SPEED_FRACTION = 0.8
# Of the horizontal thrust per mass at the thrust ceiling's tilt (g tan): a margin for the MPC's own
# error against the shown reference (at 1.0 it tilted past the ceiling's tilt by 5 deg).
RECAPTURE_ACCEL_FRACTION = 0.95
# The target's own path (its acceleration and drag) may take this share of the horizontal thrust:
# the rest closes the gap. In a figure beyond it the quad stays on the plain leash, as before.
RECAPTURE_TARGET_SHARE = 0.5
# How far ahead of the quad the intercept starts: on the quad itself the shown reference is a path
# it can fly from its state, and the MPC does not chase a lead it cannot brake from.
RECAPTURE_LEAD_M = 0.0
# A gap that opens near the target with the quad at its speed is left to the plain leash until the
# quad is back on it: the leash closes it as fast (10 m: 2.0 s against 1.8 s) without the
# intercept's braking, which cost an RTI rescue there. Decided when the gap passes the leash.
RECAPTURE_MIN_GAP_M = 15.0
RECAPTURE_MATCHED_SPEED_MPS = 3.0  # |quad's horizontal velocity - the target's| under this: matched
_D = frames.DOWN
_YAW = frames.YAW
_H = slice(0, 2)  # north, east


def stopping_speed_mps(params, stop_distance_m: float = STOP_DISTANCE_M) -> float:
    """The descent rate from which the quad (QuadParams) stops within stop_distance_m."""
    a_up = THRUST_CEILING_FRACTION * 4.0 * params.max_thrust_per_motor_n / params.mass_kg - params.gravity_mps2
    return math.sqrt(2.0 * max(a_up, 0.0) * stop_distance_m)


@dataclass(frozen=True)
class RecaptureBounds:
    """What the recapture's intercept may ask of the quad (horizontal, world frame)."""

    speed_max_mps: float  # total horizontal speed of the shown reference
    accel_max_mps2: float  # horizontal thrust per mass: the acceleration plus the drag's share
    drag_per_s: float  # linear drag per mass: what holding a speed costs of accel_max_mps2


def recapture_bounds(params, max_tilt_rad: float) -> RecaptureBounds:
    """The intercept's bounds for a vehicle (QuadParams) and the MPC's tilt bound: a fraction of
    the top speed there, and of the horizontal thrust per mass at the tilt at which the thrust
    ceiling still holds altitude (feasibility.Limits' tilt bound)."""
    from q2p_vehicle.steady import top_speed_mps

    limits = Limits.of_vehicle(params.mass_kg, THRUST_CEILING_FRACTION * params.max_thrust_per_motor_n,
                               params.gravity_mps2)
    return RecaptureBounds(
        speed_max_mps=RECAPTURE_SPEED_FRACTION * top_speed_mps(params, max_tilt_rad),
        accel_max_mps2=RECAPTURE_ACCEL_FRACTION * params.gravity_mps2 * math.tan(limits.tilt_bound_rad),
        drag_per_s=float(params.linear_drag_n_per_mps[0]) / params.mass_kg,
    )


def _largest_step(base, step, bound: float) -> float:
    """The largest s in [0, 1] with |base + s step| <= bound (0 when base alone is past it)."""
    bb, bd, dd = float(base @ base), float(base @ step), float(step @ step)
    if dd == 0.0 or bb + 2.0 * bd + dd <= bound * bound:
        return 1.0
    disc = bd * bd - dd * (bb - bound * bound)
    if bb > bound * bound or disc < 0.0:
        return 0.0
    return min(1.0, max(0.0, (-bd + math.sqrt(disc)) / dd))


def intercept_offsets(e0_ne_m, w0_ne_mps, v_target_ne_mps, dt_s: float, bounds: RecaptureBounds):
    """(offsets (n, 2), relative velocities (n, 2)) of the shown reference from the target's
    n predicted nodes (v_target_ne_mps (n, 2)), starting at e0 and w0: each step turns w towards
    the speed from which the quad still brakes to rest on the target (pointing at it, a step never
    past it) as far as the horizontal thrust (the target's acceleration, this change and the drag
    together) allows, and keeps the total speed within the bound; e is w's trapezoid integral."""
    a = bounds.accel_max_mps2
    v_t = np.asarray(v_target_ne_mps, dtype=float)
    e = np.empty_like(v_t)
    w = np.empty_like(v_t)
    e[0], w[0] = e0_ne_m, w0_ne_mps
    for k in range(len(v_t) - 1):
        r = float(np.hypot(*e[k]))
        # Braking on the bare tilt (the drag only helps it): re-planned from the quad's state at every
        # step, so the MPC's lag in pitching back is caught there.
        speed = min(math.sqrt(2.0 * a * r), r / dt_s)
        w_want = -e[k] / r * speed if r > 0.0 else np.zeros(2)
        accel_target = (v_t[k + 1] - v_t[k]) / dt_s
        thrust_base = accel_target + bounds.drag_per_s * (v_t[k] + w[k])
        dw = w_want - w[k]
        w_next = w[k] + _largest_step(thrust_base, dw / dt_s, a) * dw
        v = v_t[k + 1] + w_next
        v_norm = float(np.hypot(*v))
        if v_norm > bounds.speed_max_mps:
            w_next = v * (bounds.speed_max_mps / v_norm) - v_t[k + 1]
        w[k + 1] = w_next
        e[k + 1] = e[k] + 0.5 * dt_s * (w[k] + w_next)
    return e, w


def _recaptured(x0, ref, offset_ne_m, distance_m: float, dt_s: float, lead_m: float,
                bounds: RecaptureBounds) -> np.ndarray | None:
    """ref with its horizontal positions and velocities the intercept's (the rest kept); None
    when the target's own path takes more than RECAPTURE_TARGET_SHARE of the horizontal thrust."""
    rot = frames.euler_to_rotation(ref[:, frames.ROLL], ref[:, frames.PITCH], ref[:, _YAW])
    v_target = np.einsum("kij,kj->ki", rot, ref[:, frames.VEL_BODY])
    demand = np.diff(v_target[:, _H], axis=0) / dt_s + bounds.drag_per_s * v_target[:-1, _H]
    if float(np.max(np.hypot(demand[:, 0], demand[:, 1]))) > RECAPTURE_TARGET_SHARE * bounds.accel_max_mps2:
        return None
    v_quad = frames.velocity_world_from_state_ned(x0)
    # Node 0 lead_m from the quad towards the target: the offset from the target is what is left.
    e0 = -offset_ne_m * (1.0 - lead_m / distance_m)
    e, w = intercept_offsets(e0, v_quad[_H] - v_target[0, _H], v_target[:, _H], dt_s, bounds)
    out = ref.copy()
    out[:, _H] += e
    v_shown = v_target.copy()
    v_shown[:, _H] += w
    out[:, frames.VEL_BODY] = np.einsum("kji,kj->ki", rot, v_shown)  # R^T v: the node's body frame
    return out


def shape_reference(x0_ned, reference_ned, dt_s: float, v_stop_mps: float,
                    leash_m: float = LEASH_M, recapture: RecaptureBounds | None = None) -> tuple[np.ndarray, bool]:
    """(reference, whether it was shaped): shape_reference_detail without the recapture's flag."""
    out, shaped, _ = shape_reference_detail(x0_ned, reference_ned, dt_s, v_stop_mps, leash_m, recapture)
    return out, shaped


def shape_reference_detail(x0_ned, reference_ned, dt_s: float, v_stop_mps: float, leash_m: float = LEASH_M,
                           recapture: RecaptureBounds | None = None) -> tuple[np.ndarray, bool, bool]:
    """(reference, whether it was shaped, whether by the recapture): no node deeper below the quad than
    DEPTH_ALLOWANCE_M + v_stop t_k; past leash_m, the whole horizon moved horizontally towards the
    quad so that its first node is leash_m away (its shape, hence its velocities, kept), or with
    `recapture` the intercept from there onto the target's path (module docstring)."""
    ref = np.asarray(reference_ned, dtype=float)
    x0 = np.asarray(x0_ned, dtype=float)
    floor = float(x0[_D]) + DEPTH_ALLOWANCE_M + v_stop_mps * dt_s * np.arange(len(ref))
    deeper = ref[:, _D] > floor
    offset = ref[0, :2] - x0[:2]
    distance = float(np.hypot(offset[0], offset[1]))
    far = distance > leash_m
    if not (far or np.any(deeper)):
        return ref, False, False
    out = ref.copy()
    recaptured = None
    if far and recapture is not None:
        recaptured = _recaptured(x0, ref, offset, distance, dt_s, min(RECAPTURE_LEAD_M, leash_m), recapture)
    if recaptured is not None:
        out = recaptured
    elif far:
        out[:, :2] -= offset * (1.0 - leash_m / distance)
    out[deeper, _D] = floor[deeper]
    return out, True, recaptured is not None


# Heading (when the MPC weighs yaw): the aircraft's yaw is followed while its attitude is one a
# quad's heading can sensibly copy; towards a knife-edge bank or a steep dive it fades out (Euler
# yaw swings there, and a quad that chases it spends the differential thrust its altitude needs).
HEADING_FADE_ROLL_RAD = (math.radians(35.0), math.radians(60.0))  # full weight below, none above
HEADING_FADE_PITCH_RAD = (math.radians(30.0), math.radians(50.0))
HEADING_ERROR_MAX_RAD = math.radians(20.0)
QUAD_FADE_TILT_RAD = (math.radians(35.0), math.radians(55.0))
_ROLL, _PITCH = frames.ROLL, frames.PITCH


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
        # None: the plain leash (recapture off, or no position bounds at all).
        self.recapture = (recapture_bounds(params, config.max_tilt_rad)
                          if self.bound_position and bool(config.recapture) else None)
        self.fades_heading = float(config.state_weights[_YAW]) > 0.0
        self.reset()

    def reset(self) -> None:
        self.engaged = False
        self.shaped_steps = 0  # control steps whose reference was bounded (the run's total)
        self.recapturing = False
        self._gap_decision: bool | None = None  # recapture (True) or the plain leash, for the gap now open
        self.recapture_steps = 0  # of those, the steps shown the recapture's intercept
        self.heading_faded = False
        self.heading_faded_steps = 0

    def _recapture_for(self, x0_ned, reference_ned) -> RecaptureBounds | None:
        """The recapture's bounds for this step, or None for the plain leash: decided when the gap
        passes the leash (RECAPTURE_MIN_GAP_M, RECAPTURE_MATCHED_SPEED_MPS), kept until it is back inside."""
        if self.recapture is None:
            return None
        x0, ref = np.asarray(x0_ned, dtype=float), np.asarray(reference_ned, dtype=float)
        distance_m = float(np.hypot(*(ref[0, _H] - x0[_H])))
        if distance_m <= LEASH_M:
            self._gap_decision = None
            return None
        if self._gap_decision is None:
            v_quad = frames.velocity_world_from_state_ned(x0)[_H]
            v_target = frames.velocity_world_from_state_ned(ref[0])[_H]
            matched = float(np.hypot(*(v_quad - v_target))) < RECAPTURE_MATCHED_SPEED_MPS
            self._gap_decision = distance_m >= RECAPTURE_MIN_GAP_M or not matched
        return self.recapture if self._gap_decision else None

    def shaped(self, x0_ned, reference_ned, t_ns: int) -> np.ndarray:
        out = reference_ned
        if self.bound_position:
            out, self.engaged, self.recapturing = shape_reference_detail(
                x0_ned, out, self.dt_s, self.v_stop_mps, recapture=self._recapture_for(x0_ned, out))
            self.shaped_steps += int(self.engaged)
            self.recapture_steps += int(self.recapturing)
        if self.fades_heading:
            out, self.heading_faded = fade_heading(x0_ned, out)
            self.heading_faded_steps += int(self.heading_faded)
        return out

    def status(self) -> dict:
        out = {"reference_shaped": bool(self.engaged), "shaped_steps": int(self.shaped_steps)}
        if self.fades_heading:
            out.update(heading_faded=bool(self.heading_faded), heading_faded_steps=int(self.heading_faded_steps))
        return out
