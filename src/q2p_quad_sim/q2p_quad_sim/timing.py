"""When quad_sim steps: the lock-step tick protocol (docs/lockstep.md) and the real-time late-command
count, as plain state machines with the wall time passed in. No ROS import.

Lock-step, as the clock owner: tick k is t_k = k * tick_ns. The node publishes /clock t_k and odom
t_k, then waits for the motor command stamped t_k; when it arrives (or the bounded wait runs out: a
deadline miss, and the sim follows the plan it holds) it integrates to t_{k+1}. Before the first
command it re-publishes t_0 every `republish_period_s` of wall time, bounded by startup_timeout_s.
With `stop_at_ns`, the tick at or after it is the last: once its command is in (or its wait ran
out) nothing steps any more, so a run of a given duration ends there with every node idle.
The bounded waits are q2p_runtime.lockstep's, as every follower's.
"""

from __future__ import annotations

from q2p_runtime.lockstep import BoundedWait

STARTUP = "startup"  # publishing t_0, waiting for the first command
RUNNING = "running"
FAILED = "failed"  # startup timed out
STOPPED = "stopped"  # at its last tick (stop_at_ns): no more steps

REPUBLISH = "republish"
STEP = "step"
STARTUP_TIMEOUT = "startup_timeout"

REPUBLISH_PERIOD_S = 0.5  # wall time between re-sends of t_0 until the first command


class LockstepLoop:
    def __init__(
        self,
        tick_ns: int,
        timeout_s: float,
        startup_timeout_s: float,
        republish_period_s: float = REPUBLISH_PERIOD_S,
        stop_at_ns: int | None = None,
    ):
        if tick_ns <= 0:
            raise ValueError("tick_ns must be > 0")
        if stop_at_ns is not None and stop_at_ns < 0:
            raise ValueError("stop_at_ns must be >= 0 (or None: run on)")
        self.stop_at_ns = None if stop_at_ns is None else int(stop_at_ns)
        self.tick_ns = int(tick_ns)
        self.timeout_s = float(timeout_s)
        self.startup_timeout_s = float(startup_timeout_s)
        self.republish_period_s = float(republish_period_s)
        self.tick_index = 0
        self.phase = STARTUP
        self._started = False
        self._startup = BoundedWait(startup_timeout_s)
        self._command = BoundedWait(timeout_s)  # the current tick's motor command
        self._last_publish_wall_s = 0.0

    @property
    def deadline_misses(self) -> int:
        return self._command.misses

    @property
    def t_ns(self) -> int:
        """The current tick's time t_k."""
        return self.tick_index * self.tick_ns

    def start(self, now_wall_s: float) -> None:
        """Call right after publishing t_0 the first time."""
        self._started = True
        self._startup.start(now_wall_s)
        self._last_publish_wall_s = now_wall_s

    @property
    def at_last_tick(self) -> bool:
        return self.stop_at_ns is not None and self.t_ns >= self.stop_at_ns

    def on_command(self, stamp_ns: int) -> bool:
        """A good motor command arrived; True when it is the input of the current tick (step now)."""
        if self.phase in (FAILED, STOPPED) or stamp_ns < self.t_ns:
            return False
        self.phase = RUNNING
        self._startup.stop()
        if self.at_last_tick:
            self._stop()
            return False
        return True

    def _stop(self) -> None:
        self.phase = STOPPED
        self._command.stop()

    def poll(self, now_wall_s: float) -> str | None:
        """Called on the steady timer: REPUBLISH t_0, STEP on a deadline miss, STARTUP_TIMEOUT, or None."""
        if not self._started or self.phase == FAILED:
            return None
        if self.phase == STARTUP:
            if self._startup.expired(now_wall_s):
                self.phase = FAILED
                return STARTUP_TIMEOUT
            if now_wall_s - self._last_publish_wall_s >= self.republish_period_s:
                self._last_publish_wall_s = now_wall_s
                return REPUBLISH
            return None
        if self.phase == STOPPED or not self._command.expired(now_wall_s):
            return None
        if self.at_last_tick:  # its command never came (a deadline miss, counted): stop there
            self._stop()
            return None
        return STEP

    def advance(self, now_wall_s: float) -> int:
        """The step to t_{k+1} is done and t_{k+1} published: now wait for its command."""
        self.tick_index += 1
        self._command.start(now_wall_s)
        self._last_publish_wall_s = now_wall_s
        return self.t_ns


class LateCommandCounter:
    """Real time: a control period (tick) that ends without a new command counts one late command.
    Nothing is counted before the first command."""

    def __init__(self, tick_ns: int):
        self.tick_ns = int(tick_ns)
        self.late_commands = 0
        self._next_boundary_ns: int | None = None
        self._fresh = False

    def on_command(self, now_ns: int) -> None:
        if self._next_boundary_ns is None:
            self._next_boundary_ns = now_ns + self.tick_ns
        self._fresh = True

    def on_time(self, now_ns: int) -> None:
        """Advance the bookkeeping to now_ns (call as the sim integrates)."""
        if self._next_boundary_ns is None:
            return
        while now_ns >= self._next_boundary_ns:
            if not self._fresh:
                self.late_commands += 1
            self._fresh = False
            self._next_boundary_ns += self.tick_ns
