"""A node that does not stop is not just killed: the supervisor sends SIGABRT first, and run_node's
faulthandler writes every thread's Python stack into the node's log, so a hang (an MPC that never
commanded, once in CI) says where it was."""

from __future__ import annotations

import os
import signal
import sys
import time

import pytest
from q2p_bringup.supervisor import Supervisor
from q2p_runtime.ros_env import DomainLease

HUNG = """
import faulthandler, signal, time
faulthandler.enable(all_threads=True)
signal.signal(signal.SIGINT, signal.SIG_IGN)
print("up", flush=True)
def stuck_in_here():
    time.sleep(600)
stuck_in_here()
"""


def _wait_for(path, text: str, timeout_s: float = 60.0) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        log = path.read_text() if path.exists() else ""
        if text in log:
            return log
        time.sleep(0.1)
    raise AssertionError(f"{text!r} not in {path}: {log[-2000:]}")


def test_a_process_that_ignores_sigint_gets_sigabrt_and_its_stack_is_logged(tmp_path):
    script = tmp_path / "hung_node"
    script.write_text(f"#!{sys.executable}\n{HUNG}")
    script.chmod(0o755)
    supervisor = Supervisor(dict(os.environ))
    log = tmp_path / "logs" / "hung.log"
    supervisor.start("hung", str(script), [], log)
    _wait_for(log, "up")
    codes = supervisor.stop(timeout_s=0.3)
    assert codes == {"hung": -signal.SIGABRT}
    text = log.read_text()
    assert "most recent call first" in text and "stuck_in_here" in text


@pytest.mark.ros
def test_a_node_aborted_logs_where_each_of_its_threads_is(tmp_path):
    with DomainLease() as lease:
        supervisor = Supervisor(lease.env())
        log = tmp_path / "logs" / "mpc.log"
        # The MPC in real time: rclpy's Python executor (the events executor enables a faulthandler
        # of its own, so a lock-step node would pass without run_node's).
        node = supervisor.start("mpc", "mpc_node", [], log)
        try:
            _wait_for(log, "mpc ready")  # its start-up line: it spins now
            node.signal(signal.SIGABRT)
            assert node.proc.wait(30) == -signal.SIGABRT
        finally:
            supervisor.stop(timeout_s=1.0)
    text = log.read_text()
    assert "Fatal Python error: Aborted" in text
    # The main thread's stack, from run_node down (in the spin, or still in the last lines of the
    # node's construction after "mpc ready": the signal may come while it finishes on a busy machine).
    assert "in run_node" in text
