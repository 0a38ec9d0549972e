"""mpc_node: the t2p-MPC on topics (thin: parameters, conversions, timers; the core does the rest).

Takes /q2p/target/reference and /q2p/platform/odom; publishes /q2p/platform/motor_command (N points
at 0, T/N, ... after the stamp), /q2p/mpc/plan (N+1 predicted states) and the latched
/q2p/mpc/status. Lock-step (use_sim_time: true, docs/lockstep.md): solve tick t_k as soon as the
reference and the odometry stamped t_k are both held, re-send on a repeated tick. Real time: each new
odometry (at most control_rate_hz) is solved for its own stamp: the reference is interpolated to the
odometry's time and the command and plan carry the odometry's stamp, so a consumer reading the plan
by time (zero-order hold) starts it at the state it was solved from. Stamped with the solve time
instead, a plan that starts from older odometry makes the loop lag: 2.17 m vs 0.50 m tracking error
for a 12 Hz MPC with 40 ms old state and 40 ms late answers (q2p_mavlink_bridge/bridge.py, "Plan
timing"). The state is not predicted forward by the solve latency: the consumer already indexes
the plan by time since its stamp, so the plan itself is that prediction; predicting the state too
would count the latency twice (and need the motor state, which odometry does not carry).
"""

from __future__ import annotations

import math
import time

import numpy as np
from q2p_msgs_py.params import dataclass_params
from q2p_msgs_py.status import FaultCounts, MpcStatus, SolveStatus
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
)
from q2p_vehicle.params import QuadParams, vehicle_params

from q2p_msgs_py import contract, convert
from q2p_vehicle import compiled

from .closed_loop import plan_times_s, saturated_fraction
from .config import CONTROL_RATE_HZ, NODE_NAME, MpcConfig
from .core import MpcCore
from .guard import HOVER, SHIFTED_PLAN
from .inputs import RESEND, SOLVE, RealtimeSchedule

_STATUS_PERIOD_S = 1.0  # steady-clock status while nothing is solved (says why)

NODE_PARAMS = [
    Param("control_rate_hz", CONTROL_RATE_HZ, "real time: the most solves per second, one per new odometry (lock-step: one solve "
          "per tick) [Hz]", 1.0, 1000.0),
    Param("input_timeout_s", 0.5, "real time: no solve when an input is older than this [s]", 0.001, 60.0),
]


def config_params(defaults: MpcConfig | None = None) -> list[Param]:
    """One ROS parameter per MpcConfig field, described in config.py."""
    return dataclass_params(defaults or MpcConfig)


def declared_params() -> list[Param]:
    """Every parameter this node declares (the launcher checks `--set` against them, ROS-free)."""
    return config_params() + vehicle_params() + NODE_PARAMS + [AUTOSTART]


def _configs(values: dict) -> tuple[MpcConfig, QuadParams]:
    """The controller's config and its model of the vehicle from the node's values (ParameterError
    naming what is wrong)."""
    try:
        config = MpcConfig.from_node_values(values)
    except ValueError as exc:
        raise ParameterError(f"MPC parameters: {exc}") from exc
    try:
        params = QuadParams.from_values(values)
    except ValueError as exc:
        raise ParameterError(f"vehicle parameters: {exc}") from exc
    if len(config.state_weights) != 12:
        raise ParameterError("parameter 'state_weights' needs 12 entries")
    return config, params


