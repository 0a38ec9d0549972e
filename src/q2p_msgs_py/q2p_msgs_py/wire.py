"""What a topic does to the numbers it carries, without ROS: the numeric half of convert.py.

A state crosses a topic as 13 float64 values (ENU position, ENU<-FLU quaternion w x y z, body FLU
linear velocity, body FLU rates) and an offset within a horizon as a Duration (integer seconds
and nanoseconds). convert.py builds and reads the messages with these functions; the in-process
loop (q2p_bringup.mimicry_loop) applies the same ones, so that a number it hands from one core to
the next is the number the receiving node would have read off the wire.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from . import frames, native
from .validation import MessageRejected

NS_PER_S = 1_000_000_000


# --- time ------------------------------------------------------------------------------------
def s_to_ns(t_s: float) -> int:
    return int(round(float(t_s) * NS_PER_S))


def seconds_from_sec_nanosec(sec: int, nanosec: int) -> float:
    """A Duration's value as the receiver reads it (convert.duration_to_s)."""
    return int(sec) + int(nanosec) * 1e-9


def offsets_on_wire(times_s) -> np.ndarray:
    """Offsets (s) as a receiver reads them back after they were sent as Durations (ns rounding)."""
    out = []
    for t in np.asarray(times_s, dtype=float).ravel():
        t_ns = s_to_ns(t)
        out.append(seconds_from_sec_nanosec(t_ns // NS_PER_S, t_ns % NS_PER_S))
    return np.array(out)


# --- states ----------------------------------------------------------------------------------
# Both directions are vectorised over N states: a 21-point reference is converted with one set of
# numpy calls, not 21 (this runs at 50 Hz).
# Position, body velocity and body rates between a 12-state NED/FRD and the wire's ENU/FLU values:
# frames.ned_to_enu_position and frames.frd_to_flu_vector as one gather and one sign flip (each map
# is its own inverse, so the same gather serves both ways; tests check it against those functions).
_STATE_LINEAR = np.r_[1, 0, 2, 3, 4, 5, 9, 10, 11]  # state columns, in wire order
_WIRE_LINEAR = np.r_[0:3, 7:13]  # the wire's position, linear and angular columns
_LINEAR_SIGNS = np.array([1.0, 1.0, -1.0, 1.0, -1.0, -1.0, 1.0, -1.0, -1.0])


def wire_from_states(x_ned: np.ndarray) -> np.ndarray:
    """(N, 12) NED/FRD states -> (N, 13) wire values."""
    x_ned = np.atleast_2d(np.asarray(x_ned, dtype=float))
    if x_ned.shape[-1] != frames.STATE_SIZE:
        raise ValueError(f"state must have {frames.STATE_SIZE} entries, got shape {x_ned.shape}")
    if _C is not None and x_ned.ndim == 2 and x_ned.shape[0] > _SCALAR_ROWS_MAX_C:
        return _c_wire_from_states(x_ned)
    if x_ned.shape[0] <= _SCALAR_ROWS_MAX:
        return np.array([_wire_from_one_state(row) for row in x_ned.tolist()]).reshape(-1, 13)
    wire = np.empty((x_ned.shape[0], 13))
    wire[:, _WIRE_LINEAR] = x_ned[:, _STATE_LINEAR] * _LINEAR_SIGNS
    wire[:, 3:7] = frames.quat_ned_frd_to_enu_flu(
        frames.euler_to_quat_wxyz(x_ned[:, frames.ROLL], x_ned[:, frames.PITCH], x_ned[:, frames.YAW])
    )
    return wire


_WIRE_FIELDS = ((0, "position"), (3, "orientation"), (7, "linear"), (10, "angular"))


# --- a few states, one at a time (an odometry: ~2-4 per tick on every side of the loop) -----
# The functions above in scalar arithmetic, each operation in the same order, so the same bits
# (tests/test_msgs_frames.py compares them over random states): numpy's per-call cost on
# 1-element arrays made an odometry's conversion ~40 us each way, this ~5-9 us per state, so up
# to _SCALAR_ROWS_MAX states (a 21-state reference is cheaper vectorised). With the C helper
# below built, only one state goes this way. The transcendental functions stay numpy's (its
# arctan2 and arcsin are not libm's to the last bit).
_SCALAR_ROWS_MAX = 6
_SQRT_HALF = math.sqrt(0.5)  # frames' np.sqrt(0.5): both correctly rounded
_np_sin, _np_cos, _np_arctan2, _np_arcsin = np.sin, np.cos, np.arctan2, np.arcsin


def _wire_from_one_state(x: list) -> list:
    n, e, d, u, v, w, roll, pitch, yaw, p, q, r = x
    hr, hp, hy = 0.5 * roll, 0.5 * pitch, 0.5 * yaw
    cr, sr = float(_np_cos(hr)), float(_np_sin(hr))
    cp, sp = float(_np_cos(hp)), float(_np_sin(hp))
    cy, sy = float(_np_cos(hy)), float(_np_sin(hy))
    # frames.euler_to_quat_wxyz, then frames.quat_ned_frd_to_enu_flu
    qw = cr * cp * cy + sr * sp * sy
    qx = sr * cp * cy - cr * sp * sy
    qy = cr * sp * cy + sr * cp * sy
    qz = cr * cp * sy - sr * sp * cy
    ow, ox, oy, oz = -(qw + qz) * _SQRT_HALF, -(qx + qy) * _SQRT_HALF, (qy - qx) * _SQRT_HALF, (qz - qw) * _SQRT_HALF
    if ow < 0.0:
        ow, ox, oy, oz = -ow, -ox, -oy, -oz
    return [e * 1.0, n * 1.0, d * -1.0, ow, ox, oy, oz, u * 1.0, v * -1.0, w * -1.0, p * 1.0, q * -1.0, r * -1.0]


def _state_from_one_wire(values: list) -> list | None:
    """None when the wire values are not finite or the quaternion's norm is off (the vectorised
    path then raises its MessageRejected, naming the field)."""
    if not all(map(math.isfinite, values)):
        return None
    pe, pn, pu, qw, qx, qy, qz, vx, vy, vz, wx, wy, wz = values
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if norm <= 0.5 or norm >= 1.5:
        return None
    qw, qx, qy, qz = qw / norm, qx / norm, qy / norm, qz / norm
    # frames.quat_enu_flu_to_ned_frd, then frames.quat_to_euler (which normalises again)
    w, x, y, z = -(qw + qz) * _SQRT_HALF, -(qx + qy) * _SQRT_HALF, (qy - qx) * _SQRT_HALF, (qz - qw) * _SQRT_HALF
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    roll = float(_np_arctan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))
    pitch = float(_np_arcsin(min(max(-(2 * (x * z - w * y)), -1.0), 1.0)))
    yaw = float(_np_arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z)))
    return [pn * 1.0, pe * 1.0, pu * -1.0, vx * 1.0, vy * -1.0, vz * -1.0, roll, pitch, yaw, wx * 1.0, wy * -1.0, wz * -1.0]


