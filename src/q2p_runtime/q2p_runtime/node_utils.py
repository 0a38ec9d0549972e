"""Small rclpy helpers every q2p node uses: parameters with descriptors, steady timers, entry points.

Nodes stay thin: they declare their parameters with `declare_parameters`, check them at start-up
(a bad value raises ParameterError naming the parameter), and subclass `Q2pNode` to run under
`run_node`, which owns the process's life (signals, exit requests, the final status, shutdown); a
node with episodes subclasses `Q2pLifecycleNode` (configure, activate an episode, deactivate).
"""

from __future__ import annotations

import ctypes
import faulthandler
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

import rclpy

# Param and ParameterError live in the ROS-free params module; re-exported for the nodes.
from q2p_msgs_py.params import Param, ParameterError, check_value  # noqa: F401
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNodeMixin, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rclpy.signals import SignalHandlerOptions

from q2p_msgs_py import convert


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


def _as_declared(value: Any) -> Any:
    """A parameter's value as declare_parameters gives it: a ROS array (array.array) as a list."""
    if isinstance(value, Sequence) and not isinstance(value, str):
        return list(value)
    return value


def current_parameters(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """{name: value} of the declared parameters as they are now (after any parameter sets), each
    checked by params.check_value as at start-up: what a lifecycle transition builds from."""
    return {p.name: check_value(p, _as_declared(node.get_parameter(p.name).value)) for p in params}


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


def call_service(node: Node, srv_type, service: str, request, timeout_s: float, resend_s: float = 2.0, client=None):
    """The response to `request` on `service`, or None if none came within `timeout_s` (wall).
    `node` must be spun by another thread. The request is sent again every `resend_s` without an
    answer: Fast DDS drops a response when the server has not matched the client's response reader
    100 ms after the request (ros2/rmw_fastrtps#390), which happens on a loaded machine. `client`:
    one of node's clients of that service, kept (a caller that calls again saves its discovery)."""
    own = client is None
    client = node.create_client(srv_type, service) if own else client
    try:
        deadline = time.monotonic() + timeout_s
        if not client.wait_for_service(timeout_sec=timeout_s):
            return None
        while time.monotonic() < deadline:
            future = client.call_async(request)
            answered = threading.Event()  # set by the spinning thread: no polling latency
            future.add_done_callback(lambda _future, event=answered: event.set())
            answered.wait(max(0.0, min(deadline, time.monotonic() + resend_s) - time.monotonic()))
            if future.done():
                return future.result()
            client.remove_pending_request(future)
        return None
    finally:
        if own:
            node.destroy_client(client)


class Q2pNode(Node):
    """The skeleton every q2p node follows under run_node. A node asks to end the process with
    `request_exit(code, reason)` (from any callback: run_node ends the spin once it returns), sends
    its last status in `publish_final_status` (a node with a status topic overrides it), and spins
    on rclpy's events executor when `use_events_executor` is true (class or instance attribute)."""

    use_events_executor = False

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self.exit_code: int | None = None  # None while the node runs
        self.exit_reason = ""
        self._status_source = self.get_fully_qualified_name()

    def status_bytes(self, name: str, values: dict, stamp_ns: int, level: int = convert.LEVEL_OK,
                     message: str = "") -> bytes:
        """convert.status_bytes of this node: its status's hardware_id is the node's fully
        qualified name (contract.STATUS_QOS: a status topic may have more than one publisher)."""
        return convert.status_bytes(name, values, stamp_ns, level, message, self._status_source)

    def request_exit(self, code: int, reason: str) -> None:
        """End the process with exit code `code` (the first request wins)."""
        if self.exit_code is None:
            self.exit_code = int(code)
            self.exit_reason = reason

    def publish_final_status(self, reason: str) -> None:
        """The last status before the node is destroyed; reason: why it stops ("SIGTERM", ...)."""


AUTOSTART = Param(
    "autostart", True, "configure and activate at start-up, so the node flies its first episode at once "
    "(`ros2 run`, the launcher); false: it waits, unconfigured, for its lifecycle's configure and activate",
)


class Q2pLifecycleNode(LifecycleNodeMixin, Q2pNode):
    """A q2p node with episodes, managed by the ROS lifecycle (lifecycle_msgs' change_state):

    - configure: the declared parameters as they are now, checked into the node's config;
    - activate: configure's reading again (a value set since counts), then an episode from that
      config, the node's state as a fresh process's;
    - deactivate: the episode ends, inputs are ignored until the next activation (lock-step only:
      a flying real-time graph is never stopped by a transition, it is refused);
    - shutdown: the process ends (run_node's clean stop).

    Topics, rates and the mode are the process's, set at start-up. With `autostart` (AUTOSTART) the
    node configures and activates itself in `start_up`, a failure raising ParameterError (exit
    code 2, naming why); later transitions that fail leave the node where it was, the reason
    logged and kept in `transition_error`. Subclasses implement `configure`, `start_episode` and
    `end_episode`, raising ParameterError, ValueError or RuntimeError for a value they cannot use."""

    def __init__(self, node_name: str, **kwargs):
        Q2pNode.__init__(self, node_name, **kwargs)
        LifecycleNodeMixin.__init__(self, enable_communication_interface=True)
        self.active = False  # an episode runs: the node steps on its inputs
        self.episodes_started = 0
        self.transition_error = ""

    # --- what a node implements -----------------------------------------------------------------
    def configure(self) -> None:
        """The config from the current parameters (current_parameters)."""

    def start_episode(self) -> None:
        """A new episode from the config: the node's state as a fresh process's."""

    def end_episode(self) -> None:
        """The episode ends: release what only it needs (subscriptions of its engagement, ...)."""

    def episode_ends_by_transition(self) -> bool:
        """Whether deactivate may end an episode (lock-step; a real-time node says no)."""
        return True

    # --- the lifecycle's callbacks ----------------------------------------------------------------
    def start_up(self) -> None:
        """The end of a subclass's __init__: configure and activate when `autostart` is true."""
        if not self.get_parameter(AUTOSTART.name).value:
            self.get_logger().info("waiting for the lifecycle's configure and activate (autostart false)")
            return
        for transition in (self.trigger_configure, self.trigger_activate):
            if transition() != TransitionCallbackReturn.SUCCESS:
                raise ParameterError(self.transition_error or f"{transition.__name__} failed")

    def _transition(self, what: str, action: Callable[[], None]) -> TransitionCallbackReturn:
        try:
            action()
        except (ParameterError, ValueError, RuntimeError) as exc:
            self.transition_error = f"{what}: {exc}"
            self.get_logger().error(self.transition_error)
            return TransitionCallbackReturn.FAILURE
        self.transition_error = ""
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state) -> TransitionCallbackReturn:
        return self._transition("configure", self.configure)

    def on_activate(self, state) -> TransitionCallbackReturn:
        def activate():
            self.configure()
            self.start_episode()
            self.active = True
            self.episodes_started += 1
            self.get_logger().info(f"episode {self.episodes_started} started")

        return self._transition(f"episode {self.episodes_started + 1}", activate)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        def deactivate():
            if not self.episode_ends_by_transition():
                raise RuntimeError("a real-time node flies one episode, from start-up to its stop; deactivate refused")
            self.active = False
            self.end_episode()

        return self._transition(f"end of episode {self.episodes_started}", deactivate)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        return TransitionCallbackReturn.SUCCESS  # the next configure reads the parameters again

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self.active = False
        self.request_exit(0, "lifecycle shutdown")
        return TransitionCallbackReturn.SUCCESS


