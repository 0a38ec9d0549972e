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
import threading
from typing import NoReturn

import numpy as np

import q2p_native as native

from . import frames, native_helpers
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
# In C (csrc/q2p_wire.c, built at setup), its only implementation: a 21-state reference or a
# single odometry is one foreign call, with no per-element numpy work (this runs at 50 Hz on every
# side of every topic). Its conventions are frames.py's.
_C = native.load(native_helpers.WIRE)
_C.q2p_wire_from_states.argtypes = [ctypes.c_int, native.F64_POINTER, native.F64_POINTER]
_C.q2p_wire_from_states.restype = None
_C.q2p_states_from_wire.argtypes = [ctypes.c_int, native.F64_POINTER, native.F64_POINTER]
_C.q2p_states_from_wire.restype = ctypes.c_int
WIRE_SIZE = 13


class _OneState(threading.local):
    """Buffers for one state, bound once (an odometry, most calls): a fresh array's pointer costs
    more than the conversion. One set per thread, since nodes convert on their executors' threads."""

    def __init__(self):
        self.x = np.empty((1, frames.STATE_SIZE))
        self.wire = np.empty((1, WIRE_SIZE))
        self.back = np.empty((1, frames.STATE_SIZE))
        self.x_ptr, self.wire_ptr, self.back_ptr = (native.pointer(a) for a in (self.x, self.wire, self.back))


_ONE = _OneState()


def wire_from_states(x_ned: np.ndarray) -> np.ndarray:
    """(N, 12) NED/FRD states (or one (12,)) -> (N, 13) wire values."""
    x = np.asarray(x_ned, dtype=float)
    if x.shape in ((frames.STATE_SIZE,), (1, frames.STATE_SIZE)):
        one = _ONE
        one.x[...] = x
        _C.q2p_wire_from_states(1, one.x_ptr, one.wire_ptr)
        return one.wire.copy()
    x = np.ascontiguousarray(np.atleast_2d(x))
    if x.ndim != 2 or x.shape[-1] != frames.STATE_SIZE:
        raise ValueError(f"state must have {frames.STATE_SIZE} entries, got shape {np.shape(x_ned)}")
    wire = np.empty((x.shape[0], WIRE_SIZE))
    _C.q2p_wire_from_states(x.shape[0], native.argument(x), native.argument(wire))
    return wire


_WIRE_FIELDS = ((0, "position"), (3, "orientation"), (7, "linear"), (10, "angular"))


def states_from_wire(wire: np.ndarray, field_of=lambda i, part: f"[{i}].{part}") -> np.ndarray:
    """(N, 13) wire values -> (N, 12) NED/FRD states; MessageRejected for a value that is not
    finite or a quaternion whose norm is not ~1, `field_of(i, part)` naming its field."""
    values = np.asarray(wire, dtype=float)
    if values.ndim != 2 or values.shape[1] != WIRE_SIZE:
        raise ValueError(f"wire values must be (N, {WIRE_SIZE}), got shape {values.shape}")
    if values.shape[0] == 1:
        one = _ONE
        one.wire[...] = values
        if _C.q2p_states_from_wire(1, one.wire_ptr, one.back_ptr) < 0:
            return one.back.copy()
        _reject(values, 0, field_of)
    values = np.ascontiguousarray(values)
    x = np.empty((values.shape[0], frames.STATE_SIZE))
    i = _C.q2p_states_from_wire(values.shape[0], native.argument(values), native.argument(x))
    if i >= 0:
        _reject(values, i, field_of)
    return x


def _reject(values: np.ndarray, i: int, field_of) -> NoReturn:
    """Raises the MessageRejected of row i, which the C helper found not finite or off-unit."""
    row = values[i]
    bad = np.flatnonzero(~np.isfinite(row))
    if bad.size:
        j = int(bad[0])
        start, part = max((s, p) for s, p in _WIRE_FIELDS if s <= j)
        raise MessageRejected("non_finite", f"{field_of(i, part)}[{j - start}]", f"value {row[j]!r}")
    norm = math.sqrt(float(row[3:7] @ row[3:7]))
    raise MessageRejected("out_of_range", field_of(i, "orientation"), f"quaternion norm {norm:.3g} is not ~1")


def states_on_wire(x_ned: np.ndarray) -> np.ndarray:
    """States as a receiver reads them back: (N, 12) -> (N, 12), or (12,) -> (12,). The quaternion
    round trip moves the Euler angles by round-off (and wraps them)."""
    x = np.asarray(x_ned, dtype=float)
    if x.shape == (frames.STATE_SIZE,):  # one state: through the bound buffers, no array in between
        one = _ONE
        one.x[0] = x
        _C.q2p_wire_from_states(1, one.x_ptr, one.wire_ptr)
        if _C.q2p_states_from_wire(1, one.wire_ptr, one.back_ptr) < 0:
            return one.back[0].copy()
    out = states_from_wire(wire_from_states(x))
    return out if x.ndim == 2 else out[0]
