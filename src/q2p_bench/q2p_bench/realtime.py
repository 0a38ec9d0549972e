"""`make bench-realtime`: do the real-time graphs hold their deadlines on a busy computer?

Runs, through the launcher (q2p_bringup.launch.plan_run / execute, as `q2p-launch` does), the
real-time `sim` profile on `real_flight` (60 s) and the `rehearsal` profile on `pitch_disturbance`
(20 s, the disturbance at 8 s so that it is flown with the bridge engaged), each twice: on the
machine as it is ("idle") and while a CPU-bound child process this benchmark starts and kills keeps one
core busy ("loaded"). Prints a table and writes runs/bench/realtime.json, per case:

  missed_deadlines.{count,percent}     control steps whose command did not come within its period:
                                       commands whose solve took over a period (the MPC's own
                                       `deadline_misses`, joined to each command by its stamp)
                                       plus the periods with no command at all (a gap in the
                                       command stamps: the MPC was not even scheduled)
  carried.{periods,longest_periods}    what the platform flew on the plan it held (quad_sim and
                                       the bridge follow the MPC's last plan when a command is
                                       late): periods, and the longest run of them; quad_sim's own
                                       `late_commands` beside it in the sim profile
  mpc.{solve_ms,feedback_ms,command_age_ms,iterations}  percentiles from the MPC's status
                                       (`feedback_ms` only where the MPC publishes it)
  max_tracking_error_m, diverged, failures (the MPC's fallbacks), exit_code
  scheduling                           what the launcher applied to each process (affinity,
                                       class; `--no-scheduling` for the OS default, to compare)
  machine.{uptime_before,uptime_after,loadavg_before,loadavg_during,cpu_busy_percent_during}
  load.{cpu_s_per_s}                   how much of a core the competing process got

The verdict per loaded case: missed deadlines < 0.1 %, no divergence, max tracking error < 1 m.
Speed depends on the machine and its other work: the load seen is written beside every figure.

Usage: python -m q2p_bench.realtime [--cases sim,rehearsal-loaded] [--duration 20]
       [--no-scheduling] [--out FILE]   (make bench-realtime ARGS="--duration 20")
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from q2p_bringup.report import json_safe
from q2p_runtime.ros_env import DomainLease

from q2p_bench.common import BENCH_DIR
from q2p_bringup import launch, report

OUT = BENCH_DIR / "realtime.json"
DIVERGED_M = 20.0  # beyond this the loop has lost the target: a divergence, not a tracking error
MAX_MISSED_PERCENT = 0.1
MAX_ERROR_M = 1.0
# The competing load: one CPU-bound interpreter, as a busy companion computer's other work.
LOAD_ARGV = [sys.executable, "-c", "while True: pass"]


@dataclass(frozen=True)
class Case:
    name: str
    profile: str
    scenario: str
    duration_s: float
    loaded: bool
    overrides: dict = field(default_factory=dict)


def all_cases(duration_s: float | None) -> list[Case]:
    rehearsal = {"scenario_player": {"disturbance_time_s": 8.0}}  # flown engaged (OFFBOARD at ~4-6 s)
    out = []
    for loaded in (False, True):
        tag = "loaded" if loaded else "idle"
        out.append(Case(f"sim-{tag}", "sim", "real_flight", duration_s or 60.0, loaded))
        out.append(Case(f"rehearsal-{tag}", "rehearsal", "pitch_disturbance", duration_s or 20.0, loaded, rehearsal))
    return out


def select_cases(cases: list[Case], spec: str | None) -> list[Case]:
    """`sim`, `loaded`, `rehearsal-idle`, ... (comma-separated): cases whose name has every
    dash-separated part of one item."""
    if not spec:
        return cases
    chosen = []
    for item in (s.strip() for s in spec.split(",") if s.strip()):
        found = [c for c in cases if set(item.split("-")) <= set(c.name.split("-"))]
        if not found:
            raise SystemExit(f"--cases: {item!r} matches none of {[c.name for c in cases]}")
        chosen += [c for c in found if c not in chosen]
    return [c for c in cases if c in chosen]


# --- the machine ----------------------------------------------------------------------------------
def uptime() -> str:
    """`uptime`'s line (load averages over 1, 5, 15 min), else the load averages alone."""
    exe = shutil.which("uptime")
    if exe:
        try:
            return subprocess.run([exe], capture_output=True, text=True, timeout=5).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            pass
    return "load average: " + ", ".join(f"{v:.2f}" for v in os.getloadavg())


