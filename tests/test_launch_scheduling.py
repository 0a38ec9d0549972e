"""The launcher applies a process's scheduling (config.Scheduling) when it starts it: the child's
CPU affinity, class and niceness are read back from the kernel. Processes; one ROS node, for the
threads Fast DDS starts."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
from q2p_runtime.ros_env import DomainLease

from q2p_bringup import config as cfg
from q2p_bringup import supervisor

SLEEPER = ["-c", "import threading, time; threading.Thread(target=time.sleep, args=(30,)).start(); time.sleep(30)"]
PYTHON = os.path.basename(sys.executable)


@pytest.fixture
def sup(tmp_path):
    s = supervisor.Supervisor(dict(os.environ))
    yield s
    s.stop(2.0)


def _start(sup, tmp_path, sched):
    return sup.start("probe", PYTHON, SLEEPER, tmp_path / "probe.log", sched)


def test_the_child_runs_on_the_cpu_the_profile_names(sup, tmp_path):
    cpu = min(os.sched_getaffinity(0))
    proc = _start(sup, tmp_path, cfg.Scheduling(cpu_affinity=(cpu,)))
    assert os.sched_getaffinity(proc.pid) == {cpu}
    assert proc.scheduling.cpu_affinity == [cpu] and not proc.scheduling.notes


def test_threads_started_later_inherit_the_affinity_and_niceness(sup, tmp_path):
    cpu = max(os.sched_getaffinity(0))
    proc = _start(sup, tmp_path, cfg.Scheduling(cpu_affinity=(cpu,), nice=7))  # raising niceness: allowed
    for _ in range(100):  # until the child has started its own thread
        if len(os.listdir(f"/proc/{proc.pid}/task")) >= 2:
            break
        time.sleep(0.1)
    tids = [int(t) for t in os.listdir(f"/proc/{proc.pid}/task")]
    assert len(tids) >= 2
    for tid in tids:
        assert os.sched_getaffinity(tid) == {cpu}
        assert os.getpriority(os.PRIO_PROCESS, tid) == 7
    assert proc.scheduling.policy == "nice 7"


def test_a_real_time_class_is_applied_where_permitted_else_said(sup, tmp_path):
    proc = _start(sup, tmp_path, cfg.Scheduling(sched_policy="fifo", sched_priority=10, nice=3))
    applied = proc.scheduling
    if applied.policy == "SCHED_FIFO 10":
        assert os.sched_getscheduler(proc.pid) == os.SCHED_FIFO
        assert os.sched_getparam(proc.pid).sched_priority == 10
    else:  # no CAP_SYS_NICE here: the fallback, and a line that says why
        assert applied.policy == "nice 3" and "SCHED_FIFO priority 10 not permitted" in applied.notes[0]
        assert os.sched_getscheduler(proc.pid) == os.SCHED_OTHER


def test_a_refused_class_falls_back_to_nice_with_a_clear_line(sup, tmp_path, monkeypatch):
    def refuse(*_args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(supervisor.os, "sched_setscheduler", refuse)
    proc = _start(sup, tmp_path, cfg.Scheduling(sched_policy="fifo", sched_priority=80, nice=4))
    assert proc.scheduling.policy == "nice 4"
    assert os.getpriority(os.PRIO_PROCESS, proc.pid) == 4
    (note,) = proc.scheduling.notes
    assert note.startswith("probe: SCHED_FIFO priority 80 not permitted (needs CAP_SYS_NICE or RLIMIT_RTPRIO >= 80")
    assert note.endswith("falling back to nice 4")


def test_a_default_scheduling_leaves_the_child_alone(sup, tmp_path):
    proc = _start(sup, tmp_path, cfg.Scheduling())
    assert proc.scheduling is None
    assert os.sched_getaffinity(proc.pid) == os.sched_getaffinity(0)


def test_a_deferred_class_waits_for_raise_priority_the_affinity_does_not(sup, tmp_path):
    """The launcher raises a node's class once it has started (its start-up is no real-time work)."""
    cpu = min(os.sched_getaffinity(0))
    proc = sup.start("probe", PYTHON, SLEEPER, tmp_path / "probe.log", cfg.Scheduling(cpu_affinity=(cpu,), nice=6),
                     defer_priority=True)
    assert os.sched_getaffinity(proc.pid) == {cpu}
    assert os.getpriority(os.PRIO_PROCESS, proc.pid) == os.getpriority(os.PRIO_PROCESS, 0)
    assert proc.scheduling.policy == "default"
    assert proc.raise_priority() == []
    assert os.getpriority(os.PRIO_PROCESS, proc.pid) == 6 and proc.scheduling.policy == "nice 6"
    assert proc.raise_priority() == []  # once


# A node's participant ("up"), then, on a line from stdin, its threads' names, classes and
# priorities as JSON.
_DDS_NODE = [
    "-c",
    "import json, os, sys, rclpy\n"
    "rclpy.init(); node = rclpy.create_node('probe')\n"
    "print('up', flush=True); sys.stdin.readline()\n"
    "rows = [(open(f'/proc/self/task/{t}/comm').read().strip(), os.sched_getscheduler(int(t)),"
    " os.sched_getparam(int(t)).sched_priority) for t in os.listdir('/proc/self/task')]\n"
    "print(json.dumps(rows), flush=True)\n",
]


@pytest.mark.ros
@pytest.mark.parametrize("deferred", [False, True], ids=["at_exec", "raised_once_up"])
def test_fast_dds_builtin_writers_thread_stays_ordinary_in_a_real_time_node(deferred):
    """fastdds_profile.xml keeps the builtin writers' thread (dds.asyn.*) ordinary; the launcher's
    class reaches every other thread, whether given at exec or raised once the node is up."""
    fifo = cfg.Scheduling(sched_policy="fifo", sched_priority=10)
    with DomainLease() as lease:
        child = subprocess.Popen([sys.executable, *_DDS_NODE], env=lease.env(), stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, text=True)
        try:
            applied = supervisor.apply_scheduling(child.pid, fifo, "probe", priority=not deferred)
            assert child.stdout.readline().strip() == "up"
            if deferred:
                applied = supervisor.apply_scheduling(child.pid, fifo, "probe", affinity=False)
            out, _ = child.communicate("\n", timeout=60)
        finally:
            child.kill()
    rows = [tuple(r) for r in json.loads(out.strip().splitlines()[-1])]
    builtin = [r for r in rows if r[0].startswith("dds.asyn.")]
    others = [r for r in rows if not r[0].startswith("dds.asyn.")]
    assert builtin and all(policy == os.SCHED_OTHER for _name, policy, _prio in builtin), rows
    if applied.policy == "SCHED_FIFO 10":
        assert len(others) >= 3 and all(policy == os.SCHED_FIFO and prio == 10 for _name, policy, prio in others), rows
    else:  # no CAP_SYS_NICE here: no thread real-time, and a line that says why
        assert "SCHED_FIFO priority 10 not permitted" in applied.notes[0], applied.notes
        assert all(policy == os.SCHED_OTHER for _name, policy, _prio in others), rows
