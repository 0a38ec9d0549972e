"""mavlink_bridge_node: the platform in the field. Takes the MPC's motor command and plan, flies PX4 in
OFFBOARD with body-rate + thrust setpoints, publishes the autopilot's odometry as /q2p/platform/odom.

Thin: parameters, topics and the MAVLink socket here; everything else in BridgeCore (bridge.py).
Runs on the wall clock (the field has no clock owner): ages and timeouts on a steady clock, stamps
from the node clock. Exits with code 3 when no autopilot heartbeat arrives within
`startup_heartbeat_timeout_s`, naming the connection, so the launcher can say so and stop.
"""

from __future__ import annotations

import select
import threading
import time

from q2p_msgs_py.status import BridgeStatus, FaultCounts
from q2p_msgs_py.validation import MessageRejected, RejectionCounter
from q2p_runtime.node_utils import Param, ParameterError, Q2pNode, declare_parameters, run_node, steady_clock

from q2p_msgs_py import contract, convert

from . import offboard as hs
from .bridge import BridgeConfig, BridgeCore
from .mavlink_io import ConnectionStringError, MavlinkLink, open_transport

EXIT_NO_AUTOPILOT = 3

def declared_params() -> list[Param]:
    """Every parameter this node declares (the launcher checks `--set` against them, ROS-free)."""
    return BridgeConfig.params()


def config_from_values(values: dict) -> BridgeConfig:
    try:
        return BridgeConfig.from_values(values)
    except ValueError as exc:  # a combination the ranges do not catch (ParameterError names its own)
        raise ParameterError(f"bridge parameters: {exc}") from exc


