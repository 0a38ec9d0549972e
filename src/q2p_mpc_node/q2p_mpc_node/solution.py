"""The one interface every solver implements (RTI, IPOPT, SLSQP) and the result it returns."""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np


@dataclass
class MpcSolution:
    u_plan: np.ndarray  # (N, 4) motor thrust fractions, zero-order hold over each interval
    x_plan: np.ndarray  # (N+1, 12) predicted NED/FRD states at the node times 0, T/N, ..., T
    # Wall time of this control step's work: its preparation (done ahead, RTI) and its feedback
    # (process CPU is not what the deadline sees).
    solve_time_s: float
    iterations: int  # solver iterations (QP iterations for RTI, NLP iterations otherwise)
    status: str  # the solver's own status string
    cost: float  # the OCP cost of the returned plan
    success: bool
    fallback: str = ""  # "" when the plan is the solver's; else which fallback produced it
    # Wall time from the state in to the plan out (a real-time iteration's feedback phase; for a
    # solver without a preparation phase, None: the whole solve_time_s).
    feedback_time_s: float | None = None
    # (N+1, 4) predicted achieved thrust fractions at the node times (the motor model's states,
    # motor_time_constant_s > 0); None without the motor model.
    motor_plan: np.ndarray | None = None

    def __post_init__(self):
        if self.feedback_time_s is None:
            self.feedback_time_s = self.solve_time_s


class Solver(abc.ABC):
    """solve(x0, reference) -> MpcSolution; warm-started from its previous solution."""

    name: str = "solver"

    def __init__(self, ocp):
        self.ocp = ocp
        # The disturbance the model predicts with (ocp.nd values; the OCP's parameter), set by the
        # controller's estimator before each solve (set_disturbance); zeros without one.
        self.disturbance = ocp.disturbance(None)
        # The motor states of x0 (ocp.nm values: not measured, the controller's estimate of what
        # the motors produce, set before each solve by set_motor_state); hover without one.
        self.motor_state = ocp.hover_motors()
        # The command the platform flies now (ocp.nc values: only with the command change weighed),
        # set by the controller after each step (set_command_flown); hover without one.
        self.command_flown = ocp.command_now(None)

    def set_command_flown(self, command) -> None:
        """The command flown until the next solve's control starts (None: hover)."""
        self.command_flown = self.ocp.command_now(command)

    def set_disturbance(self, disturbance) -> None:
        """The estimate the next solves (and preparations) predict with (ocp.nd values)."""
        self.disturbance = self.ocp.disturbance(disturbance)

    def set_motor_state(self, motor_state) -> None:
        """The achieved thrust fractions of the next solve's x0 (ocp.nm values; None: hover)."""
        ocp = self.ocp
        y = ocp.hover_motors() if motor_state is None else np.asarray(motor_state, dtype=float).reshape(ocp.nm)
        if not np.all(np.isfinite(y)):
            raise ValueError("the motor state estimate is not finite")
        self.motor_state = y

    @abc.abstractmethod
    def solve(self, x0_ned: np.ndarray, reference_ned: np.ndarray) -> MpcSolution:
        """x0_ned (12,), reference_ned (N+1, 12) at the node times: the plan from x0."""

    def prepare(self) -> None:
        """The work of the next solve that needs neither its state nor its reference, done ahead
        (right after the previous command is out). A no-op for solvers without such a phase."""
        return None

    def converge_next(self) -> None:
        """The next solve iterates to convergence from its warm start (the last plan did not go
        out: the platform may not have flown the interval the warm start was shifted by). A no-op
        for solvers that always converge."""
        return None

    @abc.abstractmethod
    def reset(self) -> None:
        """Forgets the warm start: the next solve is a cold start."""
