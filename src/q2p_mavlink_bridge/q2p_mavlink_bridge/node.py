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

from q2p_msgs_py.node_utils import Param, ParameterError, Q2pNode, declare_parameters, run_node, steady_clock
from q2p_msgs_py.validation import MessageRejected, RejectionCounter
from q2p_quad_sim.params import QuadParams, vehicle_params

from q2p_msgs_py import contract, convert

from . import offboard as hs
from .bridge import STAMP_SOURCES, BridgeConfig, BridgeCore
from .failsafe import FailsafeConfig
from .mavlink_io import ConnectionStringError, MavlinkLink, open_transport
from .px4_modes import FAILSAFE_MODES
from .thrust_map import THRUST_MAP_KINDS, ThrustMap

EXIT_NO_AUTOPILOT = 3

PARAMS = [
    Param("connection", "udpin:127.0.0.1:14540",
          "MAVLink link: udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or serial:/dev/DEVICE:BAUD"),
    Param("allow_remote_host", False, "allow a non-loopback host in `connection` (the field link)"),
    Param("system_id", 1, "this bridge's MAVLink system id", 1, 255),
    Param("component_id", 191, "this bridge's MAVLink component id (191 = onboard computer)", 1, 255),
    Param("target_system", 1, "the autopilot's system id", 1, 255),
    Param("target_component", 1, "the autopilot's component id", 1, 255),
    Param("setpoint_rate_hz", 50.0, "SET_ATTITUDE_TARGET rate [Hz] (PX4 needs > 2 Hz; >= 50 here)", 50.0, 500.0),
    Param("telemetry_rate_hz", 50.0, "rate asked of the autopilot for ODOMETRY/ATTITUDE_QUATERNION/"
          "LOCAL_POSITION_NED [Hz]", 1.0, 500.0),
    Param("poll_rate_hz", 200.0, "how often a tcp/serial link is read [Hz] (UDP is read as datagrams arrive)",
          10.0, 2000.0),
    Param("heartbeat_rate_hz", 1.0, "this bridge's HEARTBEAT rate [Hz]", 0.2, 10.0),
    Param("status_rate_hz", 2.0, "/q2p/bridge/status rate [Hz] (also sent on every state change)", 0.1, 50.0),
    Param("startup_heartbeat_timeout_s", 15.0,
          "exit (code 3) if no autopilot HEARTBEAT arrives within this [s]; 0 waits forever", 0.0, 3600.0),
    Param("stream_before_offboard_s", 1.5, "setpoints streamed before OFFBOARD is requested [s] (> 1 s)",
          1.01, 60.0),
    Param("allow_arm", False, "the bridge may arm the vehicle (else it waits for the pilot)"),
    Param("require_mpc_for_offboard", True, "request OFFBOARD only while MPC commands are fresh"),
    Param("command_retry_s", 0.5, "a refused or unanswered command is sent again after [s]", 0.05, 10.0),
    Param("max_command_attempts", 10, "attempts before the handshake gives up (state `refused`)", 1, 1000),
    Param("command_timeout_s", FailsafeConfig.command_timeout_s, "MPC command older than this -> level hover "
          "setpoint [s]", 0.005, 10.0),
    Param("mode_timeout_s", 1.0, "MPC command older than this -> request failsafe_mode [s]", 0.01, 60.0),
    Param("heartbeat_timeout_s", 1.5, "autopilot heartbeat older than this is reported lost [s] "
          "(PX4 sends 1 Hz)", 0.5, 60.0),
    Param("failsafe_mode", "hold", "mode requested on a stalled MPC or a geofence breach",
          choices=tuple(FAILSAFE_MODES)),
    Param("geofence_half_width_m", 100.0, "geofence box half-size north/east around the engagement point [m]",
          1.0, 10000.0),
    Param("geofence_half_height_m", 30.0, "geofence box half-size down around the engagement point [m]",
          0.5, 10000.0),
    Param("thrust_map", "linear", "motor fractions -> PX4 thrust: linear or sqrt (thrust_map.py)",
          choices=THRUST_MAP_KINDS),
    Param("px4_hover_thrust", 0.5, "PX4's normalized hover thrust (MPC_THR_HOVER)", 0.05, 0.95),
    Param("thrust_min", 0.05, "lowest normalized thrust sent", 0.0, 1.0),
    Param("thrust_max", 0.95, "highest normalized thrust sent", 0.0, 1.0),
    Param("rate_lookahead_s", 0.05, "body rates are taken this far ahead in the MPC plan [s]; > 0, since "
          "the plan starts at the measured state (bridge.py)", 0.005, 0.5),
    Param("attitude_gain_per_s", 0.0, "rate correction towards the plan's attitude [1/s]; 0 = pure rates",
          0.0, 20.0),
    Param("max_rate_radps", 3.5, "body-rate setpoints are clipped to +- this [rad/s]", 0.1, 20.0),
    Param("stamp_source", "autopilot", "odometry stamps: the autopilot's sample time mapped to this clock, "
          "or the receive time (bridge.py, 'State stamps')", choices=STAMP_SOURCES),
    Param("clock_window_s", 2.0, "the autopilot clock offset is the minimum delay over this window [s]",
          0.1, 60.0),
] + vehicle_params()  # the MPC's model: its hover fraction anchors the thrust map