SPIN_TIMEOUT_S = 0.1  # the longest a signal or an exit request waits for the spin loop to notice it
FINAL_ACK_TIMEOUT_S = 0.3  # bounded wait for the final status to be acknowledged


class _StartupInterrupted(BaseException):
    """A signal while the node is being built (not an Exception: no `except Exception` takes it)."""


class _StopSignals:
    """SIGINT and SIGTERM (Ctrl-C, kill, systemd, docker, the launcher) only note the signal once
    the node spins: the spin loop ends after the current callback, so no callback is cut short and
    no publisher is used after shutdown (rclpy's own handlers shut the context down from another
    thread, mid-callback). While the node is being built (an MPC compile can take a minute) a
    signal ends the start-up at once."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = None
        self.starting = True
        self._previous = {sig: signal.signal(sig, self._on_signal) for sig in self.SIGNALS}

    def _on_signal(self, signum, _frame) -> None:
        if self.signum is None:
            self.signum = signum
            if self.starting:
                raise _StartupInterrupted(signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum is not None else ""

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def events_executor(context):
    """rclpy's C++ events executor: dispatch without rebuilding a wait set in Python per wake-up,
    about 4x less CPU per message than the Python SingleThreadedExecutor (the lock-step chain is
    one callback per hop, and the recorder and the gym env take every stream). The Python one
    where it is missing. Spin it with spin_once in a loop (_spin_until_stop says why)."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def _executor(node: Node):
    """events_executor when the node asks for it, else rclpy's single-threaded executor."""
    if getattr(node, "use_events_executor", False):
        return events_executor(node.context)
    return SingleThreadedExecutor(context=node.context)


