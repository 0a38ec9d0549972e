"""The MPC node's inputs as plain data: the newest good reference and odometry, the decision
docs/lockstep.md asks for (solve tick t_k once both inputs stamped t_k are held; re-send on a
repeated tick: a q2p_runtime.lockstep.TickFollower whose tick is the inputs' common stamp), and the
real-time schedule (solve each new odometry, at most at the control rate).
No ROS import: stamps are integer nanoseconds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from q2p_msgs_py.validation import LENGTH, STALE, MessageRejected
from q2p_msgs_py.wire import NS_PER_S
from q2p_runtime.lockstep import NEW, REPEATED, TickFollower

from .references import SampledTrajectory

SOLVE = "solve"
RESEND = "resend"


@dataclass
class Held:
    stamp_ns: int
    received_ns: int  # node clock at arrival (for the real-time input timeouts)


class InputLatch:
    def __init__(self):
        self.reference: SampledTrajectory | None = None
        self.reference_held: Held | None = None
        self.state_ned: np.ndarray | None = None
        self.odometry_held: Held | None = None
        # No bounded wait of its own: quad_sim's bounds the tick (it follows its plan past a miss).
        self.ticks = TickFollower()

    # --- inputs (raise MessageRejected; the held input is then unchanged) ----------------------
    def set_reference(self, stamp_ns: int, times_s, states_ned, received_ns: int = 0) -> None:
        if len(times_s) < 2:
            raise MessageRejected(LENGTH, "points", f"{len(times_s)} point(s); a horizon needs >= 2")
        self._check_order(self.reference_held, stamp_ns, "reference")
        self.reference = SampledTrajectory(times_s, states_ned)
        self.reference_held = Held(int(stamp_ns), int(received_ns))

    def set_odometry(self, stamp_ns: int, state_ned, received_ns: int = 0) -> None:
        self._check_order(self.odometry_held, stamp_ns, "odometry")
        self.state_ned = np.asarray(state_ned, dtype=float)
        self.odometry_held = Held(int(stamp_ns), int(received_ns))

    @staticmethod
    def _check_order(held: Held | None, stamp_ns: int, what: str) -> None:
        if held is not None and stamp_ns < held.stamp_ns:
            raise MessageRejected(
                STALE, "header.stamp", f"{what} stamp {stamp_ns} ns is older than the held {held.stamp_ns} ns"
            )

    # --- decisions --------------------------------------------------------------------------
    def waiting_reason(self, now_ns: int | None = None, timeout_ns: int | None = None) -> str:
        """"" when a solve can proceed; else why not (published in the status)."""
        if self.reference_held is None and self.odometry_held is None:
            return "waiting for reference and odometry"
        if self.reference_held is None:
            return "waiting for a reference"
        if self.odometry_held is None:
            return "waiting for odometry"
        if now_ns is not None and timeout_ns is not None:
            for name, held in (("reference", self.reference_held), ("odometry", self.odometry_held)):
                age_ns = now_ns - held.received_ns
                if age_ns > timeout_ns:
                    return f"{name} timed out ({age_ns / NS_PER_S:.3f} s since the last one)"
        return ""

    def lockstep_action(self) -> tuple[str, int] | None:
        """Called once per good input: (SOLVE, t_k) when both inputs are now stamped t_k and t_k is new
        (solve it, then `solved`); (RESEND, t_k) when t_k came again (a repeated tick: re-send
        `ticks.resend()`); None while the stamps differ."""
        if self.reference_held is None or self.odometry_held is None:
            return None
        t_ref, t_odom = self.reference_held.stamp_ns, self.odometry_held.stamp_ns
        if t_ref != t_odom:
            return None
        kind = self.ticks.on_tick(t_odom)
        if kind == NEW:
            return SOLVE, t_odom
        return (RESEND, t_odom) if kind == REPEATED else None

    def solved(self, answer) -> None:
        """The solve of the current tick went out as `answer` (re-sent on a repeated tick)."""
        self.ticks.answered(answer)

    def lockstep_wait_reason(self) -> str:
        reason = self.waiting_reason()
        if reason:
            return reason
        t_ref, t_odom = self.reference_held.stamp_ns, self.odometry_held.stamp_ns
        if t_ref != t_odom:
            newer = "reference" if t_odom > t_ref else "odometry"
            return f"waiting for the {newer} of tick {max(t_ref, t_odom)} ns (held: reference {t_ref}, odometry {t_odom})"
        return ""

    def horizon_at(self, t_ns: int, nodes: int, dt_s: float) -> np.ndarray:
        """The held reference resampled at t, t + dt, ..., t + nodes*dt: the identity in lock-step; in
        real time t is the odometry's stamp and the reference (older or newer) is interpolated there.
        Outside its samples the reference is held; a newer reference thus holds only node 0, which
        the cost does not weigh (x_0 is the measured state)."""
        offset_s = (int(t_ns) - self.reference_held.stamp_ns) / NS_PER_S
        return self.reference.horizon(offset_s, nodes, dt_s)


class RealtimeSchedule:
    """Real time: which odometry stamps to solve for. Each new odometry is a solve, at most one per
    control period: the periods form a grid in odometry time, and an odometry up to `slack` of a
    period early takes its slot (telemetry at the control rate jitters around the grid; without the
    slack every other sample would be skipped: jitter within +-slack/2 skips none). So solves over
    a span W of odometry time are at most W / period + 1 + slack, whatever the odometry rate. A
    solve that lands past the next slot restarts the grid at its own stamp, so a stalled source
    never causes a burst of catch-up solves."""

    def __init__(self, period_ns: int, slack: float = 0.4):
        if period_ns <= 0 or not 0.0 <= slack < 1.0:
            raise ValueError(f"need period_ns > 0 and 0 <= slack < 1, got {period_ns}, {slack}")
        self.period_ns = int(period_ns)
        self.slack_ns = int(slack * period_ns)
        self.next_due_ns: int | None = None
        self.last_solved_ns: int | None = None

    def due(self, odom_stamp_ns: int) -> bool:
        if self.last_solved_ns is not None and odom_stamp_ns <= self.last_solved_ns:
            return False  # solved already (or older): one solve per odometry
        return self.next_due_ns is None or odom_stamp_ns >= self.next_due_ns - self.slack_ns

    def solved(self, odom_stamp_ns: int) -> None:
        stamp = int(odom_stamp_ns)
        self.last_solved_ns = stamp
        next_due = stamp + self.period_ns if self.next_due_ns is None else self.next_due_ns + self.period_ns
        self.next_due_ns = next_due if next_due > stamp else stamp + self.period_ns
