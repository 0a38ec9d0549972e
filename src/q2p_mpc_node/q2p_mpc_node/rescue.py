"""The divergence rescue off the control deadline: the RTI's IPOPT rescue costs 30-350 ms,
over a 20 ms control period, so the diverged step does not wait for it.

When the real-time iterate of step k fails rti.py's divergence check, step k's command is the
last accepted plan shifted one interval (the warm start the iterate was computed from: a plan of
the model that passed the check one step earlier, held by the platform's plan follower as any
plan), and the rescue (IPOPT from the hover rollout of step k's measured state) is deferred: it
runs in the next preparation, after step k's command is out (the node calls prepare() right after
publishing; a solve without a prepare runs it first). Its optimum, shifted, is step k+1's warm
start. In lock-step the numbers do not depend on how long it takes.

In real time the rescue is a cold restart instead (restart_cold): the next step is the cold start's
converged SQP from the hover rollout of its own, fresh state (10-50 ms, one or two periods). An
IPOPT rescue took 80 ms-2.9 s there (1.2 s at the MPC's real-time priority, which starved the
platform link on its CPU), and its optimum, of a state that old, diverged the next iterates: rescue
after rescue while the quad fell (real_flight in real time, 5 runs of 5 lost).

No ROS import; the RtiSolver's state is touched through its own attributes only.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .ocp import U_MAX, U_MIN
from .solution import MpcSolution

DEFERRED = "rescue_deferred"


def hold_and_defer(solver, held_w, x0, reference_ned, why: str, start: float, prepare_time_s: float) -> MpcSolution:
    """Step k's solution when its iterate diverged: the held plan (held_w, the shifted last
    accepted solution), the rescue queued for the next preparation."""
    solver.last_divergence = why
    solver._stalled_steps = 0
    # The step's own disturbance estimate goes with it: the rescue must solve step k's problem
    # wherever it runs (the next preparation in a node, the next solve where nobody prepares, after
    # the estimator has moved on), so graph and in-process loop stay the same computation.
    solver._pending_rescue = (
        np.array(x0, dtype=float), np.array(reference_ned, dtype=float), why, np.array(solver.disturbance, dtype=float)
    )
    solver._prepared = None
    w_np = np.asarray(ca.DM(held_w)).ravel().copy()
    w_np[solver.ocp.u_index] = np.clip(w_np[solver.ocp.u_index], U_MIN, U_MAX)
    x_plan, u_plan, motor_plan = solver.ocp.unpack_plan(w_np)
    feedback_time_s = time.perf_counter() - start
    return MpcSolution(
        u_plan=u_plan,
        x_plan=x_plan,
        solve_time_s=prepare_time_s + feedback_time_s,
        iterations=0,
        status=f"{DEFERRED} ({why}): the last plan held",
        cost=float("nan"),
        success=bool(np.all(np.isfinite(w_np))),
        feedback_time_s=feedback_time_s,
        motor_plan=motor_plan,
    )


def restart_cold(solver, why: str) -> None:
    """Real time: the divergence's rescue is the next step's cold start (from its own state)."""
    rescues = solver.rescues
    solver.reset()
    solver.rescues = rescues + 1
    solver.last_divergence = why
    solver.last_rescue_time_s = 0.0


# Bang-bang chatter: a motor command jumping from below CHATTER_LOW to above
# CHATTER_HIGH (or back) between two consecutive control steps. A lost real-time iteration does it
# at most steps (10-30 % of all steps measured); a held one almost never (< 1 %). This is the one
# definition: the watch below, ClosedLoopResult.chatter_fraction and the envelope's use it.
CHATTER_LOW, CHATTER_HIGH = 0.05, 0.95
# In CHATTER_STEPS steps of the last CHATTER_WINDOW it is no plan either: every QP succeeds and the
# gaps stay small, but the iterate flips between the bounds (measured: elevator 50 % 1 s at
# thrust-to-weight 2, 0.9 s of it, 4.2 % of the run).
CHATTER_STEPS, CHATTER_WINDOW = 3, 5


def motor_jumps(commands) -> np.ndarray:
    """(K-1,) bools for commands (K, motors): at step k >= 1, did some motor jump across
    [CHATTER_LOW, CHATTER_HIGH] from step k-1."""
    u = np.asarray(commands, dtype=float)
    low, high = u < CHATTER_LOW, u > CHATTER_HIGH
    return np.any((low[:-1] & high[1:]) | (high[:-1] & low[1:]), axis=-1)


def chatter_fraction(commands) -> float:
    """Share of control steps (after the first) with a motor jump (motor_jumps); 0 below 2 steps."""
    u = np.asarray(commands, dtype=float)
    return float(np.mean(motor_jumps(u))) if len(u) >= 2 else 0.0


class ChatterWatch:
    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self._last = None
        self._jumps: list[bool] = []

    def update(self, first_control) -> str:
        """Why the iterate whose first control this is chatters ("" if it does not)."""
        u = np.asarray(first_control, dtype=float).ravel()
        jump = False
        if self._last is not None:
            jump = bool(motor_jumps(np.stack([self._last, u]))[0])
        self._last = u
        self._jumps = (self._jumps + [jump])[-CHATTER_WINDOW:]
        if sum(self._jumps) >= CHATTER_STEPS:
            self.reset()
            return f"bang-bang chatter: a motor jumped across [{CHATTER_LOW}, {CHATTER_HIGH}] in {CHATTER_STEPS} of {CHATTER_WINDOW} steps"
        return ""
