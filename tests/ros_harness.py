"""Test harness for topic-level tests: real nodes as separate processes, a probe node in the test.

- `NodeProcess`: starts one q2p executable as its own process (resolved through the venv's console
  script, the same entry point `ros2 run` calls) with parameters, in the test's ROS domain, and
  collects its output so a failing test shows the node's last lines.
- `Probe`: an rclpy node inside the test process that subscribes/publishes with the contract's QoS
  and spins in a background thread.
"""

from __future__ import annotations

import os
import signal
import subprocess
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

import yaml
from q2p_bringup.supervisor import executable_path  # the launcher's lookup, so tests start what it starts

REPO = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO / "config"


LISTEN_DEPTH = 1000

class NodeProcess:
    def __init__(
        self,
        executable: str,
        env: dict,
        params: dict | None = None,
        node_name: str | None = None,
        params_file: str | Path | None = None,
        extra_args: list[str] | None = None,
    ):
        cmd = [executable_path(executable)]
        ros_args = []
        if params_file is not None:
            ros_args += ["--params-file", str(params_file)]
        if params:
            # A params file keeps types exact (lists, floats that look like ints). Under `/**`,
            # after params_file: it wins over a file with no `/**` section (field.yaml,
            # rehearsal.yaml), not over node sections that follow a `/**` one (sim.yaml): rcl
            # orders sections by first appearance (q2p_runtime.param_files.effective_params).
            handle = tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False)
            yaml.safe_dump({"/**": {"ros__parameters": params}}, handle)
            handle.close()
            self._tmp_params = handle.name
            ros_args += ["--params-file", handle.name]
        else:
            self._tmp_params = None
        if node_name:
            ros_args += ["-r", f"__node:={node_name}"]
        cmd += list(extra_args or [])
        if ros_args:
            cmd += ["--ros-args", *ros_args]
        self.cmd = cmd
        self._log = tempfile.TemporaryFile("w+")
        self.proc = subprocess.Popen(
            cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True
        )

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        self._log.flush()
        self._log.seek(0)
        return self._log.read()

    def stop(self, timeout_s: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        if self._tmp_params:
            Path(self._tmp_params).unlink(missing_ok=True)
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def _wait_until(condition, timeout_s: float, failure: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{failure} within {timeout_s} s")
        time.sleep(0.01)


class Probe:
    """A test-side node: `listen(topic)` records messages with receive times; `publisher(topic)`.
    It joins the domain of `env` (the `ros_env` the test's processes got) in a context of its own;
    the discovery range is the process's (conftest sets LOCALHOST once)."""

    def __init__(self, name: str = "q2p_test_probe", *, env: dict):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
            raise RuntimeError("the test process must keep DDS on this host (conftest sets it)")
        self._rclpy = rclpy
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=int(env["ROS_DOMAIN_ID"]))
        self.node = rclpy.create_node(name, context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self.messages: dict[str, list] = defaultdict(list)
        self._subscriptions: dict[str, object] = {}
        self.receive_times: dict[str, list[float]] = defaultdict(list)
        self._lock = threading.Lock()
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop and self._context.ok():
            self._executor.spin_once(timeout_sec=0.05)

    def listen(self, topic, depth: int = LISTEN_DEPTH) -> None:
        """Records every message of topic, through a queue deeper than the contract's: a node that
        was starved catches up with a burst (a real-time target owes every step), and KEEP_LAST
        would drop the oldest of a burst it cannot hold: the test would see a gap the node never
        left (the recorder listens as deep, for the same reason)."""
        def callback(msg, name=topic.name):
            with self._lock:
                self.messages[name].append(msg)
                self.receive_times[name].append(time.monotonic())

        qos = topic.qos.to_ros()
        qos.depth = max(int(depth), qos.depth)
        self._subscriptions[topic.name] = self.node.create_subscription(topic.msg_type, topic.name, callback, qos)

    def publisher(self, topic, *, matched: int = 0, timeout_s: float = 30.0):
        """A publisher on topic; with `matched`, returned once that many subscriptions matched it
        (a message published before discovery matched is lost, however short the test's sleep)."""
        pub = self.node.create_publisher(topic.msg_type, topic.name, topic.qos.to_ros())
        _wait_until(lambda: pub.get_subscription_count() >= matched, timeout_s,
                    f"{topic.name}: {matched} subscription(s) never matched the probe's publisher")
        return pub

    def wait_listened(self, topic, publishers: int = 1, timeout_s: float = 30.0) -> None:
        """Returns once `publishers` publishers matched the probe's subscription to topic (listen()
        first): from then on nothing they publish is lost to discovery."""
        sub = self._subscriptions[topic.name]
        _wait_until(lambda: sub.get_publisher_count() >= publishers, timeout_s,
                    f"{topic.name}: {publishers} publisher(s) never matched the probe's subscription")

    def received(self, topic) -> list:
        with self._lock:
            return list(self.messages[topic.name])

    def wait_for(self, topic, count: int = 1, timeout_s: float = 20.0, predicate=None) -> list:
        """Waits until `count` messages (matching `predicate`, if given) arrived; returns them."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msgs = [m for m in self.received(topic) if predicate is None or predicate(m)]
            if len(msgs) >= count:
                return msgs
            time.sleep(0.02)
        msgs = [m for m in self.received(topic) if predicate is None or predicate(m)]
        raise TimeoutError(f"{len(msgs)} of {count} messages on {topic.name} within {timeout_s} s")

    def close(self):
        self._stop = True
        self._thread.join(2.0)
        self.node.destroy_node()
        self._rclpy.shutdown(context=self._context)
        self._context.destroy()  # the participant now, not at garbage collection

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
