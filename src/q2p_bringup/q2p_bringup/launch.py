"""q2p-launch: start a profile's nodes, supervise them, record every q2p topic, write the report.

    q2p-launch [--profile sim|field|...] [--scenario NAME] [--mode lockstep|realtime]
               [--out DIR] [--duration S] [--set NODE.PARAM=VALUE ...]

Each node runs as its own process:
    <exe> --ros-args -r __node:=<name> --params-file <profile> [--params-file <extra>...]
          --params-file <scenario> [--params-file <overrides>] -p use_sim_time:=<lockstep>
in a ROS domain of the run's own (DomainLease) with localhost discovery. The launcher never drives
the clock: in lock-step the profile's clock owner does (docs/lockstep.md); the run ends when /clock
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
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import yaml
from q2p_msgs_py.ros_env import DomainLease

from . import config as cfg
from .supervisor import NodeDeath, Supervisor

NS_PER_S = 1_000_000_000
EXIT_OK = 0
EXIT_NODE_DIED = 1
EXIT_STARTUP = 3
EXIT_CONFIG = 2
EXIT_CRASH = 4  # the platform hit the ground (quad_sim's status, the report's crash verdict)
END_GRACE_S = 0.5  # recording goes on this long after the end of a run
MAX_START_ATTEMPTS = 3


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


@dataclass
class RunResult:
    exit_code: int
    out_dir: Path
    report: dict | None
    failure: str | None


# --- planning (no processes) -------------------------------------------------------------------
def default_out_dir(scenario: str, mode: str) -> Path:
    repo = cfg.source_repo()
    base = (repo / "runs") if repo is not None else Path.cwd() / "runs"
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    return base / f"{stamp}_{scenario}_{mode}"


def parse_set(items: list[str]) -> dict[str, dict]:
    """["mpc.solver=ipopt", "quad_sim.motor_lag=true"] -> {"mpc": {"solver": "ipopt"}, ...}."""
    out: dict[str, dict] = {}
    for item in items:
        key, sep, value = item.partition("=")
        node, dot, param = key.partition(".")
        if not sep or not dot or not node or not param:
            raise cfg.ConfigError(f"--set {item!r}: expected NODE.PARAM=VALUE")
        out.setdefault(node, {})[param] = yaml.safe_load(value)
    return out


def _ros_bool(value: bool) -> str:
    return "true" if value else "false"


def plan_commands(
    profile: cfg.Profile,
    mode: str,
    params_files: dict[str, list[Path]],
) -> list[tuple[cfg.ProcessSpec, list[str]]]:
    """The ROS arguments of each process, in start order."""
    lockstep = mode == "lockstep"
    flags: dict[str, list[str]] = {}
    for item in profile.lockstep_params:
        node, _, param = item.partition(".")
        flags.setdefault(node, []).append(f"{param}:={_ros_bool(lockstep)}")
    out = []
    for proc in profile.processes:
        args = ["--ros-args", "-r", f"__node:={proc.node_name}"]
        for path in params_files[proc.node_name]:
            args += ["--params-file", str(path)]
        args += ["-p", f"use_sim_time:={_ros_bool(lockstep)}"]
        for flag in flags.get(proc.node_name, []):
            args += ["-p", flag]
        out.append((proc, args))
    return out


def _events_s(scenario: cfg.Scenario) -> list[float]:
    """Times to mark on the plots: the scenario player's disturbance, if it has one."""
    player = scenario.node_params.get("scenario_player", {})
    if player.get("scenario", "") in ("pitch_disturbance", "roll_disturbance") and "disturbance_time_s" in player:
        return [float(player["disturbance_time_s"])]
    return []


# --- running -------------------------------------------------------------------------------------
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


