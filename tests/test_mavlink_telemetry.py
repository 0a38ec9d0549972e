"""Telemetry -> NED/FRD 12-state: ODOMETRY frame ids, the LOCAL_POSITION_NED + attitude path,
rejections, and MAVLink 2 on the wire."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_mavlink_bridge.mavlink_io import Encoder, FrameParser, mavlink
from q2p_mavlink_bridge.telemetry import TelemetryAssembler, state_from_odometry
from q2p_msgs_py.validation import FRAME_ID, NON_FINITE, MessageRejected

from q2p_msgs_py import frames

EULER = np.array([0.2, -0.3, 2.5])
V_BODY = np.array([12.0, -1.0, 0.5])
RATES = np.array([0.1, -0.2, 0.3])
P_NED = np.array([10.0, -20.0, -50.0])


def odometry(frame_id=mavlink.MAV_FRAME_LOCAL_NED, child=mavlink.MAV_FRAME_BODY_FRD, v=V_BODY, q=None):
    q = frames.euler_to_quat_wxyz(*EULER) if q is None else q
    nan21 = [float("nan")] * 21
    return mavlink.MAVLink_odometry_message(0, frame_id, child, *P_NED, list(q), *v, *RATES, nan21, nan21)


def expected_state():
    return np.concatenate([P_NED, V_BODY, EULER, RATES])


def test_odometry_body_frd_velocity_used_as_is():
    assert np.allclose(state_from_odometry(odometry()), expected_state())


def test_odometry_world_ned_velocity_rotated_into_the_body():
    v_ned = frames.euler_to_rotation(*EULER) @ V_BODY
    assert np.allclose(state_from_odometry(odometry(child=mavlink.MAV_FRAME_LOCAL_NED, v=v_ned)), expected_state())


@pytest.mark.parametrize(
    "kwargs, kind",
    [
        ({"frame_id": mavlink.MAV_FRAME_LOCAL_FRD}, FRAME_ID),  # heading-relative: not north
        ({"child": mavlink.MAV_FRAME_BODY_NED}, FRAME_ID),
        ({"v": [np.nan, 0.0, 0.0]}, NON_FINITE),
        ({"q": [0.0, 0.0, 0.0, 0.0]}, "out_of_range"),
    ],
)
def test_bad_odometry_rejected(kwargs, kind):
    with pytest.raises(MessageRejected) as info:
        state_from_odometry(odometry(**kwargs))
    assert info.value.kind == kind


def test_local_position_with_attitude_quaternion_and_odometry_preference():
    telemetry = TelemetryAssembler()
    q = frames.euler_to_quat_wxyz(*EULER)
    v_ned = frames.euler_to_rotation(*EULER) @ V_BODY
    lpn = mavlink.MAVLink_local_position_ned_message(0, *P_NED, *v_ned)
    assert telemetry.update(lpn, 0.0) is None  # no attitude yet
    telemetry.update(mavlink.MAVLink_attitude_quaternion_message(0, *q, *RATES), 0.0)
    assert np.allclose(telemetry.update(lpn, 0.01), expected_state())
    assert telemetry.update(odometry(), 0.02) is not None
    assert telemetry.update(lpn, 0.1) is None  # ODOMETRY is fresh: one source only
    assert telemetry.update(lpn, 1.0) is not None  # ODOMETRY stopped: back to LOCAL_POSITION_NED


def test_frames_go_out_as_mavlink2_with_our_ids():
    data = Encoder(7, 191).encode(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
    assert data[0] == 0xFD
    msg = FrameParser().feed(data)[0]
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (7, 191)
