"""scenario_player: a scripted policy on /q2p/policy/command (thin: parameters, timers, conversions).

At every control step it publishes the next horizon_s of X8 commands, as an RL policy would, from a
scenario (scenarios.py): trim_hold, pitch_disturbance, roll_disturbance (fraction of full nose-up /
left deflection for disturbance_duration_s at disturbance_time_s, then trim), climbing_turn (turn
trim as feed-forward, aileron feedback on the target's roll from /q2p/target/odom), autopilot
(heading and altitude hold to target_heading_deg, target_altitude_m) and autopilot_waypoints (through
waypoints_enu_m), both on that odometry (autopilot.py), or file (a YAML or CSV schedule,
scenarios.load_schedule). The trim comes from the X8 core at initial_airspeed_mps
and initial_altitude_m, the same parameters the target uses.

Time: with use_sim_time, on each /clock tick t_k it publishes the command stamped t_k (a
policy on the state, the climbing turn or the autopilot, first waits, bounded, for the target's
odometry of that tick); a repeated tick re-sends. Otherwise a wall timer at control_rate_hz. Scenario time 0 is the first tick (lock-step)
or the node's start (real time).
"""

from __future__ import annotations

from q2p_msgs_py.status import FaultCounts, PolicyTask, ScenarioStatus
from q2p_msgs_py.validation import MessageRejected, RejectionCounter
from q2p_runtime.node_utils import (
    Param,
    ParameterError,
    Q2pNode,
    declare_parameters,
    run_node,
    steady_clock,
    uses_sim_time,
    watchdog_period_s,
)

from q2p_msgs_py import contract, convert
from q2p_runtime import lockstep

from . import scenarios
from .aircraft import load_aircraft
from .autopilot import AutopilotConfig
from .x8 import X8

NODE_NAME = "scenario_player"
_STATUS_PERIOD_S = 0.5

PARAMS = [
    Param(
        "scenario",
        "trim_hold",
        "the scripted policy",
        choices=scenarios.SCENARIOS,
    ),
    Param("command_file", "", "YAML or CSV command schedule for scenario 'file' (format: scenarios.py)"),
    Param("disturbance_time_s", 5.0, "start of the disturbance pulse [s]", 0.0, 1e6),
    Param("disturbance_duration_s", 0.2, "length of the disturbance pulse [s]", 0.001, 1e3),
    Param("disturbance_fraction", 0.5, "pulse size as a fraction of full nose-up elevator / left aileron", 0.0, 1.0),
    Param("horizon_s", 1.0, "length of each published command window [s]", 0.01, 30.0),
    Param("control_rate_hz", 50.0, "publishing rate in real time [Hz] (lock-step: every /clock tick)", 0.1, 1000.0),
    Param("aircraft", "x8", "the aircraft trimmed for the commands (as the target's)"),
    Param("initial_airspeed_mps", 18.0, "trim airspeed [m/s] (as the target's)", 1.0, 300.0),
    Param("initial_altitude_m", 200.0, "trim altitude above sea level [m] (as the target's)", 0.0, 10000.0),
    Param("climbing_turn_bank_deg", 20.0, "bank of the climbing turn, positive right [deg]", -45.0, 45.0),
    Param("climbing_turn_flight_path_deg", 3.0, "flight path angle of the climbing turn [deg]", -10.0, 15.0),
    Param("climbing_turn_start_s", 0.0, "start of the climbing turn [s]", 0.0, 1e6),
    Param("climbing_turn_duration_s", 60.0, "length of the climbing turn [s]", 0.1, 1e6),
    Param("climbing_turn_k_roll", 1.0, "aileron per rad of roll error (normalized)", 0.0, 20.0),
    Param("climbing_turn_k_roll_rate", 0.2, "aileron per rad/s of roll-rate error (normalized)", 0.0, 20.0),
    Param("target_heading_deg", 90.0, "autopilot and heading-task policy: the heading to hold, compass [deg]", -360.0, 360.0),
    Param("target_altitude_m", 220.0, "autopilot and heading-task policy: the altitude to hold, map up [m]", -1000.0, 10000.0),
    Param("waypoints_enu_m", [0.0], "autopilot_waypoints and waypoints-task policy: the waypoints, flat "
          "[e, n, u, e, n, u, ...] in map ENU [m]"),
    Param("autopilot_acceptance_radius_m", AutopilotConfig().acceptance_radius_m,
          "autopilot_waypoints: the next waypoint once within this distance horizontally [m]", 0.1, 1000.0),
    Param("state_rate_hz", 120.0, "target odometry rate: an odometry within 1/rate of the tick is current [Hz]", 1.0, 1000.0),
    Param("lockstep_timeout_s", 1.0, "lock-step: bounded wait for the target's odometry (a policy on the state) [s]", 0.0, 600.0),
]


