"""target_model_node: the X8 (or a recorded flight) on topics. Thin: parameters, conversions, timers.

Takes /q2p/policy/command (X8 controls over the horizon), steps the target at rate_hz, publishes
/q2p/target/odom for every step, /q2p/target/reference (reference_nodes + 1 predicted states at
spacing horizon_s / reference_nodes) at the control rate, and /q2p/target/status.

Time (docs/lockstep.md): with use_sim_time the node reacts to /clock ticks: step up to t_k, publish
the odometry, wait (lockstep_wait_for_policy, bounded by lockstep_timeout_s, a deadline miss when
exceeded) for the policy command stamped t_k, publish the reference stamped t_k; a repeated tick
re-sends; until the first tick the initial odometry (stamp 0) goes out every 0.2 s of wall time.
Without sim time it runs on wall-clock timers; a flight-log replay is held at its start (its initial
odometry every 0.2 s, the reference from its time 0 at the control rate) until the controller's first
/q2p/platform/motor_command, whose stamp is the replay's time 0 (docs/lockstep.md, "Real time"). Bad commands (NaN/inf, wrong joints, bad times) are
rejected and counted, out-of-bounds values clipped and counted, a command older than
command_timeout_s makes the X8 fly its trim controls.
"""

from __future__ import annotations

import numpy as np
from q2p_msgs_py.status import FaultCounts
from q2p_msgs_py.validation import MessageRejected, RejectionCounter
from q2p_runtime.node_utils import (
    AUTOSTART,
    Param,
    ParameterError,
    Q2pLifecycleNode,
    current_parameters,
    declare_parameters,
    run_node,
    steady_clock,
    uses_sim_time,
    watchdog_period_s,
)

from q2p_msgs_py import cdr, contract, convert, frames, wire
from q2p_runtime import lockstep

from .config import TargetConfig
from .target import Target, engagement_from_platform

NODE_NAME = "target_model"
_ENGAGE_REPUBLISH_S = 0.2  # initial odometry until the first tick (docs/lockstep.md)
_STATUS_PERIOD_S = 0.5

def declared_params() -> list[Param]:
    """Every parameter this node declares (the launcher checks `--set` against them, ROS-free)."""
    return [*TargetConfig.params(), AUTOSTART]


