"""policy_node: a trained policy (ONNX) in the scenario player's place on /q2p/policy/command (thin:
parameters, timers, conversions; the computation is q2p_gym.policy.PolicyPilot).

`q2p-launch --policy PATH.onnx` starts it in the scenario_player slot (node name scenario_player,
the player's parameter files and rules: it declares the player's parameters and uses horizon_s,
state_rate_hz, lockstep_timeout_s, control_rate_hz, and the task's targets target_heading_deg,
target_altitude_m, waypoints_enu_m of them: the env draws them at reset, here they are given) with
policy_path set.

Time: with use_sim_time, on each /clock tick t_k it waits (bounded) for the X8's odometry of that
tick, then publishes the command stamped t_k: every action_period_s (the model's metadata) a new
action from the observation of that odometry, held between, as Q2pEnv.step holds it; a repeated
tick re-sends. Otherwise a wall timer at control_rate_hz, which must divide the action period,
and the episode starts once the platform flies the controller's commands (its odometry no longer
held: contract.PLATFORM_HELD_FRAME): the X8 flies its trim until then, the platform carried with
it. Started at once, the policy had turned the X8 hard for the 2-3 s the rehearsal's bridge takes
to engage OFFBOARD; the vehicle joined it mid-turn, and the MPC diverged at every step (186 cold
restarts in 20 s) until the vehicle left OFFBOARD for want of setpoints.
Its status (/q2p/scenario/status, the player's) carries the task's return so far (q2p_msgs_py.status.PolicyTask).
"""

from __future__ import annotations

import math

import numpy as np
from q2p_msgs_py.status import PolicyTask
from q2p_msgs_py.validation import MessageRejected
from q2p_runtime.node_utils import Param, ParameterError, declare_parameters, run_node, uses_sim_time
from q2p_target_model.scenario_node import PARAMS as PLAYER_PARAMS
from q2p_target_model.scenario_node import CommandSourceNode

from q2p_msgs_py import contract, convert
from q2p_target_model import scenarios

from . import policy as policy_core

NODE_NAME = "scenario_player"  # the slot it takes (launch.py --policy)

PARAMS = [p for p in PLAYER_PARAMS] + [
    Param("policy_path", "", "the exported policy (.onnx with q2p_gym metadata, scripts/train_policy.py)"),
    Param("tick_period_s", 0.02, "lock-step tick (quad_sim's tick_period_s): the action period is a whole number of them [s]",
          0.001, 1.0),
]  # the task's targets (target_heading_deg, target_altitude_m, waypoints_enu_m) are the player's own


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


class PolicyNode(CommandSourceNode):
    def __init__(self, node_name: str = NODE_NAME):
        super().__init__(node_name)
        p = declare_parameters(self, PARAMS)
        self.cfg = p
        if not p["policy_path"]:
            raise ParameterError("parameter 'policy_path' is required (an .onnx from scripts/train_policy.py)")
        tick_s = p["tick_period_s"] if uses_sim_time(self) else 1.0 / p["control_rate_hz"]
        try:
            model = policy_core.OnnxPolicy(p["policy_path"])
            targets = targets_from_params(model.env["task"], p)
            self.pilot = policy_core.PolicyPilot.from_policy(model, targets, tick_s)
        except policy_core.PolicyError as exc:
            raise ParameterError(f"parameter 'policy_path' = {p['policy_path']!r}: {exc}") from exc
        self.player = scenarios.PolicyPlayer(self.pilot, p["horizon_s"])
        self._start_source(p, held=self._state_current, needs_state=True)
        self._platform_flying = self.lockstep  # lock-step: the platform flies from tick 0
        self._platform_sub = None
        if not self.lockstep:
            self._platform_sub = self.create_subscription(
                contract.PLATFORM_ODOM.msg_type, contract.PLATFORM_ODOM.name, self._on_platform_odom,
                contract.PLATFORM_ODOM.qos.to_ros(), raw=True,
            )
        self.get_logger().info(
            f"policy_node: {p['policy_path']} ({model.env['task']}, action every {self.pilot.action_period_s} s), "
            f"{'lock-step' if self.lockstep else 'real time'}, targets {targets}"
        )

    def _on_platform_odom(self, data: bytes) -> None:
        try:
            _state, stamp_ns, child = convert.odometry_from_bytes(data)
        except MessageRejected as exc:
            self.rejections.reject("platform odometry", exc)
            return
        if not convert.frame_is_held(child) and not self._platform_flying:
            self._platform_flying = True
            self.destroy_subscription(self._platform_sub)
            self._platform_sub = None
            self.get_logger().info(
                f"the platform flies the controller's commands: the policy's episode starts "
                f"(platform odometry stamp_ns={stamp_ns})"
            )

    def _send(self, t_ns: int):
        # Real time before the first odometry, or while the platform is held: nothing to decide on.
        if self._x_ned is None or not self._platform_flying:
            return None
        return super()._send(t_ns)

    def _status_values(self) -> dict:
        return {"scenario": "policy", "waiting_for_platform": not self._platform_flying}

    def _policy_task(self) -> PolicyTask:
        d = self.pilot.decisions
        return PolicyTask(policy_path=self.cfg["policy_path"], decisions=len(d), task_return=self.pilot.task_return(),
                          task_terminated=any(x.terminated for x in d))


def main(args=None) -> int:
    return run_node(PolicyNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
