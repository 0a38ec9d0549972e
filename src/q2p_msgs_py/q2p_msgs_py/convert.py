"""Messages <-> numeric arrays, the only place where q2p messages are built or read.

Conventions on the wire (docs/architecture.md, "State, frames, units"):
- Odometry: pose in `map` (ENU), twist in the child frame (body FLU), as REP-105 says.
- A state trajectory (MultiDOFJointTrajectory) has one joint, the body; per point
  transforms[0] = ENU position and ENU<-FLU attitude, velocities[0] = body FLU linear velocity and
  body FLU rates (the same split as Odometry), time_from_start relative to header.stamp.
- A control trajectory (JointTrajectory) has the named joints of contract.py; per point
  positions = the control values, time_from_start relative to header.stamp.
Numeric states are the cores' NED/FRD 12-states (frames.py). Times are integer nanoseconds
(`stamp_ns`) so lock-step stamps compare exactly, and float seconds for offsets within a horizon.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Transform, Twist
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import (
    JointTrajectory,
    JointTrajectoryPoint,
    MultiDOFJointTrajectory,
    MultiDOFJointTrajectoryPoint,
)

from . import cdr, contract, wire
from .validation import (
    EMPTY,
    FRAME_ID,
    JOINT_NAMES,
    LENGTH,
    TIME_ORDER,
    MessageRejected,
    require_finite,
)

NS_PER_S = wire.NS_PER_S
s_to_ns = wire.s_to_ns


# --- time ------------------------------------------------------------------------------------
def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(t_ns: int) -> Time:
    t_ns = int(t_ns)
    return Time(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S)


def duration_to_s(d) -> float:
    return wire.seconds_from_sec_nanosec(d.sec, d.nanosec)


def s_to_duration(t_s: float) -> Duration:
    t_ns = s_to_ns(t_s)
    return Duration(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S)


def clock_message(t_ns: int):
    from rosgraph_msgs.msg import Clock

    return Clock(clock=ns_to_stamp(t_ns))


# --- single states: Odometry ----------------------------------------------------------------
# On the wire a state is 13 numbers (wire.py, which the in-process loop applies too).
_wire_from_states = wire.wire_from_states
_states_from_wire = wire.states_from_wire


def _pose_twist_values(position, orientation, twist: Twist) -> list[float]:
    lin, ang = twist.linear, twist.angular
    return [
        position.x, position.y, position.z,
        orientation.w, orientation.x, orientation.y, orientation.z,
        lin.x, lin.y, lin.z, ang.x, ang.y, ang.z,
    ]  # fmt: skip


def _set_pose_twist(position, orientation, twist: Twist, w: list[float]) -> None:
    position.x, position.y, position.z = w[0], w[1], w[2]
    orientation.w, orientation.x, orientation.y, orientation.z = w[3], w[4], w[5], w[6]
    twist.linear.x, twist.linear.y, twist.linear.z = w[7], w[8], w[9]
    twist.angular.x, twist.angular.y, twist.angular.z = w[10], w[11], w[12]


def odometry_from_state_ned(
    x_ned: Sequence[float], stamp_ns: int, child_frame_id: str = contract.PLATFORM_BODY_FRAME
) -> Odometry:
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = contract.WORLD_FRAME
    msg.child_frame_id = child_frame_id
    pose = msg.pose.pose
    _set_pose_twist(pose.position, pose.orientation, msg.twist.twist, _wire_from_states(x_ned)[0].tolist())
    return msg


def odometry_is_held(msg: Odometry) -> bool:
    """Odometry of a platform that is held, not flying (contract.PLATFORM_HELD_FRAME)."""
    return frame_is_held(msg.child_frame_id)


def frame_is_held(child_frame_id: str) -> bool:
    """An odometry's child frame that says the platform is held, not flying."""
    return child_frame_id == contract.PLATFORM_HELD_FRAME


