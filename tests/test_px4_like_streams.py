"""The PX4-like vehicle streams what PX4 streams on an onboard link, at PX4's default rates
(px4_like.py, the table), and a ground-station library used as a new user would use it (pymavlink's
mavutil on udpin) reads Euler attitude from it. Rates are counted against the vehicle's own clock
(a simulated one, or the messages' time_boot_ms), never the wall clock, so a loaded machine does not
change them."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest
from pymavlink import mavutil
from q2p_mavlink_bridge.mavlink_io import Encoder, FrameParser
from q2p_mavlink_bridge.px4_like import ONBOARD_STREAM_RATES_HZ, Px4LikeConfig, Px4LikeVehicle, ned_to_global
from q2p_vehicle.params import QuadParams
from ros_harness import NodeProcess

from q2p_msgs_py import frames

QUAD = QuadParams()
SPEED_MPS = 18.0


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SimulatedLink:
    """The vehicle on a simulated clock, its messages sent as real UDP datagrams to a ground station
    on 127.0.0.1; after every 10 ms of vehicle time the ground station reads what is waiting, so the
    socket never overflows however slow the machine is."""

    def __init__(self, vehicle: Px4LikeVehicle, gcs_port: int):
        self.vehicle = vehicle
        self.encoder = Encoder(vehicle.config.system_id, vehicle.config.component_id)
        self.parser = FrameParser()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.gcs_address = ("127.0.0.1", gcs_port)
        self.t_s = 0.0

    def run(self, duration_s: float, step_s: float = 0.001):
        """Advances the vehicle; yields after every 10 ms so the caller can read."""
        steps = int(round(duration_s / step_s))
        for i in range(1, steps + 1):
            self.t_s = round(self.t_s + step_s, 9)
            self._answer()
            for m in self.vehicle.advance(self.t_s):
                self.sock.sendto(self.encoder.encode(m), self.gcs_address)
            if i % 10 == 0 or i == steps:
                yield self.t_s

    def _answer(self):
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            for msg in self.parser.feed(data, whole_frames=True):
                for reply in self.vehicle.handle(msg, self.t_s):
                    self.sock.sendto(self.encoder.encode(reply), self.gcs_address)

    def close(self):
        self.sock.close()


def drain(gcs, into: list, t_s: float):
    while (m := gcs.recv_match(blocking=False)) is not None:
        if m.get_type() != "BAD_DATA":
            into.append((t_s, m))


def test_a_ground_station_gets_euler_attitude_and_the_timesync_answer():
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")  # as a new user would
    vehicle = Px4LikeVehicle(Px4LikeConfig(start_armed=True, initial_mode="hold", initial_yaw_rad=0.7), QUAD)
    vehicle.x_ned[6] = 0.3  # a gust has rolled it: hold levels it again
    link = SimulatedLink(vehicle, port)
    try:
        run = link.run(2.0)
        next(run)
        assert gcs.wait_heartbeat(timeout=5) is not None
        assert gcs.messages["HEARTBEAT"].autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
        att = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=5)
        assert att is not None
        seen = gcs.messages["ATTITUDE"]
        print(f"ATTITUDE roll {seen.roll:.3f} pitch {seen.pitch:.3f} yaw {seen.yaw:.3f} rad")
        assert seen.roll == pytest.approx(0.3, abs=0.01) and seen.yaw == pytest.approx(0.7, abs=1e-3)
        # The Euler angles are the quaternion's, at the same sample time, all along.
        received = []
        for t_s in run:
            drain(gcs, received, t_s)
        pairs = 0
        quats = {m.time_boot_ms: m for _, m in received if m.get_type() == "ATTITUDE_QUATERNION"}
        for _, m in received:
            if m.get_type() == "ATTITUDE" and m.time_boot_ms in quats:
                q = quats[m.time_boot_ms]
                assert np.allclose(frames.quat_to_euler([q.q1, q.q2, q.q3, q.q4]), [m.roll, m.pitch, m.yaw], atol=1e-5)
                pairs += 1
        assert pairs > 50
        assert abs(gcs.messages["ATTITUDE"].roll) < 0.05  # levelled by the hold
        # TIMESYNC as PX4 answers it: tc1 = its clock in ns at the answer, ts1 echoed.
        gcs.mav.timesync_send(0, 123456789)
        answer = None
        for _t_s in link.run(0.05):
            answer = answer or gcs.recv_match(type="TIMESYNC", condition="TIMESYNC.tc1 != 0", blocking=False)
        assert answer is not None and answer.ts1 == 123456789
        assert 2.0e9 < answer.tc1 <= 2.002e9  # answered within the first ms of vehicle time after 2 s
    finally:
        link.close()
        gcs.close()


def test_streams_and_rates_are_pxs_onboard_defaults_on_the_vehicles_clock():
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
    config = Px4LikeConfig(initial_position_ned=(0.0, 0.0, -30.0), initial_velocity_ned=(SPEED_MPS, 0.0, 0.0))
    link = SimulatedLink(Px4LikeVehicle(config, QUAD), port)
    duration_s = 10.0
    received = []
    try:
        for t_s in link.run(duration_s):
            drain(gcs, received, t_s)
    finally:
        link.close()
        gcs.close()
    counts: dict[str, int] = {}
    for _, m in received:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    rates = {name: counts.get(name, 0) / duration_s for name in [*ONBOARD_STREAM_RATES_HZ, "HEARTBEAT"]}
    print("rates on the vehicle's clock [Hz]: " + ", ".join(f"{k} {v:.1f}" for k, v in rates.items()))
    for name, hz in {**ONBOARD_STREAM_RATES_HZ, "HEARTBEAT": 1.0}.items():
        assert rates[name] == pytest.approx(hz, rel=0.02, abs=0.11), name
    # Each message's time is the vehicle's clock at the sample it carries: carried north at 18 m/s
    # from 0, the position it reports is 18 m/s x its time, and that time is at most one physics
    # step (4 ms) before it was sent (t_s: read within 10 ms of sending).
    for t_s, m in received:
        kind = m.get_type()
        if kind in ("LOCAL_POSITION_NED", "ODOMETRY", "GLOBAL_POSITION_INT", "ALTITUDE", "ATTITUDE"):
            sample_s = m.time_usec * 1e-6 if hasattr(m, "time_usec") else m.time_boot_ms * 1e-3
            assert t_s - 0.015 <= sample_s <= t_s + 1e-9, (kind, sample_s, t_s)
        if kind in ("LOCAL_POSITION_NED", "ODOMETRY"):
            sample_s = m.time_usec * 1e-6 if kind == "ODOMETRY" else m.time_boot_ms * 1e-3
            assert m.x == pytest.approx(SPEED_MPS * sample_s, abs=1e-3 if kind == "ODOMETRY" else 0.02)
        if kind == "GLOBAL_POSITION_INT":
            lat, lon, alt = ned_to_global([SPEED_MPS * m.time_boot_ms * 1e-3, 0.0, -30.0], config.origin_lat_deg,
                                          config.origin_lon_deg, config.origin_alt_m)
            assert (m.lat, m.lon, m.alt, m.relative_alt, m.vx) == pytest.approx(
                (lat * 1e7, lon * 1e7, alt * 1e3, 30000, 1800), abs=1.0)
        if kind == "TIMESYNC":
            assert m.tc1 == 0 and round((t_s - 0.010) * 1e9) <= m.ts1 <= round(t_s * 1e9)  # a request, at sending
    ext = [m for _, m in received if m.get_type() == "EXTENDED_SYS_STATE"]
    assert ext[-1].landed_state == mavutil.mavlink.MAV_LANDED_STATE_IN_AIR  # carried, not on the ground


def test_map_projection_is_pxs_equidistant_one():
    # 1 km north of the origin is 1000 / R rad of latitude; east shrinks with cos(latitude).
    lat, lon, alt = ned_to_global([1000.0, 0.0, -10.0], 47.0, 8.0, 400.0)
    assert lat == pytest.approx(47.0 + np.degrees(1000.0 / 6371000.0), abs=1e-9) and lon == 8.0 and alt == 410.0
    lat, lon, _ = ned_to_global([0.0, 1000.0, 0.0], 47.0, 8.0, 400.0)
    assert lon == pytest.approx(8.0 + np.degrees(1000.0 / 6371000.0 / np.cos(np.radians(47.0))), rel=1e-6)
    assert lat == pytest.approx(47.0, abs=1e-4)


NEW_USER_SCRIPT = r"""
import json, sys
from pymavlink import mavutil

