"""Node processes of one run: start each as its own process group, watch them, stop them.

No ROS import. Each node's stdout and stderr go to DIR/logs/<node>.log (nodes run with
PYTHONUNBUFFERED, so a dying node's last lines are in the file when we read it).

A process can be started with a scheduling of its own (config.Scheduling: CPU affinity, a real-time
class, niceness), applied to its pid right after exec: the interpreter has not started a thread
yet (it takes tens of milliseconds to get there), and every thread it starts later (the DDS
threads, the bridge's reader) inherits the class, priority and affinity of the thread that starts
it, but Fast DDS's builtin writers' thread, which q2p's DDS profile keeps ordinary (ros_env). A
real-time class or a negative niceness needs CAP_SYS_NICE (or RLIMIT_RTPRIO / RLIMIT_NICE): where
it is refused the process runs with the fallback and the launcher says so.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from q2p_runtime.ros_env import DDS_ORDINARY_THREAD_PREFIXES

from .config import Scheduling


def executable_path(name: str) -> str:
    """The console script beside this interpreter (the venv's), else on PATH."""
    candidate = Path(sys.executable).parent / name
    if candidate.exists():
        return str(candidate)
    found = shutil.which(name)
    if not found:
        raise FileNotFoundError(f"executable {name!r} is not installed (run `make setup`)")
    return found


def tail(path: Path, lines: int = 20) -> str:
    try:
        text = Path(path).read_text(errors="replace")
    except OSError:
        return ""
    return "\n".join(text.splitlines()[-lines:])


@dataclass
class NodeDeath:
    node_name: str
    executable: str
    returncode: int
    log_path: Path

    def describe(self, lines: int = 20) -> str:
        code = self.returncode
        how = f"killed by signal {signal.Signals(-code).name}" if code < 0 else f"exited with code {code}"
        last = tail(self.log_path, lines)
        return (
            f"node {self.node_name!r} ({self.executable}) {how}; last log lines ({self.log_path}):\n"
            + (last or "(no output)")
        )


_POLICIES = {"other": "SCHED_OTHER", "fifo": "SCHED_FIFO", "rr": "SCHED_RR"}
ABORT_WAIT_S = 0.5  # a node that did not stop: from SIGABRT (its stacks logged) to SIGKILL
# After SIGKILL: a process whose thread is stuck in the kernel (uninterruptible) outlives even that;
# the launcher says so and goes on rather than hang with it.
KILL_WAIT_S = 5.0


@dataclass
class AppliedScheduling:
    """What a process got: its affinity, its class (`SCHED_FIFO 80`, `nice -10`, `default`), and a
    line for each thing that was refused."""

    requested: str
    cpu_affinity: list[int] | None = None
    policy: str = "default"
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"requested": self.requested, "cpu_affinity": self.cpu_affinity, "policy": self.policy,
                "notes": list(self.notes)}


def _threads(pid: int) -> list[int]:
    """The thread ids of a process (Linux sets affinity, class and niceness per thread)."""
    try:
        return sorted(int(t) for t in os.listdir(f"/proc/{pid}/task")) or [pid]
    except OSError:
        return [pid]


def _thread_name(pid: int, tid: int) -> str:
    try:
        with open(f"/proc/{pid}/task/{tid}/comm") as f:
            return f.read().strip()
    except OSError:  # the thread has ended
        return ""


def _classed_threads(pid: int, tids: list[int]) -> list[int]:
    """The threads of tids a class or niceness is given to: all but those Fast DDS's profile keeps
    ordinary (ros_env.DDS_ORDINARY_THREAD_PREFIXES)."""
    return [tid for tid in tids if not _thread_name(pid, tid).startswith(DDS_ORDINARY_THREAD_PREFIXES)]


def _rlimit(name: str) -> str:
    try:
        import resource

        return str(resource.getrlimit(getattr(resource, name))[0])
    except (ImportError, AttributeError, OSError, ValueError):
        return "?"