def state_ned_from_odometry(msg: Odometry) -> tuple[np.ndarray, int]:
    """(12-state NED/FRD, stamp_ns), or MessageRejected naming the field."""
    _check_world_frame(msg.header.frame_id)
    pose = msg.pose.pose
    wire = np.array([_pose_twist_values(pose.position, pose.orientation, msg.twist.twist)])
    x = _states_from_wire(wire, _odometry_field)
    return x[0], stamp_to_ns(msg.header.stamp)


def _odometry_field(i: int, part: str) -> str:
    return f"pose.pose.{part}" if part in ("position", "orientation") else f"twist.{part}"


def odometry_bytes(x_ned: Sequence[float], stamp_ns: int, child_frame_id: str = contract.PLATFORM_BODY_FRAME) -> bytes:
    """The serialized odometry_from_state_ned(x_ned, stamp_ns, child_frame_id) (cdr.py)."""
    return cdr.encode_odometry(contract.WORLD_FRAME, child_frame_id, stamp_ns, _wire_from_states(x_ned)[0])


def odometry_from_bytes(data: bytes) -> tuple[np.ndarray, int, str]:
    """(state_ned_from_odometry of a serialized Odometry, its child_frame_id): the same values and
    the same MessageRejected."""
    fast = cdr.decode_odometry(data)
    if fast is None:
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(data, Odometry)
        return (*state_ned_from_odometry(msg), msg.child_frame_id)
    frame_id, child, stamp_ns, wire_value = fast
    _check_world_frame(frame_id)
    return _states_from_wire(wire_value[None, :], _odometry_field)[0], stamp_ns, child


def _check_world_frame(frame_id: str) -> None:
    if frame_id not in ("", contract.WORLD_FRAME):
        raise MessageRejected(FRAME_ID, "header.frame_id", f"{frame_id!r}, expected {contract.WORLD_FRAME!r}")


# --- sequences: shared checks ----------------------------------------------------------------
def _check_times(times_s: np.ndarray, field: str = "points") -> None:
    if times_s.size and np.any(np.diff(times_s) <= 0.0):
        i = int(np.argmax(np.diff(times_s) <= 0.0)) + 1
        raise MessageRejected(
            TIME_ORDER,
            f"{field}[{i}].time_from_start",
            f"{times_s[i]:.6f} s does not increase after {times_s[i - 1]:.6f} s",
        )
    if times_s.size and times_s[0] < 0.0:
        raise MessageRejected(TIME_ORDER, f"{field}[0].time_from_start", "negative")


# --- control trajectories: JointTrajectory --------------------------------------------------
def controls_to_joint_trajectory(
    times_s: Sequence[float],
    values: np.ndarray,
    joint_names: Sequence[str],
    stamp_ns: int,
    frame_id: str = "",
) -> JointTrajectory:
    """values (N, m) at offsets times_s (N,) after stamp_ns, for the m named joints."""
    values = np.asarray(values, dtype=float)
    msg = JointTrajectory()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = list(joint_names)
    for t, row in zip(times_s, values, strict=True):
        point = JointTrajectoryPoint()
        point.positions = [float(v) for v in row]
        point.time_from_start = s_to_duration(t)
        msg.points.append(point)
    return msg


def _joint_order(names: list[str], joint_names: Sequence[str]) -> list[int]:
    """Where each expected joint is in names; MessageRejected unless they are exactly that set."""
    if sorted(names) != sorted(joint_names) or len(set(names)) != len(names):
        raise MessageRejected(JOINT_NAMES, "joint_names", f"{names}, expected {list(joint_names)}")
    return [names.index(n) for n in joint_names]


