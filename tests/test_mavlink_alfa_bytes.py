"""Real autopilot bytes: the raw MAVLink frames of the ALFA flight, rebuilt byte for byte, decoded
through the bridge's parser and telemetry path, must give the ENU poses mavros published."""

from __future__ import annotations

import bisect
import csv
import struct

import numpy as np
import pytest
from q2p_mavlink_bridge.mavlink_io import FrameParser
from q2p_mavlink_bridge.telemetry import (
    TelemetryAssembler,
    attitude_from_attitude_msg,
    state_from_local_position,
)
from q2p_target_model.flight_log import open_data_file

from q2p_msgs_py import convert

HEADER_FIELDS = 14  # columns before the payload64 words


def rebuild_frames(path):
    """(receive stamp ns, frame bytes) per row, as the data README says (plain or .gz)."""
    with open_data_file(path) as handle:
        reader = csv.reader(handle)
        header = next(reader)
        col = {name: i for i, name in enumerate(header[:HEADER_FIELDS])}
        for row in reader:
            n = int(row[col["field.len"]])
            words = [int(v) for v in row[HEADER_FIELDS:] if v != ""]
            payload = b"".join(struct.pack("<Q", w) for w in words)[:n]
            seq, sysid, compid, msgid = (
                int(row[col[f"field.{k}"]]) for k in ("seq", "sysid", "compid", "msgid")
            )
            if int(row[col["field.magic"]]) == 254:
                head = bytes([254, n, seq, sysid, compid, msgid])
            else:
                flags = int(row[col["field.incompat_flags"]]), int(row[col["field.compat_flags"]])
                head = bytes([253, n, *flags, seq, sysid, compid]) + msgid.to_bytes(3, "little")
            checksum = struct.pack("<H", int(row[col["field.checksum"]]))
            yield int(row[col["field.header.stamp"]]), head + payload + checksum


def read_odometry(path):
    with open_data_file(path) as handle:
        for row in csv.DictReader(handle):
            p = [float(row[f"field.pose.pose.position.{k}"]) for k in "xyz"]
            q = [float(row[f"field.pose.pose.orientation.{k}"]) for k in "wxyz"]
            yield int(row["field.header.stamp"]), np.array(p), np.array(q)


@pytest.fixture(scope="module")
def decoded(alfa_dir):
    parser = FrameParser()
    local_positions, attitudes = [], []
    assembler = TelemetryAssembler()
    streamed = 0
    for stamp_ns, frame in rebuild_frames(alfa_dir / "mavlink-from.csv"):
        for msg in parser.feed(frame):
            if msg.get_type() == "LOCAL_POSITION_NED":
                local_positions.append((stamp_ns, msg))
            elif msg.get_type() == "ATTITUDE":
                attitudes.append((stamp_ns, msg))
            if assembler.update(msg, stamp_ns * 1e-9) is not None:
                streamed += 1
    return parser, local_positions, attitudes, streamed


def test_every_rebuilt_frame_decodes(decoded):
    parser, local_positions, attitudes, _ = decoded
    assert parser.stats.bad_frames == 0 and parser.stats.errors == 0
    assert parser.stats.frames == 26183
    assert len(local_positions) == 544 and len(attitudes) == 328


def test_poses_match_mavros_odometry(decoded, alfa_dir):
    _, local_positions, attitudes, streamed = decoded
    lp_stamps = np.array([s for s, _ in local_positions])
    att_stamps = [s for s, _ in attitudes]
    pos_err_m, att_err_deg, paired = [], [], 0
    for stamp_ns, p_enu_ref, q_enu_ref in read_odometry(alfa_dir / "mavros-local_position-odom.csv"):
        j = bisect.bisect_right(att_stamps, stamp_ns) - 1
        if j < 0:
            continue  # mavros held an attitude from before the recording started
        lp = local_positions[int(np.argmin(np.abs(lp_stamps - stamp_ns)))][1]
        x_ned = state_from_local_position(lp, attitude_from_attitude_msg(attitudes[j][1]))
        odom = convert.odometry_from_state_ned(x_ned, stamp_ns)  # the bridge's publishing path
        pose = odom.pose.pose
        p_enu = np.array([pose.position.x, pose.position.y, pose.position.z])
        q_enu = np.array([pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z])
        pos_err_m.append(np.max(np.abs(p_enu - p_enu_ref)))
        dot = min(1.0, abs(float(np.dot(q_enu, q_enu_ref / np.linalg.norm(q_enu_ref)))))
        att_err_deg.append(np.degrees(2.0 * np.arccos(dot)))
        paired += 1
    print(f"paired {paired} rows: max position error {max(pos_err_m):.2e} m, "
          f"max attitude error {max(att_err_deg):.2e} deg")
    assert paired == 543
    assert max(pos_err_m) < 1e-3
    assert max(att_err_deg) < 0.01
    # The streaming path forms one state per LOCAL_POSITION_NED once an attitude is known.
    first_att = att_stamps[0]
    assert streamed == int(np.sum(lp_stamps > first_att))


def test_wrong_frame_would_be_caught(decoded):
    """The comparison can fail: NED read as if it were ENU is metres off."""
    _, local_positions, attitudes, _ = decoded
    lp = local_positions[100][1]
    x_ned = state_from_local_position(lp, attitude_from_attitude_msg(attitudes[50][1]))
    assert np.max(np.abs(x_ned[:3] - np.array([lp.y, lp.x, -lp.z]))) > 1.0
