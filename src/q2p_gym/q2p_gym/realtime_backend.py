"""The real-time backend ("rehearsal"): the rehearsal profile's graph on the wall clock (target
model, MPC, MAVLink bridge, the PX4-like vehicle on 127.0.0.1), the env in the scenario player's
place. Not reproducible (wall-clock timing): the env's equivalence and determinism are the core
and ros backends'.

As in the profile, the X8 spawns at the vehicle's first odometry (target_model
engage_from_platform): the episode's spawn options do not apply, the task's targets do. Reset
(re)starts the graph and returns once the flight has started (the MPC's first solves published,
the X8's odometry flowing). A step publishes the action's window at once and then at the control
rate on a wall timer (stamped with the wall clock, as the scenario player does in real time),
sleeps out the action period, and reports the platform odometries received in it, each with the
X8's last odometry at or before its stamp and the MPC status of its solve. Time (`t_ns`) counts
from the flight's start.

"field" would be the same with the field profile and a real vehicle; its reset is a flight
procedure (land, re-arm, take off), not a process restart: not built.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from q2p_msgs_py import contract, convert, wire

from . import actions
from .backend import BASE_SCENARIO, EpisodeParams, StepResult, TickRecord, merge
from .ros_backend import PLAYER, RosBackend, _EnvNode


class _RealtimeEnvNode(_EnvNode):
    def __init__(self, domain_id: int, target_rate_hz: float, control_rate_hz: float):
        super().__init__(domain_id, target_rate_hz)
        self._rt = None  # (start_ns, controls, offsets, horizon_s)
        self.node.create_timer(1.0 / control_rate_hz, self._on_timer)

    def now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def set_action(self, controls, offsets, horizon_s: float) -> int:
        start = self.now_ns()
        with self.cond:
            self._rt = (start, np.array(controls), np.array(offsets), float(horizon_s))
        self._on_timer()
        return start

    def _on_timer(self):
        with self.cond:
            if self._rt is None:
                return  # before the first step the target flies its trim (command_timeout_s)
            start, controls, offsets, horizon_s = self._rt
        t_ns = self.now_ns()
        times, values = actions.window_at(controls, offsets, (t_ns - start) / wire.NS_PER_S, horizon_s)
        self.pub.publish(convert.control_trajectory_bytes(times, values, contract.X8_CONTROL_JOINTS, t_ns))

    def latest_target_at(self, t_ns: int):
        stamps = [s for s in self.target if s <= t_ns]
        return self.target[max(stamps)] if stamps else None

    def latest_status_at(self, t_ns: int):
        stamps = [s for s in self.status if s <= t_ns]
        return self.status[max(stamps)] if stamps else None

    def latest_applied_at(self, t_ns: int):
        stamps = [s for s in self.applied if s <= t_ns]
        return self.applied[max(stamps)] if stamps else None


class RealtimeBackend(RosBackend):
    name = "rehearsal"

    def __init__(self, profile: str = "rehearsal", overrides=None, scheduling: bool = False, **kwargs):
        super().__init__(profile, overrides, **kwargs)
        self.scheduling = bool(scheduling)  # the profile's real-time classes: off on a shared computer

    def _plan(self, episode: EpisodeParams):
        from q2p_bringup import config as cfg

        launch = self._launch
        self.episodes += 1
        nodes = {p.node_name for p in cfg.load_profile(self.profile).processes}
        overrides = {n: v for n, v in merge(self.overrides, episode.overrides()).items() if n in nodes}
        opts = launch.RunOptions(
            profile=self.profile, scenario=BASE_SCENARIO, mode="realtime", duration_s=1e6,
            out_dir=self.runs_dir / f"episode-{self.episodes:05d}", overrides=overrides, scheduling=self.scheduling,
        )
        plan = launch.plan_run(opts, env=self.lease.env())
        return replace(plan, processes=tuple(p for p in plan.processes if p.node_name != PLAYER))

    def _start_graph(self, plan) -> None:
        from q2p_bringup import config as cfg

        launch = self._launch
        plan.out_dir.mkdir(parents=True, exist_ok=True)
        for path, data in plan.files.items():
            cfg.write_params_file(data, path, {})
        p_target = plan.params["target_model"]
        self.node = _RealtimeEnvNode(plan.domain_id, p_target["rate_hz"], p_target["control_rate_hz"])
        self.graph = launch.Graph(plan, say=lambda *a: None)
        for proc in plan.processes:
            if proc.node_name not in plan.start_last:
                self.graph.start_process(proc)
        node = self.node.node

        def graph_up():
            if node.count_subscribers(contract.POLICY_COMMAND.name) < 1:
                return None
            return True if all(node.count_publishers(t) >= 1 for t in (contract.TARGET_ODOM.name, contract.MPC_STATUS.name)) else None

        self.node.wait(graph_up, self.startup_timeout_s, self._alive, "the nodes to come up")
        for name in plan.start_last:  # the platform link last, as the launcher starts it
            self.graph.start_process(next(p for p in plan.processes if p.node_name == name))

    @property
    def tick_s(self) -> float:
        return 1.0 / float(self.plan.params["target_model"]["control_rate_hz"])

    def reset(self, episode: EpisodeParams) -> StepResult:
        self._stop_graph()
        self.plan = self._plan(episode)
        self._start_graph(self.plan)
        node = self.node

        def flying():  # a solve published and the X8's odometry after it
            if not node.status or not node.target:
                return None
            first = min(node.status)
            later = [s for s in node.target if s >= first]
            return (first, node.target[max(later)]) if later else None

        self.t0_ns, x = node.wait(flying, self.startup_timeout_s, self._alive, "the flight to start")
        self.t_ns = 0
        return StepResult((), 0, x)

    def step(self, controls: np.ndarray, offsets_s: np.ndarray, n_ticks: int) -> StepResult:
        node = self.node
        start = node.set_action(controls, offsets_s, self.horizon_s)
        end = start + wire.s_to_ns(n_ticks * self.tick_s)
        while (remaining := (end - node.now_ns()) / wire.NS_PER_S) > 0:  # paced on the wall clock
            time.sleep(min(remaining, 0.01))
            death = self._alive()
            if death is not None:
                raise RuntimeError(f"the rehearsal graph stopped: {death}")
        with node.cond:
            stamps = sorted(s for s in node.platform if start <= s < end) or [max(node.platform)]
            records = []
            for t in stamps:
                x_target = node.latest_target_at(t)
                records.append(TickRecord(
                    t_ns=t - self.t0_ns, platform_ned=node.platform[t],
                    target_ned=x_target if x_target is not None else node.target[max(node.target)],
                    solve=node.latest_status_at(t), applied_values=node.latest_applied_at(t),
                ))
            x = node.latest_target_at(end)
            for store in (node.platform, node.status, node.target, node.applied):  # keep the last of each before the step
                for s in sorted(s for s in store if s < start)[:-1]:
                    del store[s]
        self.t_ns = end - self.t0_ns
        return StepResult(tuple(records), self.t_ns, x)
