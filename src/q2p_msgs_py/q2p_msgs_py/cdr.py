"""The loop's hottest messages as their serialized bytes, built and read with NumPy.

rclpy builds a message as Python objects and converts them field by field: a 21-point reference
(MultiDOFJointTrajectory) costs ~0.5 ms to build, 0.2 ms to serialize and 0.7 ms to deserialize
on the receiving side, every lock-step tick, on the loop's critical path. These are the same
bytes (XCDR1 little endian, what rmw_fastrtps puts on the wire: `rclpy.serialization` gives the
same, tests/test_msgs_cdr.py), written into a template of the message's shape and read out of it
through NumPy views: a publisher sends them with `publish(bytes)`, a subscriber takes them with
`raw=True`. Any tool on the topic sees the contract's message type, unchanged.

Reading takes a fast path only for the shape q2p's own publishers send (convert.py's: one
transform and one velocity per point, no accelerations; positions only); anything else is handed
to rclpy's deserialization and convert.py, so every check and every MessageRejected is convert.py's.

A shape's layout (where each number sits) comes from walking the CDR rules once per shape: every
primitive aligned to its size (at most 8) from the start of the payload, after the 4-byte
encapsulation header; a string is its uint32 length with the NUL, its bytes, the NUL; a sequence
its uint32 count, then its elements. rclpy's own serialization can be longer than the message (a
buffer sized by an estimate, the rest unspecified): what follows the last field is not read.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

ENCAPSULATION_CDR_LE = b"\x00\x01\x00\x00"
_HEADER = len(ENCAPSULATION_CDR_LE)


class _Writer:
    """A payload being laid out: offsets (from the payload's start) of what it writes."""

    def __init__(self):
        self.buf = bytearray()

    def _align(self, size: int) -> None:
        self.buf += b"\x00" * ((-len(self.buf)) % size)

    def u32(self, value: int = 0) -> int:
        self._align(4)
        offset = len(self.buf)
        self.buf += struct.pack("<I", value)
        return offset

    def i32(self, value: int = 0) -> int:
        self._align(4)
        offset = len(self.buf)
        self.buf += struct.pack("<i", value)
        return offset

    def f64s(self, n: int) -> list[int]:
        out = []
        for _ in range(n):
            self._align(8)
            out.append(len(self.buf))
            self.buf += b"\x00" * 8
        return out

    def string(self, text: str) -> None:
        data = text.encode()
        self.u32(len(data) + 1)
        self.buf += data + b"\x00"

    def stamp(self) -> tuple[int, int]:
        return self.i32(), self.u32()


class _Reader:
    """The leading fields of a payload (header, names, counts): enough to know its shape."""

    def __init__(self, data: bytes):
        self.data, self.pos = data, _HEADER

    def _align(self, size: int) -> None:
        self.pos += (-(self.pos - _HEADER)) % size

    def u32(self) -> int:
        self._align(4)
        (value,) = struct.unpack_from("<I", self.data, self.pos)
        self.pos += 4
        return value

    def header(self) -> str:
        """Past header.stamp; header.frame_id."""
        self.u32(), self.u32()
        return self.string()

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > len(self.data):
            raise ValueError("bad string")
        text = self.data[self.pos : self.pos + n - 1].decode()
        self.pos += n
        return text


@dataclass(frozen=True)
class _Layout:
    """One message shape: its template bytes and the indices of its numbers in NumPy views of it
    (float64 index = offset / 8, 32-bit index = offset / 4, both from the payload's start)."""

    template: bytes
    stamp: tuple[int, int]  # 32-bit indices of header.stamp sec, nanosec
    values: np.ndarray  # (n_points, n_values) float64 indices
    times: np.ndarray  # (n_points, 2) 32-bit indices of time_from_start sec, nanosec
    counts: np.ndarray  # 32-bit indices of the per-point sequence counts
    expected_counts: np.ndarray  # their values in this shape

    def encode(self, stamp_ns: int, offsets_ns: np.ndarray, values: np.ndarray) -> bytes:
        buf = bytearray(self.template)
        n64 = (len(buf) - _HEADER) // 8
        n32 = (len(buf) - _HEADER) // 4
        f64 = np.frombuffer(buf, dtype="<f8", count=n64, offset=_HEADER)
        i32 = np.frombuffer(buf, dtype="<i4", count=n32, offset=_HEADER)
        u32 = np.frombuffer(buf, dtype="<u4", count=n32, offset=_HEADER)
        f64[self.values] = values
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        i32[self.stamp[0]], u32[self.stamp[1]] = sec, nsec
        offsets_ns = np.asarray(offsets_ns, dtype=np.int64)
        i32[self.times[:, 0]] = offsets_ns // 1_000_000_000
        u32[self.times[:, 1]] = offsets_ns % 1_000_000_000
        return bytes(buf)

    def decode(self, data: bytes) -> tuple[int, np.ndarray, np.ndarray] | None:
        """(stamp_ns, offsets_s (n,), values (n, m)), or None when data is not of this shape."""
        if len(data) < len(self.template) or data[:_HEADER] != ENCAPSULATION_CDR_LE:
            return None
        data = data[: len(self.template)]
        n32 = (len(data) - _HEADER) // 4
        u32 = np.frombuffer(data, dtype="<u4", count=n32, offset=_HEADER)
        if not np.array_equal(u32[self.counts], self.expected_counts):
            return None
        i32 = np.frombuffer(data, dtype="<i4", count=n32, offset=_HEADER)
        f64 = np.frombuffer(data, dtype="<f8", count=(len(data) - _HEADER) // 8, offset=_HEADER)
        stamp_ns = int(i32[self.stamp[0]]) * 1_000_000_000 + int(u32[self.stamp[1]])
        # Offsets as convert.duration_to_s reads a Duration: sec + nanosec * 1e-9.
        offsets_s = i32[self.times[:, 0]].astype(float) + u32[self.times[:, 1]].astype(float) * 1e-9
        return stamp_ns, offsets_s, f64[self.values]


def _finish(w: _Writer, stamp, values, times, counts, expected) -> _Layout:
    payload = bytes(w.buf)
    pad = (-len(payload)) % 4
    return _Layout(
        ENCAPSULATION_CDR_LE + payload + b"\x00" * pad,
        (stamp[0] // 4, stamp[1] // 4),
        np.array(values, dtype=np.intp) // 8,
        np.array(times, dtype=np.intp).reshape(-1, 2) // 4,
        np.array(counts, dtype=np.intp) // 4,
        np.array(expected, dtype=np.uint32),
    )


MAX_POINTS = 10_000  # more points than any trajectory q2p sends: not a shape to lay out


def _decode_points(data: bytes, n_points: int, layout_of) -> tuple[int, np.ndarray, np.ndarray] | None:
    """A trajectory's (stamp_ns, offsets_s, values) through the layout of its point count, or None
    (no points, too many, or another shape)."""
    if n_points == 0 or n_points > MAX_POINTS:
        return None
    return layout_of(n_points).decode(data)


# --- MultiDOFJointTrajectory: one joint, per point one transform and one velocity ----------------
@lru_cache(maxsize=64)
def state_trajectory_layout(frame_id: str, joint: str, n_points: int) -> _Layout:
    """Per point 13 numbers: transforms[0] translation xyz, rotation xyzw, velocities[0] linear,
    angular (wire.py's order is w x y z for the quaternion: see encode_state_trajectory)."""
    w = _Writer()
    stamp = w.stamp()
    w.string(frame_id)
    w.u32(1)
    w.string(joint)
    w.u32(n_points)
    values, times, counts, expected = [], [], [], []
    for _ in range(n_points):
        counts.append(w.u32(1))
        point = w.f64s(7)  # Transform: translation (3), rotation (4)
        counts.append(w.u32(1))
        point += w.f64s(6)  # Twist: linear (3), angular (3)
        counts.append(w.u32(0))  # accelerations
        expected += [1, 1, 0]
        values.append(point)
        times.append(w.stamp())
    return _finish(w, stamp, values, times, counts, expected)


# wire.py's 13 values [p(3), q w x y z, v(3), w(3)] -> the message's [p(3), q x y z w, v(3), w(3)]
_WIRE_TO_MSG = np.array([0, 1, 2, 4, 5, 6, 3, 7, 8, 9, 10, 11, 12])
_MSG_TO_WIRE = np.argsort(_WIRE_TO_MSG)


def encode_state_trajectory(frame_id: str, joint: str, stamp_ns: int, offsets_ns, wire_values) -> bytes:
    """The bytes of convert.states_to_multidof_trajectory's message: wire_values (n, 13) in
    wire.py's order, offsets in integer ns."""
    wire_values = np.asarray(wire_values, dtype=float)
    layout = state_trajectory_layout(frame_id, joint, wire_values.shape[0])
    return layout.encode(stamp_ns, offsets_ns, wire_values[:, _WIRE_TO_MSG])


def decode_state_trajectory(data: bytes) -> tuple[str, str, int, np.ndarray, np.ndarray] | None:
    """(frame_id, joint, stamp_ns, offsets_s, wire values (n, 13)), or None if the bytes are not
    of the shape q2p sends (then deserialize them and use convert.py)."""
    try:
        r = _Reader(data)
        frame_id = r.header()
        if r.u32() != 1:
            return None
        joint = r.string()
        n_points = r.u32()
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    out = _decode_points(data, n_points, lambda n: state_trajectory_layout(frame_id, joint, n))
    if out is None:
        return None
    stamp_ns, offsets_s, values = out
    return frame_id, joint, stamp_ns, offsets_s, values[:, _MSG_TO_WIRE]


# --- JointTrajectory: per point positions only -------------------------------------------------
@lru_cache(maxsize=64)
def control_trajectory_layout(frame_id: str, joints: tuple[str, ...], n_points: int) -> _Layout:
    w = _Writer()
    stamp = w.stamp()
    w.string(frame_id)
    w.u32(len(joints))
    for name in joints:
        w.string(name)
    w.u32(n_points)
    values, times, counts, expected = [], [], [], []
    for _ in range(n_points):
        counts.append(w.u32(len(joints)))
        values.append(w.f64s(len(joints)))
        for _empty in range(3):  # velocities, accelerations, effort
            counts.append(w.u32(0))
        expected += [len(joints), 0, 0, 0]
        times.append(w.stamp())
    return _finish(w, stamp, values, times, counts, expected)


def encode_control_trajectory(frame_id: str, joints, stamp_ns: int, offsets_ns, values) -> bytes:
    """The bytes of convert.controls_to_joint_trajectory's message: values (n, len(joints))."""
    values = np.asarray(values, dtype=float)
    return control_trajectory_layout(frame_id, tuple(joints), values.shape[0]).encode(stamp_ns, offsets_ns, values)


def decode_control_trajectory(data: bytes) -> tuple[str, tuple[str, ...], int, np.ndarray, np.ndarray] | None:
    """(frame_id, joint names, stamp_ns, offsets_s, values (n, m)), or None if not of q2p's shape."""
    try:
        r = _Reader(data)
        frame_id = r.header()
        n_joints = r.u32()
        if n_joints == 0 or n_joints > 64:
            return None
        joints = tuple(r.string() for _ in range(n_joints))
        n_points = r.u32()
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    out = _decode_points(data, n_points, lambda n: control_trajectory_layout(frame_id, joints, n))
    if out is None:
        return None
    return (frame_id, joints, *out)


# --- Odometry: pose and twist, their covariances zero (one "point", no sequences) --------------
@lru_cache(maxsize=16)
def odometry_layout(frame_id: str, child_frame_id: str) -> _Layout:
    w = _Writer()
    stamp = w.stamp()
    w.string(frame_id)
    w.string(child_frame_id)
    pose = w.f64s(7)
    w.f64s(36)  # pose covariance
    twist = w.f64s(6)
    w.f64s(36)  # twist covariance
    return _finish(w, stamp, [pose + twist], [], [], [])


def encode_odometry(frame_id: str, child_frame_id: str, stamp_ns: int, wire_value) -> bytes:
    """The bytes of convert.odometry_from_state_ned's message: wire_value (13,) in wire.py's order."""
    values = np.asarray(wire_value, dtype=float)[None, _WIRE_TO_MSG]
    return odometry_layout(frame_id, child_frame_id).encode(stamp_ns, np.zeros(0, dtype=np.int64), values)


def decode_odometry(data: bytes) -> tuple[str, str, int, np.ndarray] | None:
    """(frame_id, child_frame_id, stamp_ns, wire value (13,)), or None if the bytes are no Odometry."""
    try:
        r = _Reader(data)
        frame_id = r.header()
        child = r.string()
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    out = odometry_layout(frame_id, child).decode(data)
    if out is None:
        return None
    stamp_ns, _, values = out
    return frame_id, child, stamp_ns, values[0, _MSG_TO_WIRE]


# --- DiagnosticArray: one status, its key-values as strings (a node's status, every solve) -------
_ZEROS = (b"", b"\x00", b"\x00\x00", b"\x00\x00\x00")
_U32 = struct.Struct("<I")


def encode_diagnostic_array(stamp_ns: int, level: int, name: str, message: str, hardware_id: str,
                            key_values: list[tuple[str, str]]) -> bytes:
    """The bytes of convert.status_message's message (its alignment padding zero). Strings only,
    so no template: written in one pass, ~3x cheaper than rclpy's conversion of the ~40 KeyValue
    objects of the MPC's status, every solve."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    parts = [ENCAPSULATION_CDR_LE, struct.pack("<iI", sec, nsec)]
    size = _strings(parts, 8, ("",))  # header.frame_id
    parts += [_ZEROS[(-size) % 4], _U32.pack(1), bytes([level])]  # status[]: one; its level octet
    size += (-size) % 4 + 5
    size = _strings(parts, size, (name, message, hardware_id))
    parts += [_ZEROS[(-size) % 4], _U32.pack(len(key_values))]
    size += (-size) % 4 + 4
    _strings(parts, size, [text for pair in key_values for text in pair])
    return b"".join(parts)


def _strings(parts: list, size: int, texts) -> int:
    """Appends CDR strings (a 4-aligned uint32 length with the NUL, the bytes, the NUL) to parts,
    the payload being size bytes long; returns its new size."""
    for text in texts:
        data = text.encode()
        pad = (-size) % 4
        parts += [_ZEROS[pad], _U32.pack(len(data) + 1), data, b"\x00"]
        size += pad + len(data) + 5
    return size


def decode_diagnostic_array(data: bytes) -> tuple[int, int, str, str, str, list[tuple[str, str]]] | None:
    """(stamp_ns, level, name, message, hardware_id, key-values) of the first status, or None if the
    bytes are not a DiagnosticArray with a status (then deserialize them and use convert.py)."""
    try:
        stamp_ns = header_stamp_ns(data)
        r = _Reader(data)
        r.header()
        if stamp_ns is None or r.u32() == 0:
            return None
        level = data[r.pos]
        r.pos += 1
        name, message, hardware_id = r.string(), r.string(), r.string()
        n_values = r.u32()
        if n_values > len(data):
            return None
        key_values = [(r.string(), r.string()) for _ in range(n_values)]
    except (ValueError, IndexError, struct.error, UnicodeDecodeError):
        return None
    return stamp_ns, level, name, message, hardware_id, key_values


def header_stamp_ns(data: bytes) -> int | None:
    """header.stamp in ns of a message that starts with a std_msgs/Header, or the time of one that
    starts with a builtin_interfaces/Time (rosgraph_msgs/Clock); None: too short, or not
    little-endian CDR. A message kept by stamp is read only when it is used."""
    if len(data) < _HEADER + 8 or data[:_HEADER] != ENCAPSULATION_CDR_LE:
        return None
    sec, nsec = struct.unpack_from("<iI", data, _HEADER)
    return sec * 1_000_000_000 + nsec
