"""quad_sim_node: the simulated platform on topics (thin: parameters, conversions, timers).

Takes /q2p/platform/motor_command, publishes /q2p/platform/odom and /q2p/platform/status, and in
lock-step (lockstep: true) owns /clock and follows docs/lockstep.md: publish /clock t_k and odom
t_k, wait (bounded) for the motor command stamped t_k, integrate to t_{k+1}. In real time it
integrates up to the node clock's now on a timer at odom_rate_hz. The physics is QuadSim (sim.py),
the plan logic PlanFollower (plan.py), the tick bookkeeping timing.py.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from q2p_msgs_py.status import FaultCounts, PlatformStatus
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
    watchdog_period_s,
)

from q2p_msgs_py import contract, convert, frames

from . import timing
from .config import QuadSimConfig
from .platform import Platform

NODE_NAME = "quad_sim"
EXIT_STARTUP_TIMEOUT = 3
_STATUS_PERIOD_S = 0.5  # wall time between latched status messages
# Odometry kept before the first command: a cold start of up to 2 s at 50 Hz (it takes 10-200 ms).
_HELD_ODOMETRY_KEPT = 100



def declared_params() -> list[Param]:
    """Every parameter this node declares (the launcher checks `--set` against them, ROS-free)."""
    return [*QuadSimConfig.params(), AUTOSTART]


class QuadSimNode(Q2pLifecycleNode):
    """A lifecycle node (node_utils.Q2pLifecycleNode): each activation is an episode, the platform
    engaging again and, in lock-step, the clock from 0. Its vehicle, tick and mode are start-up's."""

    use_events_executor = True

    def __init__(self, node_name: str = NODE_NAME):
        super().__init__(node_name)
        self.values = declare_parameters(self, declared_params())
        self.cfg = self._config()
        p = self.cfg
        self.params = p.vehicle
        self.dt_ns = convert.s_to_ns(p.sim_dt_s)
        self.tick_ns = convert.s_to_ns(p.tick_period_s)
        self.lockstep = p.lockstep
        self._steady = steady_clock()
        self._target_sub = None
        self.platform: Platform | None = None  # the episode's: built at each activation

        self.odom_pub = self.create_publisher(
            contract.PLATFORM_ODOM.msg_type, contract.PLATFORM_ODOM.name, contract.PLATFORM_ODOM.qos.to_ros()
        )
        self.status_pub = self.create_publisher(
            contract.PLATFORM_STATUS.msg_type, contract.PLATFORM_STATUS.name, contract.PLATFORM_STATUS.qos.to_ros()
        )
        self.clock_pub = None
        if self.lockstep:
            self.clock_pub = self.create_publisher(
                contract.CLOCK.msg_type, contract.CLOCK.name, contract.CLOCK.qos.to_ros()
            )
        self.create_subscription(
            contract.MOTOR_COMMAND.msg_type,
            contract.MOTOR_COMMAND.name,
            self._on_motor_command,
            contract.MOTOR_COMMAND.qos.to_ros(),
            raw=True,  # read as bytes (convert.control_trajectory_from_bytes): the loop's critical path
        )
        # Lock-step runs on the steady clock (sim time is what this node makes); real time on the
        # node clock, so odometry stamps are the node's now.
        if self.lockstep:
            # The watchdog only notices a missed deadline or a t_0 re-send: the step itself is
            # taken in the motor command's callback, not on this timer.
            period_s = watchdog_period_s(min(p.lockstep_timeout_s, timing.REPUBLISH_PERIOD_S))
            self.create_timer(period_s, self._on_lockstep_timer, clock=self._steady)
        else:
            self.create_timer(1.0 / p.odom_rate_hz, self._on_realtime_timer)
        self.create_timer(_STATUS_PERIOD_S, self._publish_status, clock=self._steady)
        self.get_logger().info(
            f"quad_sim: {'lock-step clock owner' if self.lockstep else 'real time'}, integrator "
            f"{p.integrator}, dt {p.sim_dt_s} s, motor lag {'on' if p.motor_lag else 'off'}, "
            f"thrust-to-weight {self.params.thrust_to_weight:.2f}, hover u {self.params.hover_fraction:.3f}"
        )
        self._start_subscriptions = [int(v) for v in p.lockstep_start_subscriptions]
        self._start_held = p.lockstep_start_held
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.start_up()

    # --- set-up -----------------------------------------------------------------------------
    def configure(self) -> None:
        self.values = current_parameters(self, declared_params())
        self.cfg = self._config()

    def _config(self) -> QuadSimConfig:
        try:
            return QuadSimConfig.from_values(self.values)
        except ValueError as exc:  # a vehicle or a combination of values the ranges do not catch
            raise ParameterError(str(exc)) from exc

    def _new_episode_state(self) -> None:
        """Everything an episode changes, from the parameters' values: a fresh process's state."""
        self.cfg = p = self._config()
        self.platform = Platform(p)
        self.rejections = RejectionCounter(log=self.get_logger().warning)
        stop_at_s = p.lockstep_stop_at_s
        self.loop = timing.LockstepLoop(self.tick_ns, p.lockstep_timeout_s, p.startup_timeout_s,
                                        stop_at_ns=convert.s_to_ns(stop_at_s) if stop_at_s > 0 else None)
        self.late = timing.LateCommandCounter(self.tick_ns)
        self.sim_time_ns: int | None = None  # None until the clock starts (after engagement)
        self.commands_received = 0
        self._last_odom = None
        self._last_clock = None
        self._last_counts = None
        self._startup_wall_s = self._wall_s()
        self._engaged = not p.engage_from_target
        self._carried_stamp_ns: int | None = None  # real time: stamp of the target state carried to
        # Real time, before the first command: (stamp, true state) of the odometry sent, the newest
        # last, so the platform starts from the one the first command answers.
        self._held_odometry: deque[tuple[int, np.ndarray]] = deque(maxlen=_HELD_ODOMETRY_KEPT)

    def _subscribe_target_until_engaged(self) -> None:
        if not self._engaged and self._target_sub is None:
            self._target_sub = self.create_subscription(
                contract.TARGET_ODOM.msg_type,
                contract.TARGET_ODOM.name,
                self._on_target_odom,
                contract.TARGET_ODOM.qos.to_ros(),
            )

    def start_episode(self) -> None:
        """The platform engages (at the target's odometry when it engages from the target) and, in
        lock-step, the clock starts at 0 once the subscriptions are matched."""
        self._drop_target_subscription()
        self._new_episode_state()
        self._subscribe_target_until_engaged()
        if self._engaged and self.lockstep:
            self._start_lockstep_when_matched()

    def end_episode(self) -> None:
        self._drop_target_subscription()  # the clock stops at the episode's last tick

    def episode_ends_by_transition(self) -> bool:
        return self.lockstep

    def _drop_target_subscription(self) -> None:
        if self._target_sub is not None:
            self.destroy_subscription(self._target_sub)
            self._target_sub = None

    def _wall_s(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    def _on_target_odom(self, msg) -> None:
        if not self.active:
            return
        # In real time the platform is carried with the target until the first motor command (the
        # MPC may take seconds to start): engagement happens when the controller is live, not
        # before, so the quad never flies uncontrolled (as the rehearsal vehicle is carried).
        if self._engaged and (self.lockstep or self.commands_received > 0):
            return
        try:
            x_target, stamp_ns = convert.state_ned_from_odometry(msg)
        except MessageRejected as exc:
            self.rejections.reject("target odometry", exc)
            return
        v_world_ned = frames.velocity_world_from_state_ned(x_target)
        self.platform.engage_at_target(x_target)
        self._carried_stamp_ns = stamp_ns
        first = not self._engaged
        self._engaged = True
        if self.lockstep:
            self.destroy_subscription(self._target_sub)
            self._target_sub = None
        if not first:
            return
        self.get_logger().info(
            f"engaged at the target: NED position {np.round(x_target[frames.POS], 2).tolist()} m, "
            f"yaw {np.degrees(x_target[frames.YAW]):.1f} deg, world velocity {np.round(v_world_ned, 2).tolist()} m/s"
        )
        if self.lockstep:
            self._start_lockstep_when_matched()

    def _check_startup_timeout(self, waiting_for: str = "target odometry") -> bool:
        if self._wall_s() - self._startup_wall_s <= self.cfg.startup_timeout_s:
            return False
        self._fail(f"no {waiting_for} within startup_timeout_s = {self.cfg.startup_timeout_s} s")
        return True

    def _fail(self, reason: str) -> None:
        self.get_logger().error(f"quad_sim stops: {reason}")
        self.request_exit(EXIT_STARTUP_TIMEOUT, reason)  # the final status says it, at level error

    # --- commands ---------------------------------------------------------------------------
    def _on_motor_command(self, data: bytes) -> None:
        if not self.active:
            return
        if self.lockstep and self.sim_time_ns is None:
            # No tick is out, so no command answers one: one sent in the previous episode (a
            # fresh process never sees a command before its first tick).
            return
        try:
            stamp_ns, times_s, values = convert.control_trajectory_from_bytes(data, contract.MOTOR_JOINTS)
            if not self.lockstep and self.commands_received > 0 and self.sim_time_ns is not None:
                # A vehicle takes a command when it arrives: what it flew until now was the last
                # plan. (Integrated on the next timer instead, the new plan also flew the part of
                # the interval before its arrival: a platform better than a real one, and not
                # what the MPC's disturbance estimator predicts, applied_from.)
                self._integrate_to(self.get_clock().now().nanoseconds, whole_steps=False)
            self.platform.follower.accept(stamp_ns, times_s, values)
        except MessageRejected as exc:
            self.rejections.reject("motor command", exc)
            self._publish_status_if_counts_changed()
            return
        self.commands_received += 1
        if self._target_sub is not None and not self.lockstep:
            self.destroy_subscription(self._target_sub)  # engaged for good: the controller is live
            self._target_sub = None
        if self.commands_received == 1 and not self.lockstep and self._engaged:
            self._start_realtime(stamp_ns)
        if self.sim_time_ns is None:
            return
        if self.lockstep:
            if self._engaged and self.loop.on_command(stamp_ns):
                self._step_tick()
        else:
            self.late.on_command(self.sim_time_ns)

    # --- lock-step ----------------------------------------------------------------------------
    def _on_parameters_set(self, parameters) -> None:
        for parameter in parameters:
            if parameter.name == "lockstep_start_held" and not parameter.value and self._start_held:
                self._start_held = False
                if self.active and self._engaged and self.lockstep:
                    self._start_lockstep_when_matched()

    def _subscriptions_matched(self) -> bool:
        if self._start_held:
            return False
        n_clock, n_odom = self._start_subscriptions
        return self.clock_pub.get_subscription_count() >= n_clock and self.odom_pub.get_subscription_count() >= n_odom

    def _start_lockstep_when_matched(self) -> None:
        """The first tick goes out once every expected subscriber is matched (checked again on the
        lock-step timer until then): a recorder matched late would miss it."""
        if self.sim_time_ns is None and self._subscriptions_matched():
            self._start_lockstep()

    def _start_lockstep(self) -> None:
        self.sim_time_ns = self.loop.t_ns
        self._publish_tick()
        self.loop.start(self._wall_s())

    def _publish_tick(self) -> None:
        clock = contract.CLOCK.msg_type()
        clock.clock = convert.ns_to_stamp(self.sim_time_ns)
        self._last_clock = clock
        self.clock_pub.publish(clock)
        self._publish_odom()

    def _step_tick(self) -> None:
        t_next = self.loop.t_ns + self.tick_ns
        self.platform.fly(self.sim_time_ns, t_next)
        self.sim_time_ns = t_next
        self.loop.advance(self._wall_s())
        self._publish_tick()
        self._publish_status_if_counts_changed()

    def _on_lockstep_timer(self) -> None:
        if not self.active:
            return
        if not self._engaged:
            self._check_startup_timeout()
            return
        if self.sim_time_ns is None:  # engaged, waiting for the subscriptions
            self._start_lockstep_when_matched()
            if self.sim_time_ns is None:
                counts = [self.clock_pub.get_subscription_count(), self.odom_pub.get_subscription_count()]
                self._check_startup_timeout(
                    f"match of {self._start_subscriptions} subscriptions on /clock, odom (have {counts})"
                    + (" and the release of lockstep_start_held" if self._start_held else "")
                )
            return
        action = self.loop.poll(self._wall_s())
        if action == timing.REPUBLISH:
            # Re-send exactly what was sent for t_0: a late subscriber gets the same tick.
            self.clock_pub.publish(self._last_clock)
            self.odom_pub.publish(self._last_odom)
        elif action == timing.STEP:
            self.get_logger().warning(
                f"lock-step: no motor command for t = {self.loop.t_ns} ns within lockstep_timeout_s = "
                f"{self.cfg.lockstep_timeout_s} s (deadline miss {self.loop.deadline_misses}): the plan held is flown"
            )
            self._step_tick()
        elif action == timing.STARTUP_TIMEOUT:
            self._fail(f"no motor command within startup_timeout_s = {self.cfg.startup_timeout_s} s")

    # --- real time ------------------------------------------------------------------------------
    def _start_realtime(self, command_stamp_ns: int) -> None:
        """The first command: the platform starts flying from the odometry it answers, at that
        odometry's stamp (the state the MPC solved from; a flight-log target starts its replay at
        this stamp too). Carried on to a later target state instead (up to a solve's time later),
        it flew the plan 5-12 ms short of what the MPC and its disturbance estimator predicted,
        which the estimator read as a 5 m/s^2 disturbance (real_flight in real time). A stamp the
        node did not send (older than it keeps) starts from the state held now, at the later of
        the command's stamp and that state's."""
        stamp_ns = int(command_stamp_ns)
        answered = next((x for t, x in self._held_odometry if t == stamp_ns), None)
        if answered is not None:
            self.platform.place(answered)
            start_ns = stamp_ns
        else:
            start_ns = stamp_ns if self._carried_stamp_ns is None else max(stamp_ns, self._carried_stamp_ns)
        self._held_odometry.clear()
        self.sim_time_ns = start_ns
        self.get_logger().info(
            f"controller live: flying from t = {start_ns * 1e-9:.3f} s (the first command's stamp "
            f"{stamp_ns * 1e-9:.3f} s{'' if answered is not None else ', not an odometry sent'})"
        )

    def _on_realtime_timer(self) -> None:
        if not self.active:
            return
        if not self._engaged:
            self._check_startup_timeout()
            return
        now_ns = self.get_clock().now().nanoseconds
        if self.sim_time_ns is None or self.commands_received == 0:
            # Nothing integrates before the first command: the platform is held (or carried with
            # the target, above) and its odometry goes out so the MPC can start.
            self.sim_time_ns = now_ns
            self._publish_odom(held=True)
            self._held_odometry.append((now_ns, self.platform.sim.state))
            return
        self._integrate_to(now_ns)
        self._publish_odom()

    def _integrate_to(self, now_ns: int, whole_steps: bool = True) -> None:
        """Integrates in sim_dt steps up to now (whole_steps=False: the rest as a shorter last
        step, so the platform is at now); a stall longer than 0.5 s is skipped, not replayed."""
        if now_ns - self.sim_time_ns > 500_000_000:
            self.sim_time_ns = now_ns - self.dt_ns
        target_ns = self.sim_time_ns + ((now_ns - self.sim_time_ns) // self.dt_ns) * self.dt_ns
        t_ns = self.sim_time_ns
        while t_ns < target_ns:
            self.platform.sim.step(self.platform.follower.command_at(t_ns), self.dt_ns * 1e-9)
            t_ns += self.dt_ns
            self.late.on_time(t_ns)
        if not whole_steps and now_ns > t_ns:
            self.platform.sim.step(self.platform.follower.command_at(t_ns), (now_ns - t_ns) * 1e-9)
            t_ns = now_ns
            self.late.on_time(t_ns)
        self.sim_time_ns = t_ns

    # --- outputs -----------------------------------------------------------------------------
    def _publish_odom(self, held: bool = False) -> None:
        frame = contract.PLATFORM_HELD_FRAME if held else contract.PLATFORM_BODY_FRAME
        self._last_odom = convert.odometry_bytes(self.platform.sim.measured_state(), self.sim_time_ns, frame)
        self.odom_pub.publish(self._last_odom)

    def status_values(self) -> dict:
        t_ns = self.sim_time_ns if self.sim_time_ns is not None else 0
        # The typed part (q2p_msgs_py.status) is what other programs read: the crash verdict the
        # launcher ends a run with, the counts the report sums; the rest is for people.
        status = PlatformStatus(
            sim_time_s=t_ns * 1e-9, crashed=self.platform.sim.crashed,
            late_commands=self.loop.deadline_misses if self.lockstep else self.late.late_commands,
            crash_after_s=self.platform.sim.crash_time_s,  # since engagement
            ground_altitude_m=self.platform.sim.ground_altitude_m,
            counts=FaultCounts(deadline_misses=self.loop.deadline_misses, rejected_total=self.rejections.total),
        )
        return {
            "phase": (self.loop.phase if self.lockstep else "running") if self._engaged else "engaging",
            "tick": self.loop.tick_index if self.lockstep else t_ns // self.tick_ns,
            "lockstep": self.lockstep,
            "integrator": self.platform.sim.integrator,
            "motor_lag": self.platform.sim.motor_lag,
            "motor_lag_s": self.platform.sim.motor_lag_s,
            "commands_received": self.commands_received,
            "commands_accepted": self.platform.follower.commands_accepted,
            "clipped_commands": self.platform.follower.clipped_commands,
            "holding_last_point": self.platform.follower.holding_last_point(t_ns),
            "past_plan_end_steps": self.platform.follower.past_end_steps,
            "plan_stamp_ns": -1 if self.platform.follower.stamp_ns is None else self.platform.follower.stamp_ns,
            **self.rejections.as_dict(),
            **status.values(),
        }

    def _counts(self) -> tuple:
        return (
            self.loop.deadline_misses, self.late.late_commands, self.rejections.total,
            self.platform.follower.clipped_commands, self.platform.sim.crashed,
        )

    def _publish_status_if_counts_changed(self) -> None:
        if self.platform is None:
            return
        # A fault counter's change goes out at once (not only on the 0.5 s timer), so the last
        # status recorded before a stop has every count.
        if self._counts() != self._last_counts:
            self._publish_status()

    def publish_final_status(self, reason: str) -> None:
        if self.platform is None:
            return  # no episode yet: nothing to report
        failed = bool(self.exit_code)
        self._publish_status(convert.LEVEL_ERROR if failed else convert.LEVEL_OK, reason if failed else f"stopped: {reason}")

    def _publish_status(self, level: int = convert.LEVEL_OK, message: str = "") -> None:
        if self.platform is None:
            return  # before the first episode
        t_ns = self.sim_time_ns if self.sim_time_ns is not None else 0
        self._last_counts = self._counts()
        values = self.status_values()
        if level == convert.LEVEL_OK and (values["late_commands"] or self.rejections.total):
            level = convert.LEVEL_WARN
        if self.platform.sim.crashed and level != convert.LEVEL_ERROR:
            level = convert.LEVEL_ERROR
            message = message or (
                f"crashed: below the ground at {self.platform.sim.ground_altitude_m:.1f} m {self.platform.sim.crash_time_s:.2f} s after engagement"
            )
        self.status_pub.publish(self.status_bytes(NODE_NAME, values, t_ns, level, message))


def main(args=None) -> int:
    return run_node(QuadSimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
