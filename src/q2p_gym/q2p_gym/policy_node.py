"""policy_node: a trained policy (ONNX) in the scenario player's place on /q2p/policy/command (thin:
parameters, timers, conversions; the computation is q2p_gym.policy.PolicyPilot).

`q2p-launch --policy PATH.onnx` starts it in the scenario_player slot (node name scenario_player,
the player's parameter files and rules: it declares the player's parameters and uses horizon_s,
state_rate_hz, lockstep_timeout_s, control_rate_hz of them) with policy_path set. The task's
targets are its own parameters (the env draws them at reset; here they are given).

Time: with use_sim_time, on each /clock tick t_k it waits (bounded) for the X8's odometry of that
tick, then publishes the command stamped t_k: every action_period_s (the model's metadata) a new
action from the observation of that odometry, held between, as Q2pEnv.step holds it; a repeated
tick re-sends. Otherwise a wall timer at control_rate_hz, which must divide the action period.
Its status (/q2p/scenario/status, the player's) carries the task's return so far.
"""

from __future__ import annotations

import math

import numpy as np
from q2p_msgs_py.node_utils import (
    Param,
    ParameterError,
    Q2pNode,
    declare_parameters,
    run_node,
    steady_clock,
    uses_sim_time,
    watchdog_period_s,
)
from q2p_msgs_py.validation import MessageRejected, RejectionCounter
from q2p_target_model.scenario_node import PARAMS as PLAYER_PARAMS

from q2p_msgs_py import contract, convert, lockstep
from q2p_target_model import scenarios

from . import policy as policy_core

NODE_NAME = "scenario_player"  # the slot it takes (launch.py --policy)
_STATUS_PERIOD_S = 0.5

PARAMS = [p for p in PLAYER_PARAMS] + [
    Param("policy_path", "", "the exported policy (.onnx with q2p_gym metadata, scripts/train_policy.py)"),
    Param("tick_period_s", 0.02, "lock-step tick (quad_sim's tick_period_s): the action period is a whole number of them [s]",
          0.001, 1.0),
    Param("target_heading_deg", 90.0, "heading task: the heading to hold, compass [deg]", -360.0, 360.0),
    Param("target_altitude_m", 220.0, "heading task: the altitude to hold, map up [m]", -1000.0, 10000.0),
    Param("waypoints_enu_m", [0.0], "waypoints task: the waypoints, flat [e, n, u, e, n, u, ...] in map ENU [m]"),
]


def declared_params() -> list[Param]:
    """Every parameter this node declares (the launcher checks `--set` against them, ROS-free)."""
    return list(PARAMS)


def targets_from_params(task_name: str, p: dict) -> dict:
    if task_name == "heading_altitude":
        return {"heading_rad": math.radians(p["target_heading_deg"]), "altitude_m": float(p["target_altitude_m"])}
    flat = np.asarray(p["waypoints_enu_m"], dtype=float)
    if flat.size < 3 or flat.size % 3:
        raise ParameterError(f"parameter 'waypoints_enu_m' = {p['waypoints_enu_m']!r}: [e, n, u] triples, at least one")
    return {"waypoints_enu_m": flat.reshape(-1, 3), "index": 0}


class PolicyNode(Q2pNode):
    use_events_executor = True

    def __init__(self, node_name: str = NODE_NAME):
        super().__init__(node_name)
        p = declare_parameters(self, PARAMS)
        self.cfg = p
        self.lockstep = uses_sim_time(self)
        if not p["policy_path"]:
            raise ParameterError("parameter 'policy_path' is required (an .onnx from scripts/train_policy.py)")
        tick_s = p["tick_period_s"] if self.lockstep else 1.0 / p["control_rate_hz"]
        try:
            model = policy_core.OnnxPolicy(p["policy_path"])
            targets = targets_from_params(model.env["task"], p)
            self.pilot = policy_core.PolicyPilot.from_policy(model, targets, tick_s)
        except policy_core.PolicyError as exc:
            raise ParameterError(f"parameter 'policy_path' = {p['policy_path']!r}: {exc}") from exc
        self.player = scenarios.PolicyPlayer(self.pilot, p["horizon_s"])
        self.rejections = RejectionCounter(log=self.get_logger().warning)
        self.ticks = lockstep.TickResponder(
            p["lockstep_timeout_s"], held=self._state_current, answer=self._send,
            resend=lambda msg: self.pub.publish(msg), wall_s=self._wall_s,
        )
        self._x_ned = None
        self._x_stamp_ns = None
        self.sent = 0
        self._steady = steady_clock()

        qos = lambda t: t.qos.to_ros()  # noqa: E731
        self.pub = self.create_publisher(contract.POLICY_COMMAND.msg_type, contract.POLICY_COMMAND.name, qos(contract.POLICY_COMMAND))
        self.status_pub = self.create_publisher(
            contract.SCENARIO_STATUS.msg_type, contract.SCENARIO_STATUS.name, qos(contract.SCENARIO_STATUS)
        )
        self.create_subscription(contract.TARGET_ODOM.msg_type, contract.TARGET_ODOM.name, self._on_odom, qos(contract.TARGET_ODOM))
        if self.lockstep:
            self.create_subscription(contract.CLOCK.msg_type, contract.CLOCK.name, self._on_clock, qos(contract.CLOCK))
            self.create_timer(watchdog_period_s(p["lockstep_timeout_s"]), self.ticks.poll, clock=self._steady)
        else:
            self.create_timer(1.0 / p["control_rate_hz"], self._on_timer)
        self.create_timer(_STATUS_PERIOD_S, self._publish_status, clock=self._steady)
        self.get_logger().info(
            f"policy_node: {p['policy_path']} ({model.env['task']}, action every {self.pilot.action_period_s} s), "
            f"{'lock-step' if self.lockstep else 'real time'}, targets {targets}"
        )

    def _send(self, t_ns: int):
        if self._x_ned is None:  # real time before the first odometry: nothing to decide on yet
            return None
        offsets, values = self.player.command(t_ns, self._x_ned)
        msg = convert.controls_to_joint_trajectory(offsets, values, contract.X8_CONTROL_JOINTS, t_ns)
        self.pub.publish(msg)
        self.sent += 1
        return msg

    def _on_odom(self, msg) -> None:
        try:
            self._x_ned, self._x_stamp_ns = convert.state_ned_from_odometry(msg)
        except MessageRejected as exc:
            self.rejections.reject("target odometry", exc)
            return
        self.ticks.on_input()

    def _state_current(self, t_ns: int) -> bool:
        return scenarios.state_is_current(t_ns, self._x_stamp_ns, self.cfg["state_rate_hz"])

    def _on_clock(self, msg) -> None:
        self.ticks.on_tick(convert.stamp_to_ns(msg.clock))

    def _wall_s(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    def _on_timer(self) -> None:
        self._send(self.get_clock().now().nanoseconds)

    def publish_final_status(self, reason: str) -> None:
        self._publish_status(message=f"stopped: {reason}")

    def _publish_status(self, message: str = "") -> None:
        d = self.pilot.decisions
        values = {
            "scenario": "policy",
            "policy_path": self.cfg["policy_path"],
            "commands_sent": self.sent,
            "decisions": len(d),
            "task_return": self.pilot.task_return(),
            "task_terminated": any(x.terminated for x in d),
            "deadline_misses": self.ticks.deadline_misses,
            **self.rejections.as_dict(),
        }
        self.status_pub.publish(
            convert.status_message(NODE_NAME, values, self.get_clock().now().nanoseconds, message=message)
        )


def main(args=None) -> int:
    return run_node(PolicyNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
