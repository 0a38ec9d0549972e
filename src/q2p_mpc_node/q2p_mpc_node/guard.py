"""Fault handling around any Solver: the command is always finite and within [0, 1].

Order of fallbacks (docs/architecture.md, "Bad input and faults"): the solver's plan; if the solve failed,
raised, or returned something non-finite, the last good plan shifted by the control steps elapsed
since it was computed (while it still has points left); then hover thrust.

With estimate_disturbance the controller also owns the disturbance estimator (disturbance.py): each
step updates it with the measured state, hands the estimate to the solver, and tells it the plan
that went out (whichever produced it). With the motor model (motor_time_constant_s > 0) it
likewise owns the motor estimate (motor.py): x0's achieved thrust fractions, the filter of the
plans that went out up to the step's time.
"""

from __future__ import annotations

import time
from collections import Counter

import numpy as np

from .disturbance import DisturbanceEstimator
from .motor import MotorEstimator
from .ocp import U_MAX, U_MIN
from .solution import MpcSolution, Solver

SOLVER = ""
SHIFTED_PLAN = "shifted_plan"
HOVER = "hover"


class SafeController:
    def __init__(self, solver: Solver):
        self.solver = solver
        self.ocp = solver.ocp
        self.fallbacks: Counter[str] = Counter()
        self.failures = 0
        self.last_error = ""
        self._good: MpcSolution | None = None
        self._steps_since_good = 0
        self.estimator = DisturbanceEstimator.from_ocp(self.ocp) if self.ocp.nd else None
        self.motors = MotorEstimator.from_ocp(self.ocp) if self.ocp.nm else None
        self._t_s = 0.0
        self._observed: tuple[float, bytes] | None = None  # observe()'s measurement, not yet solved
        # The reference governor (closed_loop.solve_at applies it before step()), when configured.
        self.governor = None
        from .standin import StandInMonitor

        self.stand_in = StandInMonitor()  # updated per solve by margin.solve_status
        from .governor import ReferenceGovernor

        if ReferenceGovernor.shapes(self.ocp.config):
            self.governor = ReferenceGovernor(self.ocp.params, self.ocp.config)

    def clear_counts(self) -> None:
        """A new run's counters (reset() keeps them: a cold restart inside a run is one of its events):
        failures, fallbacks, the last error, the RTI's rescues and last divergence."""
        self.failures = 0
        self.fallbacks.clear()
        self.last_error = ""
        if hasattr(self.solver, "rescues"):
            self.solver.rescues = 0
            self.solver.last_divergence = ""
            self.solver.last_rescue_time_s = 0.0

    def reset(self) -> None:
        self._observed = None
        self.solver.reset()
        if self.governor is not None:
            self.governor.reset()
        self.stand_in.reset()
        self._good = None
        self._steps_since_good = 0
        self.solver.set_command_flown(None)
        if self.estimator is not None:
            self.estimator.reset()
            self.solver.set_disturbance(None)
        if self.motors is not None:
            self.motors.reset()
            self.solver.set_motor_state(None)

    @property
    def disturbance(self) -> np.ndarray:
        """The estimate the last solve predicted with (empty without the estimator)."""
        return self.solver.disturbance.copy()

    def prepare(self) -> None:
        """The solver's preparation of the next step (after this step's command is out). A solver
        bug here must not take the controller down either: the next step then starts cold."""
        try:
            self.solver.prepare()
        except Exception as exc:
            self.last_error = f"{type(exc).__name__} in the preparation: {exc}"
            self.solver.reset()

    def step(self, x0_ned, reference_ned, t_s: float | None = None) -> MpcSolution:
        """One control step: a plan whose u_plan is finite and bounded, whatever happens. t_s: the
        time of x0 (for the estimator; None: one shooting interval after the last step)."""
        solution = self._step(x0_ned, reference_ned, t_s)
        for history in (self.estimator, self.motors):
            if history is not None:
                history.commanded(self._t_s, solution.u_plan)
        if self.ocp.nc:
            # Whichever produced it, this command is what the platform flies until the next one.
            self.solver.set_command_flown(solution.u_plan[0])
        return solution

    def observe(self, x0_ned, t_s: float) -> None:
        """The measurement x0_ned of t_s for the estimators (disturbance, motors), before the step
        that solves for it: a lock-step MPC has the odometry ~2 ms before the reference, and this
        part of the step (~0.2 ms) does not need the reference. step(x0_ned, ..., t_s) then uses
        it as it is: the same numbers as a step that observes itself."""
        x0 = np.asarray(x0_ned, dtype=float)
        self._update_estimators(x0, float(t_s))
        self._observed = (float(t_s), x0.tobytes())

    def _update_estimators(self, x0: np.ndarray, t_s: float | None) -> None:
        history = self.estimator if self.estimator is not None else self.motors
        if history is not None:
            last = history.last_time_s
            self._t_s = float(t_s) if t_s is not None else (0.0 if last is None else last + self.ocp.dt_s)
        motor_state = None
        if self.motors is not None:
            motor_state = self.motors.update(self._t_s)
            self.solver.set_motor_state(motor_state)
        if self.estimator is not None:
            # With the motor model the estimator predicts from the motors at this time, too.
            self.solver.set_disturbance(self.estimator.update(self._t_s, x0, motor_state))

    def sent_at(self, t_s: float) -> None:
        """Real time: the last step's plan went out at t_s (the platform flew the one before it
        until then; the estimator predicts so)."""
        self._observed = None  # an observation predicted under the old timing is void
        for history in (self.estimator, self.motors):
            if history is not None:
                history.applied_from(t_s)

    def not_flown(self) -> None:
        """The platform did not fly the last plan up to the next measurement (it was held, or its
        autopilot was not taking the commands): the estimator predicts nothing up to it."""
        self._observed = None
        for history in (self.estimator, self.motors):
            if history is not None:
                history.forget_command()

    def not_sent(self) -> None:
        """The last step's plan was not published (the node's real-time cold start): the estimator
        predicts nothing from it and the next solve converges from it."""
        self.not_flown()
        self.solver.converge_next()

    def _step(self, x0_ned, reference_ned, t_s: float | None) -> MpcSolution:
        start = time.perf_counter()
        solution = None
        x0 = np.asarray(x0_ned, dtype=float)
        reference = np.asarray(reference_ned, dtype=float)
        observed, self._observed = self._observed, None
        if observed is None or t_s is None or observed != (float(t_s), x0.tobytes()):
            self._update_estimators(x0, t_s)
        if np.all(np.isfinite(x0)) and np.all(np.isfinite(reference)):
            try:
                solution = self.solver.solve(x0, reference)
            except Exception as exc:  # a solver bug must not take the controller down
                self.last_error = f"{type(exc).__name__}: {exc}"
                solution = None
        else:
            self.last_error = "non-finite state or reference given to the solver"
        if solution is not None and self._usable(solution):
            self._good = solution
            self._steps_since_good = 0
            return self._checked(solution)
        self.failures += 1
        if solution is not None:
            self.last_error = f"solver status {solution.status!r}"
            if solution.success:
                # The solver believes a plan it returned non-finite or out of bounds: its warm
                # start is not to be trusted. (A failure it reports itself, it handles itself.)
                self.solver.reset()
        return self._checked(self._fallback(x0, solution, time.perf_counter() - start))

    def _usable(self, solution: MpcSolution) -> bool:
        return (
            solution.success
            and solution.u_plan.shape == (self.ocp.N, self.ocp.nu)
            and bool(np.all(np.isfinite(solution.u_plan)))
            and bool(np.all(np.isfinite(solution.x_plan)))
            and bool(np.all(solution.u_plan >= U_MIN - 1e-6))
            and bool(np.all(solution.u_plan <= U_MAX + 1e-6))
        )

    def _fallback(self, x0, failed: MpcSolution | None, elapsed_s: float) -> MpcSolution:
        ocp = self.ocp
        self._steps_since_good += 1
        shift = self._steps_since_good
        base = dict(
            solve_time_s=elapsed_s,
            iterations=failed.iterations if failed is not None else 0,
            status=failed.status if failed is not None else self.last_error,
            cost=float("nan"),
            success=False,
        )
        if self._good is not None and shift < ocp.N:
            # Hold the last point of the old plan past its end (the consumer does the same).
            idx = np.minimum(np.arange(ocp.N) + shift, ocp.N - 1)
            u_plan = self._good.u_plan[idx]
            x_plan = self._good.x_plan[np.minimum(np.arange(ocp.N + 1) + shift, ocp.N)]
            self.fallbacks[SHIFTED_PLAN] += 1
            return MpcSolution(u_plan=u_plan, x_plan=x_plan, fallback=SHIFTED_PLAN, **base)
        self.fallbacks[HOVER] += 1
        x_hold = x0 if np.all(np.isfinite(x0)) else np.zeros(ocp.nx_ref)
        return MpcSolution(
            u_plan=ocp.hover_controls(), x_plan=np.tile(x_hold, (ocp.N + 1, 1)), fallback=HOVER, **base
        )

    @staticmethod
    def _checked(solution: MpcSolution) -> MpcSolution:
        u = np.clip(np.nan_to_num(solution.u_plan, nan=U_MIN), U_MIN, U_MAX)
        assert np.all(np.isfinite(u)) and np.all((u >= U_MIN) & (u <= U_MAX))
        solution.u_plan = u
        return solution
