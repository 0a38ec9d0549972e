"""Every node executable of the workspace stops cleanly on SIGINT and on SIGTERM (what Ctrl-C, kill,
systemd and docker send): exit code 0, no traceback, and its last status out (run_node's final
status, message "stopped: SIG...", on each status topic the node publishes).

The executables are the console scripts of the workspace's q2p packages (their setup.py entry
points, the ones `ros2 run` and the launcher start), so a new one is covered without editing this
file. Each signal gets its own ROS domain and one run of every executable, all started at once;
a run is up when its node is in the graph and, where it publishes a status topic, a first status
of its own arrived."""

from __future__ import annotations

import signal
import socket
import subprocess
import threading
import time
from collections import defaultdict
from importlib.metadata import distributions
from pathlib import Path

import pytest
from q2p_runtime.ros_env import DomainLease
from ros_harness import NodeProcess

from q2p_msgs_py import contract, convert

pytestmark = pytest.mark.ros

# Executables that are no node: what they do on a signal is tested where they are.
NOT_NODES = {
    "q2p-launch": "the launcher (supervisor): its SIGTERM stop is in test_launch_e2e.py",
    "q2p-envelope": "a ROS-free sweep on the in-process loop, not a node (tests/test_envelope.py)",
    "q2p-flightlog": "a ROS-free flight-log tool, not a node (tests/test_flightlog_cli.py)",
}
UP_TIMEOUT_S = 60.0  # wall time for every run of one signal to come up, all started at once
EXIT_TIMEOUT_S = 10.0
STOPPED = "stopped: "


def workspace_executables() -> list[str]:
    names = set()
    for dist in distributions():
        if dist.metadata["Name"].replace("-", "_").startswith("q2p_"):
            names.update(ep.name for ep in dist.entry_points if ep.group == "console_scripts")
    return sorted(names - set(NOT_NODES))


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _params(port: int, policy_path: Path) -> dict[str, dict]:
    """What some executables need to come up here: the PX4-like vehicle and the bridge on one
    loopback link; the MPC interpreted (its compile is not what this test is about); the policy
    node a (tiny) exported policy."""
    return {
        "px4_like_vehicle": {"connection": f"udpout:127.0.0.1:{port}"},
        "mavlink_bridge_node": {"connection": f"udpin:127.0.0.1:{port}"},
        "mpc_node": {"codegen": False},
        "policy_node": {"policy_path": str(policy_path)},
    }


