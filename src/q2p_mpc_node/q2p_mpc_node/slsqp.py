"""The paper's method as the reference: SciPy SLSQP on the single-shooting problem, same cost and
bounds, warm-started with the previous control sequence shifted by one interval.

Backends (MpcConfig.slsqp_backend):
  - "numpy_fd": as the paper ran it: the model rolled out in NumPy (q2p_vehicle.dynamics.numeric_dynamics
    with RK4) and SciPy's finite-difference gradient;
  - "casadi_exact": the cost compiled by CasADi with its exact gradient (a much stronger baseline,
    to show the speed-up is not only the NumPy overhead).
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import minimize

from q2p_msgs_py import frames

from .ocp import ANGLE_INDICES, PITCH, ROLL, U_MAX, U_MIN
from .solution import MpcSolution, Solver


def _wrap(angle):
    return math.atan2(math.sin(angle), math.cos(angle))


class NumpyCost:
    """The OCP's cost on the single-shooting rollout, in NumPy (mirrors Ocp._residual; a test checks
    both give the same number)."""

    def __init__(self, ocp):
        from q2p_vehicle.dynamics import numeric_dynamics, rk4_step

        self.ocp = ocp
        params = ocp.params
        cfg = ocp.config
        self.disturbance = None  # the estimate the rollout predicts with (None: none)
        self._f = lambda x, u: numeric_dynamics(x, u, params, None, self.disturbance)
        self._rk4 = rk4_step
        self._h = ocp.dt_s / cfg.rk4_substeps
        self._substeps = cfg.rk4_substeps
        self._weights = np.asarray(cfg.state_weights)
        self._active = [i for i in range(ocp.nx) if self._weights[i] > 0.0]

    def rollout(self, x0, u_plan):
        xs = [np.asarray(x0, dtype=float)]
        for u in u_plan:
            x = xs[-1]
            for _ in range(self._substeps):
                x = self._rk4(self._f, x, u, self._h)
            xs.append(x)
        return np.array(xs)

    def __call__(self, u_flat, x0, reference):
        ocp, cfg = self.ocp, self.ocp.config
        u_plan = np.asarray(u_flat).reshape(ocp.N, ocp.nu)
        xs = self.rollout(x0, u_plan)
        cost = 0.0
        for k in range(1, ocp.N + 1):
            err = xs[k] - reference[k]
            for i in self._active:
                e = _wrap(err[i]) if i in ANGLE_INDICES else err[i]
                cost += self._weights[i] * e * e
        cost += cfg.thrust_weight * float(np.sum((u_plan - ocp.u_ref) ** 2))
        cost += cfg.rate_weight * float(np.sum(xs[1:, frames.RATES_BODY] ** 2))
        bound = cfg.max_tilt_rad
        tilt = xs[1:, [ROLL, PITCH]]
        excess = np.maximum(tilt - bound, 0.0) + np.minimum(tilt + bound, 0.0)
        cost += cfg.tilt_weight * float(np.sum(excess**2))
        return cost


class SlsqpSolver(Solver):
    name = "slsqp"

    def __init__(self, ocp):
        if ocp.nm:
            # The paper's method on its own (12-state, NumPy) model: no motor states in it.
            raise ValueError("solver slsqp has no motor model: set motor_time_constant_s to 0 or use rti/ipopt")
        if ocp.config.command_change_weight > 0.0 and ocp.config.slsqp_backend == "numpy_fd":
            # The paper's NumPy cost is the paper's: it has no command change term.
            raise ValueError("slsqp_backend numpy_fd has no command change cost: set command_change_weight "
                             "to 0 or use slsqp_backend casadi_exact")
        super().__init__(ocp)
        self._numpy_cost = NumpyCost(ocp) if ocp.config.slsqp_backend == "numpy_fd" else None
        self._bounds = [(U_MIN, U_MAX)] * (ocp.N * ocp.nu)
        self.reset()

    def reset(self) -> None:
        self._u = None

    def solve(self, x0_ned, reference_ned) -> MpcSolution:
        ocp, cfg = self.ocp, self.ocp.config
        start = time.perf_counter()
        x0 = np.asarray(x0_ned, dtype=float).ravel()
        reference = np.asarray(reference_ned, dtype=float)
        p = ocp.parameters(x0, reference, self.disturbance, self.command_flown)
        if self._numpy_cost is not None:
            self._numpy_cost.disturbance = self.disturbance if ocp.nd else None
        if self._u is None:
            u0 = ocp.hover_controls()
        else:
            u0 = np.vstack([self._u[1:], self._u[-1:]])
        if self._numpy_cost is not None:
            fun, jac = (lambda u: self._numpy_cost(u, x0, reference)), None
        else:
            def fun(u):
                cost, grad = ocp.single_shooting_cost(u, p)
                return float(cost), np.asarray(grad).ravel()
            jac = True
        bounds = self._bounds
        if ocp.bounds_first_change:
            low, high = ocp.first_control_bounds(ocp.command_now(self.command_flown))
            bounds = list(zip(low, high, strict=True)) + bounds[ocp.nu :]
            u0[0] = np.clip(u0[0], low, high)
        result = minimize(
            fun, u0.ravel(), jac=jac, method="SLSQP", bounds=bounds,
            options={"maxiter": int(cfg.slsqp_max_iter), "ftol": cfg.slsqp_ftol},
        )
        u_plan = np.clip(np.asarray(result.x).reshape(ocp.N, ocp.nu), U_MIN, U_MAX)
        # Exit mode 9 (iteration limit) still returns a usable, bounded plan, as the paper used it.
        success = result.status in (0, 9) and bool(np.all(np.isfinite(u_plan)))
        self._u = u_plan if success else None
        x_plan = ocp.simulate(x0, u_plan, self.disturbance)
        return MpcSolution(
            u_plan=u_plan,
            x_plan=x_plan,
            solve_time_s=time.perf_counter() - start,
            iterations=int(result.nit),
            status=str(result.message),
            cost=float(ocp.cost_fn(ocp.pack(x_plan, u_plan), p)),
            success=success,
        )
