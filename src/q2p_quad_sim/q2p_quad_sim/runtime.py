"""How the node runs: rclpy's C++ events executor, and the period of a bounded-wait watchdog.

Why: in lock-step every hop of a tick is one callback in one process, on a small machine shared by
five processes. rclpy's Python SingleThreadedExecutor rebuilds its wait set in Python on every
wake-up (~0.3-0.5 ms of CPU each), and a 2 ms steady watchdog woke each node 500 times a second
whether or not anything was late. The events executor dispatches in C++, and the watchdog only
needs the resolution of the timeout it checks.

`run_node` is q2p_msgs_py.node_utils.run_node with the events executor (same exit codes, SIGTERM
handled like SIGINT); it falls back to rclpy.spin where the events executor is missing.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Sequence

import rclpy
from q2p_msgs_py.node_utils import ParameterError
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

MAX_WATCHDOG_PERIOD_S = 0.05
MIN_WATCHDOG_PERIOD_S = 0.001
_SPIN_TIMEOUT_S = 0.1


def watchdog_period_s(timeout_s: float) -> float:
    """Steady-timer period that checks a bounded wait of timeout_s: a tenth of it, 1..50 ms (a
    deadline is noticed at most that late; the wait itself is exact in wall time)."""
    return min(MAX_WATCHDOG_PERIOD_S, max(MIN_WATCHDOG_PERIOD_S, 0.1 * float(timeout_s)))


def _spin(node: Node) -> None:
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        rclpy.spin(node)
        return
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    # spin_once in a loop, not spin(): this rclpy's EventsExecutor.spin() busy-loops without firing
    # timers (measured); spin_once serves timers and messages and wakes on shutdown.
    try:
        while node.context.ok():
            executor.spin_once(timeout_sec=_SPIN_TIMEOUT_S)
    finally:
        executor.shutdown()


def run_node(
    factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    use_events: Callable[[Node], bool] = lambda node: True,
) -> int:
    """Entry point body: init, build the node, spin until SIGINT/SIGTERM, shut down cleanly.
    A ParameterError exits with code 2 and a one-line message naming the parameter. The events
    executor spins the node when use_events(node) is true, rclpy.spin otherwise."""
    rclpy.init(args=args if args is not None else sys.argv)
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = None
    try:
        node = factory()
        if use_events(node):
            _spin(node)
        else:
            rclpy.spin(node)
    except ParameterError as exc:
        print(f"[error] {exc}", file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