def _cpu_times() -> tuple[int, int] | None:
    """(busy, total) jiffies of all CPUs from /proc/stat."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except OSError:
        return None
    values = [int(v) for v in fields]
    idle = values[3] + (values[4] if len(values) > 4 else 0)  # idle + iowait
    return sum(values) - idle, sum(values)


class LoadMonitor:
    """Samples the 1-min load average and the machine's busy share once a second while a case runs."""

    def __init__(self, period_s: float = 1.0):
        self.period_s = period_s
        self.loadavg: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="load_monitor", daemon=True)
        self._start_cpu = None

    def __enter__(self):
        self._start_cpu = _cpu_times()
        self._thread.start()
        return self

    def _loop(self) -> None:
        while not self._stop.wait(self.period_s):
            self.loadavg.append(os.getloadavg()[0])

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        end = _cpu_times()
        self.busy_percent = None
        if self._start_cpu and end and end[1] > self._start_cpu[1]:
            self.busy_percent = 100.0 * (end[0] - self._start_cpu[0]) / (end[1] - self._start_cpu[1])

    def summary(self) -> dict:
        la = self.loadavg
        return {
            "loadavg_1min_during": {"mean": float(np.mean(la)), "max": float(np.max(la))} if la else None,
            "cpu_busy_percent_during": self.busy_percent,  # of all CPUs together
        }


class CompetingLoad:
    """One CPU-bound child process, killed on exit whatever happened (its own session: killpg)."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.proc: subprocess.Popen | None = None
        self._t0 = 0.0

    def __enter__(self):
        if self.enabled:
            self.proc = subprocess.Popen(LOAD_ARGV, stdin=subprocess.DEVNULL, start_new_session=True)
            self._t0 = time.monotonic()
        return self

    def cpu_s_per_s(self) -> float | None:
        """The child's CPU seconds per wall second so far (1.0: a whole core)."""
        if self.proc is None:
            return None
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            return None
        cpu_s = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime
        return cpu_s / max(1e-9, time.monotonic() - self._t0)

    def __exit__(self, *exc) -> None:
        self.stop()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait()


# --- the figures of one run -----------------------------------------------------------------------
def _stats(values) -> dict | None:
    v = np.asarray([float(x) for x in values if isinstance(x, (int, float)) and math.isfinite(x)])
    if v.size == 0:
        return None
    return {
        "median": float(np.median(v)), "p90": float(np.percentile(v, 90)), "p99": float(np.percentile(v, 99)),
        "max": float(v.max()), "count": int(v.size),
    }


def _command_gaps(stamps_ns: np.ndarray, period_ns: int) -> np.ndarray:
    """Per interval between consecutive commands, the control periods in it with no new command."""
    if stamps_ns.size < 2:
        return np.zeros(0, dtype=np.int64)
    gaps = np.diff(np.sort(stamps_ns)) / period_ns
    return np.maximum(0, np.rint(gaps).astype(np.int64) - 1)