gcs = mavutil.mavlink_connection("udpin:127.0.0.1:" + sys.argv[1])
gcs.wait_heartbeat(timeout=60)
gcs.recv_match(type="ATTITUDE", blocking=True, timeout=20)
att = gcs.messages["ATTITUDE"]
out = {"roll": att.roll, "pitch": att.pitch, "yaw": att.yaw, "counts": {}}
# Count for 3 s of the vehicle's clock, read from ATTITUDE's time_boot_ms.
t0 = clock = att.time_boot_ms
while clock - t0 < 3000:
    m = gcs.recv_match(blocking=True, timeout=20)
    if m is None:
        break
    if m.get_type() == "ATTITUDE":
        clock = m.time_boot_ms
    out["counts"][m.get_type()] = out["counts"].get(m.get_type(), 0) + 1
out["span_s"] = (clock - t0) / 1000.0
print(json.dumps(out))
"""


@pytest.mark.ros
def test_px4_like_vehicle_node_gives_a_new_user_euler_attitude(ros_env):
    """The node as the launcher starts it, and pymavlink in a fresh interpreter (no MAVLINK20 set:
    it finds MAVLink 2 on its own), as a new user would try it."""
    port = free_udp_port()
    vehicle = NodeProcess(
        "px4_like_vehicle", ros_env,
        {"connection": f"udpout:127.0.0.1:{port}", "initial_yaw_enu_rad": 0.5, "start_armed": True},
    )
    env = {k: v for k, v in ros_env.items() if k != "MAVLINK20"}
    with vehicle:
        done = subprocess.run([sys.executable, "-c", NEW_USER_SCRIPT, str(port)], env=env, capture_output=True,
                              text=True, timeout=180)
        assert vehicle.alive(), vehicle.output()[-2000:]
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"new user: roll {out['roll']:.3f} pitch {out['pitch']:.3f} yaw {out['yaw']:.3f} rad; "
          f"over {out['span_s']:.2f} s of the vehicle's clock: "
          + ", ".join(f"{k} {v / out['span_s']:.1f} Hz" for k, v in sorted(out["counts"].items())))
    # ENU yaw 0.5 rad (from east towards north) is NED yaw pi/2 - 0.5; level, held where it started.
    assert out["yaw"] == pytest.approx(np.pi / 2 - 0.5, abs=0.01)
    assert abs(out["roll"]) < 0.01 and abs(out["pitch"]) < 0.01
    assert out["span_s"] >= 3.0
    for name, hz in ONBOARD_STREAM_RATES_HZ.items():
        rate = out["counts"].get(name, 0) / out["span_s"]
        # On its wall-clock loop, a vehicle starved of CPU drops what fell due meanwhile (as PX4
        # would not): counted on its own clock the rate can only be lower, so the upper bound is
        # tight and the lower one loose.
        assert 0.5 * hz <= rate <= 1.1 * hz + 0.5, (name, rate)
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
