"""The recorder: every q2p topic into the run's bag, bytes as they came, plus a live view of the run.

Raw subscriptions hand over the serialized CDR bytes, which go to the bag unchanged (no
deserialization on the hot path). The recorder also keeps what the launcher's progress line and
end-of-run check need: the latest /clock, the latest platform odometry and recent target odometry.
It spins its own executor in a background thread, in its own rclpy context.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import numpy as np
import rclpy
from q2p_msgs_py.status import PlatformStatus, StatusError
from q2p_msgs_py.validation import MessageRejected
from q2p_runtime.node_utils import events_executor
from rclpy.serialization import deserialize_message

from q2p_msgs_py import cdr, contract, convert, frames

from .bag import BagWriter

# Deep queues: the recorder is not in the loop and must not drop what a fast lock-step run sends.
RECORDER_DEPTH = 2000
FLUSH_PERIOD_S = 1.0


def tracking_error_at(position_p_ned, t_p_ns: int, targets_newest_first) -> float | None:
    """|platform - target| [m] at t_p_ns, the target's position linearly interpolated between the
    two of its (state_ned, stamp_ns) samples (newest first, lazily) that bracket t_p_ns; None when
    none is at or after t_p_ns, or none at or before it."""
    later = None
    for x_t, t_t in targets_newest_first:
        if t_t <= t_p_ns:
            p_t = x_t[frames.POS]
            if t_t < t_p_ns:
                if later is None:
                    return None  # the target is not there yet
                x_l, t_l = later
                p_t = p_t + (x_l[frames.POS] - p_t) * ((t_p_ns - t_t) / (t_l - t_t))
            return float(((np.asarray(position_p_ned) - p_t) ** 2).sum() ** 0.5)
        later = (x_t, t_t)
    return None


class Recorder:
    def __init__(self, bag: BagWriter, topics=contract.ALL_TOPICS, node_name: str = "q2p_recorder",
                 domain_id: int | None = None):
        self.bag = bag
        self._context = rclpy.Context()
        # The run's domain for this context only: the process's environment stays as it is.
        rclpy.init(context=self._context, domain_id=domain_id)
        self.node = rclpy.create_node(node_name, context=self._context)
        self._lock = threading.Lock()
        self.clock_ns: int | None = None  # latest /clock value
        self.first_step_wall_s: float | None = None  # when /clock first moved past its start
        self._first_clock_ns: int | None = None
        self.last_message_wall_s: float | None = None
        self.first_seen_wall_s: dict[str, float] = {}  # topic -> when its first message came
        self.last_seen_wall_s: dict[str, float] = {}  # topic -> when its newest message came
        self.platform_crashed = False  # quad_sim's status said crashed (its ground)
        self.first_stamp_ns: dict[str, int] = {}  # topic -> stamp of its first message
        self._platform_raw: bytes | None = None
        # The newest target odometry only: at 120 Hz 16 messages span 133 ms, enough to bracket the
        # newest platform stamp; each is deserialized when the error is asked for (every 0.5 s).
        self._target_raw: deque = deque(maxlen=16)
        self._subscriptions = {}
        for topic in topics:
            qos = topic.qos.to_ros()
            qos.depth = RECORDER_DEPTH
            self._subscriptions[topic.name] = self.node.create_subscription(
                topic.msg_type, topic.name, self._callback(topic), qos, raw=True
            )
        self.node.create_timer(FLUSH_PERIOD_S, self._flush)  # the node's clock is the wall clock
        self._executor = events_executor(self._context)  # CPU the graph's nodes need beside it
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="q2p-recorder", daemon=True)
        self._thread.start()

    def _callback(self, topic):
        name = topic.name
        msg_type = topic.msg_type

        def on_message(data: bytes):
            now_ns = time.time_ns()
            with self._lock:
                self.bag.write(name, now_ns, data)
                self.last_message_wall_s = self.last_seen_wall_s[name] = time.monotonic()
                if name not in self.first_stamp_ns:  # one deserialization per topic
                    self.first_seen_wall_s[name] = self.last_message_wall_s
                    first = deserialize_message(data, msg_type)
                    stamp = first.clock if name == contract.CLOCK.name else first.header.stamp
                    self.first_stamp_ns[name] = convert.stamp_to_ns(stamp)
                if name == contract.CLOCK.name:
                    t_ns = cdr.header_stamp_ns(data)  # every tick: its time only, not an rclpy message
                    if t_ns is None:
                        return
                    if self._first_clock_ns is None:
                        self._first_clock_ns = t_ns
                    elif self.first_step_wall_s is None and t_ns > self._first_clock_ns:
                        self.first_step_wall_s = time.monotonic()
                    self.clock_ns = t_ns if self.clock_ns is None else max(self.clock_ns, t_ns)
                elif name == contract.PLATFORM_ODOM.name:
                    self._platform_raw = data
                elif name == contract.TARGET_ODOM.name:
                    self._target_raw.append(data)
                elif name == contract.PLATFORM_STATUS.name and not self.platform_crashed:
                    # A few per second: the crash verdict ends the run (launch.monitor).
                    try:
                        status = PlatformStatus.from_values(convert.status_values(deserialize_message(data, msg_type)))
                    except StatusError:
                        return  # recording goes on; the report names the key the status lacks
                    self.platform_crashed = status.crashed

        return on_message

    def _spin(self):
        while not self._stop.is_set() and self._context.ok():
            self._executor.spin_once(timeout_sec=0.05)

    def _flush(self):
        with self._lock:
            self.bag.flush()

    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self.bag.counts)

    def tracking_error_m(self) -> tuple[int, float] | None:
        """(stamp_ns, |platform - target|) at the newest platform stamp, the target's position
        interpolated between the two odometry messages that bracket it; None until they exist."""
        with self._lock:
            platform_raw = self._platform_raw
            targets = list(self._target_raw)
        if platform_raw is None or not targets:
            return None
        odom_type = contract.PLATFORM_ODOM.msg_type
        try:
            x_p, t_p = convert.state_ned_from_odometry(deserialize_message(platform_raw, odom_type))
            newest_first = (
                convert.state_ned_from_odometry(deserialize_message(raw, odom_type)) for raw in reversed(targets)
            )
            error_m = tracking_error_at(x_p[frames.POS], t_p, newest_first)
        except MessageRejected:
            return None
        return None if error_m is None else (t_p, error_m)

    def unmatched_publishers(self, node_names) -> dict[str, list[str]]:
        """{node: [recorded topics it publishes that the recorder is not matched with yet]}, and
        {node: ["(not discovered)"]} for a node the graph does not show yet."""
        out: dict[str, list[str]] = {}
        for name in node_names:
            try:
                pubs = self.node.get_publisher_names_and_types_by_node(name, "/")
            except Exception:  # rclpy raises NodeNameNonExistentError until it is discovered
                out[name] = ["(not discovered)"]
                continue
            topics = [t for t, _ in pubs if t in self._subscriptions]
            if not topics:
                out[name] = ["(no publishers yet)"]
                continue
            missing = [
                t
                for t in topics
                if self._subscriptions[t].get_publisher_count() < len(self.node.get_publishers_info_by_topic(t))
            ]
            if missing:
                out[name] = missing
        return out

    def close(self) -> None:
        """Stops spinning, writes the bag's summary and metadata."""
        self._stop.set()
        self._thread.join(5.0)
        with self._lock:
            self.bag.close()
        # The executor lets go of the node before the node and the context go (the events
        # executor's C++ side still holds its entities otherwise).
        self._executor.remove_node(self.node)
        self._executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self._context)
        # Its participant goes now, not when the context is collected: two participants of one
        # process tearing down discovery together is where Fast DDS can deadlock (ros_env).
        self._context.destroy()
