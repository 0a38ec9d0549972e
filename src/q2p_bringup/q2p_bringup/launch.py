"""q2p-launch: start a profile's nodes, supervise them, record every q2p topic, write the report.

    q2p-launch [--profile sim|field|...] [--scenario NAME] [--mode lockstep|realtime]
               [--out DIR] [--duration S] [--set NODE.PARAM=VALUE ...]

A run is `plan_run` (pure: each process's parameter files and command line, the cross-node rules
of config.RULES checked, a broken one refused with exit code 2 before anything starts), then
`start`, `monitor`, `finish`. Each node runs as its own process:
    <exe> --ros-args -r __node:=<name> --params-file <profile files...> [--params-file <extra>...]
          --params-file <scenario> [--params-file <overrides>] [--params-file <derived>]
          -p use_sim_time:=<lockstep>
in a ROS domain of the run's own (DomainLease), handed to the processes and to the recorder's
rclpy context; the launcher's own environment is never rewritten. The launcher never drives the
clock: in lock-step the profile's clock owner does (docs/lockstep.md); the run ends when /clock
passes the scenario's duration (lock-step) or the wall duration has elapsed (real time).

A node that dies ends the run: exit code 1, a message naming it with its last log lines, and the
bag plus a partial report (no plots, to be quick) still written. SIGINT/SIGTERM stop the run the
same way with exit code 128 + signal. A platform that hit the simulator's ground (quad_sim's status
`crashed`) makes the report's verdict a crash and the exit code EXIT_CRASH.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path

from q2p_msgs_py.wire import NS_PER_S
from q2p_runtime.ros_env import DomainLease, use_q2p_fastdds_profile

from q2p_runtime import param_files

from . import config as cfg
from .declared import typed_overrides
from .report import report_from_bag  # here, not after a failure: its import is part of the 2 s to end
from .supervisor import NodeDeath, Supervisor
from .target_check import check_plan_target

EXIT_OK = 0
EXIT_NODE_DIED = 1
EXIT_STARTUP = 3
EXIT_CONFIG = 2
DISCOVERY_RANGE_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
EXIT_CRASH = 4  # the platform hit the ground (quad_sim's status, the report's crash verdict)
END_GRACE_S = 0.5  # recording goes on this long after the end of a run
EXIT_STALLED = 5  # real time: a stream of the loop stopped while its nodes lived
# Real time: the loop has stalled when one of these streams has been silent this long while the
# run goes on (the platform's odometry at 50 Hz; the MPC's commands, which may pause for a
# divergence rescue, ~1.2 s at most measured). A hung node is still alive: without this the run
# "completed" with 0.05 s of flight in the bag.
STALL_S = {"/q2p/platform/odom": 1.0, "/q2p/platform/motor_command": 2.5}


@dataclass
class RunOptions:
    profile: str = "sim"
    scenario: str | None = None
    mode: str | None = None
    out_dir: Path | None = None
    duration_s: float | None = None
    overrides: dict[str, dict] = field(default_factory=dict)  # node -> {param: value}
    startup_timeout_s: float = 90.0  # nodes import JSBSim/CasADi and build solvers first
    stop_timeout_s: float = 5.0
    failure_stop_timeout_s: float = 0.5  # a failed run must end within ~2 s of the failure
    progress: bool | None = None  # None: when stdout is a terminal
    plots: bool = True
    check_parameters: bool = True
    quiet: bool = False
    scheduling: bool = True  # real time: the profile's cpu_affinity / sched_policy / nice per process
    policy: Path | None = None  # a trained policy (.onnx): q2p_gym's policy_node in the scenario player's slot
    allow_beyond_envelope: bool = False  # run a target the platform cannot mimic (target_check)


@dataclass
class RunResult:
    exit_code: int
    out_dir: Path
    report: dict | None
    failure: str | None


# --- command lines ---------------------------------------------------------------------------------
def default_out_dir(scenario: str, mode: str) -> Path:
    repo = cfg.source_repo()
    base = (repo / "runs") if repo is not None else Path.cwd() / "runs"
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    return base / f"{stamp}_{scenario}_{mode}"


def parse_set(items: list[str]) -> dict[str, dict]:
    """["mpc.solver=ipopt", "quad_sim.motor_lag=true"] -> {"mpc": {"solver": "ipopt"}, ...}: the
    values as text; plan_run converts each to the type its node declares (declared.typed_overrides)."""
    out: dict[str, dict] = {}
    for item in items:
        key, sep, value = item.partition("=")
        node, dot, param = key.partition(".")
        if not sep or not dot or not node or not param:
            raise cfg.ConfigError(f"--set {item!r}: expected NODE.PARAM=VALUE")
        out.setdefault(node, {})[param] = value
    return out


def _ros_bool(value: bool) -> str:
    return "true" if value else "false"


def mode_flags(profile: cfg.Profile, mode: str) -> dict[str, dict]:
    """node -> the booleans its command line sets for the mode: use_sim_time, lockstep_params."""
    lockstep = mode == "lockstep"
    flags = {proc.node_name: {"use_sim_time": lockstep} for proc in profile.processes}
    for item in profile.lockstep_params:
        node, _, param = item.partition(".")
        flags[node][param] = lockstep
    return flags


def plan_commands(
    profile: cfg.Profile,
    mode: str,
    params_files: dict[str, list[Path]],
) -> list[tuple[cfg.ProcessSpec, list[str]]]:
    """The ROS arguments of each process, in start order. The -p flags name the node: a plain
    `-p name:=value` goes to rcl's `/**` entry, which a node's own section in a file beats when the
    file's `/**` section comes first (sim.yaml); `-p node:name:=value` wins over every file."""
    flags = mode_flags(profile, mode)
    out = []
    for proc in profile.processes:
        args = ["--ros-args", "-r", f"__node:={proc.node_name}"]
        for path in params_files[proc.node_name]:
            args += ["--params-file", str(path)]
        for param, value in flags[proc.node_name].items():
            args += ["-p", f"{proc.node_name}:{param}:={_ros_bool(value)}"]
        out.append((proc, args))
    return out