def _spin_until_stop(node: Node, stop: _StopSignals) -> None:
    executor = _executor(node)
    executor.add_node(node)
    # spin_once in a loop, not spin(): this rclpy's EventsExecutor.spin() busy-loops without firing
    # timers (measured); spin_once serves timers and messages, and the loop sees signals and exit
    # requests at least every SPIN_TIMEOUT_S.
    try:
        while node.context.ok() and stop.signum is None and getattr(node, "exit_code", None) is None:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    finally:
        executor.shutdown()


def _finish(node: Node, reason: str) -> None:
    """The last status out, acknowledged (bounded) before the node's endpoints go away: published
    alone, it was lost when the process ended right after (measured). Only latched (transient-local)
    publishers are waited for: their last message is the node's state; a stream's reader may lag
    (the recorder's odometry reader took more than 0.1 s) and the launcher gives a node 0.5 s to
    stop after a failed run."""
    if not node.context.ok():
        return
    node.get_logger().info(f"stopping: {reason}")
    if isinstance(node, Q2pNode):
        node.publish_final_status(reason)
    deadline = time.monotonic() + FINAL_ACK_TIMEOUT_S
    for publisher in list(node.publishers):
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            break
        if publisher.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL:
            publisher.wait_for_all_acked(Duration(seconds=remaining))


def end_process(code: int) -> NoReturn:
    """Ends the process at once with `code`, stdio flushed (Python's and C's: a solver's printf); for
    when everything of ours is closed (rclpy shut down, files written). Python's finalisation and the
    C++ libraries' static teardown (Fast DDS, CasADi, JSBSim) took another 0.2-0.4 s per process
    (measured): a failed run must end within 2 s, and the launcher gives its nodes 0.5 s to stop
    before it kills them. No atexit handler runs: nothing of q2p's registers one."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # closed or gone: nothing left to say
            pass
    ctypes.CDLL(None).fflush(None)
    os._exit(code)


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> NoReturn:
    """The whole life of a node process (every node's main() is `return run_node(Factory, args)`):
    init, build the node, spin until SIGINT/SIGTERM or the node's request_exit, publish the node's
    final status, destroy it, shut down, end the process (end_process). Its exit code: 0 on a
    signal, the requested code, or 2 with a one-line message naming the parameter on a
    ParameterError. An unexpected exception propagates (its traceback, exit code 1)."""
    # A node that does not stop gets SIGABRT from the launcher before SIGKILL: every thread's Python
    # stack then goes to its log (a hung node is otherwise a log that just ends).
    faulthandler.enable(all_threads=True)
    stop = _StopSignals()  # before init: a signal during start-up is a clean stop too
    node = None
    code = 0
    try:
        rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = factory()
        except Exception:
            if stop.signum is None:
                raise
            # The start-up interruption, turned into a library's own error on its way out: a signal
            # during an extension module's init comes back as pybind11's "ImportError:
            # initialization failed" (onnxruntime's import: tests/test_node_signals.py caught it).
            raise _StartupInterrupted(stop.signum) from None
        stop.starting = False
        try:
            _spin_until_stop(node, stop)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        requested = getattr(node, "exit_code", None)
        if stop.signum is not None:
            reason = stop.name
        elif requested is not None:
            code, reason = requested, getattr(node, "exit_reason", "") or f"exit code {requested}"
        else:
            reason = "context shut down"
        _finish(node, reason)
    except ParameterError as exc:
        print(f"[error] {exc}", file=sys.stderr, flush=True)
        code = 2
    except _StartupInterrupted:
        print(f"[info] stopped by {stop.name} while starting", file=sys.stderr, flush=True)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    end_process(code)
