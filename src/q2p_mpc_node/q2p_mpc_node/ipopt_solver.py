"""The same multiple-shooting problem solved to convergence by IPOPT (exact Hessian), warm-started
from the shifted previous primal-dual solution, iteration and time capped. The accuracy reference
for RTI: what the controller would do if there were time to converge every step."""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from . import codegen
from .solution import MpcSolution, Solver

# Not converged, but a finite plan from an iterate that is as good as the cap allowed.
_USABLE_STATUSES = {"Solved_To_Acceptable_Level", "Maximum_Iterations_Exceeded", "Maximum_WallTime_Exceeded"}


class IpoptSolver(Solver):
    name = "ipopt"

    def __init__(self, ocp, warm: bool = True):
        """warm=False: every solve is cold (the RTI's rescue), and the warm-start NLP (0.6 s to
        build) is not built."""
        super().__init__(ocp)
        cfg = ocp.config
        nlp = {"x": ocp.w_sym, "p": ocp.p_sym, "f": ocp.cost_sym, "g": ocp.gaps_sym}
        self._opts = {
            "print_time": False,
            "error_on_fail": False,
            "ipopt": {
                "print_level": 0,
                "sb": "yes",
                "tol": cfg.ipopt_tol,
                "max_iter": int(cfg.ipopt_max_iter),
                "max_wall_time": float(cfg.ipopt_max_time_s),
            },
        }
        self.cold_build = self._built("t2p_ipopt_cold", nlp, self._opts)
        self._warm = None
        self.reset()
        if not warm:
            return
        warm_opts = {**self._opts, "ipopt": {
            **self._opts["ipopt"],
            # Start from the given point and multipliers with little push into the interior.
            "warm_start_init_point": "yes",
            "warm_start_bound_push": 1e-9,
            "warm_start_mult_bound_push": 1e-9,
            "mu_init": 1e-6,
        }}
        self._warm = self._built("t2p_ipopt_warm", nlp, warm_opts)

    def _built(self, name: str, nlp: dict, opts: dict) -> codegen.BackgroundNlpBuild:
        """The nlpsol (one per problem and options), its compiled twin built in the background
        (codegen.BackgroundNlpBuild: the same numbers, a third of the time, once cached)."""
        ocp, cfg = self.ocp, self.ocp.config

        def build():
            key_fn = ocp.memo("nlp_key_function", lambda: ca.Function("t2p_nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]]),
                              persist=True)
            library = codegen.nlp_library_path(key_fn, name, repr(opts), cfg.cache_dir)
            return codegen.BackgroundNlpBuild(ca.nlpsol(name, "ipopt", nlp, opts), "ipopt", opts, library, cfg.codegen)

        return ocp.memo((name, repr(opts)), build)

    def reset(self) -> None:
        self._w = None
        self._lam_g = np.zeros(self.ocp.ng)
        self._lam_x = np.zeros(self.ocp.nw)

    def solve(self, x0_ned, reference_ned) -> MpcSolution:
        ocp = self.ocp
        start = time.perf_counter()
        x0 = ocp.model_state(x0_ned, self.motor_state)  # with the motor estimate (motor model)
        p = ocp.parameters(x0, reference_ned, self.disturbance, self.command_flown)
        lbw, ubw = ocp.bounds(x0, self.command_flown)
        if self._w is None or self._warm is None:
            solver, w0 = self.cold_build.get(), ocp.cold_guess(x0, self.disturbance)
            lam_g, lam_x = np.zeros(ocp.ng), np.zeros(ocp.nw)
        else:
            solver, w0 = self._warm.get(), ocp.shift(self._w, self.disturbance)
            lam_g = ocp.shift_stagewise(self._lam_g, ocp.nx)
            lam_x = ocp.shift_stagewise(
                np.concatenate([self._lam_x, np.zeros(ocp.nu)]), ocp.nx + ocp.nu
            )[: ocp.nw]
        w0[ocp.x_index[0]] = x0
        sol = solver(x0=w0, p=p, lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0, lam_g0=lam_g, lam_x0=lam_x)
        stats = solver.stats()
        w = np.asarray(sol["x"]).ravel()
        status = str(stats.get("return_status", ""))
        usable = bool(stats.get("success", False)) or status in _USABLE_STATUSES
        success = usable and bool(np.all(np.isfinite(w)))
        w[ocp.u_index] = np.clip(w[ocp.u_index], 0.0, 1.0)
        if success:
            self._w = w
            self._lam_g = np.asarray(sol["lam_g"]).ravel()
            self._lam_x = np.asarray(sol["lam_x"]).ravel()
        else:
            self.reset()
        x_plan, u_plan, motor_plan = ocp.unpack_plan(w)
        return MpcSolution(
            u_plan=u_plan,
            x_plan=x_plan,
            solve_time_s=time.perf_counter() - start,
            iterations=int(stats.get("iter_count", 0)),
            status=status,
            cost=float(sol["f"]),
            success=success,
            motor_plan=motor_plan,
        )
