"""What a topic does to the numbers it carries, without ROS: the numeric half of convert.py.

A state crosses a topic as 13 float64 values (ENU position, ENU<-FLU quaternion w x y z, body FLU
linear velocity, body FLU rates) and an offset within a horizon as a Duration (integer seconds
and nanoseconds). convert.py builds and reads the messages with these functions; the in-process
loop (q2p_bringup.mimicry_loop) applies the same ones, so that a number it hands from one core to
the next is the number the receiving node would have read off the wire.
"""

from __future__ import annotations

import numpy as np

from . import frames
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
    wire = np.empty((x_ned.shape[0], 13))
    wire[:, _WIRE_LINEAR] = x_ned[:, _STATE_LINEAR] * _LINEAR_SIGNS
    wire[:, 3:7] = frames.quat_ned_frd_to_enu_flu(
        frames.euler_to_quat_wxyz(x_ned[:, frames.ROLL], x_ned[:, frames.PITCH], x_ned[:, frames.YAW])
    )
    return wire


_WIRE_FIELDS = ((0, "position"), (3, "orientation"), (7, "linear"), (10, "angular"))


def states_from_wire(wire: np.ndarray, field_of=lambda i, part: f"[{i}].{part}") -> np.ndarray:
    """(N, 13) wire values -> (N, 12) NED/FRD states; `field_of(i, part)` names a field for errors."""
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


def states_on_wire(x_ned: np.ndarray) -> np.ndarray:
    """States as a receiver reads them back: (N, 12) -> (N, 12), or (12,) -> (12,). The quaternion
    round trip moves the Euler angles by round-off (and wraps them)."""
    x = np.asarray(x_ned, dtype=float)
    out = states_from_wire(wire_from_states(x))
    return out if x.ndim == 2 else out[0]
