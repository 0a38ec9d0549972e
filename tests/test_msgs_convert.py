"""q2p_msgs_py.convert: messages <-> arrays, and every kind of bad message rejected by field."""

import math

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from q2p_msgs_py.validation import MessageRejected, RejectionCounter

from q2p_msgs_py import contract, convert


def sample_state(seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-5.0, 5.0, 12)
    x[6:9] = rng.uniform(-1.0, 1.0, 3)
    return x


def test_odometry_round_trip_and_frames():
    x = sample_state()
    msg = convert.odometry_from_state_ned(x, 1_234_567_890_123, contract.TARGET_BODY_FRAME)
    assert msg.header.frame_id == contract.WORLD_FRAME
    assert msg.child_frame_id == contract.TARGET_BODY_FRAME
    # ENU position on the wire: x east, y north, z up
    assert msg.pose.pose.position.x == pytest.approx(x[1])
    assert msg.pose.pose.position.z == pytest.approx(-x[2])
    back, stamp_ns = convert.state_ned_from_odometry(msg)
    assert stamp_ns == 1_234_567_890_123
    assert np.allclose(back, x, atol=1e-12)


def test_control_trajectory_round_trip_any_joint_order():
    times = np.array([0.0, 0.05, 0.1])
    values = np.array([[0.1, 0.2, 0.3, 0.4], [0.5, 0.6, 0.7, 0.8], [0.9, 1.0, 0.0, 0.1]])
    msg = convert.controls_to_joint_trajectory(times, values, contract.MOTOR_JOINTS, 20_000_000)
    msg.joint_names = list(reversed(msg.joint_names))
    for p in msg.points:
        p.positions = list(reversed(p.positions))
    stamp, t, v = convert.joint_trajectory_to_controls(msg, contract.MOTOR_JOINTS)
    assert stamp == 20_000_000
    assert np.allclose(t, times) and np.allclose(v, values)


def test_state_trajectory_round_trip():
    times = np.linspace(0.0, 1.0, 21)
    states = np.stack([sample_state(i) for i in range(21)])
    msg = convert.states_to_multidof_trajectory(times, states, 5, contract.TARGET_STATE_JOINT)
    stamp, t, x = convert.multidof_trajectory_to_states(msg, contract.TARGET_STATE_JOINT)
    assert stamp == 5 and np.allclose(t, times) and np.allclose(x, states, atol=1e-12)


def controls_msg():
    return convert.controls_to_joint_trajectory(
        [0.0, 0.5], [[0.0, 0.1, 0.2, 0.0], [0.0, 0.1, 0.2, 0.0]], contract.X8_CONTROL_JOINTS, 0
    )


def rejected(fn, *args):
    with pytest.raises(MessageRejected) as info:
        fn(*args)
    return info.value


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_control_names_the_field(bad):
    msg = controls_msg()
    msg.points[1].positions[2] = bad
    err = rejected(convert.joint_trajectory_to_controls, msg, contract.X8_CONTROL_JOINTS)
    assert err.kind == "non_finite" and err.field == "points[1].positions[2]"


def test_wrong_joint_names():
    msg = controls_msg()
    msg.joint_names[0] = "flap"
    err = rejected(convert.joint_trajectory_to_controls, msg, contract.X8_CONTROL_JOINTS)
    assert err.kind == "joint_names" and err.field == "joint_names"
    msg = controls_msg()
    msg.joint_names.append("extra")
    assert rejected(convert.joint_trajectory_to_controls, msg, contract.X8_CONTROL_JOINTS).kind == "joint_names"


def test_wrong_length():
    msg = controls_msg()
    msg.points[0].positions = [0.0, 0.1]
    err = rejected(convert.joint_trajectory_to_controls, msg, contract.X8_CONTROL_JOINTS)
    assert err.kind == "length" and err.field == "points[0].positions"


def test_non_increasing_times():
    msg = controls_msg()
    msg.points[1].time_from_start = msg.points[0].time_from_start
    err = rejected(convert.joint_trajectory_to_controls, msg, contract.X8_CONTROL_JOINTS)
    assert err.kind == "time_order" and err.field == "points[1].time_from_start"


def test_empty():
    msg = controls_msg()
    msg.points = []
    err = rejected(convert.joint_trajectory_to_controls, msg, contract.X8_CONTROL_JOINTS)
    assert err.kind == "empty" and err.field == "points"
    traj = convert.states_to_multidof_trajectory([], np.zeros((0, 12)), 0, contract.TARGET_STATE_JOINT)
    assert rejected(convert.multidof_trajectory_to_states, traj).kind == "empty"


def test_bad_state_trajectory_fields():
    states = np.stack([sample_state(i) for i in range(3)])
    msg = convert.states_to_multidof_trajectory([0.0, 0.05, 0.1], states, 0, contract.TARGET_STATE_JOINT)
    msg.points[2].transforms[0].translation.y = math.nan
    err = rejected(convert.multidof_trajectory_to_states, msg)
    assert err.kind == "non_finite" and err.field == "points[2].transforms[0].translation[1]"
    msg = convert.states_to_multidof_trajectory([0.0, 0.05, 0.1], states, 0, contract.TARGET_STATE_JOINT)
    msg.points[1].velocities = []
    assert rejected(convert.multidof_trajectory_to_states, msg).field == "points[1].transforms"
    msg = convert.states_to_multidof_trajectory([0.0, 0.05, 0.1], states, 0, contract.TARGET_STATE_JOINT)
    assert rejected(convert.multidof_trajectory_to_states, msg, "other").kind == "joint_names"


def test_bad_odometry_fields():
    msg = convert.odometry_from_state_ned(sample_state(), 0)
    msg.twist.twist.angular.z = math.inf
    err = rejected(convert.state_ned_from_odometry, msg)
    assert err.kind == "non_finite" and err.field == "twist.angular[2]"
    msg = Odometry()
    msg.pose.pose.orientation.w = 0.0  # an all-zero quaternion is no attitude
    assert rejected(convert.state_ned_from_odometry, msg).field == "pose.pose.orientation"
    msg = convert.odometry_from_state_ned(sample_state(), 0)
    msg.header.frame_id = "odom"
    assert rejected(convert.state_ned_from_odometry, msg).kind == "frame_id"


def test_rejection_counter_logs_once_per_kind():
    lines = []
    counter = RejectionCounter(log=lines.append)
    for _ in range(5):
        counter.reject("cmd", MessageRejected("non_finite", "points[0]", "nan"))
    counter.reject("cmd", MessageRejected("empty", "points", "none"))
    assert len(lines) == 2
    assert counter.as_dict() == {"rejected_empty": 1, "rejected_non_finite": 5, "rejected_total": 6}


def test_status_round_trip():
    msg = convert.status_message("mpc", {"solve_ms": 1.5, "iterations": 1, "solver": "rti"}, 7)
    values = convert.status_values(msg)
    assert values["solve_ms"] == 1.5 and values["iterations"] == 1 and values["solver"] == "rti"
    assert values["level"] == convert.LEVEL_OK


def test_stamps_are_exact_nanoseconds():
    t_ns = 123 * convert.NS_PER_S + 20_000_000
    assert convert.stamp_to_ns(convert.ns_to_stamp(t_ns)) == t_ns
    assert convert.s_to_ns(0.02) == 20_000_000


def test_every_topic_type_resolves():
    for topic in contract.ALL_TOPICS:
        assert topic.msg_type.__name__ == topic.type_name.split("/")[-1]
        assert topic.name.startswith("/")
