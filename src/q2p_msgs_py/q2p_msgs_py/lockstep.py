"""Following the lock-step clock (docs/lockstep.md) as plain state machines: no ROS import, stamps in
integer nanoseconds, the wall time passed in (seconds of a steady clock).

- `BoundedWait`: a wait for a tick's input that runs out after timeout_s of wall time, counted as a
  deadline miss. The clock owner (quad_sim's LockstepLoop) and every follower wait this way.
- `TickFollower`: what a node that follows /clock does with each tick t_k. A new tick opens; the
  node does its own step and answers at once when it holds the tick's inputs, else the tick waits
  (bounded) until they arrive or the wait runs out (a deadline miss: the node answers with what it
  holds). A repeated tick asks for the answer again: it is re-sent when it went out. An older tick
  is ignored.

The node's side, in outline (target_model, scenario_player; the MPC opens a tick when both of its
inputs carry the same stamp and has no wait of its own):

    on /clock t:    kind = ticks.on_tick(t)
                    REPEATED -> publish ticks.resend() unless None
                    NEW      -> own step; if ticks.await_inputs(held(t), now): answer(t)
    on an input:    t = ticks.on_input(held); if t is not None: answer(t)
    on the watchdog t = ticks.poll(now); if t is not None: answer(t)   (a deadline miss)
    answer(t):      build and publish the message, ticks.answered(message)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

NEW = "new"  # a tick newer than any seen: step, then answer (now or after the wait)
REPEATED = "repeated"  # the last tick again: re-send its answer


class BoundedWait:
    """A wait of at most timeout_s of wall time. `expired` ends it once, counted in `misses`."""

    def __init__(self, timeout_s: float):
        self.timeout_s = float(timeout_s)
        self.misses = 0
        self._since_wall_s: float | None = None

    @property
    def waiting(self) -> bool:
        return self._since_wall_s is not None

    def start(self, now_wall_s: float) -> None:
        self._since_wall_s = now_wall_s

    def stop(self) -> None:
        self._since_wall_s = None

    def expired(self, now_wall_s: float) -> bool:
        """True when more than timeout_s passed since start: a deadline miss, and the wait ends."""
        if self._since_wall_s is None or not now_wall_s - self._since_wall_s > self.timeout_s:
            return False
        self.misses += 1
        self._since_wall_s = None
        return True


class TickFollower:
    """One follower's view of the ticks: the last tick, the one waiting for its inputs, the last answer."""

    def __init__(self, timeout_s: float = float("inf")):
        self.last_tick_ns: int | None = None
        self.pending_tick_ns: int | None = None  # opened, not answered yet
        self.last_answer: Any = None  # what was sent for last_tick_ns (None until it went out)
        self._wait = BoundedWait(timeout_s)

    @property
    def deadline_misses(self) -> int:
        return self._wait.misses

    def on_tick(self, t_ns: int) -> str | None:
        """NEW (the tick is now pending), REPEATED, or None for a tick older than the last."""
        t_ns = int(t_ns)
        if self.last_tick_ns is not None and t_ns <= self.last_tick_ns:
            return REPEATED if t_ns == self.last_tick_ns else None
        # A newer tick supersedes one still waiting (the owner moved on after its own timeout).
        self.last_tick_ns = t_ns
        self.pending_tick_ns = t_ns
        self.last_answer = None
        self._wait.stop()
        return NEW

    def await_inputs(self, held: bool, now_wall_s: float) -> bool:
        """After the node's own step for a NEW tick: True to answer now (its inputs are held), else
        False and the bounded wait starts."""
        if self.pending_tick_ns is None:
            return False
        if held:
            return True
        self._wait.start(now_wall_s)
        return False

    def on_input(self, held_for: Callable[[int], bool]) -> int | None:
        """An input arrived: the pending tick to answer now when held_for(tick) is true, else None."""
        if self.pending_tick_ns is None or not self._wait.waiting or not held_for(self.pending_tick_ns):
            return None
        return self.pending_tick_ns

    def poll(self, now_wall_s: float) -> int | None:
        """On the steady watchdog: the pending tick whose wait ran out (a deadline miss counted: answer
        it with what is held), else None."""
        if self.pending_tick_ns is None or not self._wait.expired(now_wall_s):
            return None
        return self.pending_tick_ns

    def answered(self, message: Any) -> None:
        """The answer for the pending tick went out: kept for a repeated tick."""
        if self.pending_tick_ns is None:
            return
        self.pending_tick_ns = None
        self.last_answer = message
        self._wait.stop()

    def resend(self) -> Any:
        """For a REPEATED tick: the answer sent for it, or None while it is still pending."""
        return self.last_answer if self.pending_tick_ns is None else None
