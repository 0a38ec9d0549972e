"""The whole mimicry loop in one process, without a ROS graph: the cores the nodes run, stepped in
the order docs/lockstep.md defines, configured from the parameter values the nodes would get.

    loop = MimicryLoop.from_config("sim", "pitch_disturbance", overrides={"quad_sim": {...}})
    run = loop.run(10.0)          # or loop.reset(); loop.tick() ... (one lock-step tick each)
    run.report()                  # the launcher's report keys, computed by q2p_bringup.report

One tick k (t_k = k * tick_ns), as the graph runs it:
1. quad_sim: the platform's odometry at t_k (QuadSim.measured_state).
2. target_model: JSBSim stepped at its own rate up to t_k (target.Target.advance: the odometry).
3. scenario_player (or the policy given): the X8 command for t_k (scenarios.PolicyPlayer), held by
   the target (Target.set_command); the X8 re-engaged at the platform if that is due
   (Target.reengage_if_lost); the target's predicted reference at t_k (Target.reference).
4. mpc: reference and odometry latched, one solve (the mpc node's core, q2p_mpc_node.core.MpcCore).
5. quad_sim: the motor command taken as a plan (plan.PlanFollower) and the platform integrated to
   t_{k+1} (sim.integrate_plan: the zero-order hold of the plan, motor lag if configured).
Engagement as in the graph: the target spawns from its parameters (or at the platform with
engage_from_platform), the platform at the target's first odometry (engage_from_target).

What a topic does to the numbers is applied too (q2p_msgs_py.wire: the quaternion round trip of a
state, the ns rounding of an offset): each core gets exactly the value its node would read, so a
run equals the lock-step graph's tick by tick (tests/test_mimicry_loop.py).

Parameters: the nodes' declared defaults, then the profile's files and node_params, the
scenario's file and the overrides, merged by q2p_bringup.config as the launcher does, plus the
lock-step flags the launcher sets. The declared defaults are read from the node modules' parameter
lists (an import of rclpy, no ROS context or DDS: nothing is started).

    python -m q2p_bringup.mimicry_loop --scenario pitch_disturbance --duration 10
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from q2p_mpc_node.closed_loop import saturated_fraction
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.core import MpcCore
from q2p_msgs_py.status import MpcStatus, SolveStatus
from q2p_msgs_py.wire import NS_PER_S
from q2p_quad_sim.config import QuadSimConfig
from q2p_quad_sim.platform import Platform
from q2p_target_model.aircraft import load_aircraft
from q2p_target_model.config import TargetConfig
from q2p_target_model.target import Target, engagement_from_platform
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import wire
from q2p_target_model import scenarios

from . import config as cfg

NODES = ("quad_sim", "mpc", "target_model", "scenario_player")
# Where the time of a tick goes (LoopTiming keys, in tick order).
PHASES = ("odometry", "target_step", "policy", "predictor", "mpc", "sim")


# --- parameters -----------------------------------------------------------------------------
def declared_defaults(profile: str = "sim") -> dict[str, dict]:
    """{node: {parameter: default}} as each node of the profile declares them."""
    from .declared import declared_by_node

    declared = declared_by_node(cfg.load_profile(profile))
    return {node: {p.name: p.default for p in declared[node].values()} for node in NODES}


def node_params(
    profile: str = "sim",
    scenario: str | None = None,
    overrides: Mapping[str, Mapping] | None = None,
    mode: str = "lockstep",
) -> dict[str, dict]:
    """{node: {parameter: value}}: what each node of the profile would run with (the launcher's
    merge, ${...} substitutions resolved, the lock-step flags set)."""
    from .launch import RunOptions, plan_run

    prof = cfg.load_profile(profile)
    missing = [n for n in NODES if n not in {p.node_name for p in prof.processes}]
    if missing:
        raise cfg.ConfigError(f"profile {prof.name!r} does not run {missing}: the loop needs {list(NODES)}")
    # The launcher's own plan (files in rcl's order, cross-node rules derived and checked, the
    # mode's flags): the loop runs with exactly what the graph's nodes would get. Nothing is written.
    opts = RunOptions(profile=profile, scenario=scenario, mode=mode, overrides={k: dict(v) for k, v in (overrides or {}).items()},
                      out_dir=Path(tempfile.gettempdir()) / "q2p-mimicry-loop-plan")
    plan = plan_run(opts, env={})
    lockstep = mode == "lockstep"
    out = declared_defaults(profile)
    for node in NODES:
        out[node].update(plan.params.get(node, {}))
        out[node]["use_sim_time"] = lockstep
    return out


def scenario_duration_s(profile: str = "sim", scenario: str | None = None) -> float:
    prof = cfg.load_profile(profile)
    return cfg.load_scenario(scenario or prof.default_scenario).duration_s


# --- records --------------------------------------------------------------------------------
@dataclass
class Tick:
    """One tick: what crossed each topic of the loop (as its receiver read it) and the MPC status."""

    t_ns: int
    platform_ned: np.ndarray  # (12,) the odometry at t_k (what the MPC read)
    target_odom: list[tuple[int, np.ndarray]]  # the target's odometry of the steps up to t_k
    policy_offsets_s: np.ndarray
    policy_values: np.ndarray
    reference_ned: np.ndarray  # (N+1, 12) at offsets reference_times_s after t_k
    motor_plan: np.ndarray  # (N, 4) the motor command: points at offsets command_times_s
    solver_status: str
    iterations: int
    success: bool
    fallback: str
    saturated_fraction: float
    solve_time_s: float
    # The status values the mpc node adds per solve: the mimicry margin (q2p_mpc_node.margin) and
    # its components, the RTI's rescues and last divergence.
    status: dict = field(default_factory=dict)
    # With the shield: the values (m, 4) of the command the X8 flies from t_k (at policy_offsets_s),
    # what /q2p/target/applied_command carries; None without it.
    applied_values: np.ndarray | None = None

    @property
    def motor_command(self) -> np.ndarray:
        """The point applied at t_k."""
        return self.motor_plan[0]

    @property
    def solve(self) -> SolveStatus:
        """The solve as the mpc node's status says it (q2p_msgs_py.status)."""
        return SolveStatus(
            solver_status=str(self.solver_status), iterations=int(self.iterations), success=bool(self.success),
            fallback=str(self.fallback), saturated_fraction=float(self.saturated_fraction),
            solve_time_ms=1e3 * self.solve_time_s, mimicry_margin=float(self.status.get("mimicry_margin", math.nan)),
        )

    def mpc_status(self, solves: int) -> MpcStatus:
        """The mpc node's status after this tick's solve, the `solves`-th (no counts: the loop has
        no deadlines and no messages to refuse)."""
        return MpcStatus(solves=solves, solve=self.solve, standing_in=self.status.get("standing_in"),
                         rescues=self.status.get("rescues"))