# --- the plan of a run (no processes) ------------------------------------------------------------
@dataclass(frozen=True)
class ProcessPlan:
    node_name: str
    executable: str
    args: tuple[str, ...]  # after the executable: --ros-args ...
    params_files: tuple[Path, ...]  # the run's copies, in --params-file order
    scheduling: cfg.Scheduling = field(default_factory=cfg.Scheduling)  # applied at start


@dataclass(frozen=True)
class RunPlan:
    """Everything a run will do, decided before anything starts: what `start` writes and starts."""

    profile: str
    scenario: str
    mode: str
    duration_s: float
    out_dir: Path
    processes: tuple[ProcessPlan, ...]  # in start order (the clock owner is held back: `start`)
    clock_owner: str | None  # in this mode
    start_last: tuple[str, ...]  # the clock owner (lock-step), the platform link (real time): `start`
    files: dict[Path, dict]  # the run's parameter files: path -> content (substitutions resolved)
    params: dict[str, dict]  # node -> what it gets, as rcl resolves the files (derived ones in)
    derived: dict[str, dict]  # node -> parameters the launcher derived (RULES)
    own_keys: dict[str, list[str]]  # node -> keys of its own sections: it must declare each
    wildcard_keys: list[str]  # keys of `/**` sections: some node of the run must declare each
    env: dict  # the processes' environment (the run's domain, localhost discovery)
    events_s: tuple[float, ...] = ()  # times marked on the plots
    target_check: dict | None = None  # can the platform mimic the target's trim (target_check.py)

    def flight_log_report(self) -> dict:
        """The report's `flight_log` entry: what a flight-log target replayed, at which time scale,
        and its start check's verdict."""
        target = self.params.get("target_model", {})
        if target.get("source") != "flight_log":
            return {}
        from q2p_target_model.config import TargetConfig

        defaults = TargetConfig()
        info = {k: target.get(k, getattr(defaults, k)) for k in (
            "flight_log_path", "flight_log_format", "flight_log_start_s", "flight_log_end_s", "flight_log_time_scale")}
        check = self.target_check or {}
        if check.get("source") == "flight_log":
            info["first_beyond"] = check["first_beyond"]
            info["within_time_scale"] = check["within_time_scale"]
        return {"flight_log": info}

    @property
    def domain_id(self) -> int:
        return int(self.env["ROS_DOMAIN_ID"])


def _events_s(player: dict) -> tuple[float, ...]:
    """Times to mark on the plots: the scenario player's disturbance, if it has one."""
    if player.get("scenario", "") in ("pitch_disturbance", "roll_disturbance") and "disturbance_time_s" in player:
        return (float(player["disturbance_time_s"]),)
    return ()