class MpcNode(Q2pLifecycleNode):
    """A lifecycle node (node_utils.Q2pLifecycleNode): each activation is an episode, the controller
    cold; a configure whose parameters describe another controller builds it again."""

    def __init__(self, node_name: str = NODE_NAME):
        super().__init__(node_name)
        # The MPC's model of the vehicle: the vehicle's own list, the same names as quad_sim's, so one
        # YAML block feeds both.
        values = declare_parameters(self, declared_params())
        self.cfg = values
        self.config, self.params = _configs(values)
        self.period_s = 1.0 / values["control_rate_hz"]
        self.period_ns = convert.s_to_ns(self.period_s)
        self.timeout_ns = convert.s_to_ns(values["input_timeout_s"])
        self.lockstep = uses_sim_time(self)
        # Lock-step: rclpy's C++ events executor (less CPU per message on the loop's critical path).
        # Real time keeps rclpy's executor: the odometry drain takes queued messages from the
        # subscription itself, which the events executor does not expect.
        self.use_events_executor = self.lockstep

        self._build()
        self.schedule = RealtimeSchedule(convert.s_to_ns(self.period_s))
        self._episode_reset = False  # a new episode began here (its first inputs are stamped 0)

        def pub(topic):
            return self.create_publisher(topic.msg_type, topic.name, topic.qos.to_ros())

        self.command_pub = pub(contract.MOTOR_COMMAND)
        self.plan_pub = pub(contract.MPC_PLAN)
        self.status_pub = pub(contract.MPC_STATUS)
        # The reference, the odometry, the command and the plan travel as bytes (convert.*_bytes):
        # no Python message objects on the loop's critical path.
        self.create_subscription(
            contract.TARGET_REFERENCE.msg_type, contract.TARGET_REFERENCE.name, self._on_reference,
            contract.TARGET_REFERENCE.qos.to_ros(), raw=True,
        )
        odom_qos = contract.PLATFORM_ODOM.qos.to_ros()
        on_odometry = self._on_odometry
        if not self.lockstep:
            # Real time: while a solve runs only the newest odometry waits (KEEP_LAST 1), so the next
            # solve is for it, not for the oldest of a queue (the contract's 10 are 200 ms at 50 Hz).
            odom_qos.depth = 1
            on_odometry = self._on_realtime_odometry
        self.create_subscription(
            contract.PLATFORM_ODOM.msg_type, contract.PLATFORM_ODOM.name, on_odometry, odom_qos, raw=True
        )
        self.odometry_skipped = 0  # real time: odometry sent but replaced by a newer one before a solve
        self._odom_sequence: int | None = None  # the publisher's sequence number of the last one
        self._steady = steady_clock()
        self.create_timer(_STATUS_PERIOD_S, self._on_status_timer, clock=self._steady)
        self.get_logger().info(
            f"mpc ready: solver {self.config.solver} ({self.config.qp_solver}), N={self.config.nodes}, "
            f"T={self.config.horizon_s} s, {'lock-step' if self.lockstep else f'{1 / self.period_s:.0f} Hz'}, "
            f"codegen {self.codegen_outcome}, built in {self.build_s:.1f} s"
        )
        self.start_up()
        if self.episodes_started:
            self._publish_status(self._now_ns())

    # --- the lifecycle ----------------------------------------------------------------------------
    def _build(self) -> None:
        started = time.perf_counter()
        self.core = MpcCore(self.config, self.params, realtime=not self.lockstep)
        self.build_s = time.perf_counter() - started
        self.codegen_outcome = compiled.last_outcome if self.config.codegen else "off"

    def configure(self) -> None:
        values = current_parameters(self, declared_params())
        config, params = _configs(values)
        self.cfg = values
        if (config, params) != (self.config, self.params):
            self.config, self.params = config, params
            self.get_logger().info("configure: the parameters describe another controller, building it")
            self._build()

    def start_episode(self) -> None:
        """The controller cold, the inputs empty; after an earlier episode, until this one's first
        solve, inputs stamped after tick 0 are the earlier one's, still in flight, and dropped."""
        self._new_episode_state()
        self._episode_reset = self.episodes_started > 0

    def episode_ends_by_transition(self) -> bool:
        return self.lockstep

    def _new_episode_state(self) -> None:
        """Everything an episode changes: a fresh process's state (the solver keeps its functions)."""
        self.core.reset()
        self.rejections = RejectionCounter(log=self.get_logger().warning)
        self.solves = 0
        self.resends = 0
        self.deadline_misses = 0
        self.last_solution = None
        self.last_solve_status: dict = {}  # its values and the RTI's rescues, in the status
        self.state_age_ms = float("nan")  # real time: node clock at solve start minus the odometry stamp
        self.command_age_ms = float("nan")  # real time: ... at publication
        # Real time, RTI: the cold start (a converged SQP, ~30 one-QP steps) runs once on the first
        # inputs and is not published; the first command comes from a warm solve of an odometry
        # stamped after it. (IPOPT's and SLSQP's first solve costs what every solve does.)
        self.cold_start_ms = float("nan")
        self.held_odometry_skipped = 0  # held platform odometry after the first command
        self._first_command_ns: int | None = None  # real time: the first published command's stamp
        self._odometry_held = False  # the latched odometry is of a platform not flying the commands
        self.feedback_ms = float("nan")  # the last solve: input handled -> motor command published
        self.prepare_ms = float("nan")  # the last preparation of the next step (after publishing)
        self._fresh_after_ns: int | None = None if self.config.solver == "rti" else 0

    def _of_previous_episode(self, stamp_ns: int) -> bool:
        return self._episode_reset and self.solves == 0 and stamp_ns != 0

    # --- inputs -------------------------------------------------------------------------------
    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_reference(self, data: bytes) -> None:
        if not self.active:
            return
        try:
            stamp_ns, times_s, states = convert.state_trajectory_from_bytes(data, contract.TARGET_STATE_JOINT)
            if self._of_previous_episode(stamp_ns):
                return
            self.core.inputs.set_reference(stamp_ns, times_s, states, self._now_ns())
        except MessageRejected as exc:
            self.rejections.reject("reference", exc)
            return
        if self.lockstep:
            self._lockstep_step()

    def _on_odometry(self, data: bytes) -> None:
        if not self.active:
            return
        odometry = self._read_odometry(data)
        if odometry is not None and self._of_previous_episode(odometry[1]):
            return
        if odometry is not None and self._hold_odometry(*odometry[:2]):
            if self._reference_pending(odometry[1]):
                # The odometry of a new tick comes ~2 ms before its reference (which waits for
                # the policy and the X8): the estimators' part of the step is done now, off the
                # path from the reference to the motor command (guard.SafeController.observe).
                self.core.controller.observe(self.core.inputs.state_ned, odometry[1] * 1e-9)
            else:
                self._lockstep_step()

    def _reference_pending(self, stamp_ns: int) -> bool:
        """Lock-step: the odometry of a tick not solved yet whose reference has not come."""
        reference, last = self.core.inputs.reference_held, self.core.inputs.ticks.last_tick_ns
        return (reference is None or reference.stamp_ns < stamp_ns) and (last is None or stamp_ns > last)

    def _on_realtime_odometry(self, data: bytes, info) -> None:
        """Real time: solve for this odometry (the newest: the queue is one deep). The publisher's
        sequence numbers count what the queue replaced while a solve ran."""
        if not self.active:
            return
        sequence = info.get("publication_sequence_number")
        if isinstance(sequence, int) and 0 < sequence < 2**63:  # rmw's "unsupported" is UINT64_MAX
            if self._odom_sequence is not None and sequence > self._odom_sequence + 1:
                self.odometry_skipped += sequence - self._odom_sequence - 1
            self._odom_sequence = sequence
        odometry = self._read_odometry(data)
        if odometry is None:
            return
        state_ned, stamp_ns, child_frame_id = odometry
        held = convert.frame_is_held(child_frame_id)
        if held and self._first_command_ns is not None:
            if self._first_command_ns < stamp_ns <= self._first_command_ns + self.period_ns:
                # Sent while the first command was on its way to quad_sim, which then flies from
                # the state that command answered (docs/lockstep.md, "Real time"): no state of
                # the platform at its stamp.
                self.held_odometry_skipped += 1
                return
        self._odometry_held = held
        if self._hold_odometry(state_ned, stamp_ns):
            self._realtime_step()

    def _read_odometry(self, data: bytes):
        """(state_ned, stamp_ns, child_frame_id) of the odometry's bytes, or None (rejected)."""
        try:
            return convert.odometry_from_bytes(data)
        except MessageRejected as exc:
            self.rejections.reject("odometry", exc)
            return None

    def _hold_odometry(self, state_ned, stamp_ns: int) -> bool:
        try:
            self.core.inputs.set_odometry(stamp_ns, state_ned, self._now_ns())
        except MessageRejected as exc:
            self.rejections.reject("odometry", exc)
            return False
        return True

    # --- control --------------------------------------------------------------------------------
    def _lockstep_step(self) -> None:
        action = self.core.inputs.lockstep_action()
        if action is None:
            return
        kind, t_ns = action
        if kind == RESEND:
            sent = self.core.inputs.ticks.resend()
            if sent is not None:
                self.resends += 1
                for publisher, message in zip((self.command_pub, self.plan_pub), sent, strict=True):
                    publisher.publish(message)
            return
        if kind == SOLVE:
            self.core.inputs.solved(self._solve_and_publish(t_ns))  # kept for a repeated tick

    def _realtime_step(self) -> None:
        now_ns = self._now_ns()
        if self.core.inputs.waiting_reason(now_ns, self.timeout_ns):
            return  # the status timer says why
        odom_ns = self.core.inputs.odometry_held.stamp_ns
        if self._fresh_after_ns is None:
            self._cold_start(odom_ns)
            return
        if odom_ns < self._fresh_after_ns or not self.schedule.due(odom_ns):
            return
        self.schedule.solved(odom_ns)
        self.state_age_ms = 1e-6 * (now_ns - odom_ns)
        self._solve_and_publish(odom_ns)

    def _cold_start(self, odom_ns: int) -> None:
        """Converges the first problem without publishing it. Published, its command would be as
        old as the cold solve (50-200 ms) when it lands, and the platform and a flight-log target
        start at its stamp (docs/lockstep.md, "Real time"): the odometry the platform sent in
        between, still held, would then be false, and the next solve, from it, saturated the
        motors. The odometry queued meanwhile is passed over: the first command is ~2 ms old."""
        started = time.perf_counter()
        self.core.solve(odom_ns)
        self.core.controller.not_sent()
        self.core.controller.prepare()
        self.cold_start_ms = 1e3 * (time.perf_counter() - started)
        self._fresh_after_ns = self._now_ns()

    def _solve_and_publish(self, t_ns: int) -> tuple:
        """Solves for t_ns (the feedback), publishes the command, then the plan and the status,
        then prepares the next step (real time and lock-step alike: the preparation depends on
        this solution only, so lock-step stays deterministic); returns (command, plan)."""
        started = time.perf_counter()
        if self._odometry_held:
            self.core.controller.not_flown()  # what it did since the last command is not the plan's
        solution = self.core.solve(t_ns)
        times_s = plan_times_s(self.config)
        command = convert.control_trajectory_bytes(times_s[:-1], solution.u_plan, contract.MOTOR_JOINTS, t_ns)
        self.command_pub.publish(command)
        # Input handled -> command published: the latency the platform sees (plus transport).
        self.feedback_ms = 1e3 * (time.perf_counter() - started)
        self.solves += 1
        if not self.lockstep:
            if self._first_command_ns is None:
                self._first_command_ns = t_ns
            sent_ns = self._now_ns()
            self.command_age_ms = 1e-6 * (sent_ns - t_ns)
            self.core.controller.sent_at(sent_ns * 1e-9)
        # The plan is built after the command is out: the platform's next step waits for the
        # command only (lock-step), not for this ~0.3 ms message build.
        plan = convert.state_trajectory_bytes(times_s, np.nan_to_num(solution.x_plan), t_ns, contract.PLATFORM_STATE_JOINT)
        self.plan_pub.publish(plan)
        # After the command is out (no latency for the platform): the margin of this solve.
        self.last_solve_status = self.core.status(t_ns, solution)
        self.last_solution = solution
        prepare_started = time.perf_counter()
        self.core.prepare()
        self.prepare_ms = 1e3 * (time.perf_counter() - prepare_started)
        # The step's work is both phases (the preparation it used and its feedback).
        if solution.solve_time_s > self.period_s:
            self.deadline_misses += 1
        self._publish_status(t_ns)
        return command, plan

    # --- status ---------------------------------------------------------------------------------
    def _waiting(self) -> str:
        if self.lockstep:
            return self.core.inputs.lockstep_wait_reason() if self.solves == 0 else ""
        return self.core.inputs.waiting_reason(self._now_ns(), self.timeout_ns)

    def _on_status_timer(self) -> None:
        if not self.episodes_started:
            return  # no episode yet
        if self.solves == 0 or self._waiting():
            self._publish_status(self._now_ns())

    def publish_final_status(self, reason: str) -> None:
        if not self.episodes_started:
            return
        self._publish_status(self._now_ns(), final=f"stopped: {reason}")

    def _publish_status(self, stamp_ns: int, final: str = "") -> None:
        solution = self.last_solution
        waiting = self._waiting()
        values = {
            "solver": self.config.solver,
            "qp_solver": self.config.qp_solver,
            "mode": "lockstep" if self.lockstep else "realtime",
            "codegen": self.codegen_outcome,
            "resends": self.resends,
            f"fallbacks_{SHIFTED_PLAN}": self.core.controller.fallbacks[SHIFTED_PLAN],
            f"fallbacks_{HOVER}": self.core.controller.fallbacks[HOVER],
            "waiting_for": waiting,
        }
        if not self.lockstep:
            values.update(cold_start_ms=self.cold_start_ms, held_odometry_skipped=self.held_odometry_skipped)
        solve, per_solve = None, {}
        if solution is not None:
            per_solve = self.last_solve_status  # the margin's components, the stand-in's, the RTI's
            solve = SolveStatus(
                solver_status=solution.status, iterations=int(solution.iterations), success=bool(solution.success),
                fallback=solution.fallback, saturated_fraction=saturated_fraction(solution.u_plan),
                solve_time_ms=1e3 * solution.solve_time_s,
                mimicry_margin=float(per_solve.get("mimicry_margin", math.nan)),
            )
            values.update(prepare_ms=self.prepare_ms, cost=float(solution.cost))
            values.update(per_solve)
        values.update(self.rejections.as_dict())
        # The typed part (q2p_msgs_py.status) last: what the report, the gym and the benchmarks read.
        status = MpcStatus(
            solves=self.solves, solve=solve, standing_in=per_solve.get("standing_in"),
            rescues=per_solve.get("rescues"), failures=self.core.controller.failures,
            feedback_ms=self.feedback_ms if solve is not None else math.nan,
            state_age_ms=self.state_age_ms, command_age_ms=self.command_age_ms,
            odometry_skipped=None if self.lockstep else self.odometry_skipped,
            counts=FaultCounts(deadline_misses=self.deadline_misses, rejected_total=self.rejections.total),
        )
        values.update(status.values())
        if self.core.controller.last_error:
            values["last_error"] = self.core.controller.last_error
        if solution is None:
            level, message = convert.LEVEL_WARN, waiting or "no solve yet"
        elif solution.fallback:
            level, message = convert.LEVEL_WARN, f"fallback {solution.fallback}: {self.core.controller.last_error}"
        elif status.standing_in is False:
            # standin.py: flown safely, but too far from the aircraft to stand in for it.
            level = convert.LEVEL_WARN
            message = (f"not standing in for the aircraft: {per_solve['stand_in_error_m']:.1f} m "
                       f"away for {per_solve['not_standing_in_s']:.1f} s")
        else:
            level, message = convert.LEVEL_OK, waiting or "ok"
        message = final or message
        self.status_pub.publish(self.status_bytes(NODE_NAME, values, stamp_ns, level, message))


def main(args=None) -> int:
    return run_node(MpcNode, args)


if __name__ == "__main__":
    raise SystemExit(main())


