"""Topic level: the bridge node and the PX4-like vehicle as processes on 127.0.0.1 UDP, the test in
the MPC's place publishing hover motor commands and plans; garbage datagrams on the bridge's port;
no autopilot at all."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest
from q2p_mavlink_bridge.closed_loop import hover_mpc
from q2p_vehicle.params import QuadParams
from ros_harness import CONFIG_DIR, NodeProcess, Probe

from q2p_msgs_py import contract, convert

pytestmark = pytest.mark.ros


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def last_status(probe):
    msgs = probe.received(contract.BRIDGE_STATUS)
    return convert.status_values(msgs[-1]) if msgs else {}


class StandInMpc:
    """Publishes motor command + plan at 50 Hz from the newest platform odometry (hover_mpc)."""

    def __init__(self, probe: Probe, quad: QuadParams):
        self._probe = probe
        self._motor_pub = probe.publisher(contract.MOTOR_COMMAND)
        self._plan_pub = probe.publisher(contract.MPC_PLAN)
        self._mpc = hover_mpc(quad)
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        times = np.arange(10) * 0.02
        while not self._stop:
            odoms = self._probe.received(contract.PLATFORM_ODOM)
            x = convert.state_ned_from_odometry(odoms[-1])[0] if odoms else None
            motors, rates = self._mpc(time.monotonic(), x)
            stamp_ns = self._probe.node.get_clock().now().nanoseconds
            states = np.zeros((10, 12))
            states[:, 9:12] = rates
            if x is not None:
                states[:, :9] = x[:9]
            self._motor_pub.publish(
                convert.controls_to_joint_trajectory(times, np.tile(motors, (10, 1)), contract.MOTOR_JOINTS, stamp_ns)
            )
            self._plan_pub.publish(
                convert.states_to_multidof_trajectory(times, states, stamp_ns, contract.PLATFORM_STATE_JOINT)
            )
            time.sleep(0.02)

    def stop(self):
        self._stop = True
        self._thread.join(1.0)


def wait_status(probe, predicate, timeout_s, procs):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        status = last_status(probe)
        if status and predicate(status):
            return status
        for p in procs:
            assert p.alive(), p.output()[-3000:]
        time.sleep(0.05)
    raise AssertionError(f"status never matched; last {last_status(probe)}\n" + procs[0].output()[-3000:])


def test_arms_enters_offboard_after_the_stream_and_holds_hover(ros_env):
    port = free_udp_port()
    quad = QuadParams()
    # The rehearsal profile's parameters, on a port of this test's own and with no target to follow.
    profile = CONFIG_DIR / "rehearsal.yaml"
    vehicle = NodeProcess(
        "px4_like_vehicle", ros_env,
        {"connection": f"udpout:127.0.0.1:{port}", "follow_target_until_offboard": False,
         "initial_velocity_enu_mps": [0.0, 0.0, 0.0]},
        params_file=profile,
    )
    bridge = NodeProcess(
        "mavlink_bridge_node", ros_env,
        {"connection": f"udpin:127.0.0.1:{port}", "startup_heartbeat_timeout_s": 20.0},
        params_file=profile,
    )
    with Probe(env=ros_env) as probe, vehicle, bridge:
        probe.listen(contract.BRIDGE_STATUS)
        probe.listen(contract.PLATFORM_ODOM)
        mpc = StandInMpc(probe, quad)
        try:
            status = wait_status(probe, lambda s: s["state"] == "engaged", 40.0, [bridge, vehicle])
            assert status["armed"] is True and status["autopilot_mode"] == "OFFBOARD"
            print(f"OFFBOARD requested after {status['stream_s_at_offboard_request']} s of setpoints")
            assert status["stream_s_at_offboard_request"] >= 1.0
            assert status["offboard_requests"] >= 1 and status["arm_requests"] >= 1
            # Hover in OFFBOARD, the stand-in MPC's commands passed through: the next 150 odometry
            # messages (3 s of the 50 Hz stream asked of the autopilot), however long the machine
            # takes to deliver them; the bound only catches a stream far slower than asked.
            first = len(probe.received(contract.PLATFORM_ODOM))
            deadline = time.monotonic() + 60.0
            while len(probe.received(contract.PLATFORM_ODOM)) < first + 150:
                assert time.monotonic() < deadline, f"{len(probe.received(contract.PLATFORM_ODOM)) - first} odometry in 60 s"
                assert bridge.alive() and vehicle.alive(), bridge.output()[-3000:]
                time.sleep(0.1)
            odoms = probe.received(contract.PLATFORM_ODOM)[first : first + 150]
            assert np.all(np.diff([convert.stamp_to_ns(m.header.stamp) for m in odoms]) > 0)  # in order
            xs = np.array([convert.state_ned_from_odometry(m)[0] for m in odoms])
            spread_m = np.max(np.abs(xs[:, :3] - xs[0, :3]), axis=0)
            print(f"hover: {len(odoms)} odometry, position spread {spread_m.round(3)} m")
            assert np.all(spread_m < 0.5)
            assert np.all(np.abs(xs[:, 6:8]) < np.radians(3.0))
            # ENU on the topic: the profile starts the vehicle at ENU (0, 0, 100).
            pos = odoms[-1].pose.pose.position
            assert pos.z == pytest.approx(100.0, abs=0.5)
            status = last_status(probe)
            assert status["state"] == "engaged" and status["failsafe_action"] == "mimic"
            assert status["setpoint_source"] == "mpc"

            # Garbage datagrams from another socket: the bridge stays up, engaged, on its peer.
            rng = np.random.default_rng(3)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as junk:
                for _ in range(300):
                    junk.sendto(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes(),
                                ("127.0.0.1", port))
                    time.sleep(0.002)
            time.sleep(1.0)
            assert bridge.alive()
            status = wait_status(probe, lambda s: s["mavlink_bad_frames"] > 0, 5.0, [bridge, vehicle])
            assert status["state"] == "engaged" and status["heartbeat_lost"] is False
        finally:
            mpc.stop()
        # Stop the MPC: the failsafe path runs in the real node too.
        status = wait_status(probe, lambda s: s["state"] == "holding", 10.0, [bridge, vehicle])
        assert status["failsafe_reason"] == "mpc_stalled" and status["autopilot_mode"] == "LOITER"


def test_no_autopilot_exits_nonzero_and_says_so(ros_env):
    """The field profile with nobody on the other end."""
    port = free_udp_port()
    bridge = NodeProcess(
        "mavlink_bridge_node", ros_env,
        {"connection": f"udpin:127.0.0.1:{port}", "startup_heartbeat_timeout_s": 1.0},
        params_file=CONFIG_DIR / "field.yaml",
    )
    try:
        bridge.proc.wait(30.0)
    finally:
        bridge.stop()
    assert bridge.proc.returncode == 3, bridge.output()
    assert "no autopilot HEARTBEAT" in bridge.output()


def test_remote_host_refused_without_permission(ros_env):
    bridge = NodeProcess("mavlink_bridge_node", ros_env, {"connection": "udpout:192.0.2.1:14550"})
    try:
        bridge.proc.wait(30.0)
    finally:
        bridge.stop()
    assert bridge.proc.returncode == 2 and "connection" in bridge.output()
