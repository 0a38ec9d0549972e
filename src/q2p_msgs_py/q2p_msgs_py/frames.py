"""Frames: NED/FRD (JSBSim, MAVLink, PX4, the dynamics cores) <-> ENU/FLU (ROS topics, REP-103/105).

No ROS import. Every function takes arrays of shape (..., n) so it converts a single state or a
whole trajectory alike. This is the one home of the project's rotation conventions: quaternions
(w, x, y, z), scalar first; ZYX Euler angles; R taking body to world coordinates. The closed forms
are numpy (the per-message and per-MPC-step paths: a scipy Rotation object per call costs 2-5x
more for one attitude) and are checked against scipy.spatial.transform.Rotation in
tests/test_msgs_frames.py; what scipy has and these do not (slerp, rotation vectors) is reached
through `scipy_rotation` and `rotation_vector`, so no caller writes scipy's scalar-last order.
The wire's state conversions (wire.py) follow these conventions in C (csrc/q2p_wire.c), checked
against these functions in tests/test_msgs_frames.py.

The numeric 12-state of every core is the paper's, in NED/FRD:
    x = [north_m, east_m, down_m, u_mps, v_mps, w_mps, roll_rad, pitch_rad, yaw_rad, p, q, r]
with (u, v, w) and (p, q, r) in the body FRD frame and Euler angles ZYX (yaw, pitch, roll) from
NED to FRD. Its ENU/FLU image, as carried on topics, is
    [east_m, north_m, up_m, u_f, v_l, w_u, roll_flu, pitch_flu, yaw_enu, p_f, q_l, r_u].
"""

from __future__ import annotations

import numpy as np

STATE_SIZE = 12
# Slices into the 12-state, named once.
POS = slice(0, 3)
VEL_BODY = slice(3, 6)
EULER = slice(6, 9)
RATES_BODY = slice(9, 12)
# Its scalar entries, named once.
NORTH, EAST, DOWN = range(POS.start, POS.stop)
VEL_U, VEL_V, VEL_W = range(VEL_BODY.start, VEL_BODY.stop)
ROLL, PITCH, YAW = range(EULER.start, EULER.stop)
RATE_P, RATE_Q, RATE_R = range(RATES_BODY.start, RATES_BODY.stop)

# The gravity every core assumes, along +down in NED (a vehicle may carry its own gravity_mps2).
G_MPS2 = 9.81

_SQRT_HALF = np.sqrt(0.5)
# Rotation taking NED coordinates to ENU coordinates (swap x/y, negate z): a pi turn about (1,1,0)/sqrt2.
Q_ENU_FROM_NED_WXYZ = np.array([0.0, _SQRT_HALF, _SQRT_HALF, 0.0])
# Rotation taking FLU body coordinates to FRD (a pi turn about body x).
Q_FRD_FROM_FLU_WXYZ = np.array([0.0, 1.0, 0.0, 0.0])


def wrap_angle_rad(angle):
    """Wraps to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


# --- positions and vectors --------------------------------------------------------------------
def ned_to_enu_position(p_ned):
    """(north, east, down) -> (east, north, up). The map is its own inverse."""
    p = np.asarray(p_ned, dtype=float)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


enu_to_ned_position = ned_to_enu_position
# A world vector (velocity, wind, force) maps like a position: swap x/y, negate z.
ned_to_enu_vector = ned_to_enu_position
enu_to_ned_vector = ned_to_enu_position


def frd_to_flu_vector(v_frd):
    """A body vector (velocity, rate, force) from FRD to FLU: (x, -y, -z). Its own inverse."""
    v = np.asarray(v_frd, dtype=float)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


flu_to_frd_vector = frd_to_flu_vector


# --- rotations -------------------------------------------------------------------------------
def euler_to_rotation(roll, pitch, yaw):
    """R (..., 3, 3) taking body coordinates to world coordinates, ZYX Euler angles."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    rot = np.empty(np.broadcast(cr, cp, cy).shape + (3, 3))
    rot[..., 0, 0] = cp * cy
    rot[..., 0, 1] = sr * sp * cy - cr * sy
    rot[..., 0, 2] = cr * sp * cy + sr * sy
    rot[..., 1, 0] = cp * sy
    rot[..., 1, 1] = sr * sp * sy + cr * cy
    rot[..., 1, 2] = cr * sp * sy - sr * cy
    rot[..., 2, 0] = -sp
    rot[..., 2, 1] = sr * cp
    rot[..., 2, 2] = cr * cp
    return rot