def _check_parameters(recorder_node, merged: dict[str, dict], node_names, timeout_s: float = 5.0) -> dict:
    """{node: [keys in the config files that the node did not declare]}, asked over ROS."""
    from rcl_interfaces.srv import ListParameters

    unknown: dict[str, list[str]] = {}
    for name in node_names:
        keys = cfg.flatten_params(merged.get(name, {}))
        if not keys:
            continue
        client = recorder_node.create_client(ListParameters, f"/{name}/list_parameters")
        try:
            if not client.wait_for_service(timeout_sec=timeout_s):
                unknown[name] = ["(list_parameters not answered)"]
                continue
            future = client.call_async(ListParameters.Request())
            deadline = time.monotonic() + timeout_s
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.02)
            if not future.done():
                unknown[name] = ["(list_parameters not answered)"]
                continue
            declared = set(future.result().result.names)
            missing = sorted(k for k in keys if k not in declared)
            if missing:
                unknown[name] = missing
        finally:
            recorder_node.destroy_client(client)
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


def _start_graph(supervisor, recorder, commands, owner, out_dir, run_info, timeout_s, say) -> None:
    """Starts every process; in lock-step the clock owner last, once the recorder is matched with
    every other node's publishers (nothing steps before then)."""

    def start(proc, args):
        managed = supervisor.start(proc.node_name, proc.executable, args, out_dir / "logs" / f"{proc.node_name}.log")
        run_info["processes"].append(
            {"node": proc.node_name, "executable": proc.executable, "pid": managed.pid, "argv": managed.argv}
        )
        (out_dir / "run.json").write_text(json.dumps(run_info, indent=2) + "\n")

    for proc, args in commands:
        if proc.node_name != owner:
            start(proc, args)
    if owner is not None:
        others = [p.node_name for p, _ in commands if p.node_name != owner]
        pending = _wait_until_recorded(recorder, supervisor, others, timeout_s)
        if pending:
            say(f"q2p-launch: warning: recorder not matched with {pending} before the clock starts")
        start(*next((p, a) for p, a in commands if p.node_name == owner))


def _missed_start(recorder, supervisor, stopped, timeout_s: float, settle_ticks_ns: int = 100_000_000) -> list[str]:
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