def plan_run(opts: RunOptions, env: dict, subs: dict[str, str] | None = None) -> RunPlan:
    """The plan of a run: profile, scenario and overrides resolved into each process's parameter
    files and command line, the cross-node rules checked (ConfigError names both parameters of a
    broken one). Writes nothing, starts nothing; `env` is what the processes will get."""
    profile = cfg.load_profile(opts.profile)
    if opts.policy is not None:  # policy_node in the player's slot: its parameters are checked below
        profile = _policy_profile(profile, Path(opts.policy))
    # Each override as its node declares it (lossless conversion), an unknown name refused: before
    # anything is written or started.
    overrides = typed_overrides(profile, _policy_overrides(opts.overrides) if opts.policy is not None else opts.overrides)
    scenario_name = opts.scenario or profile.default_scenario
    if not scenario_name:
        raise cfg.ConfigError(f"profile {profile.name!r} has no default_scenario: give --scenario")
    scenario = cfg.load_scenario(scenario_name)
    mode = opts.mode or profile.modes[0]
    if mode not in profile.modes:
        raise cfg.ConfigError(f"profile {profile.name!r} runs in {profile.modes}, not {mode!r}")
    duration_s = float(opts.duration_s or scenario.duration_s)
    out_dir = Path(opts.out_dir or default_out_dir(scenario.name, mode)).resolve()
    if (out_dir / "bag").exists():
        raise cfg.ConfigError(f"{out_dir / 'bag'} exists: give a new --out")
    subs = cfg.substitutions(profile.path.parent) if subs is None else subs

    # The run's own copies of its parameter files, substitutions resolved (provenance).
    pdir = out_dir / "params"
    files: dict[Path, dict] = {}

    def add(dst: Path, data: dict, where: str) -> Path:
        files[dst] = cfg.substitute(data, subs, where)
        return dst

    def add_copy(src: Path, dst: Path) -> Path:
        return add(dst, cfg.load_yaml(src), src.name)

    def as_file(params: dict[str, dict]) -> dict:
        return {n: {cfg.PARAMS_KEY: p} for n, p in params.items()}

    common = [add_copy(f, pdir / f"profile_{i}_{f.name}") for i, f in enumerate(profile.params_files)]
    if profile.inline_params:
        common.append(add(pdir / f"profile_{profile.name}_nodes.yaml", as_file(profile.inline_params), "node_params"))
    scenario_file = add_copy(scenario.path, pdir / f"scenario_{scenario.name}.yaml")
    overrides_file = add(pdir / "overrides.yaml", as_file(overrides), "--set") if overrides else None
    params_files: dict[str, list[Path]] = {}
    for proc in profile.processes:
        own = [add_copy(extra, pdir / f"{proc.node_name}_{i}_{extra.name}") for i, extra in enumerate(proc.params_files)]
        params_files[proc.node_name] = [*common, *own, scenario_file, *([overrides_file] if overrides_file else [])]

    def layers(node: str) -> list[dict]:
        return [cfg.parse_sections(files[f], f) for f in params_files[node]]

    names = [p.node_name for p in profile.processes]
    params = {n: param_files.effective_params(layers(n), n) for n in names}
    derived = cfg.check_rules(params, names)
    if derived:
        derived_file = add(pdir / "derived.yaml", as_file(derived), "derived")
        for node in names:  # sets only what no other file sets: its place in the list is free
            params_files[node].append(derived_file)
            params[node].update(derived.get(node, {}))
    for node, node_flags in mode_flags(profile, mode).items():
        params[node].update(node_flags)
    # The target's trim against the platform, before anything starts (refused: ConfigError).
    check = check_plan_target(_with_defaults(profile, params), opts.allow_beyond_envelope)
    all_layers = {n: layers(n) for n in names}
    commands = plan_commands(profile, mode, params_files)
    # Real time only (config.Scheduling); the CPUs named must exist on this computer.
    scheduled = mode == "realtime" and opts.scheduling
    if scheduled:
        cfg.check_cpu_affinity(profile)
    processes = tuple(
        ProcessPlan(spec.node_name, spec.executable, tuple(args), tuple(params_files[spec.node_name]),
                    spec.scheduling if scheduled else cfg.Scheduling())
        for spec, args in commands
    )
    if opts.policy is not None:
        processes = _with_policy(processes, Path(opts.policy), params)
    return RunPlan(
        profile=profile.name,
        scenario=scenario.name,
        mode=mode,
        duration_s=duration_s,
        out_dir=out_dir,
        processes=processes,
        clock_owner=profile.clock_owner if mode == "lockstep" else None,
        start_last=(profile.clock_owner,) if mode == "lockstep" else profile.platform,
        files=files,
        params=params,
        derived=derived,
        own_keys={n: param_files.own_keys(all_layers[n], n) for n in names},
        wildcard_keys=list(dict.fromkeys(k for n in names for k in param_files.wildcard_keys(all_layers[n]))),
        env=dict(env),
        events_s=_events_s(params.get("scenario_player", {})),
        target_check=check.as_dict() if check is not None else None,
    )


POLICY_SLOT = "scenario_player"
POLICY_EXECUTABLE = "policy_node"


# A policy explores: the target model's shield (q2p_target_model/shield.py) is on unless --set says
# otherwise (the scenario players, which replay the paper's saturating pulses, keep it off).
POLICY_OVERRIDES = {"target_model": {"shield": True}}


def _policy_overrides(overrides) -> dict:
    out = {n: dict(v) for n, v in (overrides or {}).items()}
    for node, values in POLICY_OVERRIDES.items():
        out[node] = {**values, **out.get(node, {})}
    return out


def _policy_profile(profile: cfg.Profile, path: Path) -> cfg.Profile:
    """--policy: the profile with q2p_gym's policy_node as the scenario player's executable (its
    name, files, rules and scheduling stay; the node declares the player's parameters and its own)."""
    if not path.is_file():
        raise cfg.ConfigError(f"--policy {str(path)!r}: no such file")
    if POLICY_SLOT not in {p.node_name for p in profile.processes}:
        raise cfg.ConfigError(f"--policy: profile {profile.name!r} runs no {POLICY_SLOT} whose place the policy takes")
    procs = [replace(p, executable=POLICY_EXECUTABLE) if p.node_name == POLICY_SLOT else p for p in profile.processes]
    return replace(profile, processes=procs)