def states_from_wire(wire: np.ndarray, field_of=lambda i, part: f"[{i}].{part}") -> np.ndarray:
    """(N, 13) wire values -> (N, 12) NED/FRD states; `field_of(i, part)` names a field for errors."""
    if _C is not None and wire.ndim == 2 and wire.shape[0] > _SCALAR_ROWS_MAX_C:
        x = _c_states_from_wire(wire)
        if x is not None:
            return x
    elif 0 < wire.shape[0] <= _SCALAR_ROWS_MAX:
        rows = [_state_from_one_wire(row) for row in wire.tolist()]
        if None not in rows:
            return np.array(rows)
    bad = ~np.isfinite(wire)
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        start, part = max((s, p) for s, p in _WIRE_FIELDS if s <= j)
        raise MessageRejected("non_finite", f"{field_of(i, part)}[{j - start}]", f"value {wire[i, j]!r}")
    norm = np.linalg.norm(wire[:, 3:7], axis=1)
    off = (norm <= 0.5) | (norm >= 1.5)
    if off.any():
        i = int(np.argmax(off))
        raise MessageRejected(
            "out_of_range", field_of(i, "orientation"), f"quaternion norm {norm[i]:.3g} is not ~1"
        )
    roll, pitch, yaw = frames.quat_to_euler(frames.quat_enu_flu_to_ned_frd(wire[:, 3:7] / norm[:, None]))
    x = np.empty((wire.shape[0], frames.STATE_SIZE))
    x[:, _STATE_LINEAR] = wire[:, _WIRE_LINEAR] * _LINEAR_SIGNS
    x[:, frames.ROLL], x[:, frames.PITCH], x[:, frames.YAW] = roll, pitch, yaw
    return x


# --- many states through the C helper (csrc/q2p_wire.c, built by native.py) ----------------
# The scalar functions' arithmetic in C, state by state, the same bits (tests/test_msgs_frames.py
# compares all three paths over random states); numpy's cos, sin, arctan2 and arcsin once each on
# whole arrays. A 21-state reference's round trip: ~18 us instead of ~75 (numpy's per-call cost).
# Without a compiler (or Q2P_NATIVE=0) the paths above.
_SCALAR_ROWS_MAX_C = 1  # one state: the scalar path is as fast
_C = native.load(native.CSRC / "q2p_wire.c")
if _C is not None:
    _C.q2p_wire_from_states.argtypes = [ctypes.c_int] + [ctypes.c_void_p] * 4
    _C.q2p_wire_from_states.restype = None
    _C.q2p_states_from_wire.argtypes = [ctypes.c_int] + [ctypes.c_void_p] * 3
    _C.q2p_states_from_wire.restype = ctypes.c_int


def _c_wire_from_states(x_ned: np.ndarray) -> np.ndarray:
    x = np.ascontiguousarray(x_ned)
    half = 0.5 * x[:, frames.EULER]
    cos, sin = np.cos(half), np.sin(half)
    wire = np.empty((x.shape[0], 13))
    _C.q2p_wire_from_states(x.shape[0], x.ctypes.data, cos.ctypes.data, sin.ctypes.data, wire.ctypes.data)
    return wire


def _c_states_from_wire(wire: np.ndarray) -> np.ndarray | None:
    """None where a state is not finite or its quaternion is off (the numpy path names it)."""
    if wire.shape[1] != 13:
        return None
    values = np.ascontiguousarray(wire, dtype=float)
    n = values.shape[0]
    x = np.empty((n, frames.STATE_SIZE))
    args = np.empty((5, n))
    if _C.q2p_states_from_wire(n, values.ctypes.data, x.ctypes.data, args.ctypes.data) >= 0:
        return None
    roll_yaw = np.arctan2(args[0:2], args[2:4])
    x[:, frames.ROLL], x[:, frames.YAW] = roll_yaw
    x[:, frames.PITCH] = np.arcsin(args[4])
    return x


def states_on_wire(x_ned: np.ndarray) -> np.ndarray:
    """States as a receiver reads them back: (N, 12) -> (N, 12), or (12,) -> (12,). The quaternion
    round trip moves the Euler angles by round-off (and wraps them)."""
    x = np.asarray(x_ned, dtype=float)
    out = states_from_wire(wire_from_states(x))
    return out if x.ndim == 2 else out[0]
