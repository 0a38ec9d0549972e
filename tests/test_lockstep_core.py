"""The lock-step follower core (q2p_runtime.lockstep, docs/lockstep.md) with a fake wall clock: new
and repeated ticks, inputs before and after the tick, the bounded wait and its deadline misses."""

from __future__ import annotations

from q2p_runtime.lockstep import NEW, REPEATED, BoundedWait, TickFollower, TickResponder

TICK = 20_000_000


class FakeClock:
    def __init__(self):
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


class Follower:
    """A follower node in miniature on TickResponder: a step per new tick, then the answer
    ("answer", t, input) once the input stamped t is held; records what it publishes."""

    def __init__(self, timeout_s: float = 0.1):
        self.clock = FakeClock()
        self.input_ns: int | None = None
        self.published: list = []
        self.steps: list[int] = []
        self.ticks = TickResponder(
            timeout_s, held=lambda t_ns: self.input_ns == t_ns, answer=self._answer,
            resend=self.published.append, wall_s=self.clock, step=self.steps.append,
        )

    def _answer(self, t_ns):
        msg = ("answer", t_ns, self.input_ns)
        self.published.append(msg)
        return msg

    def on_clock(self, t_ns, now_s):
        self.clock.now_s = now_s
        return self.ticks.on_tick(t_ns)

    def on_input(self, stamp_ns):
        self.input_ns = stamp_ns
        self.ticks.on_input()

    def on_watchdog(self, now_s):
        self.clock.now_s = now_s
        self.ticks.poll()


def test_new_tick_with_its_input_already_held_is_answered_at_once():
    f = Follower()
    f.on_input(0)
    assert f.on_clock(0, now_s=0.0) == NEW
    assert f.steps == [0] and f.published == [("answer", 0, 0)]
    assert f.ticks.ticks.pending_tick_ns is None and f.ticks.deadline_misses == 0


def test_input_after_the_tick_answers_the_pending_tick():
    f = Follower()
    assert f.on_clock(TICK, now_s=1.0) == NEW
    assert f.steps == [TICK] and f.published == [] and f.ticks.ticks.pending_tick_ns == TICK
    f.on_watchdog(now_s=1.05)  # within the bound: still waiting
    assert f.published == []
    f.on_input(0)  # an input of another tick does not answer this one
    assert f.published == []
    f.on_input(TICK)
    assert f.published == [("answer", TICK, TICK)]
    f.on_watchdog(now_s=5.0)  # answered: no miss later
    assert f.ticks.deadline_misses == 0 and len(f.published) == 1


def test_repeated_tick_resends_the_answer_once_it_went_out():
    f = Follower()
    f.on_clock(0, now_s=0.0)
    assert f.on_clock(0, now_s=0.5) == REPEATED
    assert f.published == []  # still pending: nothing to re-send yet
    f.on_input(0)
    assert f.on_clock(0, now_s=1.0) == REPEATED
    assert f.published == [("answer", 0, 0), ("answer", 0, 0)]  # the same message again, not a new answer
    assert f.steps == [0]  # a repeated tick is not stepped again


def test_wait_that_runs_out_counts_one_miss_and_answers_with_what_is_held():
    f = Follower(timeout_s=0.1)
    f.on_input(0)
    f.on_clock(0, now_s=0.0)
    f.on_clock(TICK, now_s=1.0)
    f.on_watchdog(now_s=1.09)  # within the bound: not yet
    assert f.published == [("answer", 0, 0)]
    f.on_watchdog(now_s=1.11)
    assert f.published[-1] == ("answer", TICK, 0) and f.ticks.deadline_misses == 1
    f.on_watchdog(now_s=9.0)
    f.on_input(TICK)  # the late input: the tick was answered already
    assert f.ticks.deadline_misses == 1 and len(f.published) == 2


def test_old_ticks_are_ignored_and_a_newer_tick_supersedes_a_pending_one():
    f = Follower()
    f.on_input(2 * TICK)
    f.on_clock(2 * TICK, now_s=0.0)
    assert f.on_clock(TICK, now_s=0.1) is None
    assert f.published == [("answer", 2 * TICK, 2 * TICK)]
    f.on_clock(3 * TICK, now_s=0.2)  # waits for its input ...
    f.on_clock(4 * TICK, now_s=0.25)  # ... the owner moved on: tick 3 is no longer answered
    f.on_input(3 * TICK)
    assert len(f.published) == 1 and f.ticks.ticks.pending_tick_ns == 4 * TICK
    assert f.steps == [2 * TICK, 3 * TICK, 4 * TICK]  # a step per new tick, none for old ones
    assert f.on_clock(3 * TICK, now_s=0.3) is None
    f.on_input(4 * TICK)
    assert f.published[-1] == ("answer", 4 * TICK, 4 * TICK) and f.ticks.deadline_misses == 0


def test_bounded_wait_expires_once_after_the_timeout():
    wait = BoundedWait(0.5)
    assert not wait.expired(100.0)  # not started
    wait.start(1.0)
    assert wait.waiting and not wait.expired(1.5)
    assert wait.expired(1.51) and wait.misses == 1 and not wait.waiting
    assert not wait.expired(3.0) and wait.misses == 1
    wait.start(3.0)
    wait.stop()
    assert not wait.expired(10.0) and wait.misses == 1


def test_follower_without_a_wait_of_its_own_solves_once_and_resends():
    """The MPC's use: the tick opens when both inputs carry its stamp; answered right after."""
    ticks = TickFollower()
    assert ticks.on_tick(0) == NEW and ticks.resend() is None
    ticks.answered("plan of t_0")
    assert ticks.on_tick(0) == REPEATED and ticks.resend() == "plan of t_0"
    assert ticks.on_tick(TICK) == NEW and ticks.resend() is None
    assert ticks.poll(1e9) is None and ticks.deadline_misses == 0  # no wait was started