@dataclass
class MimicryRun:
    """A run's ticks as arrays (stamps in ns), plus where the wall time went."""

    ticks: list[Tick]
    target_t_ns: np.ndarray
    target_ned: np.ndarray
    wall_s: np.ndarray  # (K,) perf_counter after each tick
    timing_s: dict[str, float]  # phase -> CPU seconds (this thread) over the run
    tick_s: float
    target_status: dict = field(default_factory=dict)  # the target model's at the end (its status topic's)

    @property
    def t_ns(self) -> np.ndarray:
        return np.array([t.t_ns for t in self.ticks], dtype=np.int64)

    @property
    def platform_ned(self) -> np.ndarray:
        return np.array([t.platform_ned for t in self.ticks])

    @property
    def motor_commands(self) -> np.ndarray:
        return np.array([t.motor_command for t in self.ticks])

    @property
    def motor_plans(self) -> np.ndarray:
        return np.array([t.motor_plan for t in self.ticks])

    @property
    def reference_ned(self) -> np.ndarray:
        return np.array([t.reference_ned for t in self.ticks])

    def run_data(self):
        """The run as report.RunData, the bag's arrays: the report's metrics are computed from it
        exactly as from a bag."""
        from . import metrics
        from .report import RunData

        wall_ns = (np.asarray(self.wall_s) * 1e9).astype(np.int64)
        statuses = [{**t.status, **t.mpc_status(solves=k + 1).values()} for k, t in enumerate(self.ticks)]
        return RunData(
            platform=metrics.Track.from_samples(self.t_ns, self.platform_ned),
            target=metrics.Track.from_samples(self.target_t_ns, self.target_ned),
            motor_t_ns=self.t_ns,
            motor_values=self.motor_commands,
            clock_ns=self.t_ns,
            clock_recv_ns=wall_ns,
            statuses={"mpc": statuses, "target_model": [self.target_status]},
            status_stamps_ns={"mpc": self.t_ns.tolist(), "target_model": [int(self.t_ns[-1]) if len(self.ticks) else 0]},
        )

    def report(self, **info) -> dict:
        """report.compute_report of run_data(); `info` as for compute_report (scenario, profile, ...)."""
        from .report import compute_report

        wall = float(self.wall_s[-1] - self.wall_s[0]) if len(self.wall_s) > 1 else float("nan")
        report = compute_report(self.run_data(), wall_time_s=wall, **info)
        report["mode"] = report.get("mode") or "in-process"
        return report

    def speed(self) -> dict:
        """Ticks per second and the real-time factor, on the wall clock (first to last tick) and
        on this thread's CPU time (what the loop costs without the waits a loaded machine adds),
        and per phase the CPU milliseconds of a tick."""
        n = len(self.ticks)
        wall = float(self.wall_s[-1] - self.wall_s[0]) if n > 1 else float("nan")
        cpu = float(sum(self.timing_s.values()))

        def rates(seconds, ticks):
            ok = seconds > 0
            return (ticks / seconds if ok else float("nan"), ticks * self.tick_s / seconds if ok else float("nan"))

        wall_tps, wall_rtf = rates(wall, n - 1)
        cpu_tps, cpu_rtf = rates(cpu, n)
        return {
            "ticks": n,
            "wall_s": wall,
            "cpu_s": cpu,
            "ticks_per_s": wall_tps,
            "realtime_factor": wall_rtf,
            "cpu_ticks_per_s": cpu_tps,
            "cpu_realtime_factor": cpu_rtf,
            "cpu_ms_per_tick": {k: 1e3 * v / max(n, 1) for k, v in self.timing_s.items()},
        }