def rotation_to_euler(rot):
    """ZYX Euler angles (roll, pitch, yaw) of R (..., 3, 3); pitch is clipped into [-pi/2, pi/2]."""
    rot = np.asarray(rot, dtype=float)
    roll = np.arctan2(rot[..., 2, 1], rot[..., 2, 2])
    pitch = np.arcsin(np.clip(-rot[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(rot[..., 1, 0], rot[..., 0, 0])
    return roll, pitch, yaw


def euler_to_quat_wxyz(roll, pitch, yaw):
    """Unit quaternion (w, x, y, z) of ZYX Euler angles."""
    cr, sr = np.cos(0.5 * np.asarray(roll)), np.sin(0.5 * np.asarray(roll))
    cp, sp = np.cos(0.5 * np.asarray(pitch)), np.sin(0.5 * np.asarray(pitch))
    cy, sy = np.cos(0.5 * np.asarray(yaw)), np.sin(0.5 * np.asarray(yaw))
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quat_to_rotation(q_wxyz):
    q = np.asarray(q_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rot = np.empty(q.shape[:-1] + (3, 3))
    rot[..., 0, 0] = 1 - 2 * (y * y + z * z)
    rot[..., 0, 1] = 2 * (x * y - w * z)
    rot[..., 0, 2] = 2 * (x * z + w * y)
    rot[..., 1, 0] = 2 * (x * y + w * z)
    rot[..., 1, 1] = 1 - 2 * (x * x + z * z)
    rot[..., 1, 2] = 2 * (y * z - w * x)
    rot[..., 2, 0] = 2 * (x * z - w * y)
    rot[..., 2, 1] = 2 * (y * z + w * x)
    rot[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return rot


_VEE_ROWS, _VEE_COLS = np.array([2, 0, 1]), np.array([1, 2, 0])


def attitude_error(rot, rot_desired):
    """The geometric attitude error vee(R_d^T R - R^T R_d) / 2 (body frame, (..., 3)) of R against
    R_d, both body -> world: sin(angle) * axis of R_d^T R; -K times it is a rate that turns R to R_d."""
    rot = np.asarray(rot, dtype=float)
    rot_desired = np.asarray(rot_desired, dtype=float)
    e = 0.5 * (np.swapaxes(rot_desired, -1, -2) @ rot - np.swapaxes(rot, -1, -2) @ rot_desired)
    return e[..., _VEE_ROWS, _VEE_COLS]  # (e32, e13, e21): one indexing op, cheap per rate-loop step


def scipy_rotation(q_wxyz=None, rot=None):
    """scipy.spatial.transform.Rotation of quaternions (w, x, y, z) or of matrices R (..., 3, 3):
    for what scipy adds (Slerp, composition), in this module's conventions."""
    from scipy.spatial.transform import Rotation  # here: its import costs nodes that never use it

    if (q_wxyz is None) == (rot is None):
        raise ValueError("give q_wxyz or rot")
    if q_wxyz is not None:
        return Rotation.from_quat(np.asarray(q_wxyz, dtype=float), scalar_first=True)
    return Rotation.from_matrix(np.asarray(rot, dtype=float))


def rotation_vector(rot):
    """Rotation vector (..., 3) [rad] of R (..., 3, 3): axis * angle, angle in [0, pi]."""
    return scipy_rotation(rot=rot).as_rotvec()


def quat_to_euler(q_wxyz):
    """ZYX Euler angles (roll, pitch, yaw) of a quaternion: rotation_to_euler(quat_to_rotation(q))
    to the last bit, from the five entries of R it reads (per odometry and reference state on
    every receiving side: the whole matrix cost twice as much)."""
    q = np.asarray(q_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(-(2 * (x * z - w * y)), -1.0, 1.0))
    yaw = np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_multiply(a_wxyz, b_wxyz):
    a = np.asarray(a_wxyz, dtype=float)
    b = np.asarray(b_wxyz, dtype=float)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q_wxyz):
    q = np.asarray(q_wxyz, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


# Below this angle [rad] the rotation-vector maps use their series (sin(a/2)/a loses digits).
_SMALL_ANGLE_RAD = 1e-3


def quat_from_rotvec(rotvec):
    """Unit quaternion (..., 4) (w, x, y, z) of rotation vectors (..., 3) [rad]."""
    v = np.asarray(rotvec, dtype=float)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    small = angle < _SMALL_ANGLE_RAD
    scale = np.where(small, 0.5 - angle**2 / 48.0 + angle**4 / 3840.0, np.sin(0.5 * angle) / np.where(small, 1.0, angle))
    return np.concatenate([np.cos(0.5 * angle), scale * v], axis=-1)


def quat_to_rotvec(q_wxyz):
    """Rotation vectors (..., 3) [rad], angle in [0, pi], of quaternions (..., 4) (w, x, y, z)."""
    q = np.asarray(q_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0.0, -q, q)  # q and -q are one rotation: the shorter way round
    sin_half = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(sin_half, q[..., :1])
    small = angle < _SMALL_ANGLE_RAD
    scale = np.where(small, 2.0 + angle**2 / 12.0 + 7.0 * angle**4 / 2880.0, angle / np.where(small, 1.0, sin_half))
    return scale * q[..., 1:]


class QuatSlerp:
    """Spherical linear interpolation of attitudes (scipy's Slerp, as quaternion arithmetic in
    NumPy: one evaluation costs a few NumPy calls, not the ~0.1 ms each scipy Rotation call
    takes whatever its size; a flight log's reference is evaluated per tick). Times outside
    [times_s[0], times_s[-1]] extrapolate the end interval's rotation, as scipy's would not:
    callers clip."""

    def __init__(self, times_s, q_wxyz):
        self.times_s = np.asarray(times_s, dtype=float)
        q = np.asarray(q_wxyz, dtype=float)
        if self.times_s.ndim != 1 or len(self.times_s) < 2 or q.shape != (len(self.times_s), 4):
            raise ValueError(f"need >= 2 times and one quaternion each, got {self.times_s.shape} and {q.shape}")
        if np.any(np.diff(self.times_s) <= 0.0):
            raise ValueError("times must increase strictly")
        self._q = q / np.linalg.norm(q, axis=1, keepdims=True)
        self._rotvecs = quat_to_rotvec(quat_multiply(quat_conjugate(self._q[:-1]), self._q[1:]))
        self._dt_s = np.diff(self.times_s)

    def __call__(self, t_s) -> np.ndarray:
        """Quaternions (m, 4) at times t_s (m,)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        idx = np.clip(np.searchsorted(self.times_s, t, side="right") - 1, 0, len(self.times_s) - 2)
        alpha = (t - self.times_s[idx]) / self._dt_s[idx]
        return quat_multiply(self._q[idx], quat_from_rotvec(self._rotvecs[idx] * alpha[:, None]))


def quat_ned_frd_to_enu_flu(q_ned_frd_wxyz):
    """Attitude quaternion (body FRD -> world NED) to (body FLU -> world ENU): q_en * q * q_fl."""
    # The two products with the fixed quaternions, written out (per odometry and per reference on
    # both sides of every topic: quat_multiply's general form costs ~4x): with s = sqrt(1/2),
    # q_en * q * q_fl = s (-(w + z), -(x + y), y - x, z - w); tests check it against the products.
    q = np.asarray(q_ned_frd_wxyz, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(np.broadcast_shapes(q.shape, (4,)))
    out[..., 0], out[..., 1], out[..., 2], out[..., 3] = -(w + z), -(x + y), y - x, z - w
    out *= _SQRT_HALF
    # Keep w >= 0 so equal attitudes give equal quaternions.
    return np.where(out[..., :1] < 0.0, -out, out)


def quat_enu_flu_to_ned_frd(q_enu_flu_wxyz):
    # Both fixed rotations are pi turns, so each is its own inverse and the same formula applies.
    return quat_ned_frd_to_enu_flu(q_enu_flu_wxyz)


def euler_ned_frd_to_enu_flu(roll, pitch, yaw):
    """ZYX Euler angles NED/FRD -> ENU/FLU: (roll, -pitch, pi/2 - yaw), yaw wrapped."""
    return np.asarray(roll, dtype=float), -np.asarray(pitch, dtype=float), wrap_angle_rad(
        0.5 * np.pi - np.asarray(yaw, dtype=float)
    )


def euler_enu_flu_to_ned_frd(roll, pitch, yaw):
    # The same map: roll -> roll, pitch -> -pitch, yaw -> pi/2 - yaw is an involution.
    return euler_ned_frd_to_enu_flu(roll, pitch, yaw)


# --- whole states ----------------------------------------------------------------------------
def state_ned_to_enu(x_ned):
    """12-state NED/FRD -> its ENU/FLU image (see the module doc)."""
    x = np.asarray(x_ned, dtype=float)
    if x.shape[-1] != STATE_SIZE:
        raise ValueError(f"state must have {STATE_SIZE} entries, got shape {x.shape}")
    out = np.empty_like(x)
    out[..., POS] = ned_to_enu_position(x[..., POS])
    out[..., VEL_BODY] = frd_to_flu_vector(x[..., VEL_BODY])
    roll, pitch, yaw = euler_ned_frd_to_enu_flu(x[..., ROLL], x[..., PITCH], x[..., YAW])
    out[..., ROLL], out[..., PITCH], out[..., YAW] = roll, pitch, yaw
    out[..., RATES_BODY] = frd_to_flu_vector(x[..., RATES_BODY])
    return out


def state_enu_to_ned(x_enu):
    """Inverse of state_ned_to_enu (every part of the map is an involution)."""
    return state_ned_to_enu(x_enu)


def velocity_world_from_state_ned(x_ned):
    """World NED velocity (..., 3) of a 12-state: R(euler) @ v_body."""
    x = np.asarray(x_ned, dtype=float)
    rot = euler_to_rotation(x[..., ROLL], x[..., PITCH], x[..., YAW])
    return np.einsum("...ij,...j->...i", rot, x[..., VEL_BODY])


def body_velocity_from_air_data(airspeed_mps: float, alpha_rad: float, beta_rad: float) -> np.ndarray:
    """FRD body velocity [u, v, w] of an airspeed, angle of attack and sideslip (still air):
    the inverse of air_data_from_body_velocity."""
    return np.array([airspeed_mps * np.cos(alpha_rad) * np.cos(beta_rad), airspeed_mps * np.sin(beta_rad),
                     airspeed_mps * np.sin(alpha_rad) * np.cos(beta_rad)])


def air_data_from_body_velocity(v_body_frd) -> tuple[float, float, float]:
    """(airspeed, alpha, beta) of an FRD body velocity in still air."""
    u, v, w = (float(c) for c in v_body_frd)
    speed = float(np.sqrt(u * u + v * v + w * w))
    alpha = float(np.arctan2(w, u))
    beta = float(np.arcsin(np.clip(v / speed, -1.0, 1.0))) if speed > 0.0 else 0.0
    return speed, alpha, beta
