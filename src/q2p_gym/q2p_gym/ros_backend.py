"""The ros backend: the lock-step ROS graph, started through the launcher's API, with the env in the
scenario player's place (the one module of q2p_gym that imports rclpy).

    backend = RosBackend("sim", overrides)   # a ROS_DOMAIN_ID of its own for its lifetime
    backend.reset(episode)                    # (re)starts the graph with the episode's parameters
    backend.step(controls, offsets_s, n)      # answers n /clock ticks, reads the topics
    backend.close()

A run is launch.plan_run (the profile, the scenario, the overrides: the same merge the core backend
gets) less the scenario_player process; launch.Graph and its Supervisor start the nodes in the
run's domain, the clock owner (quad_sim) last, told how many /clock and odometry subscriptions to
wait for (docs/lockstep.md, start-up), the env's among them. No recorder: the env's node is the
only extra participant. In the env's node:
- on /clock = t_k inside the current step: publish /q2p/policy/command stamped t_k (the action's
  window seen from t_k, q2p_gym.actions.window_at, as the core backend computes it); a repeated
  tick re-sends it (the lock-step protocol's re-send);
- /q2p/target/odom, /q2p/platform/odom and /q2p/mpc/status are kept by stamp; a step returns once
  it holds, for each of its ticks, the platform odometry stamped t_k, the X8's last odometry at or
  before t_k (current: scenarios.state_is_current) and the MPC's solve status stamped t_k, and the
  X8's odometry of the next tick.
Between steps the graph waits for the env (target_model waits for the policy command, quad_sim for
the motor command): their lock-step timeouts are set to the maximum (600 s), so an agent that
thinks for less than that never changes the run.

Reset, once the graph runs, keeps its processes (reset_in_place, the default): the nodes are
lifecycle nodes (q2p_runtime.node_utils.Q2pLifecycleNode) and each, in turn, is deactivated (its
episode ends), given the episode's parameters (set_parameters_atomically) and activated (the new
episode starts inside the call, its state as a fresh process's). The order: the MPC (it then drops what the last episode still has in flight), the
clock owner (stops, waits to engage at the target), the target model (spawns; its odometry engages
the platform, whose tick 0 starts the episode); a platform that spawns from its parameters goes
last instead. The first reset, a dead graph, or
reset_in_place=False start the processes (a few seconds). Everything the env reads crossed a
topic: the numbers equal the core backend's, after either reset (tests/test_gym_env.py).
"""

from __future__ import annotations

import shutil
import tempfile
import threading
import time
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np
from q2p_msgs_py.status import SolveStatus
from q2p_quad_sim.config import QuadSimConfig
from q2p_target_model.config import TargetConfig

from q2p_msgs_py import contract, convert, wire

from . import actions
from .backend import BASE_SCENARIO, EpisodeParams, StepResult, TickRecord, merge

# The graph must wait for the env however long the agent takes between steps (params' maximum).
WAIT_FOR_ENV = {
    "target_model": {"lockstep_timeout_s": 600.0},
    "quad_sim": {"lockstep_timeout_s": 600.0, "startup_timeout_s": 3600.0},
}
PLAYER = "scenario_player"


class GraphError(RuntimeError):
    """A node of the graph died, or the graph did not answer in time."""