# --- the loop -------------------------------------------------------------------------------
def _as_policy(policy):
    """An object with window(t_s, horizon_s, x_ned) -> (offsets_s, values): a scenario (scenarios.py)
    as it is, a callable f(t_s, horizon_s, x_ned) wrapped."""
    if policy is None or hasattr(policy, "window"):
        return policy

    class _Callable:
        needs_state = True

        def window(self, t_s, horizon_s, x_ned=None):
            return policy(t_s, horizon_s, x_ned)

    return _Callable()


class MimicryLoop:
    def __init__(self, params: Mapping[str, Mapping], policy=None):
        """params: {node: {parameter: value}} (node_params()); policy: None for the scenario
        player's scenario, else a scenario object or a callable (see _as_policy)."""
        self.params = {n: dict(params[n]) for n in NODES}
        # The nodes' typed configs, as each node builds its own from the same values.
        self.sim_config = QuadSimConfig.from_values(self.params["quad_sim"])
        self.target_config = TargetConfig.from_values(self.params["target_model"])
        p_sim, p_mpc = self.sim_config, self.params["mpc"]
        self.tick_ns = wire.s_to_ns(p_sim.tick_period_s)
        self.config = MpcConfig.from_node_values(p_mpc)
        mpc_vehicle = QuadParams.from_values(p_mpc)
        self.mpc = MpcCore(self.config, mpc_vehicle)  # the mpc node's core, built once: reset() keeps it
        self.command_times_s = wire.offsets_on_wire(self.config.dt_s * np.arange(self.config.nodes))
        if p_sim.engage_from_target and self.target_config.engage_from_platform:
            raise ValueError("quad_sim.engage_from_target and target_model.engage_from_platform: each waits for the other")
        self._policy = _as_policy(policy)
        if self._policy is None:
            # The scenario player's policy, trimmed on an X8 of its own as the node does. Built once:
            # a scenario is immutable, and a trim on an X8 that trimmed before differs in the last
            # bits (JSBSim keeps state: 5e-15 in the controls), so it is never trimmed again.
            self._policy, _trim = scenarios.build_policy(
                self.params["scenario_player"], load_aircraft(self.params["scenario_player"]["aircraft"]))
        self.reset()

    @classmethod
    def from_config(cls, profile: str = "sim", scenario: str | None = None,
                    overrides: Mapping[str, Mapping] | None = None, policy=None) -> MimicryLoop:
        return cls(node_params(profile, scenario, overrides), policy)

    # --- state ----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Fresh cores (the MPC's solver keeps its compiled functions, starts cold), tick 0 next."""
        # An episode's values (the gym's reset options) reach the nodes' configs here, as a node's episode.
        self.sim_config = QuadSimConfig.from_values(self.params["quad_sim"])
        self.target_config = TargetConfig.from_values(self.params["target_model"])
        p_sim, p_target, p_player = self.sim_config, self.target_config, self.params["scenario_player"]
        self.platform = Platform(p_sim)  # the quad_sim node's core
        self.mpc.reset()  # a run's rescues and fallbacks are its own (a sweep reuses the loop)
        self.target = Target.from_config(p_target)
        self.reference_times_s = wire.offsets_on_wire(self.target.offsets_s)
        self.player = scenarios.PolicyPlayer(self._policy, p_player["horizon_s"])
        self.k = 0
        self.timing_s: dict[str, float] = defaultdict(float)
        if p_target.engage_from_platform:
            x_platform = wire.states_on_wire(self.platform.sim.measured_state())
            x_target = self.target.engage(*engagement_from_platform(x_platform), engage_ns=0)
        else:
            x_target = self.target.engage_at_spawn(0)
        # The target's initial odometry (stamp 0): the platform spawns there, the policy sees it.
        self.target_state = wire.states_on_wire(x_target)
        self.target_odom: list[tuple[int, np.ndarray]] = [(0, self.target_state)]
        if p_sim.engage_from_target:
            self.platform.engage_at_target(self.target_state)

    @property
    def t_ns(self) -> int:
        return self.k * self.tick_ns

    def tick(self, command: tuple[np.ndarray, np.ndarray] | None = None) -> Tick:
        """One lock-step tick at t_k; `command` (offsets_s, values (m, 4)) stands in for the policy's."""
        # Thread CPU time per phase: on a shared machine the wall time also holds other work's.
        t_ns, clock, timing = self.t_ns, time.thread_time, self.timing_s
        t0 = clock()
        x_odom = wire.states_on_wire(self.platform.sim.measured_state())
        t1 = clock()
        steps = self.target.advance(t_ns)
        if steps:  # one conversion for the tick's 2-3 JSBSim steps (each call costs ~0.17 ms)
            on_wire = wire.states_on_wire(np.array([x for _, x in steps]))
            steps = [(stamp, x) for (stamp, _), x in zip(steps, on_wire, strict=True)]
            self.target_state = steps[-1][1]
        t2 = clock()
        offsets, values = command if command is not None else self.player.command(t_ns, self.target_state)
        offsets, values = wire.offsets_on_wire(offsets), np.asarray(values, dtype=float)
        self.target.set_command(t_ns, offsets, values)
        if self.target.needs_platform:  # the last resort, before the reference (reengage.py)
            self.target.reengage_if_lost(t_ns, x_odom)
        t3 = clock()
        reference = wire.states_on_wire(self.target.reference(t_ns, x_odom))
        applied = self.target.applied_command() if self.target.shield is not None else None
        t4 = clock()
        self.mpc.inputs.set_reference(t_ns, self.reference_times_s, reference)
        self.mpc.inputs.set_odometry(t_ns, x_odom)
        solution = self.mpc.solve(t_ns)
        t5 = clock()
        self.platform.follower.accept(t_ns, self.command_times_s, solution.u_plan)
        self.platform.fly(t_ns, t_ns + self.tick_ns)
        t6 = clock()
        status = self.mpc.status(t_ns, solution)
        for phase, dt in zip(PHASES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5), strict=True):
            timing[phase] += dt
        self.k += 1
        return Tick(
            t_ns=t_ns, platform_ned=x_odom, target_odom=steps, policy_offsets_s=offsets, policy_values=values,
            reference_ned=reference, motor_plan=solution.u_plan.copy(), solver_status=solution.status,
            iterations=int(solution.iterations), success=bool(solution.success), fallback=solution.fallback,
            saturated_fraction=saturated_fraction(solution.u_plan), solve_time_s=float(solution.solve_time_s),
            status=status, applied_values=None if applied is None else applied[2].copy(),
        )

    def run(self, duration_s: float, on_tick: Callable[[Tick], None] | None = None) -> MimicryRun:
        """Ticks 0 .. duration (inclusive, as the launcher's lock-step report counts them) from a reset."""
        self.reset()
        n_ticks = int(round(duration_s * NS_PER_S / self.tick_ns)) + 1
        ticks, wall = [], []
        for _ in range(n_ticks):
            tick = self.tick()
            ticks.append(tick)
            wall.append(time.perf_counter())
            if on_tick is not None:
                on_tick(tick)
        odom = self.target_odom + [s for t in ticks for s in t.target_odom]
        return MimicryRun(
            ticks=ticks,
            target_t_ns=np.array([s for s, _ in odom], dtype=np.int64),
            target_ned=np.array([x for _, x in odom]),
            wall_s=np.array(wall),
            timing_s=dict(self.timing_s),
            tick_s=self.tick_ns / NS_PER_S,
            target_status=self.target_status(),
        )

    def target_status(self) -> dict:
        """The target model's status values the report reads (its status topic's: Target.status)."""
        return {**self.target.shield_diagnostics(), **self.target.status().values()}