def _with_policy(processes: tuple[ProcessPlan, ...], path: Path, params: dict[str, dict]) -> tuple[ProcessPlan, ...]:
    """--policy: policy_path set on the slot's command line, and the quad_sim's tick (the policy's
    action period is a whole number of ticks)."""
    path = path.resolve()
    extra = {"policy_path": str(path)}
    if "tick_period_s" in params.get("quad_sim", {}):
        extra["tick_period_s"] = float(params["quad_sim"]["tick_period_s"])
    params[POLICY_SLOT].update(extra)
    out = []
    for proc in processes:
        if proc.node_name == POLICY_SLOT:
            flags = [a for k, v in extra.items() for a in ("-p", f"{POLICY_SLOT}:{k}:={v}")]
            proc = replace(proc, args=(*proc.args, *flags))
        out.append(proc)
    return tuple(out)
def _with_defaults(profile: cfg.Profile, params: dict[str, dict]) -> dict[str, dict]:
    """Each node's values over its declared defaults (what it will run with)."""
    from .declared import declared_by_node

    out = {}
    for node, declared in declared_by_node(profile).items():
        out[node] = {**{p.name: p.default for p in (declared or {}).values()}, **params.get(node, {})}
    return out


def ensure_localhost_discovery() -> None:
    """DDS on this host for the launcher's own rclpy context too (the recorder). rclpy takes the
    domain per context but reads the discovery range from the process's environment: set it there
    once if unset (the Makefile, .ci/run and the tests set it already), refuse anything else."""
    value = os.environ.get(DISCOVERY_RANGE_ENV)
    if value is None:
        os.environ[DISCOVERY_RANGE_ENV] = "LOCALHOST"
    elif value != "LOCALHOST":
        raise cfg.ConfigError(f"{DISCOVERY_RANGE_ENV}={value}: q2p keeps DDS on this host (LOCALHOST)")
    if os.environ.get("ROS_STATIC_PEERS"):
        raise cfg.ConfigError("ROS_STATIC_PEERS is set: q2p keeps DDS on this host")
    use_q2p_fastdds_profile()  # the recorder's participant, and a gym env's beside it


# --- start, monitor, finish ----------------------------------------------------------------------
class _Progress:
    def __init__(self, enabled: bool, quiet: bool):
        self.enabled = enabled
        self.quiet = quiet
        self._last = 0.0
        self._last_plain = time.monotonic()

    def update(self, text: str) -> None:
        now = time.monotonic()
        if self.enabled and now - self._last >= 0.25:
            self._last = now
            sys.stdout.write("\r" + text.ljust(78))
            sys.stdout.flush()
        elif not self.enabled and not self.quiet and now - self._last_plain >= 10.0:
            self._last_plain = now
            print(text, flush=True)

    def done(self) -> None:
        if self.enabled:
            sys.stdout.write("\n")
            sys.stdout.flush()


def _list_parameters(recorder_node, name: str, timeout_s: float) -> set[str] | None:
    from q2p_runtime.node_utils import call_service
    from rcl_interfaces.srv import ListParameters

    response = call_service(recorder_node, ListParameters, f"/{name}/list_parameters", ListParameters.Request(), timeout_s)
    return None if response is None else set(response.result.names)


def _check_parameters(recorder_node, plan: RunPlan, timeout_s: float = 5.0) -> dict:
    """{node: [keys its sections set that it does not declare]}, asked over ROS (ROS accepts those
    silently), and {"/**": [wildcard keys no node of the run declares]}."""
    unknown: dict[str, list[str]] = {}
    declared_by_any: set[str] = set()
    for proc in plan.processes:
        declared = _list_parameters(recorder_node, proc.node_name, timeout_s)
        if declared is None:
            unknown[proc.node_name] = ["(list_parameters not answered)"]
            continue
        declared_by_any |= declared
        missing = sorted(k for k in plan.own_keys.get(proc.node_name, []) if k not in declared)
        if missing:
            unknown[proc.node_name] = missing
    nobody = sorted(k for k in plan.wildcard_keys if k not in declared_by_any)
    if nobody and not any(v == ["(list_parameters not answered)"] for v in unknown.values()):
        unknown[cfg.WILDCARD] = nobody
    return unknown


def _wait_until_recorded(recorder, supervisor, node_names, timeout_s: float, settle_s: float = 0.3) -> dict:
    """Waits until the recorder is matched with every publisher of the named nodes and that has
    held for settle_s (a node creates its publishers one after another). Returns what is pending."""
    deadline = time.monotonic() + timeout_s
    ok_since = None
    pending: dict = {}
    while time.monotonic() < deadline and supervisor.first_death() is None:
        pending = recorder.unmatched_publishers(node_names)
        if pending:
            ok_since = None
        elif ok_since is None:
            ok_since = time.monotonic()
        elif time.monotonic() - ok_since >= settle_s:
            return {}
        time.sleep(0.05)
    return pending