class GraphProbe:
    """A node in one domain that sees which nodes are up and records every status topic."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("q2p_signal_probe", context=self.context)
        self.status: dict[str, list] = defaultdict(list)  # topic -> DiagnosticArray messages
        self._lock = threading.Lock()
        for topic in contract.ALL_TOPICS:
            if topic.name.endswith("/status"):
                self.node.create_subscription(
                    topic.msg_type, topic.name, lambda m, n=topic.name: self._on_status(n, m), topic.qos.to_ros()
                )
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop and self.context.ok():
            self._executor.spin_once(timeout_sec=0.05)

    def _on_status(self, topic, msg):
        with self._lock:
            self.status[topic].append(msg)

    def heard_from(self, topic, node_name: str) -> bool:
        """A status on topic published by node_name (its hardware_id): on a shared topic (the
        player's and the policy node's) another node's status says nothing of this one, which may
        still be building itself (a signal then ends its start-up, with no final status)."""
        with self._lock:
            return any(m.status and m.status[0].hardware_id == "/" + node_name for m in self.status[topic])

    def statuses(self, topic) -> list[dict]:
        with self._lock:
            return [convert.status_values(m) for m in self.status[topic]]

    def status_topics_of(self, node_name: str) -> list[str] | None:
        """The status topics node_name publishes, or None while it is not in the graph."""
        if node_name not in self.node.get_node_names():
            return None
        pubs = self.node.get_publisher_names_and_types_by_node(node_name, "/")
        return sorted(name for name, _types in pubs if name.endswith("/status"))

    def close(self):
        self._stop = True
        self._thread.join(2.0)
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)
        self.context.destroy()


class Run:
    def __init__(self, executable: str, sig: int, env: dict, params: dict):
        self.executable, self.sig = executable, sig
        self.node_name = "sig_" + executable.replace("-", "_")
        self.proc = NodeProcess(executable, env, params=params or None, node_name=self.node_name)
        self.status_topics: list[str] | None = None


def _up(run: Run, probe: GraphProbe) -> bool:
    """In the graph, and a status heard on each status topic it publishes (so far: a node's
    publishers join the graph one by one, hence asked again before the signal)."""
    run.status_topics = probe.status_topics_of(run.node_name)
    return run.status_topics is not None and all(probe.heard_from(t, run.node_name) for t in run.status_topics)


def _wait_until(predicate, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.02)


def test_every_executable_is_found():
    found = workspace_executables()
    # The graph's nodes are all there (a lookup that finds nothing would make the test below vacuous).
    for name in ("target_model_node", "scenario_player", "mpc_node", "quad_sim_node", "mavlink_bridge_node",
                 "px4_like_vehicle", "policy_node"):
        assert name in found, found


def test_sigint_and_sigterm_stop_every_node_cleanly(tmp_path):
    from policy_fixtures import write_tiny_policy

    policy_path = write_tiny_policy(tmp_path / "policy.onnx")
    executables = workspace_executables()
    leases, probes, runs = [], [], []
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            lease = DomainLease()
            leases.append(lease)
            probe = GraphProbe(lease.domain_id)
            probes.append(probe)
            params = _params(_free_udp_port(), policy_path)
            for exe in executables:
                runs.append((Run(exe, sig, lease.env(), params.get(exe, {})), probe))
        deadline = time.monotonic() + UP_TIMEOUT_S
        pending = list(runs)
        while pending and time.monotonic() < deadline:
            for run, probe in list(pending):
                assert run.proc.alive(), f"{run.executable} died at start:\n{run.proc.output()[-3000:]}"
                if _up(run, probe):
                    pending.remove((run, probe))
            time.sleep(0.1)
        assert not pending, "not up: " + ", ".join(
            f"{r.executable} ({signal.Signals(r.sig).name}):\n{r.proc.output()[-1500:]}" for r, _ in pending
        )

        _wait_until(lambda: all(_up(run, probe) for run, probe in runs))  # every publisher known by now
        assert all(_up(run, probe) for run, probe in runs)
        assert any(run.status_topics for run, _ in runs)  # the final status is checked somewhere
        t_signal = time.monotonic()
        for run, _probe in runs:
            run.proc.proc.send_signal(run.sig)
        for run, probe in runs:
            name = signal.Signals(run.sig).name
            try:
                code = run.proc.proc.wait(EXIT_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                # Hung (once in CI, quad_sim after "stopping: SIGTERM"): SIGABRT makes run_node's
                # faulthandler write every thread's stack into the output said below.
                run.proc.proc.send_signal(signal.SIGABRT)
                try:
                    run.proc.proc.wait(5.0)
                except subprocess.TimeoutExpired:
                    pass
                code = None
            print(f"{run.executable} {name}: exit {code}, gone {time.monotonic() - t_signal:.2f} s after the signals")
            out = run.proc.output()
            assert code == 0, f"{run.executable} on {name}: exit {code}\n{out[-3000:]}"
            assert "Traceback" not in out, f"{run.executable} on {name}:\n{out[-3000:]}"
            for topic in run.status_topics:
                # Acknowledged by the probe's reader before the node went away (run_node): here once
                # the probe's executor has taken it.
                def finals(topic=topic, probe=probe):
                    return [v["message"] for v in probe.statuses(topic) if str(v.get("message", "")).startswith(STOPPED)]

                # One final status per node publishing the topic in this domain (the scenario
                # player and the policy node, which takes its slot, share /q2p/scenario/status).
                n_publishers = sum(topic in (r.status_topics or []) for r, p in runs if p is probe)
                _wait_until(lambda n=n_publishers: len(finals()) >= n)
                assert finals() == [STOPPED + name] * n_publishers, f"{run.executable} {topic}: {probe.statuses(topic)[-3:]}"
    finally:
        for run, _probe in runs:
            run.proc.stop()
        for probe in probes:
            probe.close()
        for lease in leases:
            lease.release()


def test_a_node_that_asks_to_exit_ends_with_its_code_and_final_status(ros_env):
    """request_exit: quad_sim with no target to engage from gives up after startup_timeout_s with
    exit code 3, its last status at level error naming why, and no traceback."""
    from q2p_quad_sim.node import EXIT_STARTUP_TIMEOUT

    probe = GraphProbe(int(ros_env["ROS_DOMAIN_ID"]))
    try:
        # The probe hears the node's periodic status before it gives up, so the final status
        # (acknowledged by run_node, not timed) reaches it.
        timeout_s = 8.0
        run = NodeProcess("quad_sim_node", ros_env, params={"engage_from_target": True, "startup_timeout_s": timeout_s})
        try:
            deadline = time.monotonic() + 2 * timeout_s
            while not probe.statuses(contract.PLATFORM_STATUS.name) and run.alive() and time.monotonic() < deadline:
                time.sleep(0.05)
            assert probe.statuses(contract.PLATFORM_STATUS.name), "no status before the exit:\n" + run.output()[-2000:]
            code = run.proc.wait(2 * timeout_s)
        finally:
            run.stop()
        out = run.output()
        assert code == EXIT_STARTUP_TIMEOUT and "Traceback" not in out, out[-3000:]
        _wait_until(lambda: probe.statuses(contract.PLATFORM_STATUS.name)[-1]["level"] == convert.LEVEL_ERROR)
        last = probe.statuses(contract.PLATFORM_STATUS.name)[-1]
        assert last["level"] == convert.LEVEL_ERROR and "no target odometry" in last["message"], last
    finally:
        probe.close()