def run(opts: RunOptions) -> RunResult:
    profile = cfg.load_profile(opts.profile)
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
    out_dir.mkdir(parents=True, exist_ok=True)

    # The run's own copies of its parameter files, substitutions resolved (provenance).
    subs = cfg.substitutions(profile.path.parent)
    pdir = out_dir / "params"
    profile_files = [
        cfg.resolve_params_file(f, pdir / f"profile_{i}_{f.name}", subs) for i, f in enumerate(profile.params_files)
    ]
    if profile.inline_params:
        profile_files.append(
            cfg.write_params_file(
                {n: {"ros__parameters": p} for n, p in profile.inline_params.items()},
                pdir / f"profile_{profile.name}_nodes.yaml",
                subs,
            )
        )
    scenario_file = cfg.resolve_params_file(scenario.path, pdir / f"scenario_{scenario.name}.yaml", subs)
    overrides_file = None
    if opts.overrides:
        overrides_file = cfg.write_params_file(
            {n: {"ros__parameters": p} for n, p in opts.overrides.items()}, pdir / "overrides.yaml", subs
        )
    params_files: dict[str, list[Path]] = {}
    for proc in profile.processes:
        files = list(profile_files)
        for i, extra in enumerate(proc.params_files):
            files.append(cfg.resolve_params_file(extra, pdir / f"{proc.node_name}_{i}_{extra.name}", subs))
        files.append(scenario_file)
        if overrides_file is not None:
            files.append(overrides_file)
        params_files[proc.node_name] = files
    merged = cfg.merged_node_params(profile, scenario)
    for node, params in opts.overrides.items():
        merged.setdefault(node, {}).update(params)
    commands = plan_commands(profile, mode, params_files)

    lease = DomainLease()
    saved_env = dict(os.environ)
    env = lease.env()
    os.environ.update(env)  # the recorder's rclpy context reads the domain from the environment
    say = (lambda *a: None) if opts.quiet else (lambda *a: print(*a, flush=True))
    say(
        f"q2p-launch: profile {profile.name}, scenario {scenario.name}, mode {mode}, "
        f"{duration_s:g} s, ROS_DOMAIN_ID {lease.domain_id}, out {out_dir}"
    )

    from .bag import BagWriter
    from .recorder import Recorder

    stop_signal: list[int] = []
    previous_handlers = {}

    def on_signal(signum, _frame):
        stop_signal.append(signum)

    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            previous_handlers[sig] = signal.signal(sig, on_signal)
        except ValueError:  # not the main thread (an in-process caller): no handlers
            pass

    supervisor = Supervisor(env)
    recorder = None
    failure: str | None = None
    exit_code = EXIT_OK
    death: NodeDeath | None = None
    unknown_params: dict = {}
    t_start = time.monotonic()
    t_stepping: float | None = None
    run_info = {
        "profile": profile.name,
        "scenario": scenario.name,
        "mode": mode,
        "duration_s": duration_s,
        "ros_domain_id": lease.domain_id,
        "started_utc": datetime.now(UTC).isoformat(),
        "attempts": 0,
        "processes": [],
    }
    try:
        owner = profile.clock_owner if mode == "lockstep" else None
        for attempt in range(1, MAX_START_ATTEMPTS + 1):
            run_info["attempts"] = attempt
            run_info["processes"] = []
            recorder = Recorder(BagWriter(out_dir / "bag"))
            supervisor = Supervisor(env)
            _start_graph(supervisor, recorder, commands, owner, out_dir, run_info, opts.startup_timeout_s, say)
            if owner is None:
                break
            missed = _missed_start(recorder, supervisor, lambda: bool(stop_signal), opts.startup_timeout_s)
            if not missed:
                break
            if attempt == MAX_START_ATTEMPTS:
                say(f"q2p-launch: warning: the bag misses the start of {missed}; going on")
                break
            # DDS discovery of the recorder was late (rare): the bag would miss the first ticks and
            # the run would not be reproducible, so the graph starts again.
            say(f"q2p-launch: the recorder missed the start of {missed}; restarting the graph")
            supervisor.stop(opts.failure_stop_timeout_s)
            recorder.close()
            recorder = None
            shutil.rmtree(out_dir / "bag")
            if (out_dir / "logs").is_dir():
                shutil.move(out_dir / "logs", out_dir / f"logs_attempt{attempt}")
            t_start = time.monotonic()

        progress = _Progress(sys.stdout.isatty() if opts.progress is None else opts.progress, opts.quiet)
        duration_ns = int(round(duration_s * NS_PER_S))
        checked = not opts.check_parameters
        t_reached = None
        t_err, err = 0.0, None
        while True:
            death = supervisor.first_death()
            if death is not None:
                failure = death.describe()
                exit_code = EXIT_NODE_DIED
                print(f"\nq2p-launch: {failure}", file=sys.stderr, flush=True)  # say it first
                break
            if stop_signal:
                failure = f"stopped by {signal.Signals(stop_signal[0]).name}"
                exit_code = 128 + stop_signal[0]
                break
            now = time.monotonic()
            if mode == "lockstep":
                started = recorder.first_step_wall_s
                sim_ns = recorder.clock_ns or 0
            else:
                started = recorder.first_seen_wall_s.get("/q2p/platform/odom")
                sim_ns = int((now - started) * NS_PER_S) if started is not None else 0
            if started is None:
                if now - t_start > opts.startup_timeout_s:
                    failure = (
                        f"the run did not start within {opts.startup_timeout_s:g} s "
                        f"(no {'stepping /clock' if mode == 'lockstep' else 'platform odometry'}); "
                        f"message counts: {recorder.counts()}"
                    )
                    exit_code = EXIT_STARTUP
                    break
                time.sleep(0.05)
                continue
            if t_stepping is None:
                t_stepping = started
            if not checked:
                checked = True
                unknown_params = _check_parameters(recorder.node, merged, [p.node_name for p in profile.processes])
                for node, keys in unknown_params.items():
                    say(f"\nq2p-launch: warning: {node} does not declare {keys} (set in the config files)")
            if sim_ns >= duration_ns:
                if t_reached is None:
                    t_reached = now
                # Messages stamped at the last tick may still be on their way to the recorder
                # (the MPC's command for it, its status): keep recording a little.
                if now - t_reached >= END_GRACE_S:
                    break
            elapsed = max(1e-9, now - t_stepping)
            if now - t_err >= 0.5:  # deserializing odometry costs CPU the graph could use
                t_err, err = now, recorder.tracking_error_m()
            line = f"sim {sim_ns / NS_PER_S:7.2f}/{duration_s:g} s | RTF {sim_ns / NS_PER_S / elapsed:5.2f}"
            progress.update(line + (f" | tracking error {err[1]:7.3f} m" if err else ""))
            time.sleep(0.05)
        progress.done()
    except Exception as exc:  # the bag and a report are written whatever went wrong
        failure = f"launcher error: {type(exc).__name__}: {exc}"
        exit_code = EXIT_CONFIG
    finally:
        t_end = time.monotonic()
        stop_timeout = opts.stop_timeout_s if failure is None else opts.failure_stop_timeout_s
        exit_codes = supervisor.stop(stop_timeout)
        t_nodes_stopped = time.monotonic()
        if recorder is not None:
            recorder.close()
        lease.release()
        os.environ.clear()
        os.environ.update(saved_env)
        for sig, handler in previous_handlers.items():
            signal.signal(sig, handler)
    if failure and death is None:
        print(f"q2p-launch: {failure}", file=sys.stderr, flush=True)
    timings = {
        "nodes_s": round(t_nodes_stopped - t_end, 3),
        "recorder_s": round(time.monotonic() - t_nodes_stopped, 3),
    }

    report = None
    try:
        from .report import report_from_bag

        until_ns = None
        if failure is None and mode == "lockstep":
            until_ns = duration_ns  # the nodes ran a few ticks on while stopping: cut them
        report = report_from_bag(
            out_dir,
            plots=opts.plots and failure is None,
            scenario=scenario.name,
            profile=profile.name,
            mode=mode,
            wall_time_s=(t_end - t_stepping) if t_stepping is not None else None,
            complete=failure is None,
            failure=failure,
            until_ns=until_ns,
            events_s=_events_s(scenario),
            extra={
                "duration_s": duration_s,
                "unknown_parameters": unknown_params,
                "exit_codes": exit_codes,
                "ros_domain_id": run_info["ros_domain_id"],
                "dead_node": death.node_name if death else None,
                "shutdown": timings,
                "start_attempts": run_info["attempts"],
            },
        )
    except Exception as exc:
        print(f"q2p-launch: report failed: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        if exit_code == EXIT_OK:
            exit_code = EXIT_CONFIG
    if report is not None and report.get("crashed"):
        print(f"q2p-launch: CRASH: the platform hit the ground ({report.get('crash')})", file=sys.stderr, flush=True)
        if exit_code == EXIT_OK:
            exit_code = EXIT_CRASH
    if report is not None and not opts.quiet:
        print(
            f"q2p-launch: {scenario.name}: sim {report.get('sim_time_s', 0):.2f} s, "
            f"RTF {report.get('realtime_factor') or float('nan'):.2f}, "
            f"max error {report.get('max_position_error_m') or float('nan'):.3f} m, "
            f"report {out_dir / 'report.md'}",
            flush=True,
        )
    return RunResult(exit_code, out_dir, report, failure)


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
    parser.add_argument("--startup-timeout", type=float, default=90.0, help="seconds until the loop runs")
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
        )
        return run(opts).exit_code
    except cfg.ConfigError as exc:
        print(f"q2p-launch: {exc}", file=sys.stderr)
        return EXIT_CONFIG


if __name__ == "__main__":
    sys.exit(main())
