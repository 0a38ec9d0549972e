"""The hot messages as bytes (q2p_msgs_py.cdr, convert.*_bytes): the bytes are the contract's
messages as rclpy reads them, rclpy's bytes of convert.py's messages read to the same numbers, and
every bad input is rejected as convert.py rejects it (the same kind, the same field)."""

import numpy as np
import pytest
from geometry_msgs.msg import Transform, Twist
from nav_msgs.msg import Odometry
from q2p_msgs_py.validation import MessageRejected
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from q2p_msgs_py import cdr, contract, convert

RNG = np.random.default_rng(11)
JOINT = contract.TARGET_STATE_JOINT


def _states(n):
    x = RNG.normal(size=(n, 12))
    x[:, 6:9] = RNG.uniform(-1.0, 1.0, size=(n, 3))
    return x


def _times(n, dt=0.05):
    return np.arange(n) * dt + RNG.uniform(0.0, 1e-3)  # not on a whole ns: the rounding is checked


@pytest.mark.parametrize("n", [1, 2, 3, 20, 21])
def test_state_trajectory_bytes_are_the_message(n):
    times, x = _times(n), _states(n)
    stamp_ns = 1_234_567_890_123
    data = convert.state_trajectory_bytes(times, x, stamp_ns, JOINT)
    msg = convert.states_to_multidof_trajectory(times, x, stamp_ns, JOINT)
    read = deserialize_message(data, MultiDOFJointTrajectory)
    assert read == msg  # every field, as rclpy reads the bytes
    expected = convert.multidof_trajectory_to_states(msg, JOINT)
    for theirs in (convert.state_trajectory_from_bytes(data, JOINT),
                   convert.state_trajectory_from_bytes(serialize_message(msg), JOINT)):
        assert theirs[0] == expected[0]
        np.testing.assert_array_equal(theirs[1], expected[1])
        np.testing.assert_array_equal(theirs[2], expected[2])
    assert cdr.decode_state_trajectory(serialize_message(msg)) is not None  # rclpy's bytes: the fast path


@pytest.mark.parametrize("n", [1, 19, 20])
@pytest.mark.parametrize("frame_id", ["", "base_link"])
def test_control_trajectory_bytes_are_the_message(n, frame_id):
    times, u = _times(n), RNG.uniform(size=(n, 4))
    data = convert.control_trajectory_bytes(times, u, contract.MOTOR_JOINTS, 42, frame_id)
    msg = convert.controls_to_joint_trajectory(times, u, contract.MOTOR_JOINTS, 42, frame_id)
    assert deserialize_message(data, JointTrajectory) == msg
    expected = convert.joint_trajectory_to_controls(msg, contract.MOTOR_JOINTS)
    for theirs in (convert.control_trajectory_from_bytes(data, contract.MOTOR_JOINTS),
                   convert.control_trajectory_from_bytes(serialize_message(msg), contract.MOTOR_JOINTS)):
        assert theirs[0] == expected[0]
        np.testing.assert_array_equal(theirs[1], expected[1])
        np.testing.assert_array_equal(theirs[2], expected[2])
    assert cdr.decode_control_trajectory(serialize_message(msg)) is not None


def test_joints_in_another_order_are_reordered():
    names = list(reversed(contract.MOTOR_JOINTS))
    u = RNG.uniform(size=(3, 4))
    data = convert.control_trajectory_bytes(_times(3), u, names, 0)
    _, _, values = convert.control_trajectory_from_bytes(data, contract.MOTOR_JOINTS)
    np.testing.assert_array_equal(values, u[:, ::-1])


def test_another_shape_goes_through_rclpy_to_the_same_numbers():
    """A state trajectory with accelerations (a tool other than q2p): not the fast path's shape."""
    times, x = _times(4), _states(4)
    msg = convert.states_to_multidof_trajectory(times, x, 7, JOINT)
    for point in msg.points:
        point.accelerations = [Twist()]
    data = serialize_message(msg)
    assert cdr.decode_state_trajectory(data) is None
    got = convert.state_trajectory_from_bytes(data, JOINT)
    np.testing.assert_array_equal(got[2], convert.multidof_trajectory_to_states(msg, JOINT)[2])


def _rejection(call):
    with pytest.raises(MessageRejected) as info:
        call()
    return info.value.kind, info.value.field


def _state_cases():
    def nan_position(m):
        m.points[3].transforms[0].translation.y = float("nan")

    def bad_quaternion(m):
        m.points[1].transforms[0].rotation.w, m.points[1].transforms[0].rotation.x = 3.0, 0.0

    def frame(m):
        m.header.frame_id = "odom"

    def joint(m):
        m.joint_names = ["other"]

    def two_joints(m):
        m.joint_names = [JOINT, "other"]

    def time_order(m):
        m.points[2].time_from_start = m.points[1].time_from_start

    def empty(m):
        m.points = []

    def two_transforms(m):
        m.points[0].transforms = [Transform(), Transform()]

    return [nan_position, bad_quaternion, frame, joint, two_joints, time_order, empty, two_transforms]


@pytest.mark.parametrize("corrupt", _state_cases(), ids=lambda f: f.__name__)
def test_a_bad_state_trajectory_is_rejected_as_convert_rejects_it(corrupt):
    msg = convert.states_to_multidof_trajectory(_times(5), _states(5), 9, JOINT)
    corrupt(msg)
    expected = _rejection(lambda: convert.multidof_trajectory_to_states(msg, JOINT))
    assert _rejection(lambda: convert.state_trajectory_from_bytes(serialize_message(msg), JOINT)) == expected