def apply_scheduling(pid: int, sched: Scheduling, who: str = "", affinity: bool = True,
                     priority: bool = True) -> AppliedScheduling:
    """Applies sched (its CPU affinity, its class and niceness, or both) to every thread of pid; a
    refused request leaves a note (never raises for a permission: a computer without CAP_SYS_NICE
    still runs, at the fallback)."""
    who = who or f"pid {pid}"
    out = AppliedScheduling(sched.describe())
    tids = _threads(pid)
    if affinity and sched.cpu_affinity is not None:
        try:
            for tid in tids:
                os.sched_setaffinity(tid, sched.cpu_affinity)
            out.cpu_affinity = sorted(os.sched_getaffinity(pid))
        except OSError as exc:  # EINVAL: none of the CPUs is usable here
            out.notes.append(f"{who}: CPU affinity {list(sched.cpu_affinity)} refused ({exc}): runs on any CPU")
    if not priority:
        return out
    tids = _classed_threads(pid, tids)
    nice = sched.nice
    if sched.realtime:
        name = _POLICIES[sched.sched_policy]
        try:
            for tid in tids:
                os.sched_setscheduler(tid, getattr(os, name), os.sched_param(sched.sched_priority))
            out.policy = f"{name} {sched.sched_priority}"
            nice = None  # a real-time thread's niceness does not count
        except PermissionError:
            then = f"falling back to nice {nice}" if nice is not None else "running as an ordinary process"
            out.notes.append(
                f"{who}: {name} priority {sched.sched_priority} not permitted (needs CAP_SYS_NICE or "
                f"RLIMIT_RTPRIO >= {sched.sched_priority}; RLIMIT_RTPRIO here: {_rlimit('RLIMIT_RTPRIO')}): {then}"
            )
        except OSError as exc:
            out.notes.append(f"{who}: {name} priority {sched.sched_priority} refused ({exc})")
    if nice is not None:
        try:
            for tid in tids:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
            out.policy = f"nice {nice}"
        except PermissionError:
            out.notes.append(
                f"{who}: nice {nice} not permitted (a negative niceness needs CAP_SYS_NICE or RLIMIT_NICE "
                f">= {20 - nice}; RLIMIT_NICE here: {_rlimit('RLIMIT_NICE')}): running at the default priority"
            )
        except OSError as exc:
            out.notes.append(f"{who}: nice {nice} refused ({exc})")
    return out


class ManagedProcess:
    def __init__(self, node_name: str, executable: str, argv: list[str], env: dict, log_path: Path,
                 scheduling: Scheduling | None = None, defer_priority: bool = False):
        self.node_name = node_name
        self.executable = executable
        self.argv = argv
        self.log_path = log_path
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(log_path, "w")
        # Its own session: a Ctrl-C on the terminal reaches the launcher only, which stops the
        # nodes in order; and killpg reaches anything a node started.
        self.proc = subprocess.Popen(
            argv, env=env, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True
        )
        # Not a preexec_fn: the launcher has threads (the recorder's rclpy), and a preexec_fn
        # can deadlock a child forked from a threaded process.
        # defer_priority: the CPU affinity now, the class and niceness at raise_priority(), once the
        # node has started: its start-up (the MPC's CasADi build, seconds) is no real-time work,
        # and in SCHED_FIFO it held its CPU against every other process there.
        self.scheduling = None
        self._deferred: Scheduling | None = None
        if scheduling is not None and not scheduling.is_default():
            self.scheduling = apply_scheduling(self.proc.pid, scheduling, node_name, priority=not defer_priority)
            if defer_priority:
                self._deferred = scheduling

    def raise_priority(self) -> list[str]:
        """The deferred class and niceness, applied now to every thread; returns the new notes."""
        if self._deferred is None or self.proc.poll() is not None:
            return []
        applied = apply_scheduling(self.proc.pid, self._deferred, self.node_name, affinity=False)
        self._deferred = None
        self.scheduling.policy = applied.policy
        self.scheduling.notes.extend(applied.notes)
        return applied.notes

    @property
    def pid(self) -> int:
        return self.proc.pid

    def poll(self) -> int | None:
        return self.proc.poll()

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def close_log(self) -> None:
        self._log.close()


class Supervisor:
    def __init__(self, env: dict):
        self.env = env
        self.processes: list[ManagedProcess] = []
        self.stopping = False

    def start(self, node_name: str, executable: str, args: list[str], log_path: Path,
              scheduling: Scheduling | None = None, defer_priority: bool = False) -> ManagedProcess:
        argv = [executable_path(executable), *args]
        proc = ManagedProcess(node_name, executable, argv, self.env, log_path, scheduling, defer_priority)
        self.processes.append(proc)
        return proc

    def first_death(self) -> NodeDeath | None:
        """The first node found dead (any exit, 0 included: nodes never end on their own)."""
        for p in self.processes:
            code = p.poll()
            if code is not None:
                return NodeDeath(p.node_name, p.executable, code, p.log_path)
        return None

    def stop(self, timeout_s: float = 5.0) -> dict[str, int]:
        """SIGINT to all (run_node leaves spin and shuts down); after timeout_s SIGABRT (the stacks
        into the node's log), SIGKILL ABORT_WAIT_S later."""
        self.stopping = True
        for p in self.processes:
            p.signal(signal.SIGINT)
        deadline = time.monotonic() + timeout_s
        for p in self.processes:
            remaining = max(0.0, deadline - time.monotonic())
            try:
                p.proc.wait(remaining)
            except subprocess.TimeoutExpired:
                # SIGABRT first: run_node's faulthandler writes where every thread is to its log.
                p.signal(signal.SIGABRT)
                try:
                    p.proc.wait(ABORT_WAIT_S)
                except subprocess.TimeoutExpired:
                    p.signal(signal.SIGKILL)
                    try:
                        p.proc.wait(KILL_WAIT_S)
                    except subprocess.TimeoutExpired:
                        print(f"q2p-launch: {p.node_name} (pid {p.pid}) outlived SIGKILL by {KILL_WAIT_S:g} s "
                              "(a thread stuck in the kernel): left behind", file=sys.stderr, flush=True)
        codes = {p.node_name: p.proc.returncode for p in self.processes}
        for p in self.processes:
            p.close_log()
        return codes