class MavlinkBridgeNode(Q2pNode):
    def __init__(self):
        super().__init__("mavlink_bridge")
        v = self.cfg = config_from_values(declare_parameters(self, declared_params()))
        self.core = BridgeCore(v)
        try:
            transport = open_transport(v.connection, v.allow_remote_host)
        except (ConnectionStringError, OSError) as exc:
            raise ParameterError(f"parameter 'connection' = {v.connection!r}: {exc}") from exc
        self.link = MavlinkLink(transport, v.system_id, v.component_id)
        self.rejections = RejectionCounter(self.get_logger().warning)
        self._start_s = time.monotonic()
        self._last_state = ""

        self.odom_pub = self.create_publisher(
            contract.PLATFORM_ODOM.msg_type, contract.PLATFORM_ODOM.name, contract.PLATFORM_ODOM.qos.to_ros()
        )
        self.status_pub = self.create_publisher(
            contract.BRIDGE_STATUS.msg_type, contract.BRIDGE_STATUS.name, contract.BRIDGE_STATUS.qos.to_ros()
        )
        self.create_subscription(
            contract.MOTOR_COMMAND.msg_type, contract.MOTOR_COMMAND.name, self._on_motor_command,
            contract.MOTOR_COMMAND.qos.to_ros(),
        )
        self.create_subscription(
            contract.MPC_PLAN.msg_type, contract.MPC_PLAN.name, self._on_plan, contract.MPC_PLAN.qos.to_ros()
        )
        clock = steady_clock()
        # UDP: a reader thread wakes on each datagram (an rclpy timer at 200 Hz costs ~10 % of a core);
        # the core is shared with the timers below, hence the lock.
        self._lock = threading.Lock()
        self._running = True
        self._reader = None
        if transport.fileno() is not None:
            self._reader = threading.Thread(target=self._read_loop, name="mavlink_reader", daemon=True)
            self._reader.start()
        else:
            self.create_timer(1.0 / v.poll_rate_hz, self._poll, clock=clock)
        self.create_timer(1.0 / v.setpoint_rate_hz, self._tick, clock=clock)
        self.create_timer(1.0 / v.heartbeat_rate_hz, self._heartbeat, clock=clock)
        self.create_timer(1.0 / v.status_rate_hz, self._publish_status, clock=clock)
        self._heartbeat()
        self.get_logger().info(f"MAVLink bridge on {v.connection}, allow_arm={v.handshake.allow_arm}")

    # --- ROS inputs -------------------------------------------------------------------------------
    def _on_motor_command(self, msg) -> None:
        try:
            stamp_ns, times_s, values = convert.joint_trajectory_to_controls(msg, contract.MOTOR_JOINTS)
            with self._lock:
                self.core.set_motor_command(stamp_ns, times_s, values, time.monotonic())
        except MessageRejected as exc:
            self.rejections.reject("motor_command", exc)

    def _on_plan(self, msg) -> None:
        try:
            stamp_ns, times_s, states = convert.multidof_trajectory_to_states(msg, contract.PLATFORM_STATE_JOINT)
            with self._lock:
                self.core.set_plan(stamp_ns, times_s, states, time.monotonic())
        except MessageRejected as exc:
            self.rejections.reject("mpc_plan", exc)

    # --- MAVLink ------------------------------------------------------------------------------
    def _read_loop(self) -> None:
        fileno = self.link.transport.fileno()
        while self._running:
            try:
                select.select([fileno], [], [], 0.1)
            except (OSError, ValueError):
                return  # the socket was closed: the node is going down
            if self._running:
                self._poll()

    def _poll(self) -> None:
        states = []
        with self._lock:
            try:
                msgs = self.link.receive(self.cfg.target_system)
            except Exception as exc:  # noqa: BLE001 - a link error must not stop the bridge
                self.rejections.reject("mavlink", MessageRejected("link", "transport", str(exc)))
                return
            # One receive time per read, taken after it: every message read was in by then (an
            # earlier time could make a delay negative and the autopilot clock offset too small).
            now_s = time.monotonic()
            stamp_ns = self.get_clock().now().nanoseconds
            for m in msgs:
                try:
                    x = self.core.on_message(m, now_s, stamp_ns)
                except MessageRejected as exc:
                    self.rejections.reject(f"MAVLink {m.get_type()}", exc)
                    continue
                if x is not None:
                    states.append((x, self.core.last_state_stamp_ns))
        frame = contract.PLATFORM_BODY_FRAME if self.core.flying_mpc_commands else contract.PLATFORM_HELD_FRAME
        for x, stamp_ns in states:
            self.odom_pub.publish(convert.odometry_from_state_ned(x, stamp_ns, frame))

    def _check_startup(self, now_s: float) -> None:
        timeout_s = self.cfg.startup_heartbeat_timeout_s
        if self.exit_code is not None or timeout_s <= 0 or self.core.handshake.vehicle.heartbeat_s is not None:
            return
        if now_s - self._start_s > timeout_s:
            reason = (
                f"no autopilot HEARTBEAT from system {self.cfg.target_system} on "
                f"{self.cfg.connection} within {timeout_s:.1f} s: is the autopilot connected?"
            )
            self.get_logger().error(reason)
            self.request_exit(EXIT_NO_AUTOPILOT, reason)

    def _tick(self) -> None:
        now_s = time.monotonic()
        with self._lock:
            for m in self.core.tick(now_s, self.get_clock().now().nanoseconds):
                self.link.send(m)
        self._check_startup(now_s)
        if self.core.handshake.state != self._last_state:
            self.get_logger().info(f"offboard state: {self.core.handshake.state}")
            self._last_state = self.core.handshake.state
            self._publish_status()

    def _heartbeat(self) -> None:
        with self._lock:
            self.link.send(self.core.heartbeat())

    def publish_final_status(self, reason: str) -> None:
        self._publish_status(message=f"stopped: {reason}")

    def _publish_status(self, message: str = "") -> None:
        now_s = time.monotonic()
        with self._lock:
            values = self.core.status(now_s)
            engaged = self.core.handshake.engaged
        stats = self.link.parser.stats
        values.update(
            mavlink_frames=stats.frames, mavlink_bad_frames=stats.bad_frames, mavlink_parser_resets=stats.errors,
            mavlink_sent=self.link.sent, connection=self.cfg.connection,
        )
        values.update(self.rejections.as_dict())
        # The typed part (q2p_msgs_py.status): the report's tracking window is the engaged one.
        values.update(BridgeStatus(engaged=engaged, counts=FaultCounts(rejected_total=self.rejections.total)).values())
        if values["heartbeat_lost"] or values["state"] in (hs.REFUSED, hs.LEFT_OFFBOARD):
            level, text = convert.LEVEL_ERROR, f"{values['state']}, heartbeat lost: {values['heartbeat_lost']}"
        elif values["failsafe_action"] in ("hover", "mode"):
            level, text = convert.LEVEL_WARN, f"failsafe {values['failsafe_action']}: {values['failsafe_reason']}"
        else:
            level, text = convert.LEVEL_OK, values["state"]
        text = message or text
        self.status_pub.publish(
            self.status_bytes("mavlink_bridge", values, self.get_clock().now().nanoseconds, level, text)
        )

    def destroy_node(self):
        self._running = False
        if self._reader is not None:
            self._reader.join(1.0)
        self.link.close()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(MavlinkBridgeNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
