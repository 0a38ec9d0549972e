"""Small rclpy helpers every q2p node uses: parameters with descriptors, steady timers, entry points.

Nodes stay thin: they declare their parameters with `declare_parameters`, check them at start-up
(a bad value raises ParameterError naming the parameter), and run under `run_node`.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

# Param and ParameterError live in the ROS-free params module; re-exported for the nodes.
from .params import Param, ParameterError, check_value  # noqa: F401


def declare_parameters(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """Declares each parameter with a descriptor and returns {name: value}, checked against its
    range and choices by params.check_value (ROS checks ranges on set; we check the start-up
    values too)."""
    values = {}
    for p in params:
        descriptor = ParameterDescriptor(description=p.description)
        if p.choices:
            descriptor.additional_constraints = "one of: " + ", ".join(p.choices)
        if p.min is not None and p.max is not None and not isinstance(p.default, bool):
            if isinstance(p.default, int):
                descriptor.integer_range = [IntegerRange(from_value=int(p.min), to_value=int(p.max), step=0)]
            elif isinstance(p.default, float):
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(p.min), to_value=float(p.max), step=0.0)
                ]
        try:
            value = node.declare_parameter(p.name, p.default, descriptor).value
        except Exception as exc:  # rclpy raises several types for bad overrides
            raise ParameterError(f"parameter {p.name!r}: {exc}") from exc
        values[p.name] = check_value(p, value)
    return values


def steady_clock() -> Clock:
    """A wall clock unaffected by sim time, for bounded waits and watchdogs in lock-step mode."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def uses_sim_time(node: Node) -> bool:
    return bool(node.get_parameter("use_sim_time").value)


MAX_WATCHDOG_PERIOD_S = 0.05
MIN_WATCHDOG_PERIOD_S = 0.001


def watchdog_period_s(timeout_s: float) -> float:
    """Steady-timer period that checks a bounded wait of timeout_s: a tenth of it, 1..50 ms. A
    deadline is noticed at most that late; a 2 ms poll instead woke each node 500 times a second
    at ~0.4 ms of executor CPU per wake-up, on a machine shared by five processes."""
    return min(MAX_WATCHDOG_PERIOD_S, max(MIN_WATCHDOG_PERIOD_S, 0.1 * float(timeout_s)))


def _spin_events(node: Node, spin_timeout_s: float = 0.1) -> None:
    """rclpy's C++ events executor: dispatch without rebuilding a wait set in Python per wake-up
    (the lock-step chain is one callback per hop). Falls back to rclpy.spin where it is missing."""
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
            executor.spin_once(timeout_sec=spin_timeout_s)
    finally:
        executor.shutdown()


def run_node(
    factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    use_events: bool | Callable[[Node], bool] = False,
) -> int:
    """Entry point body: init, build the node, spin until SIGINT/SIGTERM, shut down cleanly.

    A ParameterError exits with code 2 and a one-line message naming the parameter. With
    use_events (or use_events(node) true) the node spins on the events executor."""
    rclpy.init(args=args if args is not None else sys.argv)
    # SIGTERM (the launcher's stop) is handled like SIGINT: leave spin, destroy, exit 0.
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = None
    try:
        node = factory()
        if use_events(node) if callable(use_events) else use_events:
            _spin_events(node)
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
