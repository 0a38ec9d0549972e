"""px4_like_vehicle: the PX4-like vehicle (px4_like.py) as a process on 127.0.0.1 UDP, for rehearsal.

A ROS node for its parameters (so the launcher configures it from the same profile file as every
other node) and, with `follow_target_until_offboard`, for /q2p/target/odom: the vehicle is carried
along with the X8 until the bridge has it armed in OFFBOARD (px4_like.py, "Carried"). It publishes
no topic: the bridge publishes the platform's odometry from this vehicle's MAVLink telemetry. The vehicle runs in its own thread on the wall clock:
read the socket, answer commands, integrate to now, send what is due (PX4's onboard streams at
PX4's rates, px4_like.py), sleep until the next step. Its clock, the one in its messages' time_boot_ms
and TIMESYNC, is the monotonic time since the node started (a starved loop drops what fell due meanwhile).
By default it plays PX4 SITL's side of the offboard link: it sends to udp 127.0.0.1:14540, where
the bridge listens (`udpin:127.0.0.1:14540`), and answers whoever replies.
"""

from __future__ import annotations

import select
import threading
import time

from q2p_msgs_py.params import dataclass_param_names, dataclass_params
from q2p_msgs_py.validation import MessageRejected, RejectionCounter
from q2p_runtime.node_utils import Param, ParameterError, Q2pNode, declare_parameters, run_node
from q2p_vehicle.params import QuadParams, vehicle_params

from q2p_msgs_py import contract, convert, frames

from .mavlink_io import ConnectionStringError, MavlinkLink, open_transport
from .px4_like import Px4LikeConfig, Px4LikeVehicle

_DEFAULTS = Px4LikeConfig()


def _enu(vector_ned) -> list[float]:
    return [float(c) + 0.0 for c in frames.ned_to_enu_vector(vector_ned)]  # + 0.0: no -0.0 default


# Px4LikeConfig's own parameters (its defaults, descriptions and ranges), and the start state in
# map ENU as every other node takes it (defaults: Px4LikeConfig's NED ones, converted).
PARAMS = [
    Param("connection", "udpout:127.0.0.1:14540", "MAVLink link (loopback only): udpout/udpin:127.0.0.1:PORT"),
    *dataclass_params(_DEFAULTS),
    Param("initial_position_enu_m", _enu(_DEFAULTS.initial_position_ned), "start position in map ENU [m]"),
    Param("initial_yaw_enu_rad", float(frames.euler_ned_frd_to_enu_flu(0.0, 0.0, _DEFAULTS.initial_yaw_rad)[2]),
          "start heading, ENU yaw [rad] (pi/2 = north)", -7.0, 7.0),
    Param("initial_velocity_enu_mps", _enu(_DEFAULTS.initial_velocity_ned),
          "start velocity in map ENU [m/s]; non-zero: carried at it (level) until released"),
    Param("ground_altitude_m", -_DEFAULTS.ground_down_m + 0.0, "ENU height of the ground [m]", -1000.0, 10000.0),
    Param("follow_target_until_offboard", False,
          "carry the vehicle with /q2p/target/odom (position, heading, velocity) until armed in OFFBOARD"),
] + vehicle_params()


def config_from_values(v: dict) -> Px4LikeConfig:
    if len(v["initial_position_enu_m"]) != 3:
        raise ParameterError("parameter 'initial_position_enu_m' needs 3 values (east, north, up)")
    if len(v["initial_velocity_enu_mps"]) != 3:
        raise ParameterError("parameter 'initial_velocity_enu_mps' needs 3 values (east, north, up)")
    p_ned = frames.enu_to_ned_position(v["initial_position_enu_m"])
    v_ned = frames.enu_to_ned_vector(v["initial_velocity_enu_mps"])
    _, _, yaw_ned = frames.euler_enu_flu_to_ned_frd(0.0, 0.0, v["initial_yaw_enu_rad"])
    try:
        return Px4LikeConfig(
            **{name: v[name] for name in dataclass_param_names(Px4LikeConfig)},
            initial_position_ned=tuple(float(c) for c in p_ned), initial_yaw_rad=float(yaw_ned),
            initial_velocity_ned=tuple(float(c) for c in v_ned),
            ground_down_m=-float(v["ground_altitude_m"]),
        )
    except ValueError as exc:
        raise ParameterError(f"px4_like_vehicle parameters: {exc}") from exc


def declared_params() -> list[Param]:
    """Every parameter this node declares (the launcher checks `--set` against them, ROS-free)."""
    return list(PARAMS)


class Px4LikeNode(Q2pNode):
    def __init__(self):
        super().__init__("px4_like_vehicle")
        v = declare_parameters(self, declared_params())
        self.vehicle = Px4LikeVehicle(config_from_values(v), QuadParams.from_values(v))
        try:
            transport = open_transport(v["connection"], allow_remote=False)
        except (ConnectionStringError, OSError) as exc:
            raise ParameterError(f"parameter 'connection' = {v['connection']!r}: {exc}") from exc
        self.link = MavlinkLink(transport, v["system_id"], v["component_id"])
        self._lock = threading.Lock()  # the vehicle is shared by the loop thread and ROS callbacks
        self.rejections = RejectionCounter(self.get_logger().warning)
        if v["follow_target_until_offboard"]:
            self._target_sub = self.create_subscription(
                contract.TARGET_ODOM.msg_type, contract.TARGET_ODOM.name, self._on_target_odom,
                contract.TARGET_ODOM.qos.to_ros(),
            )
        self._running = True
        self._thread = threading.Thread(target=self._loop, name="px4_like", daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"PX4-like vehicle on {v['connection']} at ENU {v['initial_position_enu_m']}, mode {self.vehicle.mode_name}"
        )

    def _on_target_odom(self, msg) -> None:
        try:
            x_ned, _ = convert.state_ned_from_odometry(msg)
        except MessageRejected as exc:
            self.rejections.reject("target odometry", exc)
            return
        v_ned = frames.velocity_world_from_state_ned(x_ned)
        with self._lock:
            still_carried = self.vehicle.carry(x_ned[frames.POS], v_ned, float(x_ned[frames.YAW]))
        if not still_carried:
            self.destroy_subscription(self._target_sub)
            self.get_logger().info("released from the target: flying on its own")

    def _loop(self) -> None:
        t0 = time.monotonic()
        dt = self.vehicle.config.sim_dt_s
        fileno = self.link.transport.fileno()
        seen = (None, None)
        errors = 0
        while self._running:
            now_s = time.monotonic() - t0
            try:
                with self._lock:
                    for msg in self.link.receive():
                        for reply in self.vehicle.handle(msg, now_s):
                            self.link.send(reply)
                    for msg in self.vehicle.advance(now_s):
                        self.link.send(msg)
            except Exception as exc:  # noqa: BLE001 - the vehicle keeps flying whatever it is sent
                errors += 1
                if errors == 1 or errors % 1000 == 0:
                    self.get_logger().warning(f"vehicle loop error ({errors} so far): {exc!r}")
            now_seen = (self.vehicle.mode_name, self.vehicle.armed)
            if now_seen != seen:
                self.get_logger().info(f"mode {now_seen[0]}, armed {now_seen[1]}")
                seen = now_seen
            wait_s = max(0.0, dt - (time.monotonic() - t0 - now_s))
            if fileno is not None:
                select.select([fileno], [], [], wait_s)
            else:
                time.sleep(wait_s)

    def destroy_node(self):
        self._running = False
        self._thread.join(1.0)
        self.link.close()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(Px4LikeNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