def run_figures(out_dir: Path, rep: dict, period_s: float, window_ns: tuple[int, int] | None) -> dict:
    """What the bench adds to the launcher's report, from the run's bag."""
    run = report.load_run(out_dir / "bag")
    period_ns = int(round(period_s * 1e9))
    pairs = list(zip(report.typed_statuses(run, "mpc"), run.status_stamps_ns.get("mpc", []), strict=True))
    stamps = run.motor_t_ns
    if window_ns is not None:  # rehearsal: only what was flown with the bridge engaged
        lo, hi = window_ns
        stamps = stamps[(stamps >= lo) & (stamps <= hi)]
        pairs = [(s, t) for s, t in pairs if lo <= t <= hi]
    mpc = [s for s, _ in pairs]
    solved = [s for s in mpc if s.solve is not None and s.solves >= 1]
    # The status published after each solve carries that solve's figures, stamped with its
    # odometry's stamp, as its command is: a command is late when its solve took over a period.
    solve_ms_at = {t: s.solve.solve_time_ms for s, t in pairs if s.solve is not None}
    late = sum(1 for t in stamps.tolist() if solve_ms_at.get(int(t), 0.0) > 1e3 * period_s)
    gaps = _command_gaps(stamps, period_ns)
    skipped = int(gaps.sum())
    steps = int(stamps.size + skipped)
    missed = late + skipped
    quad = report.typed_statuses(run, "quad_sim")
    return {
        "control_steps": steps,
        "commands": int(stamps.size),
        "missed_deadlines": {
            "count": missed,
            "percent": 100.0 * missed / steps if steps else None,
            "late_commands": late,  # their solve took longer than one period
            "periods_without_command": skipped,  # no command at all for that period's odometry
        },
        "mpc_deadline_misses": rep.get("deadline_misses_per_node", {}).get("mpc"),  # its own count, whole run
        # The platform flies the plan it holds when no fresh command came: how much it carried.
        "carried": {
            "periods": missed,
            "longest_periods": int(gaps.max()) + 1 if gaps.size and gaps.max() > 0 else (1 if late else 0),
            "quad_sim_late_commands": quad[-1].late_commands if quad else None,  # whole run
        },
        "mpc": {
            "solve_ms": _stats(s.solve.solve_time_ms for s in solved),
            "feedback_ms": _stats(s.feedback_ms for s in solved),  # None where the MPC times none
            "command_age_ms": _stats(s.command_age_ms for s in solved),
            "state_age_ms": _stats(s.state_age_ms for s in solved),
            "iterations": _stats(s.solve.iterations for s in solved),
            "odometry_skipped": mpc[-1].odometry_skipped if mpc else None,
            "failures": mpc[-1].failures if mpc else None,
        },
    }


def run_case(case: Case, root: Path, say, scheduling: bool = True) -> dict:
    opts = launch.RunOptions(
        profile=case.profile, scenario=case.scenario, mode="realtime", out_dir=root / case.name,
        duration_s=case.duration_s, overrides=case.overrides, plots=False, progress=False,
        scheduling=scheduling,
    )
    if (root / case.name).exists():
        shutil.rmtree(root / case.name)
    machine = {"uptime_before": uptime(), "loadavg_before": list(os.getloadavg())}
    launch.ensure_localhost_discovery()
    with DomainLease() as lease:
        plan = launch.plan_run(opts, env=lease.env())
        period_s = 1.0 / float(plan.params["mpc"]["control_rate_hz"])
        with CompetingLoad(case.loaded) as load, LoadMonitor() as monitor:
            result = launch.execute(plan, opts)
            load_cpu = load.cpu_s_per_s()
    machine.update(monitor.summary(), uptime_after=uptime())
    rep = result.report or {}
    out = {
        "profile": case.profile, "scenario": case.scenario, "duration_s": case.duration_s,
        "competing_load": case.loaded, "out_dir": str(result.out_dir), "exit_code": result.exit_code,
        "failure": result.failure, "complete": rep.get("complete"),
        "max_tracking_error_m": rep.get("max_position_error_m"),
        "tracking_rmse_m": rep.get("position_rmse_m"),
        "tracking_window": rep.get("tracking_window"),
        "report_deadline_miss_fraction": rep.get("deadline_miss_fraction"),
        "machine": machine,
        "load": {"argv": LOAD_ARGV if case.loaded else None, "cpu_s_per_s": load_cpu},
    }
    run_info = result.out_dir / "run.json"
    if run_info.is_file():
        procs = json.loads(run_info.read_text()).get("processes", [])
        out["scheduling"] = {p["node"]: p.get("scheduling") for p in procs}
    if (result.out_dir / "bag").is_dir():
        try:
            window = report.mimicry_window_ns(report.load_run(result.out_dir / "bag"))
            out.update(run_figures(result.out_dir, rep, period_s, window))
        except Exception as exc:  # noqa: BLE001 - one unreadable bag must not cost the other cases
            out["figures_error"] = f"{type(exc).__name__}: {exc}"
    err = out["max_tracking_error_m"]
    out["diverged"] = bool(
        result.exit_code != 0 or rep.get("crashed") or err is None or not math.isfinite(err) or err > DIVERGED_M
    )
    missed = (out.get("missed_deadlines") or {}).get("percent")
    out["meets_target"] = bool(  # missed None: nothing was flown (a rehearsal that never engaged)
        not out["diverged"] and missed is not None and missed < MAX_MISSED_PERCENT
        and err is not None and err < MAX_ERROR_M
    )
    say(f"bench-realtime: {case.name}: exit {result.exit_code}, max error {_f(err, '.3f')} m, "
        f"missed {_f(missed, '.3f')} %, {machine['uptime_after']}")
    return out