# The streams of the lock-step loop whose first message is stamped at the first tick.
_START_TOPICS = (
    "/clock", "/q2p/platform/odom", "/q2p/platform/motor_command", "/q2p/target/reference",
    "/q2p/target/odom", "/q2p/policy/command", "/q2p/mpc/plan",
)


def missed_start(recorder, supervisor, stopped, timeout_s: float, settle_ticks_ns: int = 100_000_000) -> list[str]:
    """Lock-step: once the clock has run settle_ticks_ns, the loop streams the bag got whose first
    message is later than the first tick (the recorder matched their publisher late)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and supervisor.first_death() is None and not stopped():
        first_clock = recorder.first_stamp_ns.get("/clock")
        if first_clock is not None and (recorder.clock_ns or 0) >= first_clock + settle_ticks_ns:
            if first_clock != 0:
                return ["/clock"]
            return [t for t in _START_TOPICS if recorder.first_stamp_ns.get(t, 0) > first_clock]
        time.sleep(0.02)
    return []  # the main loop reports the death, signal or start-up timeout


class Graph:
    """The processes and the recorder of a run while it runs (`start` fills it, `stop` empties it)."""

    def __init__(self, plan: RunPlan, say=print):
        self.plan = plan
        self.say = say
        self.supervisor = Supervisor(plan.env)
        self.recorder = None
        self._managed: dict = {}
        self.t_start = time.monotonic()
        self.run_info = {
            "profile": plan.profile,
            "scenario": plan.scenario,
            "mode": plan.mode,
            "duration_s": plan.duration_s,
            "ros_domain_id": plan.domain_id,
            "started_utc": datetime.now(UTC).isoformat(),
            "attempts": 0,
            "processes": [],
        }

    def start_process(self, proc: ProcessPlan, defer_priority: bool = False) -> None:
        """defer_priority: its real-time class once it has started (raise_priorities)."""
        log = self.plan.out_dir / "logs" / f"{proc.node_name}.log"
        managed = self.supervisor.start(proc.node_name, proc.executable, list(proc.args), log, proc.scheduling,
                                        defer_priority)
        self._managed[proc.node_name] = managed
        for note in managed.scheduling.notes if managed.scheduling is not None else ():
            self.say(f"q2p-launch: {note}")
        self.run_info["processes"].append(
            {"node": proc.node_name, "executable": proc.executable, "pid": managed.pid, "argv": managed.argv}
        )
        self._write_run_info()

    def raise_priorities(self, node_names) -> None:
        for name in node_names:
            for note in self._managed[name].raise_priority():
                self.say(f"q2p-launch: {note}")
        self._write_run_info()

    def _write_run_info(self) -> None:
        for entry in self.run_info["processes"]:
            applied = self._managed[entry["node"]].scheduling
            entry["scheduling"] = applied.as_dict() if applied is not None else None
        (self.plan.out_dir / "run.json").write_text(json.dumps(self.run_info, indent=2) + "\n")

    def stop(self, timeout_s: float) -> tuple[dict[str, int], float]:
        """Stops the nodes, then closes the bag; returns the exit codes and when the nodes were gone."""
        codes = self.supervisor.stop(timeout_s)
        t_nodes = time.monotonic()
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
        return codes, t_nodes


class StartRefused(RuntimeError):
    """The lock-step bag misses the first tick of a stream: the run would not be reproducible."""


# The clock owner's lock-step streams it waits for (quad_sim's lockstep_start_subscriptions, in
# this order): it publishes the first tick only when each has this many matched subscriptions.
_OWNER_START_TOPICS = ("/clock", "/q2p/platform/odom")


def _release_start(recorder_node, owner: str, timeout_s: float) -> bool:
    """Sets the clock owner's lockstep_start_held to false; True once it has taken it."""
    from q2p_runtime.node_utils import call_service
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    value = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=False)
    request = SetParameters.Request(parameters=[Parameter(name="lockstep_start_held", value=value)])
    response = call_service(recorder_node, SetParameters, f"/{owner}/set_parameters", request, timeout_s)
    return response is not None and all(r.successful for r in response.results)