class _EnvNode:
    """The env's rclpy node, in a context of its own (the graph's domain), spun in a thread."""

    def __init__(self, domain_id: int, target_rate_hz: float):
        import rclpy
        from q2p_runtime.node_utils import events_executor
        from q2p_runtime.ros_env import use_q2p_fastdds_profile

        use_q2p_fastdds_profile()  # before this process's first participant (ros_env says why)
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("q2p_gym_env", context=self.context)
        self.target_rate_hz = float(target_rate_hz)
        self.cond = threading.Condition()
        self.clock_ns: int | None = None
        self.platform: dict[int, np.ndarray] = {}
        self.target: dict[int, np.ndarray] = {}
        self.status: dict[int, SolveStatus] = {}
        self.applied: dict[int, np.ndarray] = {}  # the X8's command as flown, by its stamp (shield on)
        self._plan = None  # (k0_ns, n_ticks, tick_ns, controls, offsets, horizon_s)
        self._plan_end_ns = 0
        self._sent: dict[int, object] = {}
        self._clients: dict[str, object] = {}
        qos = lambda t: t.qos.to_ros()  # noqa: E731
        self.pub = self.node.create_publisher(contract.POLICY_COMMAND.msg_type, contract.POLICY_COMMAND.name,
                                              qos(contract.POLICY_COMMAND))
        self.node.create_subscription(contract.CLOCK.msg_type, contract.CLOCK.name, self._on_clock, qos(contract.CLOCK))
        # The streams as bytes (convert's *_from_bytes: the same values, several per tick).
        self.node.create_subscription(contract.TARGET_ODOM.msg_type, contract.TARGET_ODOM.name,
                                      self._on_odom(self.target), qos(contract.TARGET_ODOM), raw=True)
        self.node.create_subscription(contract.PLATFORM_ODOM.msg_type, contract.PLATFORM_ODOM.name,
                                      self._on_odom(self.platform), qos(contract.PLATFORM_ODOM), raw=True)
        self.node.create_subscription(contract.MPC_STATUS.msg_type, contract.MPC_STATUS.name, self._on_status,
                                      qos(contract.MPC_STATUS), raw=True)
        self.node.create_subscription(contract.TARGET_APPLIED_COMMAND.msg_type, contract.TARGET_APPLIED_COMMAND.name,
                                      self._on_applied, qos(contract.TARGET_APPLIED_COMMAND), raw=True)
        self.executor = events_executor(self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="q2p-gym-env", daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    # --- callbacks (the executor's thread) ----------------------------------------------------
    def _on_odom(self, store: dict):
        def on_message(data: bytes):
            x, stamp, _child = convert.odometry_from_bytes(data)
            with self.cond:
                store.setdefault(stamp, x)  # a re-sent tick is a copy
                self._notify()

        return on_message

    def _on_status(self, data: bytes):
        stamp, values = convert.status_from_bytes(data)
        solve = SolveStatus.from_values(values)
        if solve is None:  # a status before the first solve
            return
        with self.cond:
            self.status.setdefault(stamp, solve)
            self._notify()

    def _on_applied(self, data: bytes):
        stamp, _times, values = convert.control_trajectory_from_bytes(data, contract.X8_CONTROL_JOINTS)
        with self.cond:
            self.applied[stamp] = values  # the newest judgement of a command stamped so
            self._notify()

    def _notify(self) -> None:
        """Wakes the env's thread (under the lock) when what came can end its wait: during a step,
        once its last tick is out (before that the step cannot be complete); else always."""
        if self._plan is None or self.clock_ns is None or self.clock_ns >= self._plan_end_ns:
            self.cond.notify_all()

    def _on_clock(self, msg):
        t_ns = convert.stamp_to_ns(msg.clock)
        with self.cond:
            self.clock_ns = t_ns if self.clock_ns is None else max(self.clock_ns, t_ns)
            self._notify()
            if t_ns in self._sent:  # a repeated tick: re-send what it got
                self.pub.publish(self._sent[t_ns])
                return
            if self._plan is None:
                return
            k0, n, tick_ns, controls, offsets, horizon_s = self._plan
            j, rest = divmod(t_ns - k0, tick_ns)
            if rest or not 0 <= j < n:
                return  # not this step's tick: the graph waits for the next step
            times, values = actions.window_at(controls, offsets, j * (tick_ns / wire.NS_PER_S), horizon_s)
            command = convert.control_trajectory_bytes(times, values, contract.X8_CONTROL_JOINTS, t_ns)
            self._sent = {t_ns: command}
            self.pub.publish(command)

    # --- the env's side -----------------------------------------------------------------------
    def begin_episode(self) -> None:
        """Forgets the last episode: its plan, its re-sends, its clock and what the topics carried."""
        with self.cond:
            self._plan, self._sent, self.clock_ns = None, {}, None
            for store in (self.platform, self.target, self.status, self.applied):
                store.clear()

    def change_state(self, node_name: str, transition: str, timeout_s: float) -> None:
        """The lifecycle transition ("deactivate", "activate", ...) of the node (one client per node)."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState
        from q2p_runtime.node_utils import call_service

        service = f"/{node_name}/change_state"
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(ChangeState, service)
        request = ChangeState.Request(transition=Transition(label=transition))
        response = call_service(self.node, ChangeState, service, request, timeout_s, client=client)
        if response is None:
            raise GraphError(f"{node_name} did not answer its {transition} within {timeout_s:g} s")
        if not response.success:
            raise GraphError(f"{node_name} refused to {transition} (its log says why)")

    def set_parameters(self, node_name: str, values: Mapping, timeout_s: float) -> None:
        """Sets values ({name: value}) on the node atomically (one client per node, kept)."""
        from q2p_runtime.node_utils import call_service
        from rcl_interfaces.srv import SetParametersAtomically
        from rclpy.parameter import Parameter

        service = f"/{node_name}/set_parameters_atomically"
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(SetParametersAtomically, service)
        request = SetParametersAtomically.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
        response = call_service(self.node, SetParametersAtomically, service, request, timeout_s, client=client)
        if response is None:
            raise GraphError(f"{node_name} did not answer set_parameters_atomically within {timeout_s:g} s")
        if not response.result.successful:
            raise GraphError(f"{node_name} refused the episode's parameters: {response.result.reason}")

    def set_step(self, k0_ns: int, n_ticks: int, tick_ns: int, controls, offsets, horizon_s: float) -> None:
        with self.cond:
            self._plan = (int(k0_ns), int(n_ticks), int(tick_ns), np.array(controls), np.array(offsets), float(horizon_s))
            self._plan_end_ns = int(k0_ns) + int(n_ticks) * int(tick_ns)
        # The first tick of the step is already out (the graph waits on it): answer it now.
        if self.clock_ns is not None and self.clock_ns == k0_ns:
            self._on_clock(_Clock(k0_ns))

    def target_at(self, t_ns: int) -> np.ndarray | None:
        """The X8's odometry of tick t_ns: its last step at or before it, if that is the current one."""
        from q2p_target_model.scenarios import state_is_current

        stamps = [s for s in self.target if s <= t_ns]
        if not stamps:
            return None
        last = max(stamps)
        return self.target[last] if state_is_current(t_ns, last, self.target_rate_hz) else None

    def wait(self, ready, timeout_s: float, alive, what: str):
        """Waits until ready() (under the lock) returns a value; GraphError when a node died or the
        timeout passed."""
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while True:
                value = ready()
                if value is not None:
                    return value
                death = alive()
                if death is not None:
                    raise GraphError(f"the graph stopped while the env waited for {what}: {death}")
                if time.monotonic() > deadline:
                    raise GraphError(f"the graph did not answer within {timeout_s:g} s: waiting for {what}")
                self.cond.wait(0.1)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            if self.context.ok():
                self._rclpy.shutdown(context=self.context)
            self.context.destroy()  # the participant now, not at garbage collection


class _Clock:
    """A /clock message's shape, to answer a tick already received."""

    def __init__(self, t_ns: int):
        self.clock = convert.ns_to_stamp(t_ns)


class RosBackend:
    name = "ros"

    def __init__(self, profile: str = "sim", overrides: Mapping[str, Mapping] | None = None,
                 startup_timeout_s: float = 120.0, step_timeout_s: float = 60.0, keep_runs: Path | None = None,
                 reset_in_place: bool = True):
        from q2p_runtime.ros_env import DomainLease

        from q2p_bringup import launch

        self._launch = launch
        launch.ensure_localhost_discovery()
        self.profile = profile
        self.overrides = merge(overrides, {})
        self.startup_timeout_s = float(startup_timeout_s)
        self.step_timeout_s = float(step_timeout_s)
        self.reset_in_place = bool(reset_in_place)
        self.restarts = 0  # resets that started the graph's processes
        self.lease = DomainLease()
        self._own_dir = keep_runs is None
        self.runs_dir = Path(tempfile.mkdtemp(prefix="q2p-gym-ros-")) if keep_runs is None else Path(keep_runs)
        self.episodes = 0
        self.graph = None
        self.node: _EnvNode | None = None
        self.plan = None
        self.t_ns = 0

    # --- the graph ----------------------------------------------------------------------------
    def _plan(self, episode: EpisodeParams):
        launch = self._launch
        self.episodes += 1
        opts = launch.RunOptions(
            profile=self.profile, scenario=BASE_SCENARIO, mode="lockstep", duration_s=1e6,
            out_dir=self.runs_dir / f"episode-{self.episodes:05d}",
            overrides=merge(merge(self.overrides, episode.overrides()), WAIT_FOR_ENV),
        )
        plan = launch.plan_run(opts, env=self.lease.env())
        return replace(plan, processes=tuple(p for p in plan.processes if p.node_name != PLAYER))

    def _stop_graph(self) -> None:
        if self.graph is not None:
            self.graph.stop(2.0)
            self.graph = None
        if self.node is not None:
            self.node.close()
            self.node = None

    def _alive(self):
        death = self.graph.supervisor.first_death() if self.graph is not None else None
        return death.describe(5) if death is not None else None

    def _start_graph(self, plan) -> None:
        from q2p_bringup import config as cfg

        launch = self._launch
        plan.out_dir.mkdir(parents=True, exist_ok=True)
        for path, data in plan.files.items():
            cfg.write_params_file(data, path, {})
        self.node = _EnvNode(plan.domain_id, plan.params["target_model"]["rate_hz"])
        self.graph = launch.Graph(plan, say=lambda *a: None)
        owner = plan.clock_owner
        for proc in plan.processes:
            if proc.node_name != owner:
                self.graph.start_process(proc)
        node = self.node.node
        # Every other node's topics are up (as the launcher waits for its recorder): the policy
        # command has its reader (target_model), the streams the env reads have their writers.
        needed_publishers = (contract.TARGET_ODOM.name, contract.TARGET_REFERENCE.name, contract.MPC_STATUS.name,
                             contract.MOTOR_COMMAND.name)

        def graph_up():
            if node.count_subscribers(contract.POLICY_COMMAND.name) < 1:
                return None
            return True if all(node.count_publishers(t) >= 1 for t in needed_publishers) else None

        self.node.wait(graph_up, self.startup_timeout_s, self._alive, "the nodes to come up")
        time.sleep(0.3)  # a node creates its endpoints one after another
        counts = [node.count_subscribers(t) for t in ("/clock", contract.PLATFORM_ODOM.name)]
        proc = next(p for p in plan.processes if p.node_name == owner)
        arg = f"{owner}:lockstep_start_subscriptions:=[{', '.join(str(c) for c in counts)}]"
        self.graph.start_process(replace(proc, args=(*proc.args, "-p", arg)))

    @property
    def tick_s(self) -> float:
        return self.tick_ns / wire.NS_PER_S

    @property
    def horizon_s(self) -> float:
        return float(self.plan.params["target_model"]["horizon_s"])

    # --- the backend API ------------------------------------------------------------------------
    def _episode_order(self) -> tuple[str, ...]:
        """The nodes an episode resets, in this order (the module's doc says why): the one that
        engages at the other waits for it, so it goes first (a platform spawned from parameters
        would start the clock before the target model had reset, and wait for its re-send)."""
        if QuadSimConfig.from_values(self.plan.params["quad_sim"]).engage_from_target:
            return ("mpc", "quad_sim", "target_model")
        return ("mpc", "target_model", "quad_sim")

    def reset(self, episode: EpisodeParams) -> StepResult:
        if self.reset_in_place and self.graph is not None and self._alive() is None:
            self._reset_nodes(episode)
        else:
            self._stop_graph()
            self.plan = self._plan(episode)
            self.tick_ns = wire.s_to_ns(self.plan.params["quad_sim"]["tick_period_s"])
            self._start_graph(self.plan)
            self.restarts += 1
        self.t_ns = 0
        self._shielded = TargetConfig.from_values(self.plan.params["target_model"]).shield_config.shield
        x = self.node.wait(lambda: self.node.target_at(0) if self.node.clock_ns == 0 else None,
                           self.startup_timeout_s, self._alive, "the first tick and the X8's engagement")
        return StepResult((), 0, x)

    def _reset_nodes(self, episode: EpisodeParams) -> None:
        """The next episode in the running graph: each node's episode ends, it takes the new one's
        parameters and starts it (its lifecycle's deactivate, a parameter set, activate)."""
        self.episodes += 1
        values = episode.overrides()
        in_graph = {p.node_name for p in self.plan.processes}
        self.node.begin_episode()
        for name in self._episode_order():
            if name in in_graph:
                self.node.change_state(name, "deactivate", self.step_timeout_s)
                if values.get(name):
                    self.node.set_parameters(name, values[name], self.step_timeout_s)
                self.node.change_state(name, "activate", self.step_timeout_s)

    def step(self, controls: np.ndarray, offsets_s: np.ndarray, n_ticks: int) -> StepResult:
        node, k0 = self.node, self.t_ns
        node.set_step(k0, n_ticks, self.tick_ns, controls, offsets_s, self.horizon_s)
        end = k0 + n_ticks * self.tick_ns
        ticks = [k0 + j * self.tick_ns for j in range(n_ticks)]
        # With the shield each tick's command comes back as flown (stamped as the env sent it).
        shielded = self._shielded

        def done():
            if node.clock_ns is None or node.clock_ns < end:
                return None
            rows = []
            for t in ticks:
                x_target, status = node.target_at(t), node.status.get(t)
                applied = node.applied.get(t)
                if t not in node.platform or x_target is None or status is None or (shielded and applied is None):
                    return None
                rows.append((t, node.platform[t], x_target, status, applied))
            x_next = node.target_at(end)
            return None if x_next is None else (rows, x_next)

        rows, x_next = node.wait(done, self.step_timeout_s, self._alive, f"the ticks {k0}..{end} ns")
        records = tuple(
            TickRecord(t_ns=t, platform_ned=x_p, target_ned=x_t, solve=s, applied_values=applied)
            for t, x_p, x_t, s, applied in rows
        )
        with node.cond:  # what the next steps no longer need (the X8's: all but its odometry at `end`)
            for store in (node.platform, node.status, node.applied):
                for t in [s for s in store if s < k0]:
                    del store[t]
            at_end = max(s for s in node.target if s <= end)
            for t in [s for s in node.target if s < at_end]:
                del node.target[t]
        self.t_ns = end
        return StepResult(records, end, x_next)

    def close(self) -> None:
        self._stop_graph()
        if self.lease is not None:
            self.lease.release()
            self.lease = None
        if self._own_dir and self.runs_dir.exists():
            shutil.rmtree(self.runs_dir, ignore_errors=True)