class TargetModelNode(Q2pLifecycleNode):
    """A lifecycle node (node_utils.Q2pLifecycleNode): each activation is an episode, the X8 spawned
    again from the parameters; its rates and its mode are start-up's."""

    use_events_executor = True

    def __init__(self, node_name: str = NODE_NAME):
        super().__init__(node_name)
        self.values = declare_parameters(self, declared_params())
        self.lockstep = uses_sim_time(self)
        self._steady = steady_clock()
        self.cfg = p = self._config()
        self.target = None  # the episode's aircraft: built at each activation
        self.start_on_command = False
        self._motor_sub = None
        self._engage_timer = None

        qos = lambda t: t.qos.to_ros()  # noqa: E731
        self.odom_pub = self.create_publisher(contract.TARGET_ODOM.msg_type, contract.TARGET_ODOM.name, qos(contract.TARGET_ODOM))
        self.ref_pub = self.create_publisher(
            contract.TARGET_REFERENCE.msg_type, contract.TARGET_REFERENCE.name, qos(contract.TARGET_REFERENCE)
        )
        self.applied_pub = self.create_publisher(
            contract.TARGET_APPLIED_COMMAND.msg_type, contract.TARGET_APPLIED_COMMAND.name, qos(contract.TARGET_APPLIED_COMMAND)
        )
        self.status_pub = self.create_publisher(
            contract.TARGET_STATUS.msg_type, contract.TARGET_STATUS.name, qos(contract.TARGET_STATUS)
        )
        self.create_subscription(
            contract.POLICY_COMMAND.msg_type, contract.POLICY_COMMAND.name, self._on_command, qos(contract.POLICY_COMMAND),
            raw=True,  # read as bytes (convert.control_trajectory_from_bytes): every tick, on the critical path
        )
        self._platform_sub = None
        self._reengage_sub = None
        if self.lockstep:
            self.create_subscription(contract.CLOCK.msg_type, contract.CLOCK.name, self._on_clock, qos(contract.CLOCK))
            self.create_timer(watchdog_period_s(p.lockstep_timeout_s), self._on_watchdog, clock=self._steady)
        else:
            self.create_timer(p.dt_s, self._on_step_timer)
            self.create_timer(1.0 / p.control_rate_hz, self._on_reference_timer)
        self.create_timer(_STATUS_PERIOD_S, self._publish_status, clock=self._steady)
        self.get_logger().info(
            f"target_model: {'lock-step (sim time)' if self.lockstep else 'real time'}, "
            f"{p.rate_hz} Hz, reference {p.reference_nodes + 1} states over {p.horizon_s} s"
        )
        self.start_up()

    # --- the lifecycle --------------------------------------------------------------------------
    def _config(self) -> TargetConfig:
        try:
            return TargetConfig.from_values(self.values)
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc

    def configure(self) -> None:
        self.values = current_parameters(self, declared_params())
        self.cfg = self._config()

    def start_episode(self) -> None:
        """The X8 spawns from the parameters (or waits for the platform's odometry) and, in
        lock-step, waits for the clock's tick 0, its initial odometry re-sent until then."""
        self._new_episode_state()
        self._watch_platform()
        p = self.cfg
        self.get_logger().info(
            f"source {self.source.name}{' (aircraft ' + p.aircraft + ')' if self.source.name == 'jsbsim' else ''}")
        if not self.lockstep:  # one episode in real time: a replay waits for the controller (sources.py)
            self.start_on_command = self.source.starts_with_controller
            if self.start_on_command:
                self._motor_sub = self.create_subscription(
                    contract.MOTOR_COMMAND.msg_type, contract.MOTOR_COMMAND.name, self._on_first_motor_command,
                    contract.MOTOR_COMMAND.qos.to_ros(),
                )
                self._engage_timer = self.create_timer(_ENGAGE_REPUBLISH_S, self._republish_held, clock=self._steady)
        self._spawn()
        if self.lockstep and self._engage_timer is None:
            self._engage_timer = self.create_timer(_ENGAGE_REPUBLISH_S, self._republish_initial, clock=self._steady)

    def episode_ends_by_transition(self) -> bool:
        return self.lockstep

    def _on_watchdog(self) -> None:
        if self.active:
            self.ticks.poll()

    def _new_episode_state(self) -> None:
        """Everything an episode changes, from the config: a fresh process's state."""
        self.rejections = RejectionCounter(log=self.get_logger().warning)
        try:
            self.target = Target.from_config(self.cfg)  # the per-tick computation (target.py)
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        p = self.cfg
        self.source = self.target.source
        self.offsets_s = self.target.offsets_s
        self.references_sent = 0
        # Lock-step: each tick steps the target, and the reference answers it once the policy
        # command stamped t_k (and the platform's odometry, _inputs_held) is held (bounded wait).
        self.ticks = lockstep.TickResponder(
            p.lockstep_timeout_s, held=self._inputs_held, answer=self._publish_reference,
            resend=lambda reference: self.ref_pub.publish(reference), wall_s=self._wall_s, step=self._advance,
        )
        self._last_odom = None
        self._last_odom_ns: int | None = None  # its stamp
        self._command_stamp_ns: int | None = None
        self._platform_raw: dict[int, bytes] = {}  # stamp -> the platform's odometry (re-engagement)

    def _watch_platform(self) -> None:
        """The platform's odometry, when the target re-engages at it (reengage.py): in lock-step
        the reference of t_k waits for the one stamped t_k, in real time it takes the newest."""
        if self.target.needs_platform and self._reengage_sub is None:
            self._reengage_sub = self.create_subscription(
                contract.PLATFORM_ODOM.msg_type, contract.PLATFORM_ODOM.name, self._on_platform_for_reengage,
                contract.PLATFORM_ODOM.qos.to_ros(), raw=True,
            )

    def _on_platform_for_reengage(self, data: bytes) -> None:
        if not self.active:
            return
        stamp_ns = cdr.header_stamp_ns(data)
        # Before this episode's first reference, a stamp after 0 is the last episode's, in flight.
        if stamp_ns is None or (self.lockstep and self.references_sent == 0 and stamp_ns > 0):
            return
        self._platform_raw[stamp_ns] = data
        if self.lockstep:
            self.ticks.on_input()

    def _platform_at(self, t_ns: int):
        """The platform's odometry for the reference of t_ns (None: none held, or rejected)."""
        # Lock-step: the one stamped t_ns; real time: the newest. Older ones are no longer needed.
        wanted_ns = t_ns if self.lockstep else max(self._platform_raw, default=t_ns)
        data = self._platform_raw.get(wanted_ns)
        for stamp in [s for s in self._platform_raw if s < wanted_ns]:
            del self._platform_raw[stamp]
        if data is None:
            return None
        try:
            x, _stamp, child = convert.odometry_from_bytes(data)
        except MessageRejected as exc:
            self.rejections.reject("platform odometry", exc)
            return None
        # A held platform does not fly the controller's commands (real time, before engagement).
        return None if convert.frame_is_held(child) else x

    def _spawn(self) -> None:
        """Engages at the spawn parameters, or at the platform's first odometry (engage_from_platform)."""
        if self.cfg.engage_from_platform:
            if self._platform_sub is None:
                self._platform_sub = self.create_subscription(
                    contract.PLATFORM_ODOM.msg_type, contract.PLATFORM_ODOM.name, self._on_platform_odom,
                    contract.PLATFORM_ODOM.qos.to_ros(),
                )
        else:
            self._engage_at_spawn()

    @property
    def engage_ns(self) -> int | None:
        """Node time (ns) of target time 0."""
        return self.target.engage_ns

    def _engage_at_spawn(self) -> None:
        try:
            x = self.target.engage_at_spawn()
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        except RuntimeError as exc:  # no trim at that airspeed
            raise ParameterError(f"engagement: {exc}") from exc
        self._engaged(x)

    def _engage(self, position_ned, yaw_rad, speed_mps, lockstep_engage_ns: int = 0) -> None:
        try:
            x = self.target.engage(position_ned, yaw_rad, speed_mps, lockstep_engage_ns)
        except RuntimeError as exc:  # no trim at that airspeed
            raise ParameterError(f"engagement: {exc}") from exc
        self._engaged(x)

    def _engaged(self, x) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if not self.lockstep:  # target time 0 is now, once the X8 is trimmed; a replay's: later
            self.target.engage_ns = None if self.start_on_command else now_ns
        self._last_odom = self._odom(x, now_ns if self.engage_ns is None else self.engage_ns)
        self.odom_pub.publish(self._last_odom)
        held = ", held at its start until the controller's first motor command" if self.engage_ns is None else ""
        self.get_logger().info(
            f"engaged: NED {np.round(x[frames.POS], 2).tolist()} m, yaw {np.degrees(x[frames.YAW]):.1f} deg, "
            f"body velocity {np.round(x[frames.VEL_BODY], 2).tolist()} m/s{held}"
        )

    def _on_platform_odom(self, msg) -> None:
        if not self.active or self.source.engaged:
            return
        try:
            x_platform, stamp_ns = convert.state_ned_from_odometry(msg)
        except MessageRejected as exc:
            self.rejections.reject("platform odometry", exc)
            return
        # Lock-step: target time 0 is the platform odometry's stamp.
        self._engage(*engagement_from_platform(x_platform), lockstep_engage_ns=stamp_ns)
        self.destroy_subscription(self._platform_sub)
        self._platform_sub = None

    # --- messages -----------------------------------------------------------------------------
    def _odom(self, x_ned, stamp_ns: int) -> bytes:
        """The odometry's bytes (convert.odometry_bytes: the same message, built with NumPy)."""
        self._last_odom_ns = stamp_ns
        return convert.odometry_bytes(x_ned, stamp_ns, contract.TARGET_BODY_FRAME)

    def _on_command(self, data: bytes) -> None:
        if not self.active:
            return
        try:
            stamp_ns, offsets, values = convert.control_trajectory_from_bytes(data, contract.X8_CONTROL_JOINTS)
        except MessageRejected as exc:
            self.rejections.reject("policy command", exc)
            return
        if self._command_stamp_ns is not None and stamp_ns < self._command_stamp_ns:
            self.rejections.reject(
                "policy command", MessageRejected("stale", "header.stamp", f"{stamp_ns} ns is older than the held {self._command_stamp_ns} ns")
            )
            return
        if not self.source.engaged:
            return
        self.target.set_command(stamp_ns, offsets, values)
        self._command_stamp_ns = stamp_ns
        self.ticks.on_input()

    def _advance(self, t_ns: int) -> None:
        for stamp_ns, x in self.target.advance(t_ns):
            self._last_odom = self._odom(x, stamp_ns)
            self.odom_pub.publish(self._last_odom)

    def _publish_reference(self, t_ns: int):
        x_platform = None
        if self.target.needs_platform:
            x_platform = self._platform_at(t_ns)
            if x_platform is not None and self.target.reengage_if_lost(t_ns, x_platform) is not None:
                x = self.source.state_ned()
                self.get_logger().warning(
                    f"re-engaged the aircraft at the platform (the last resort: more than "
                    f"{self.cfg.reengage_error_m:g} m away for {self.cfg.reengage_after_s:g} s): NED "
                    f"{np.round(x[frames.POS], 1).tolist()} m, yaw {np.degrees(x[frames.YAW]):.0f} deg, "
                    f"{self.target.reengage.count} so far")
        states = self.target.reference(t_ns, x_platform)
        # Its serialized bytes (convert.state_trajectory_bytes: the same message, ~6x cheaper).
        reference = convert.state_trajectory_bytes(self.offsets_s, states, t_ns, contract.TARGET_STATE_JOINT)
        if self.target.shield is not None:  # what the X8 flies, before the reference that goes with it
            applied = self.target.applied_command()
            if applied is not None:
                stamp_s, offsets_s, values = applied
                self.applied_pub.publish(convert.control_trajectory_bytes(
                    offsets_s, values, contract.X8_CONTROL_JOINTS, self.engage_ns + wire.s_to_ns(stamp_s)))
        self.ref_pub.publish(reference)
        self.references_sent += 1
        return reference

    # --- lock-step ----------------------------------------------------------------------------
    def _on_clock(self, msg) -> None:
        t_ns = convert.stamp_to_ns(msg.clock)
        if not self.active or not self.source.engaged or t_ns < self.engage_ns:
            return
        if self._engage_timer is not None:
            self.destroy_timer(self._engage_timer)
            self._engage_timer = None
        if t_ns == self.ticks.last_tick_ns and self._last_odom is not None:
            self.odom_pub.publish(self._last_odom)  # a repeated tick: its odometry again (and the reference)
        self.ticks.on_tick(t_ns)

    def _inputs_held(self, t_ns: int) -> bool:
        """The reference of t_ns waits for the policy's command of t_ns and, when the target may
        re-engage, for the platform's odometry of t_ns."""
        if self.target.needs_platform and t_ns not in self._platform_raw:
            return False
        return not self.cfg.lockstep_wait_for_policy or self._command_stamp_ns == t_ns

    def _wall_s(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    def _republish_initial(self) -> None:
        if self.active and self._last_odom is not None and self.ticks.last_tick_ns is None:
            self.odom_pub.publish(self._last_odom)

    # --- real time ----------------------------------------------------------------------------
    def _on_first_motor_command(self, msg) -> None:
        """The controller is live: the replay's time 0 is this command's stamp, the time of the
        platform state it was solved from, where the platform (held until now) starts flying it."""
        if not self.active or not self.source.engaged or self.engage_ns is not None:
            return
        try:
            stamp_ns, _, _ = convert.joint_trajectory_to_controls(msg, contract.MOTOR_JOINTS)
        except MessageRejected as exc:
            self.rejections.reject("motor command", exc)
            return
        held_ns = self._last_odom_ns
        self.target.engage_ns = max(stamp_ns, held_ns)  # never before the held odometry already published
        self.destroy_subscription(self._motor_sub)
        self._motor_sub = None
        self.destroy_timer(self._engage_timer)
        self._engage_timer = None
        # Time 0 on the record: the held state up to the start, the replay's steps after it.
        self._last_odom = self._odom(self.source.state_ned(), self.engage_ns)
        self.odom_pub.publish(self._last_odom)
        self.get_logger().info(
            f"started at the controller's first motor command: target time 0 = its stamp "
            f"({(self.get_clock().now().nanoseconds - self.engage_ns) * 1e-6:.1f} ms ago), "
            f"{(self.engage_ns - held_ns) * 1e-9:.3f} s after engagement"
        )

    def _republish_held(self) -> None:
        # The initial odometry, unchanged (same stamp), as in lock-step before the first tick: a
        # late subscriber (quad_sim engaging from the target) still gets it.
        if self.engage_ns is None and self._last_odom is not None:
            self.odom_pub.publish(self._last_odom)

    def _on_step_timer(self) -> None:
        if self.active and self.source.engaged:
            self._advance(self.get_clock().now().nanoseconds)

    def _on_reference_timer(self) -> None:
        if not self.active or not self.source.engaged:
            return
        now_ns = self.get_clock().now().nanoseconds
        self._advance(now_ns)
        self._publish_reference(now_ns)

    # --- status -------------------------------------------------------------------------------
    def publish_final_status(self, reason: str) -> None:
        if self.target is None:
            return  # no episode yet
        self._publish_status(message=f"stopped: {reason}")

    def _publish_status(self, message: str = "") -> None:
        if self.target is None:
            return  # before the first episode
        counters = self.source.counters
        values = {
            "source": self.source.name,
            "mode": "lockstep" if self.lockstep else "realtime",
            "engaged": self.source.engaged,
            "waiting_for_controller": self.source.engaged and self.engage_ns is None,
            "target_time_s": self.source.time_s if self.source.engaged else 0.0,
            "commands": counters.commands,
            "clipped_commands": counters.clipped_commands,
            "clipped_values": counters.clipped_values,
            "stale_command_holds": counters.stale_holds,
            "holding_trim": self.source.holding_trim,
            "references": self.references_sent,
            **self.rejections.as_dict(),
        }
        trim = getattr(self.source, "trim", None)
        if trim is not None:
            values.update(
                trim_elevator=float(trim.controls[1]), trim_throttle=float(trim.controls[2]), trim_pitch_rad=trim.pitch_rad
            )
        lookahead = getattr(self.source, "lookahead", None)
        if lookahead is not None:  # how often the reference's prediction was carried on (lookahead.py)
            values.update(predictor_restarts=lookahead.restarts, predictor_carried=lookahead.carried)
        values.update(self.target.shield_diagnostics())
        if self.source.name == "flight_log":
            values["log_ended"] = self.source.ended if self.source.engaged else False
        # The typed part (q2p_msgs_py.status): the re-engagements, how often the shield changed the
        # policy's command, the counts; what the report reads.
        counts = FaultCounts(deadline_misses=self.ticks.deadline_misses, rejected_total=self.rejections.total)
        values.update(self.target.status(counts).values())
        level = convert.LEVEL_OK
        if self.rejections.total or self.ticks.deadline_misses or counters.stale_holds:
            level = convert.LEVEL_WARN
        stamp_ns = self.get_clock().now().nanoseconds
        self.status_pub.publish(self.status_bytes(NODE_NAME, values, stamp_ns, level, message))


def main(args=None) -> int:
    return run_node(TargetModelNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