def joint_trajectory_to_controls(
    msg: JointTrajectory, joint_names: Sequence[str]
) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp_ns, times_s (N,), values (N, m)) in the order of `joint_names`, or MessageRejected.

    Joints may arrive in any order but must be exactly the expected set."""
    names = list(msg.joint_names)
    order = _joint_order(names, joint_names)
    if not msg.points:
        raise MessageRejected(EMPTY, "points", "no points")
    values = np.empty((len(msg.points), len(joint_names)))
    times = np.empty(len(msg.points))
    for i, point in enumerate(msg.points):
        if len(point.positions) != len(names):
            raise MessageRejected(
                LENGTH, f"points[{i}].positions", f"{len(point.positions)} values for {len(names)} joints"
            )
        row = require_finite(point.positions, f"points[{i}].positions")
        values[i] = row[order]
        times[i] = duration_to_s(point.time_from_start)
    _check_times(times)
    return stamp_to_ns(msg.header.stamp), times, values


# --- state trajectories: MultiDOFJointTrajectory --------------------------------------------
def _multidof_field(i: int, part: str) -> str:
    """The field of point i that holds a wire part (wire.states_from_wire's errors)."""
    name = {"position": "translation", "orientation": "rotation"}.get(part)
    return f"points[{i}].transforms[0].{name}" if name else f"points[{i}].velocities[0].{part}"


def states_to_multidof_trajectory(
    times_s: Sequence[float], states_ned: np.ndarray, stamp_ns: int, joint_name: str
) -> MultiDOFJointTrajectory:
    """states_ned (N, 12) at offsets times_s (N,) after stamp_ns, for one body."""
    states_ned = np.asarray(states_ned, dtype=float)
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = contract.WORLD_FRAME
    msg.joint_names = [joint_name]
    wires = _wire_from_states(states_ned).tolist() if len(states_ned) else []
    for t, w in zip(times_s, wires, strict=True):
        point = MultiDOFJointTrajectoryPoint()
        transform, twist = Transform(), Twist()
        _set_pose_twist(transform.translation, transform.rotation, twist, w)
        point.transforms = [transform]
        point.velocities = [twist]
        point.time_from_start = s_to_duration(t)
        msg.points.append(point)
    return msg


def multidof_trajectory_to_states(
    msg: MultiDOFJointTrajectory, joint_name: str | None = None
) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp_ns, times_s (N,), states_ned (N, 12)), or MessageRejected naming the field."""
    _check_world_frame(msg.header.frame_id)
    if len(msg.joint_names) != 1 or (joint_name is not None and msg.joint_names[0] != joint_name):
        raise MessageRejected(
            JOINT_NAMES, "joint_names", f"{list(msg.joint_names)}, expected [{joint_name!r}]"
        )
    if not msg.points:
        raise MessageRejected(EMPTY, "points", "no points")
    wire = np.empty((len(msg.points), 13))
    times = np.empty(len(msg.points))
    for i, point in enumerate(msg.points):
        if len(point.transforms) != 1 or len(point.velocities) != 1:
            raise MessageRejected(
                LENGTH,
                f"points[{i}].transforms",
                f"{len(point.transforms)} transforms and {len(point.velocities)} velocities for 1 joint",
            )
        transform = point.transforms[0]
        wire[i] = _pose_twist_values(transform.translation, transform.rotation, point.velocities[0])
        times[i] = duration_to_s(point.time_from_start)

    states = _states_from_wire(wire, _multidof_field)
    _check_times(times)
    return stamp_to_ns(msg.header.stamp), times, states


# --- the hot messages as bytes (cdr.py): the same messages, without Python message objects -------
def _offsets_ns(times_s) -> np.ndarray:
    """Offsets as s_to_duration sends them: each rounded to integer ns (np.rint rounds the same
    float64 product half to even, as s_to_ns's round() does)."""
    return np.rint(np.asarray(times_s, dtype=float).ravel() * NS_PER_S).astype(np.int64)


def state_trajectory_bytes(times_s: Sequence[float], states_ned: np.ndarray, stamp_ns: int, joint_name: str) -> bytes:
    """The serialized states_to_multidof_trajectory(times_s, states_ned, stamp_ns, joint_name)."""
    return cdr.encode_state_trajectory(
        contract.WORLD_FRAME, joint_name, stamp_ns, _offsets_ns(times_s), _wire_from_states(states_ned)
    )


def state_trajectory_from_bytes(data: bytes, joint_name: str | None = None) -> tuple[int, np.ndarray, np.ndarray]:
    """multidof_trajectory_to_states of a serialized MultiDOFJointTrajectory: the same values and
    the same MessageRejected (a shape q2p does not send goes through rclpy and that function)."""
    fast = cdr.decode_state_trajectory(data)
    if fast is None:
        from rclpy.serialization import deserialize_message

        return multidof_trajectory_to_states(deserialize_message(data, MultiDOFJointTrajectory), joint_name)
    frame_id, joint, stamp_ns, times, wire_values = fast
    _check_world_frame(frame_id)
    if joint_name is not None and joint != joint_name:
        raise MessageRejected(JOINT_NAMES, "joint_names", f"{[joint]}, expected [{joint_name!r}]")
    states = _states_from_wire(wire_values, _multidof_field)
    _check_times(times)
    return stamp_ns, times, states


def control_trajectory_bytes(times_s: Sequence[float], values: np.ndarray, joint_names: Sequence[str],
                             stamp_ns: int, frame_id: str = "") -> bytes:
    """The serialized controls_to_joint_trajectory(times_s, values, joint_names, stamp_ns, frame_id)."""
    return cdr.encode_control_trajectory(frame_id, tuple(joint_names), stamp_ns, _offsets_ns(times_s), values)


def control_trajectory_from_bytes(data: bytes, joint_names: Sequence[str]) -> tuple[int, np.ndarray, np.ndarray]:
    """joint_trajectory_to_controls of a serialized JointTrajectory: the same values and the same
    MessageRejected (a shape q2p does not send goes through rclpy and that function)."""
    fast = cdr.decode_control_trajectory(data)
    if fast is None:
        from rclpy.serialization import deserialize_message

        return joint_trajectory_to_controls(deserialize_message(data, JointTrajectory), joint_names)
    _frame_id, names, stamp_ns, times, values = fast
    order = _joint_order(list(names), joint_names)
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.argwhere(bad)[0][0])
        require_finite(values[i], f"points[{i}].positions")  # raises, naming the point
    _check_times(times)
    return stamp_ns, times, values[:, order]


