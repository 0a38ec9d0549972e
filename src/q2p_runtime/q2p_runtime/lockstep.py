"""Following the lock-step clock (docs/lockstep.md) as plain state machines: no ROS import, stamps in
integer nanoseconds, the wall time passed in (seconds of a steady clock).

- `BoundedWait`: a wait for a tick's input that runs out after timeout_s of wall time, counted as a
  deadline miss. The clock owner (quad_sim's LockstepLoop) and every follower wait this way.
- `TickFollower`: what a node that follows /clock does with each tick t_k, as state. A new tick
  opens; the node does its own step and answers at once when it holds the tick's inputs, else the
  tick waits (bounded) until they arrive or the wait runs out (a deadline miss: the node answers
  with what it holds). A repeated tick asks for the answer again: it is re-sent once it went out.
  An older tick is ignored. The MPC uses it directly: its tick opens when both of its inputs carry
  the same stamp, and it has no wait of its own (quad_sim's bounds the tick).
- `TickResponder`: a TickFollower wired to a node's hooks (held, answer, resend, its own step, a
  steady wall clock): the whole follower protocol of target_model and scenario_player. The node
  calls on_tick from its /clock callback, on_input when an input arrived, poll on a steady timer.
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


class TickResponder:
    """A follower node's side of the protocol, on the node's hooks:

    - held(t_ns) -> bool: the inputs tick t_ns waits for are held
    - answer(t_ns) -> message: build and publish the tick's answer (returned: kept for re-sends)
    - resend(message): publish that answer again
    - wall_s() -> float: a steady clock [s] for the bounded wait
    - step(t_ns), optional: the node's own work for a new tick, before it is answered
    """

    def __init__(
        self,
        timeout_s: float,
        held: Callable[[int], bool],
        answer: Callable[[int], Any],
        resend: Callable[[Any], None],
        wall_s: Callable[[], float],
        step: Callable[[int], None] | None = None,
    ):
        self.ticks = TickFollower(timeout_s)
        self._held, self._answer, self._resend, self._wall_s, self._step = held, answer, resend, wall_s, step

    @property
    def deadline_misses(self) -> int:
        return self.ticks.deadline_misses

    @property
    def last_tick_ns(self) -> int | None:
        return self.ticks.last_tick_ns

    def on_tick(self, t_ns: int) -> str | None:
        """/clock t_ns: NEW (stepped; answered now or waiting), REPEATED (answer re-sent if it went
        out) or None (an older tick)."""
        kind = self.ticks.on_tick(t_ns)
        if kind == REPEATED:
            sent = self.ticks.resend()
            if sent is not None:
                self._resend(sent)
        elif kind == NEW:
            if self._step is not None:
                self._step(t_ns)
            if self.ticks.await_inputs(self._held(t_ns), self._wall_s()):
                self._reply(t_ns)
        return kind

    def on_input(self) -> None:
        """An input arrived: answers the waiting tick if its inputs are now held."""
        t_ns = self.ticks.on_input(self._held)
        if t_ns is not None:
            self._reply(t_ns)

    def poll(self) -> None:
        """The steady watchdog: a wait that ran out is a deadline miss, answered with what is held."""
        t_ns = self.ticks.poll(self._wall_s())
        if t_ns is not None:
            self._reply(t_ns)

    def _reply(self, t_ns: int) -> None:
        self.ticks.answered(self._answer(t_ns))
