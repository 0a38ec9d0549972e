"""Real-time iteration (RTI) with a Gauss-Newton Hessian: one convex QP per control step.

The cost is a sum of squares ||r(w)||^2, so H = J_r^T J_r is positive semi-definite by construction
(an exact-Hessian SQP is not, and diverges from off-reference starts with active bounds). Each step:
shift the previous solution (states, controls, multipliers) one interval, linearize the gaps and the
residual there, solve the QP in the step dw, take the full step. `rti_iterations > 1` repeats the
linearization until max|dw| < rti_step_tol (a Gauss-Newton SQP, used to measure convergence).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from . import codegen
from .solution import MpcSolution, Solver

_QP_OPTIONS = {
    # HPIPM stalls on infinite bounds (free states); a large finite stand-in is exact here.
    "hpipm": {"inf": 1e6, "hpipm": {"iter_max": 100, "mode": "balance"}},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False, "max_iter": 200},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 4000}, "warm_start_primal": True},
    "piqp": {"piqp": {"verbose": False}},
    "daqp": {},
    "qpoases": {"printLevel": "none", "sparse": True},
    "proxqp": {"proxqp": {"eps_abs": 1e-7}},
    "highs": {"highs": {"output_flag": False}},
}
# Status strings each QP solver uses for success.
_QP_OK = {"Solve_Succeeded", "SUCCESS", "solved", "PIQP_SOLVED", "Optimal", "Success", "EXIT_OPTIMAL", "0"}


class RtiSolver(Solver):
    name = "rti"

    def __init__(self, ocp):
        super().__init__(ocp)
        cfg = ocp.config
        residual, gaps, w, p = ocp.residual_sym, ocp.gaps_sym, ocp.w_sym, ocp.p_sym
        j_r = ca.jacobian(residual, w)
        # Levenberg-Marquardt damping: the position-only cost leaves attitude and rates free, so an
        # undamped Gauss-Newton step trusts the linearization over large attitude changes and a
        # real-time iteration (one step per sample) can run away. The damping only shapes the
        # steps: a fixed point (dw = 0) is the same optimum as without it.
        hessian = ca.mtimes(j_r.T, j_r) + cfg.rti_damping * ca.SX.eye(ocp.nw)
        gradient = ca.mtimes(j_r.T, residual)
        j_g = ca.jacobian(gaps, w)
        lin = ca.Function(
            "t2p_rti_linearization",
            [w, p],
            [hessian, gradient, j_g, gaps, ca.sumsqr(residual)],
            ["w", "p"],
            ["h", "g", "a", "gaps", "cost"],
            {"cse": True},
        )
        self._lin = codegen.maybe_compile(lin, cfg) if cfg.codegen else lin
        self._h_sp, self._a_sp = hessian.sparsity(), j_g.sparsity()
        opts = dict(_QP_OPTIONS.get(cfg.qp_solver, {}))
        opts.setdefault("error_on_fail", False)
        self._qp = ca.conic("t2p_rti_qp", cfg.qp_solver, {"h": self._h_sp, "a": self._a_sp}, opts)
        self.reset()

    def reset(self) -> None:
        self._w = None
        self._lam_x = np.zeros(self.ocp.nw)
        self._lam_a = np.zeros(self.ocp.ng)

    @property
    def warm(self) -> bool:
        return self._w is not None

    def solve(self, x0_ned, reference_ned) -> MpcSolution:
        ocp = self.ocp
        start = time.perf_counter()
        x0 = np.asarray(x0_ned, dtype=float).ravel()
        p = ocp.parameters(x0, reference_ned)
        iterations = ocp.config.rti_iterations
        if self._w is None:
            # A cold start has no previous solution to stay close to: converge it (SQP) once, so
            # the real-time iterations that follow start from an optimum, not from hover.
            iterations = max(iterations, ocp.config.rti_cold_iterations)
            w = ocp.cold_guess(x0)
            lam_x, lam_a = np.zeros(ocp.nw), np.zeros(ocp.ng)
        else:
            w = ocp.shift(self._w)
            lam_x = ocp.shift_stagewise(
                np.concatenate([self._lam_x, np.zeros(ocp.nu)]), ocp.nx + ocp.nu
            )[: ocp.nw]
            lam_a = ocp.shift_stagewise(self._lam_a, ocp.nx)
        lbw, ubw = ocp.bounds(x0)
        qp_iterations, status, success = 0, "", True
        for _ in range(iterations):
            h, g, a, gaps, _ = self._lin(w, p)
            gaps = np.asarray(gaps).ravel()
            sol = self._qp(
                h=h, g=g, a=a, lba=-gaps, uba=-gaps, lbx=lbw - w, ubx=ubw - w,
                x0=np.zeros(ocp.nw), lam_x0=lam_x, lam_a0=lam_a,
            )
            stats = self._qp.stats()
            status = str(stats.get("return_status", stats.get("success", "")))
            qp_iterations += int(stats.get("iter_count", stats.get("n_iter", 0)) or 0)
            dw = np.asarray(sol["x"]).ravel()
            success = bool(stats.get("success", status in _QP_OK)) and bool(np.all(np.isfinite(dw)))
            if not success:
                break
            w = w + dw
            lam_x = np.asarray(sol["lam_x"]).ravel()
            lam_a = np.asarray(sol["lam_a"]).ravel()
            if np.max(np.abs(dw)) < ocp.config.rti_step_tol:
                break
        # Clip the tiny bound violations an interior-point QP leaves (1e-9 and such).
        w[ocp.u_index] = np.clip(w[ocp.u_index], 0.0, 1.0)
        cost = float(ocp.cost_fn(w, p)) if success else float("nan")
        x_plan, u_plan = ocp.unpack(w)
        if success:
            self._w, self._lam_x, self._lam_a = w, lam_x, lam_a
        else:
            self.reset()
        return MpcSolution(
            u_plan=u_plan,
            x_plan=x_plan,
            solve_time_s=time.perf_counter() - start,
            iterations=qp_iterations,
            status=status,
            cost=cost,
            success=success,
        )