# --- command line ---------------------------------------------------------------------------
SUMMARY_KEYS = (
    "max_position_error_m", "position_rmse_m", "position_mse_m2", "altitude_departure_m", "heading_error_deg",
    "saturation_fraction", "saturation_intervals_s", "control_steps",
)


def main(argv: list[str] | None = None) -> int:
    from .launch import parse_set

    parser = argparse.ArgumentParser(prog="python -m q2p_bringup.mimicry_loop", description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="sim")
    parser.add_argument("--scenario", help="config/scenarios/<name>.yaml (default: the profile's)")
    parser.add_argument("--duration", type=float, help="seconds of sim time (default: the scenario's)")
    parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE")
    parser.add_argument("--json", help="write the report and the speed here")
    args = parser.parse_args(argv)
    try:
        params = node_params(args.profile, args.scenario, parse_set(args.set))
        duration = args.duration or scenario_duration_s(args.profile, args.scenario)
    except cfg.ConfigError as exc:
        print(f"mimicry_loop: {exc}", file=sys.stderr)
        return 2
    started = time.perf_counter()
    loop = MimicryLoop(params)
    build_s = time.perf_counter() - started
    run = loop.run(duration)
    from .report import json_safe

    report = json_safe(run.report(scenario=args.scenario or "", profile=args.profile, mode="in-process"))
    speed = run.speed()
    print(f"mimicry loop: {args.profile} / {args.scenario}, {duration:g} s, set-up {build_s:.2f} s")
    for key in SUMMARY_KEYS:
        print(f"  {key}: {report.get(key)}")
    print(
        f"  speed (wall): {speed['ticks']} ticks in {speed['wall_s']:.2f} s = {speed['ticks_per_s']:.0f} ticks/s, "
        f"{speed['realtime_factor']:.2f}x real time"
    )
    print(
        f"  speed (CPU of the loop): {speed['cpu_s']:.2f} s = {speed['cpu_ticks_per_s']:.0f} ticks/s, "
        f"{speed['cpu_realtime_factor']:.2f}x real time"
    )
    print("  CPU ms per tick: " + ", ".join(f"{k} {v:.2f}" for k, v in speed["cpu_ms_per_tick"].items()))
    try:
        import os

        print(f"  load average: {', '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    except OSError:
        pass
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(json_safe({"report": report, "speed": speed, "build_s": build_s}), handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