def start(plan: RunPlan, graph: Graph, opts: RunOptions, say, stopped) -> None:
    """Writes the run's files, starts the recorder and every process; in lock-step the clock owner
    last, once the recorder is matched with every other node's publishers, told how many
    subscriptions its /clock and odometry have in the graph then (the recorder's among them) and
    held (lockstep_start_held) until the recorder is matched with its publishers: it starts the
    clock only when both sides of those matches exist (docs/lockstep.md, start-up), so the bag has
    the first tick. A bag that misses it anyway is refused (StartRefused)."""
    from .bag import BagWriter
    from .recorder import Recorder

    plan.out_dir.mkdir(parents=True, exist_ok=True)
    for path, data in plan.files.items():
        cfg.write_params_file(data, path, {})
    owner = plan.clock_owner
    last = plan.start_last
    graph.run_info["attempts"] = 1
    graph.recorder = Recorder(BagWriter(plan.out_dir / "bag"), domain_id=plan.domain_id)
    for proc in plan.processes:
        if proc.node_name not in last:
            graph.start_process(proc, defer_priority=bool(last))
    if not last:
        return
    others = [p.node_name for p in plan.processes if p.node_name not in last]
    pending = _wait_until_recorded(graph.recorder, graph.supervisor, others, opts.startup_timeout_s)
    if pending:
        say(f"q2p-launch: warning: recorder not matched with {pending} before {', '.join(last)} start")
    # Matched: their publishers exist, so their start-up (which creates them last) is over.
    graph.raise_priorities(others)
    if owner is None:
        # Real time: the platform link last, so the flight starts at the MPC's answer to its first
        # odometry with every other stream already recorded.
        for name in last:
            graph.start_process(next(p for p in plan.processes if p.node_name == name))
        return
    counts = [graph.recorder.node.count_subscribers(t) for t in _OWNER_START_TOPICS]
    proc = next(p for p in plan.processes if p.node_name == owner)
    arg = f"{owner}:lockstep_start_subscriptions:=[{', '.join(str(c) for c in counts)}]"
    # The clock stops at the run's duration: the nodes then idle, and the statuses they send when
    # stopped are stamped within the run (the report cuts at the duration by stamp).
    stop_at = f"{owner}:lockstep_stop_at_s:={float(plan.duration_s)!r}"
    graph.start_process(replace(proc, args=(*proc.args, "-p", arg, "-p", f"{owner}:lockstep_start_held:=true",
                                            "-p", stop_at)))
    # The owner's counts are of its own side of each match; the recorder's side can come later,
    # and a volatile reader gets only what is published after it matched: the owner holds the
    # first tick until the recorder is matched with its publishers too.
    pending = _wait_until_recorded(graph.recorder, graph.supervisor, [owner], opts.startup_timeout_s)
    if pending or not _release_start(graph.recorder.node, owner, opts.startup_timeout_s):
        if graph.supervisor.first_death() is not None:
            return  # the main loop reports the death
        raise StartRefused(f"{owner} could not be released to start the clock (recorder not matched with {pending})")
    missed = missed_start(graph.recorder, graph.supervisor, stopped, opts.startup_timeout_s)
    if missed:
        raise StartRefused(
            f"the bag misses the first tick of {missed}: the clock owner started before the recorder "
            f"received it (subscriptions waited for: {dict(zip(_OWNER_START_TOPICS, counts, strict=True))})"
        )


def stalled_stream(recorder, now: float, since: float | None = None) -> str | None:
    """Real time: why the loop has stalled (a stream of STALL_S silent too long), else None. A
    stream never seen is silent since `since`, when the loop started (None: not started yet): an
    MPC hung before its first command left a run that "completed" with no command in its bag."""
    for topic, limit_s in STALL_S.items():
        last = recorder.last_seen_wall_s.get(topic)
        silent_since = last if last is not None else since
        if silent_since is not None and now - silent_since > limit_s:
            what = f"for {now - last:.1f} s" if last is not None else f"since the loop started {now - since:.1f} s ago"
            return (f"the loop stalled: no {topic} {what} (limit {limit_s:g} s) while its nodes run; "
                    f"message counts: {recorder.counts()}")
    return None


@dataclass
class Outcome:
    failure: str | None = None
    exit_code: int = EXIT_OK
    death: NodeDeath | None = None
    unknown_parameters: dict = field(default_factory=dict)
    t_stepping: float | None = None  # when the loop started to run (monotonic)