def config_from_values(v: dict) -> BridgeConfig:
    quad = QuadParams.from_values(v)
    try:
        return BridgeConfig(
            system_id=v["system_id"], component_id=v["component_id"],
            target_system=v["target_system"], target_component=v["target_component"],
            telemetry_rate_hz=v["telemetry_rate_hz"], rate_lookahead_s=v["rate_lookahead_s"],
            max_rate_radps=v["max_rate_radps"],
            attitude_gain_per_s=v["attitude_gain_per_s"],
            stamp_source=v["stamp_source"], clock_window_s=v["clock_window_s"],
            thrust_map=ThrustMap(quad.hover_fraction, v["px4_hover_thrust"], v["thrust_map"],
                                 v["thrust_min"], v["thrust_max"]),
            handshake=hs.HandshakeConfig(v["stream_before_offboard_s"], v["allow_arm"],
                                         v["require_mpc_for_offboard"], v["command_retry_s"],
                                         v["max_command_attempts"]),
            failsafe=FailsafeConfig(v["command_timeout_s"], v["mode_timeout_s"], v["heartbeat_timeout_s"],
                                    v["geofence_half_width_m"], v["geofence_half_height_m"], v["failsafe_mode"]),
        )
    except ValueError as exc:
        raise ParameterError(f"bridge parameters: {exc}") from exc


def declared_params() -> list[Param]:
    """Every parameter this node declares (the launcher checks `--set` against them, ROS-free)."""
    return list(PARAMS)


class MavlinkBridgeNode(Q2pNode):
    def __init__(self):
        super().__init__("mavlink_bridge")
        v = declare_parameters(self, declared_params())
        self._values = v
        self.core = BridgeCore(config_from_values(v))
        try:
            transport = open_transport(v["connection"], v["allow_remote_host"])
        except (ConnectionStringError, OSError) as exc:
            raise ParameterError(f"parameter 'connection' = {v['connection']!r}: {exc}") from exc
        self.link = MavlinkLink(transport, v["system_id"], v["component_id"])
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
            self.create_timer(1.0 / v["poll_rate_hz"], self._poll, clock=clock)
        self.create_timer(1.0 / v["setpoint_rate_hz"], self._tick, clock=clock)
        self.create_timer(1.0 / v["heartbeat_rate_hz"], self._heartbeat, clock=clock)
        self.create_timer(1.0 / v["status_rate_hz"], self._publish_status, clock=clock)
        self._heartbeat()
        self.get_logger().info(f"MAVLink bridge on {v['connection']}, allow_arm={v['allow_arm']}")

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
                msgs = self.link.receive(self._values["target_system"])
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
        timeout_s = self._values["startup_heartbeat_timeout_s"]
        if self.exit_code is not None or timeout_s <= 0 or self.core.handshake.vehicle.heartbeat_s is not None:
            return
        if now_s - self._start_s > timeout_s:
            reason = (
                f"no autopilot HEARTBEAT from system {self._values['target_system']} on "
                f"{self._values['connection']} within {timeout_s:.1f} s: is the autopilot connected?"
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
        stats = self.link.parser.stats
        values.update(
            mavlink_frames=stats.frames, mavlink_bad_frames=stats.bad_frames, mavlink_parser_resets=stats.errors,
            mavlink_sent=self.link.sent, connection=self._values["connection"],
        )
        values.update(self.rejections.as_dict())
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