# --- status ---------------------------------------------------------------------------------
# DiagnosticStatus levels as ints (the message field is a byte).
LEVEL_OK = 0
LEVEL_WARN = 1
LEVEL_ERROR = 2


def _format_value(v) -> str:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_format_value(e) for e in v) + "]"
    return str(v)


def status_message(
    name: str, values: dict, stamp_ns: int, level: int = LEVEL_OK, message: str = "", hardware_id: str = ""
) -> DiagnosticArray:
    """A DiagnosticArray with one status whose key-values are `values` (str() of each)."""
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    status = DiagnosticStatus()
    status.level = bytes([level]) if isinstance(level, int) else level
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=key, value=value) for key, value in _status_key_values(values)]
    msg.status = [status]
    return msg


def status_bytes(
    name: str, values: dict, stamp_ns: int, level: int = LEVEL_OK, message: str = "", hardware_id: str = ""
) -> bytes:
    """The serialized status_message(...): what a node publishes (publish(bytes))."""
    return cdr.encode_diagnostic_array(stamp_ns, level, name, message, hardware_id, _status_key_values(values))


def _status_key_values(values: dict) -> list[tuple[str, str]]:
    return [(str(k), _format_value(v)) for k, v in values.items()]


def _parse_value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    if text in ("True", "False"):
        return text == "True"
    return text


def status_values(msg: DiagnosticArray) -> dict:
    """{key: int | float | bool | str} of the first status, plus 'level', 'name' and 'message'."""
    if not msg.status:
        return {}
    status = msg.status[0]
    level = status.level
    level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
    return _status_dict([(kv.key, kv.value) for kv in status.values], level, status.name, status.message)


def status_from_bytes(data: bytes) -> tuple[int, dict]:
    """(header stamp in ns, status_values) of a serialized DiagnosticArray."""
    fast = cdr.decode_diagnostic_array(data)
    if fast is None:
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(data, DiagnosticArray)
        return stamp_to_ns(msg.header.stamp), status_values(msg)
    stamp_ns, level, name, message, _hardware_id, key_values = fast
    return stamp_ns, _status_dict(key_values, level, name, message)


def _status_dict(key_values, level: int, name: str, message: str) -> dict:
    out = {key: _parse_value(value) for key, value in key_values}
    out["level"], out["name"], out["message"] = level, name, message
    return out
