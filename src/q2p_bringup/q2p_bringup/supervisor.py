"""Node processes of one run: start each as its own process group, watch them, stop them.

No ROS import. Each node's stdout and stderr go to DIR/logs/<node>.log (nodes run with
PYTHONUNBUFFERED, so a dying node's last lines are in the file when we read it).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path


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


class ManagedProcess:
    def __init__(self, node_name: str, executable: str, argv: list[str], env: dict, log_path: Path):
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

    def start(self, node_name: str, executable: str, args: list[str], log_path: Path) -> ManagedProcess:
        argv = [executable_path(executable), *args]
        proc = ManagedProcess(node_name, executable, argv, self.env, log_path)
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
        """SIGINT to all (run_node leaves spin and shuts down), SIGKILL after timeout_s."""
        self.stopping = True
        for p in self.processes:
            p.signal(signal.SIGINT)
        deadline = time.monotonic() + timeout_s
        for p in self.processes:
            remaining = max(0.0, deadline - time.monotonic())
            try:
                p.proc.wait(remaining)
            except subprocess.TimeoutExpired:
                p.signal(signal.SIGKILL)
                p.proc.wait()
        codes = {p.node_name: p.proc.returncode for p in self.processes}
        for p in self.processes:
            p.close_log()
        return codes