def _control_cases():
    def nan(m):
        m.points[2].positions[1] = float("inf")

    def names(m):
        m.joint_names = ["motor_0", "motor_1", "motor_2", "motor_9"]

    def duplicate(m):
        m.joint_names = ["motor_0", "motor_0", "motor_2", "motor_3"]

    def short_point(m):
        m.points[1].positions = [0.5, 0.5]

    def time_order(m):
        m.points[3].time_from_start = m.points[0].time_from_start

    def empty(m):
        m.points = []

    return [nan, names, duplicate, short_point, time_order, empty]


@pytest.mark.parametrize("corrupt", _control_cases(), ids=lambda f: f.__name__)
def test_a_bad_control_trajectory_is_rejected_as_convert_rejects_it(corrupt):
    msg = convert.controls_to_joint_trajectory(_times(5), RNG.uniform(size=(5, 4)), contract.MOTOR_JOINTS, 3)
    corrupt(msg)
    expected = _rejection(lambda: convert.joint_trajectory_to_controls(msg, contract.MOTOR_JOINTS))
    got = _rejection(lambda: convert.control_trajectory_from_bytes(serialize_message(msg), contract.MOTOR_JOINTS))
    assert got == expected


@pytest.mark.parametrize("data", [b"", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00" + b"\xff" * 40])
def test_garbage_is_not_taken_for_the_fast_path(data):
    assert cdr.decode_state_trajectory(data) is None
    assert cdr.decode_control_trajectory(data) is None


@pytest.mark.parametrize("child", [contract.PLATFORM_BODY_FRAME, contract.PLATFORM_HELD_FRAME, ""])
def test_odometry_bytes_are_the_message(child):
    x = _states(1)[0]
    data = convert.odometry_bytes(x, 5_000_000_123, child)
    msg = convert.odometry_from_state_ned(x, 5_000_000_123, child)
    assert deserialize_message(data, Odometry) == msg
    expected = convert.state_ned_from_odometry(msg)
    for theirs in (convert.odometry_from_bytes(data), convert.odometry_from_bytes(serialize_message(msg))):
        np.testing.assert_array_equal(theirs[0], expected[0])
        assert theirs[1] == expected[1] and theirs[2] == child
    assert convert.frame_is_held(child) == convert.odometry_is_held(msg)


def _odometry_cases():
    def nan_velocity(m):
        m.twist.twist.linear.z = float("nan")

    def bad_quaternion(m):
        m.pose.pose.orientation.w, m.pose.pose.orientation.z = 0.1, 0.0

    def frame(m):
        m.header.frame_id = "odom"

    return [nan_velocity, bad_quaternion, frame]


@pytest.mark.parametrize("corrupt", _odometry_cases(), ids=lambda f: f.__name__)
def test_a_bad_odometry_is_rejected_as_convert_rejects_it(corrupt):
    msg = convert.odometry_from_state_ned(_states(1)[0], 1)
    corrupt(msg)
    expected = _rejection(lambda: convert.state_ned_from_odometry(msg))
    assert _rejection(lambda: convert.odometry_from_bytes(serialize_message(msg))) == expected


@pytest.mark.parametrize("level,message,hardware_id", [(0, "", ""), (1, "fallback hover: qp failed", "fc"), (2, "ü", "")])
def test_status_bytes_are_the_message(level, message, hardware_id):
    from diagnostic_msgs.msg import DiagnosticArray

    values = {"solver": "rti", "solve_time_ms": 0.8123, "solves": 12, "success": True, "nan": float("nan"),
              "weights": [1.0, 2.5], "": "", "waiting_for": "reference"}
    for name in ("mpc", "quad_sim_", "ab"):  # every padding after the level octet
        data = convert.status_bytes(name, values, 1_234_567_890_123, level, message, hardware_id)
        msg = convert.status_message(name, values, 1_234_567_890_123, level, message, hardware_id)
        assert deserialize_message(data, DiagnosticArray) == msg
        assert len(data) == len(serialize_message(msg))  # rclpy's padding bytes are unspecified
        assert convert.status_values(deserialize_message(data, DiagnosticArray))["solves"] == 12


def test_status_from_bytes_reads_what_status_values_reads():
    from diagnostic_msgs.msg import DiagnosticArray

    values = {"solver": "rti", "saturated_fraction": 0.25, "solves": 3, "success": False, "x": float("inf")}
    for data in (convert.status_bytes("mpc", values, 7_000_000_123, 1, "fallback"),
                 serialize_message(convert.status_message("quad_sim", values, 5, 2, "crashed", "hw"))):
        msg = deserialize_message(data, DiagnosticArray)
        stamp_ns, read = convert.status_from_bytes(data)
        assert stamp_ns == convert.stamp_to_ns(msg.header.stamp)
        assert read == convert.status_values(msg) and read["solves"] == 3 and read["success"] is False
    empty = serialize_message(DiagnosticArray())  # no status: rclpy's path, as status_values
    assert convert.status_from_bytes(empty) == (0, {})
    assert cdr.decode_diagnostic_array(b"\x00\x01\x00\x00\x01") is None  # truncated