# --- output ---------------------------------------------------------------------------------------
def _f(value, spec=".2f") -> str:
    return "-" if value is None or (isinstance(value, float) and not math.isfinite(value)) else format(value, spec)


def table(results: dict) -> str:
    head = ("| case | missed (count, %) | longest carry | solve ms med/p99/max | feedback ms med/p99 | "
            "cmd age ms p99 | max err m | diverged | load 1-min before/during | busy % | target |")
    lines = [head, "| " + " | ".join(["---"] * (head.count("|") - 1)) + " |"]
    for name, r in results.items():
        missed = r.get("missed_deadlines") or {}
        mpc = r.get("mpc") or {}
        solve = mpc.get("solve_ms") or {}
        feedback = mpc.get("feedback_ms") or {}
        age = mpc.get("command_age_ms") or {}
        m = r.get("machine", {})
        during = m.get("loadavg_1min_during") or {}
        lines.append(
            f"| {name} | {missed.get('count', '-')}, {_f(missed.get('percent'), '.3f')} | "
            f"{(r.get('carried') or {}).get('longest_periods', '-')} | {_f(solve.get('median'))}/{_f(solve.get('p99'))}/{_f(solve.get('max'))} | "
            f"{_f(feedback.get('median'))}/{_f(feedback.get('p99'))} | {_f(age.get('p99'))} | "
            f"{_f(r.get('max_tracking_error_m'), '.3f')} | {'yes' if r.get('diverged') else 'no'} | "
            f"{_f(m.get('loadavg_before', [None])[0])}/{_f(during.get('mean'))} | "
            f"{_f(m.get('cpu_busy_percent_during'), '.0f')} | {'met' if r.get('meets_target') else 'NOT met'} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", help="comma-separated: sim, rehearsal, idle, loaded, sim-loaded, ... (default all)")
    parser.add_argument("--duration", type=float, help="seconds per case (default: sim 60, rehearsal 20)")
    parser.add_argument("--out", type=Path, default=OUT, help="JSON file (default runs/bench/realtime.json)")
    parser.add_argument("--no-scheduling", action="store_true",
                        help="start the nodes without the profiles' cpu_affinity / sched_policy / nice (compare)")
    parser.add_argument("--runs", type=Path, help="run directories (default: beside --out, realtime/)")
    args = parser.parse_args(argv)
    cases = select_cases(all_cases(args.duration), args.cases)
    root = args.runs or args.out.parent / "realtime"
    root.mkdir(parents=True, exist_ok=True)

    def say(*a):
        print(*a, flush=True)

    # SIGTERM between cases ends the bench like Ctrl-C (during a case the launcher's handler stops
    # the run, and we stop after it); the competing load dies with its context either way.
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    doc = {
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": {"cpus": os.cpu_count(), "affinity_of_bench": sorted(os.sched_getaffinity(0)),
                    "platform": platform.platform(), "python": platform.python_version(),
                    "uptime_at_start": uptime()},
        "scheduling": not args.no_scheduling,
        "targets_under_load": {"missed_deadlines_percent_below": MAX_MISSED_PERCENT,
                               "max_tracking_error_m_below": MAX_ERROR_M, "diverged": False},
        "cases": {},
    }
    interrupted = False
    try:
        for case in cases:
            say(f"bench-realtime: {case.name}: {case.profile} profile, {case.scenario}, {case.duration_s:g} s"
                f"{', one core busy with a competing process' if case.loaded else ''}; {uptime()}")
            result = run_case(case, root, say, scheduling=not args.no_scheduling)
            doc["cases"][case.name] = result
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(json_safe(doc), indent=2) + "\n")
            if result["exit_code"] >= 128:  # stopped by a signal
                interrupted = True
                break
    except KeyboardInterrupt:
        interrupted = True
    doc["machine"]["uptime_at_end"] = uptime()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(json_safe(doc), indent=2) + "\n")
    say("\n" + table(doc["cases"]))
    say(f"\n{doc['machine']['uptime_at_end']}; written {args.out}")
    if interrupted:
        return 130
    loaded = [r for r in doc["cases"].values() if r.get("competing_load")]
    return 0 if all(r["meets_target"] for r in loaded) else 1


if __name__ == "__main__":
    sys.exit(main())