def monitor(plan: RunPlan, graph: Graph, opts: RunOptions, say, stop_signal: list[int]) -> Outcome:
    """Until the run's duration has passed, a node died, a signal came or the loop never started."""
    out = Outcome()
    progress = _Progress(sys.stdout.isatty() if opts.progress is None else opts.progress, opts.quiet)
    recorder, supervisor = graph.recorder, graph.supervisor
    duration_ns = int(round(plan.duration_s * NS_PER_S))
    checked = not opts.check_parameters
    t_reached = None
    t_err, err = 0.0, None
    while True:
        death = supervisor.first_death()
        if death is not None:
            out.death, out.failure, out.exit_code = death, death.describe(), EXIT_NODE_DIED
            print(f"\nq2p-launch: {out.failure}", file=sys.stderr, flush=True)  # say it first
            break
        if stop_signal:
            out.failure = f"stopped by {signal.Signals(stop_signal[0]).name}"
            out.exit_code = 128 + stop_signal[0]
            break
        now = time.monotonic()
        if plan.mode == "lockstep":
            started = recorder.first_step_wall_s
            sim_ns = recorder.clock_ns or 0
        else:
            started = recorder.first_seen_wall_s.get("/q2p/platform/odom")
            sim_ns = int((now - started) * NS_PER_S) if started is not None else 0
        if started is None:
            if now - graph.t_start > opts.startup_timeout_s:
                out.failure = (
                    f"the run did not start within {opts.startup_timeout_s:g} s "
                    f"(no {'stepping /clock' if plan.mode == 'lockstep' else 'platform odometry'}); "
                    f"message counts: {recorder.counts()}"
                )
                out.exit_code = EXIT_STARTUP
                break
            time.sleep(0.05)
            continue
        if out.t_stepping is None:
            out.t_stepping = started
        if plan.mode != "lockstep" and sim_ns < duration_ns:
            stalled = stalled_stream(recorder, now, out.t_stepping)
            if stalled:
                out.failure, out.exit_code = stalled, EXIT_STALLED
                break
        if not checked:
            checked = True
            out.unknown_parameters = _check_parameters(recorder.node, plan)
            for node, keys in out.unknown_parameters.items():
                say(f"\nq2p-launch: warning: {node} does not declare {keys} (set in the config files)")
        if sim_ns >= duration_ns or recorder.platform_crashed:
            # A crash ends the run too (its report says so, exit 4): nothing flies after it, and
            # the MPC's rescues of a quad on the ground took 30 s of a lock-step run of 8.
            if t_reached is None:
                t_reached = now
            # Messages stamped at the last tick may still be on their way to the recorder
            # (the MPC's command for it, its status): keep recording a little.
            if now - t_reached >= END_GRACE_S:
                break
        elapsed = max(1e-9, now - out.t_stepping)
        if now - t_err >= 0.5:  # deserializing odometry costs CPU the graph could use
            t_err, err = now, recorder.tracking_error_m()
        line = f"sim {sim_ns / NS_PER_S:7.2f}/{plan.duration_s:g} s | RTF {sim_ns / NS_PER_S / elapsed:5.2f}"
        progress.update(line + (f" | tracking error {err[1]:7.3f} m" if err else ""))
        time.sleep(0.05)
    progress.done()
    return out