def build_policy(p: dict, x8: X8):
    """scenarios.build_policy with the node's error type."""
    try:
        return scenarios.build_policy(p, x8)
    except ValueError as exc:
        raise ParameterError(str(exc)) from exc


def declared_params() -> list[Param]:
    """Every parameter this node declares (the launcher checks `--set` against them, ROS-free)."""
    return list(PARAMS)


class CommandSourceNode(Q2pNode):
    """The wiring every source of /q2p/policy/command shares (this player, q2p_gym's policy_node):
    the lock-step tick answer (bounded wait for `held`), the real-time timer, the X8 odometry
    latch, the re-send, the status. A subclass builds `self.player` (scenarios.PolicyPlayer) and
    gives `_status_values()`."""

    use_events_executor = True

    def _start_source(self, p: dict, held, needs_state: bool) -> None:
        self.lockstep = uses_sim_time(self)
        self.rejections = RejectionCounter(log=self.get_logger().warning)
        # Lock-step: the command answers a tick at once, or once `held(t_k)` (the target's
        # odometry of the tick, for a policy that needs it: bounded wait).
        self.ticks = lockstep.TickResponder(
            p["lockstep_timeout_s"], held=held, answer=self._send,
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
        if needs_state:
            self.create_subscription(contract.TARGET_ODOM.msg_type, contract.TARGET_ODOM.name, self._on_odom, qos(contract.TARGET_ODOM))
        if self.lockstep:
            self.create_subscription(contract.CLOCK.msg_type, contract.CLOCK.name, self._on_clock, qos(contract.CLOCK))
            self.create_timer(watchdog_period_s(p["lockstep_timeout_s"]), self.ticks.poll, clock=self._steady)
        else:
            self.create_timer(1.0 / p["control_rate_hz"], self._on_timer)
        self.create_timer(_STATUS_PERIOD_S, self._publish_status, clock=self._steady)

    @property
    def start_ns(self) -> int | None:
        return self.player.start_ns

    def _send(self, t_ns: int):
        offsets, values = self.player.command(t_ns, self._x_ned)
        msg = convert.control_trajectory_bytes(offsets, values, contract.X8_CONTROL_JOINTS, t_ns)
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

    def _status_values(self) -> dict:
        raise NotImplementedError

    def _policy_task(self) -> PolicyTask | None:
        """A trained policy's task so far (q2p_gym.policy_node); None: a scripted scenario."""
        return None

    def _publish_status(self, message: str = "") -> None:
        # The typed part (q2p_msgs_py.status) last: what the report reads.
        status = ScenarioStatus(policy=self._policy_task(), counts=FaultCounts(
            deadline_misses=self.ticks.deadline_misses, rejected_total=self.rejections.total))
        values = {**self._status_values(), "commands_sent": self.sent, **self.rejections.as_dict(), **status.values()}
        self.status_pub.publish(
            self.status_bytes(NODE_NAME, values, self.get_clock().now().nanoseconds, message=message)
        )


class ScenarioPlayerNode(CommandSourceNode):
    def __init__(self, node_name: str = NODE_NAME):
        super().__init__(node_name)
        p = declare_parameters(self, declared_params())
        self.cfg = p
        try:
            aircraft = load_aircraft(p["aircraft"])
        except ValueError as exc:  # no such aircraft
            raise ParameterError(f"parameter 'aircraft': {exc}") from exc
        try:
            self.policy, self.trim = build_policy(p, aircraft)
        except RuntimeError as exc:
            raise ParameterError(f"trim at initial_airspeed_mps/initial_altitude_m: {exc}") from exc
        self.player = scenarios.PolicyPlayer(self.policy, p["horizon_s"])  # the per-tick computation
        self._start_source(p, held=self._state_held, needs_state=self.policy.needs_state)
        self.get_logger().info(
            f"scenario_player: {p['scenario']}, {'lock-step' if self.lockstep else 'real time'}, trim "
            f"elevator {self.trim.controls[1]:.4f} throttle {self.trim.controls[2]:.4f}"
        )

    def _state_held(self, t_ns: int) -> bool:
        return not self.policy.needs_state or self._state_current(t_ns)

    def _status_values(self) -> dict:
        return {
            "scenario": self.cfg["scenario"],
            "trim_elevator": float(self.trim.controls[1]),
            "trim_throttle": float(self.trim.controls[2]),
        }


def main(args=None) -> int:
    return run_node(ScenarioPlayerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