def finish(plan: RunPlan, opts: RunOptions, out: Outcome, graph: Graph, exit_codes: dict,
           t_end: float, t_nodes_stopped: float) -> RunResult:
    """The report from the bag alone (a partial one, no plots, after a failure)."""
    if out.failure and out.death is None:
        print(f"q2p-launch: {out.failure}", file=sys.stderr, flush=True)
    timings = {
        "nodes_s": round(t_nodes_stopped - t_end, 3),
        "recorder_s": round(time.monotonic() - t_nodes_stopped, 3),
    }
    exit_code = out.exit_code
    report = None
    try:
        until_ns = None
        if out.failure is None and plan.mode == "lockstep":
            until_ns = int(round(plan.duration_s * NS_PER_S))  # the nodes ran a few ticks on: cut them
        report = report_from_bag(
            plan.out_dir,
            plots=opts.plots and out.failure is None,
            scenario=plan.scenario,
            profile=plan.profile,
            mode=plan.mode,
            wall_time_s=(t_end - out.t_stepping) if out.t_stepping is not None else None,
            complete=out.failure is None,
            failure=out.failure,
            until_ns=until_ns,
            events_s=list(plan.events_s),
            extra={
                "duration_s": plan.duration_s,
                "unknown_parameters": out.unknown_parameters,
                "exit_codes": exit_codes,
                "ros_domain_id": plan.domain_id,
                "dead_node": out.death.node_name if out.death else None,
                "shutdown": timings,
                "start_attempts": graph.run_info["attempts"],
                "target_check": plan.target_check,
                **plan.flight_log_report(),
            },
        )
    except Exception as exc:
        print(f"q2p-launch: report failed: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        if exit_code == EXIT_OK:
            exit_code = EXIT_CONFIG
    if report is not None and report.get("crashed"):
        crash = report.get("crash") or {}
        whose = (
            f" with the aircraft: the target went below it at {crash['target_below_ground_s']:.2f} s (its own flight "
            "took it there; the platform followed)" if crash.get("aircraft_reached_ground") else ""
        )
        print(f"q2p-launch: CRASH: the platform hit the ground{whose} ({crash})", file=sys.stderr, flush=True)
        if exit_code == EXIT_OK:
            exit_code = EXIT_CRASH
    if report is not None and not opts.quiet:
        print(
            f"q2p-launch: {plan.scenario}: sim {report.get('sim_time_s', 0):.2f} s, "
            f"RTF {report.get('realtime_factor') or float('nan'):.2f}, "
            f"max error {report.get('max_position_error_m') or float('nan'):.3f} m, "
            f"report {plan.out_dir / 'report.md'}",
            flush=True,
        )
    return RunResult(exit_code, plan.out_dir, report, out.failure)


def execute(plan: RunPlan, opts: RunOptions) -> RunResult:
    """Starts the plan's graph, supervises it, stops it and writes the report (whatever happened)."""
    say = (lambda *a: None) if opts.quiet else (lambda *a: print(*a, flush=True))
    say(
        f"q2p-launch: profile {plan.profile}, scenario {plan.scenario}, mode {plan.mode}, "
        f"{plan.duration_s:g} s, ROS_DOMAIN_ID {plan.domain_id}, out {plan.out_dir}"
    )
    check = plan.target_check or {}
    if check.get("source") == "flight_log":
        say(f"q2p-launch: target flight log {check['flight_log_path']} at time scale {check['time_scale']:g}: "
            + ("not judged" if not check["judged"] else "within the platform" if check["first_beyond"] is None
               else f"beyond the platform from {check['first_beyond']}"))
    elif check:
        say(f"q2p-launch: target {check['aircraft']} at {check['airspeed_mps']:g} m/s: the platform's top speed "
            f"{float(check['top_speed_mps']):.1f} m/s, top climb there {float(check['top_climb_mps']):.1f} m/s")
        for line in check.get("refusals", []) + check.get("warnings", []):
            say(f"q2p-launch: warning: {line}")
    stop_signal: list[int] = []
    previous_handlers = {}

    def on_signal(signum, _frame):
        stop_signal.append(signum)

    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            previous_handlers[sig] = signal.signal(sig, on_signal)
        except ValueError:  # not the main thread (an in-process caller): no handlers
            pass
    graph = Graph(plan, say)
    out = Outcome()
    try:
        start(plan, graph, opts, say, lambda: bool(stop_signal))
        out = monitor(plan, graph, opts, say, stop_signal)
    except StartRefused as exc:
        print(f"\nq2p-launch: {exc}", file=sys.stderr, flush=True)
        out = Outcome(failure=f"start refused: {exc}", exit_code=EXIT_STARTUP)
    except Exception as exc:  # the bag and a report are written whatever went wrong
        out = Outcome(failure=f"launcher error: {type(exc).__name__}: {exc}", exit_code=EXIT_CONFIG)
    finally:
        t_end = time.monotonic()
        # A user's stop (SIGINT/SIGTERM) lets every node end cleanly; a failure ends fast.
        failed = out.failure is not None and not stop_signal
        exit_codes, t_nodes_stopped = graph.stop(opts.failure_stop_timeout_s if failed else opts.stop_timeout_s)
        for sig, handler in previous_handlers.items():
            signal.signal(sig, handler)
    return finish(plan, opts, out, graph, exit_codes, t_end, t_nodes_stopped)


def run(opts: RunOptions) -> RunResult:
    """Plans the run (ConfigError before anything starts), takes a domain of its own for the
    processes and the recorder (the parent's environment is left as it is), executes the plan."""
    ensure_localhost_discovery()
    with DomainLease() as lease:
        plan = plan_run(opts, env=lease.env())
        return execute(plan, opts)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="q2p-launch", description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="sim", help="a profile of config/profiles.yaml (default sim)")
    parser.add_argument("--scenario", help="config/scenarios/<name>.yaml (default: the profile's)")
    parser.add_argument("--mode", choices=cfg.MODES, help="default: the profile's first mode")
    parser.add_argument("--out", type=Path, help="run directory (default runs/<time>_<scenario>_<mode>)")
    parser.add_argument("--duration", type=float, help="seconds of sim time (default: the scenario's)")
    parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                        help="override one parameter (YAML value), repeatable")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--policy", type=Path, metavar="PATH.onnx",
                        help="fly a trained policy (scripts/train_policy.py) in the scenario player's place")
    parser.add_argument("--startup-timeout", type=float, default=90.0, help="seconds until the loop runs")
    parser.add_argument("--no-scheduling", action="store_true",
                        help="real time: start the nodes without the profile's cpu_affinity, sched_policy, nice")
    parser.add_argument("--allow-beyond-envelope", action="store_true",
                        help="run a target whose trim the platform cannot fly (refused otherwise, with the speeds)")
    parser.add_argument("--list", action="store_true", help="list profiles and scenarios and exit")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.list:
            print("profiles: " + ", ".join(cfg.list_profiles()))
            print("scenarios: " + ", ".join(cfg.list_scenarios()))
            return EXIT_OK
        opts = RunOptions(
            profile=args.profile,
            scenario=args.scenario,
            mode=args.mode,
            out_dir=args.out,
            duration_s=args.duration,
            overrides=parse_set(args.set),
            plots=not args.no_plots,
            startup_timeout_s=args.startup_timeout,
            scheduling=not args.no_scheduling,
            policy=args.policy,
            allow_beyond_envelope=args.allow_beyond_envelope,
        )
        return run(opts).exit_code
    except cfg.ConfigError as exc:
        print(f"q2p-launch: {exc}", file=sys.stderr)
        return EXIT_CONFIG


def cli() -> None:
    """The q2p-launch command: main(), then out of the process at once (end_process): the bag is
    closed and the report written by then, and the teardown took 0.25 s of a failed run's 2 s."""
    from q2p_runtime.node_utils import end_process

    end_process(main())


if __name__ == "__main__":
    cli()
