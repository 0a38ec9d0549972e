"""Real-time iteration (RTI) with a Gauss-Newton Hessian: one convex QP per control step.

The cost is a sum of squares ||r(w)||^2, so H = J_r^T J_r is positive semi-definite by construction
(an exact-Hessian SQP is not, and diverges from off-reference starts with active bounds). Each step:
shift the previous solution (states, controls, multipliers) one interval, linearize the gaps and the
residual there, solve the QP in the step dw, take the full step. `rti_iterations > 1` repeats the
linearization until max|dw| < rti_step_tol (a Gauss-Newton SQP, used to measure convergence); a cold
start runs `rti_cold_iterations` of them. `rti_prepare_iterations > 0` iterates in the preparation
instead, on the problem the next step is predicted to be (the shifted plan's first state, the
reference one interval on): the feedback stays one QP, from a guess near that problem's optimum.

Divergence and rescue: a real-time iteration takes one full Gauss-Newton step per sample with no
globalization. From a target beyond the platform's envelope (a 40 m/s velocity reversal in 2 s,
the X8 after a full-aileron pulse of 1 s) the steps stop converging: the plan's shooting gaps grow
from < 0.05 to 6-900 within 0.2 s, its Euler angles go past 200 deg, and the QPs still "succeed"
while the quad flips (measured: q2p_bench.mpc_edge). Such a plan is not a solution of the
model at all, so each accepted iterate is checked (`diverged`: max nonlinear gap above
DIVERGED_GAP, a planned roll/pitch beyond the Euler singularity, or the zero-thrust trap of
STALLED_STEPS free-fall commands in a row) and, when it fails the check,
the step is re-solved to convergence by IPOPT from the feasible hover rollout of the measured
state (the same NLP); its optimum becomes the iteration's new warm start. Normal tracking never
trips the check (max gap <= 0.05 on the bench scenarios), so its cost there is the one gap
evaluation (~10 us compiled).

Preparation and feedback: a step is split the way acados' RTI splits it. `prepare()`
(right after the previous command is out) shifts the last solution and linearizes there: Hessian,
gap Jacobian and gaps, control bounds, the gradient of the cost terms of w alone; none of it needs
the new measured state or reference (x_0 is a variable fixed by bounds, the reference enters only
the tracking part of the gradient, whose Jacobian is constant). `solve(x0, reference)` is the
feedback: the x_0 bounds and the gradient updated (one small compiled function), the QP solved, the
plan returned. The latency that matters, state in -> command out, is the feedback's
(`MpcSolution.feedback_time_s`); `solve_time_s` is both phases. A solve without a prepare() before
it prepares first (same numbers: the preparation depends on the last solution only).

Speed: the QP layer is qp_backend's: by default HPIPM through its own C API on NumPy buffers that
the generated linearization writes into (no NumPy <-> DM conversion per step, workspaces kept, no
state boxes, x_0 eliminated); CasADi's conic interface for the other QP solvers. The iterate and
its multipliers are NumPy arrays, the shift an index array.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
from q2p_msgs_py.frames import YAW

from q2p_vehicle import compiled

from . import qp_backend, rescue
from .ocp import PITCH, ROLL, U_MAX, U_MIN
from .solution import MpcSolution, Solver

# A plan whose largest shooting gap exceeds this is not a solution of the model: the iteration
# diverges. Healthy real-time iterates stay below 0.05 (bench scenarios, 5 m offsets); the
# divergences measured jumped from 0.4 to 6.5 within one step, so 1.0 separates both with margin.
DIVERGED_GAP = 1.0
# Roll or pitch planned beyond this is past the ZYX Euler singularity: no flyable plan goes there.
DIVERGED_ANGLE_RAD = 0.5 * np.pi
# Every motor commanded (almost) zero for STALLED_STEPS steps in a row (0.2 s of free fall at 50 Hz)
# is the iteration's trap, not a plan: at u = 0 the attitude has no first-order effect on the
# position (force = R(att) T), so no Gauss-Newton step turns the quad back and the fixed point
# holds while the error grows (measured: 5 s of free fall at 60 deg of tilt after a full-aileron
# pulse of 1 s, cost x 7000). A legitimate dive that long only costs a converged solve.
STALLED_THRUST = 0.01
STALLED_STEPS = 10
RESCUE = "ipopt_rescue"
CONVERGE_ITERATIONS = 3  # SQP iterations of a solve after converge_next()

_QP_OPTIONS = {
    # HPIPM stalls on infinite bounds (free states): a large finite stand-in is exact here.
    # Mode "balance" for the cold SQP: "speed" and "speed_abs" save ~0.2 ms but their QPs failed
    # from the 5 m offset start of q2p_bench.mpc, and the failures cascaded. The warm
    # real-time steps use _WARM_QP_OPTIONS.
    "hpipm": {"inf": 1e6, "hpipm": {"iter_max": 100, "mode": "balance"}},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False, "max_iter": 200},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 4000}, "warm_start_primal": True},
    "piqp": {"piqp": {"verbose": False}},
    "daqp": {},
    "qpoases": {"printLevel": "none", "sparse": True},
    "proxqp": {"proxqp": {"eps_abs": 1e-7}},
    "highs": {"highs": {"output_flag": False}},
}
# The real-time steps' QPs (warm: a small step from the shifted optimum). HPIPM's "speed" mode
# (no iterative refinement, Cholesky only) takes 3 interior-point iterations where "balance" takes
# 4 and 4.0 M instructions per QP against 6.2 M (callgrind, a climbing-turn QP). From the cold
# start's large steps "speed" QPs failed (the 5 m offset), so the cold SQP keeps "balance"; the
# warm steps with "speed" gave the same RMSE to 5 digits and no failure on the three bench
# scenarios (pitch 0.06196, turn 0.05353, 5 m offset 0.89795 m).
_WARM_QP_OPTIONS = {"hpipm": {"hpipm": {"iter_max": 100, "mode": "speed"}}}


def _shift_function(ocp):
    """(w, lam_x, lam_a) -> the same one interval ahead (NumPy): stage k takes stage k+1's values,
    the last control and state are held (the last gap then opens; multiple shooting closes it in
    the next QP), the multipliers of the new last stage start at 0."""
    nx, nu, N = ocp.nx, ocp.nu, ocp.N
    src = np.empty(ocp.nw, dtype=int)
    src[ocp.x_index[:N].ravel()] = ocp.x_index[1:].ravel()
    src[ocp.x_index[N]] = ocp.x_index[N]
    src[ocp.u_index[: N - 1].ravel()] = ocp.u_index[1:].ravel()
    src[ocp.u_index[N - 1]] = ocp.u_index[N - 1]
    stride = nx + nu

    def shift(w, lam_x, lam_a):
        lam_x_new = np.zeros_like(lam_x)
        lam_x_new[:-stride] = lam_x[stride:]
        lam_a_new = np.zeros_like(lam_a)
        lam_a_new[:-nx] = lam_a[nx:]
        return w[src], lam_x_new, lam_a_new

    return shift


def _rti_functions(ocp) -> tuple:
    """(preparation, feedback, divergence check, Hessian and gap Jacobian sparsity) of the RTI on
    ocp: symbolic, built once per problem (Ocp.memo)."""
    cfg = ocp.config
    gaps, w, p, d = ocp.gaps_sym, ocp.w_sym, ocp.p_sym, ocp.d_sym
    tracking, own = ocp.tracking_sym, ocp.own_residual_sym
    # Gauss-Newton: J_r = [J_tracking; J_own]. J_tracking is a constant selection (ocp.py), so
    # neither the Hessian nor the constraint Jacobian sees the reference or the measured state:
    # they are the preparation's. The reference enters the gradient only, through
    # J_tracking^T r_tracking(w, p); x0 enters the bounds of the first node only.
    j_r = ca.vertcat(ocp.tracking_jacobian, ca.jacobian(own, w))
    # Levenberg-Marquardt damping: the position-only cost leaves attitude and rates nearly
    # free, so an undamped Gauss-Newton step trusts the linearization over large attitude
    # changes. The damping only shapes the steps: a fixed point (dw = 0) is the same optimum.
    hessian = ca.mtimes(j_r.T, j_r) + cfg.rti_damping * ca.SX.eye(ocp.nw)
    j_g = ca.jacobian(gaps, w)
    # Bounds of the step dw: 0 <= u + du <= 1, states free; x_0 + dx_0 = x0 (the feedback's).
    lbw = [-ca.inf] * ocp.nw
    ubw = [ca.inf] * ocp.nw
    for j in ocp.u_index.ravel():
        lbw[j], ubw[j] = U_MIN, U_MAX
    own_gradient = ca.mtimes(ca.jacobian(own, w).T, own)
    # The preparation linearizes with the disturbance estimate it is given (the OCP's parameter
    # block d, empty without the estimator): the one of the last solve, a control step old.
    prep = ca.Function(
        "t2p_rti_preparation",
        [w, d],
        [hessian, j_g, -gaps, ca.vertcat(*lbw) - w, ca.vertcat(*ubw) - w, own_gradient, ca.sumsqr(own)],
        ["w", "d"],
        ["h", "a", "lba", "lbx", "ubx", "g_own", "cost_own"],
        {"cse": True},
    )
    # The feedback: what the new x0 and reference change. Tiny (no derivative of the model).
    g_own, lbx_in, ubx_in, cost_own = (ca.SX.sym(n, m) for n, m in (
        ("g_own", ocp.nw), ("lbx", ocp.nw), ("ubx", ocp.nw), ("cost_own", 1)))
    x0_idx = ocp.x_index[0]
    assert list(x0_idx) == list(range(ocp.nx))  # x_0 leads w (HPIPM's stage order)
    dx0 = ocp.x0_sym - w[: ocp.nx]
    lbx_rest, ubx_rest = lbx_in[ocp.nx :], ubx_in[ocp.nx :]
    if ocp.bounds_first_change:
        # u_0 within max_command_step of the command flown now (a parameter: the feedback's).
        assert list(ocp.u_index[0]) == list(range(ocp.nx, ocp.nx + ocp.nu))  # u_0 follows x_0
        lb_u0, ub_u0 = ocp.first_control_bounds(ocp.u_now_sym, ca.fmax, ca.fmin)
        u0 = w[ocp.nx : ocp.nx + ocp.nu]
        lbx_rest = ca.vertcat(lb_u0 - u0, lbx_in[ocp.nx + ocp.nu :])
        ubx_rest = ca.vertcat(ub_u0 - u0, ubx_in[ocp.nx + ocp.nu :])
    feedback = ca.Function(
        "t2p_rti_feedback",
        [w, p, g_own, lbx_in, ubx_in, cost_own],
        [
            g_own + ca.mtimes(ocp.tracking_jacobian.T, tracking),
            ca.vertcat(dx0, lbx_rest),
            ca.vertcat(dx0, ubx_rest),
            cost_own + ca.sumsqr(tracking),
        ],
        ["w", "p", "g_own", "lbx_u", "ubx_u", "cost_own"],
        ["g", "lbx", "ubx", "cost"],
        {"cse": True},
    )
    # The check's gaps by stage (one interval function in a loop, not the horizon's straight-line
    # code: the same numbers, a twentieth of the code to fetch at each call).
    w_mx, d_mx = ca.MX.sym("w", ocp.nw), ca.MX.sym("d", ocp.nd)
    stage_x = ca.horzcat(*[w_mx[ocp.x_index[k].tolist()] for k in range(ocp.N + 1)])
    stage_u = ca.horzcat(*[w_mx[ocp.u_index[k].tolist()] for k in range(ocp.N)])
    gaps_mx = ocp.interval.map(ocp.N, "serial")(stage_x[:, :-1], stage_u, ca.repmat(d_mx, 1, ocp.N)) - stage_x[:, 1:]
    check = ca.Function(
        "t2p_rti_check",
        [w_mx, d_mx],
        [
            ca.mmax(ca.fabs(gaps_mx)),
            ca.mmax(ca.fabs(stage_x[[ROLL, PITCH], :])),
            ca.mmax(w_mx[ocp.u_index[0].tolist()]),
        ],
        ["w", "d"],
        ["max_gap", "max_angle", "max_first_thrust"],
    )
    return prep, feedback, check, hessian.sparsity(), j_g.sparsity()


class RtiSolver(Solver):
    name = "rti"

    def __init__(self, ocp, realtime: bool = False):
        """realtime: on the wall clock, a divergence restarts the iteration cold (rescue.py)."""
        super().__init__(ocp)
        cfg = ocp.config
        prep, feedback, check, h_sp, a_sp = ocp.memo("rti_functions", lambda: _rti_functions(ocp), persist=True)
        self.shift = _shift_function(ocp)
        self._h_sp, self._a_sp = h_sp, a_sp
        opts = dict(_QP_OPTIONS.get(cfg.qp_solver, {}))
        opts.setdefault("error_on_fail", False)
        # The cold SQP's QP (large steps from hover) keeps the robust options; the real-time steps'
        # (warm: a small step from the shifted optimum) take HPIPM's faster mode.
        warm_opts = dict(opts)
        if cfg.qp_solver in _WARM_QP_OPTIONS:
            warm_opts.update(_WARM_QP_OPTIONS[cfg.qp_solver])
        # The QP layer (qp_backend): HPIPM's C API on NumPy buffers, or CasADi's conic interface.
        # Public, as the rescuer and the shift are: the solver's parts, for tools and tests to inspect or wrap.
        self.backend = qp_backend.make_backend(ocp, prep, feedback, self._h_sp, self._a_sp, opts, warm_opts)
        self._check = compiled.DirectCall(check, cfg)
        from .ipopt_solver import IpoptSolver

        # Every rescue starts cold (from the hover rollout): no warm-start NLP.
        self.rescuer = IpoptSolver(ocp, warm=False)
        self.realtime = realtime
        self.rescues = 0  # control steps solved by the rescue (the iteration had diverged)
        self._d = self.disturbance
        # The estimate the next preparation linearizes with: the one of the last solve, whether
        # prepare() runs after that solve (the node) or inside the next one (a caller that never
        # calls it): the same numbers either way.
        self._d_prepare = self._d
        self.last_divergence = ""
        self.last_rescue_time_s = 0.0
        self.rescue_mode = cfg.rti_rescue  # "deferred" (rescue.py) or "inline"
        self._chatter = rescue.ChatterWatch()
        self._u0_index = ocp.u_index[0].tolist()
        self.reset()

    @property
    def warm_start(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(w, lam_x, lam_a) of the last accepted solution, the next step's start; None when cold."""
        return None if self._w is None else (self._w, self._lam_x, self._lam_a)

    def reset(self) -> None:
        self._failures_in_row = 0
        self._stalled_steps = 0
        self._w = None  # NumPy: the last accepted solution
        self._lam_x = np.zeros(self.ocp.nw)
        self._lam_a = np.zeros(self.ocp.ng)
        self._prepared = None  # (shifted guess, its multipliers, its QP data) for the next feedback
        self._prepare_time_s = 0.0
        self._pending_rescue = None  # (x0, reference, why): a divergence whose rescue is deferred
        self._converge_next = False
        self._last_reference = None  # the last feedback's reference (the preparation's prediction)
        if hasattr(self, "_chatter"):
            self._chatter.reset()

    def prepare(self) -> None:
        """The preparation of the next control step, from the last accepted solution alone (no new
        state, no new reference): shift it one interval, linearize there. Runs right after the
        previous command is out; a cold solver has nothing to prepare (its first solve is an SQP)."""
        start = time.perf_counter()
        if self._pending_rescue is not None:
            self._run_deferred_rescue()
        if self._w is None or self._prepared is not None:
            return
        w, lam_x, lam_a = self._pre_iterate(*self.shift(self._w, self._lam_x, self._lam_a))
        self._prepared = (w, lam_x, lam_a, self.backend.linearize(w, self._d_prepare))
        self._prepare_time_s = time.perf_counter() - start

    def _pre_iterate(self, w, lam_x, lam_a):
        """rti_prepare_iterations Gauss-Newton steps from the shifted guess on the problem the next
        feedback is predicted to solve: x0 the guess's first state (the plan's next state), the
        last reference one interval on (its last node held), this command as the one flown. The
        feedback then fixes x0 and the reference that do arrive. A failed or non-finite step is
        dropped (the preparation linearizes where the last good iterate is, as the plain RTI)."""
        ocp = self.ocp
        iterations = int(ocp.config.rti_prepare_iterations)
        if iterations == 0 or self._last_reference is None:
            return w, lam_x, lam_a
        reference = np.vstack([self._last_reference[1:], self._last_reference[-1:]])
        p = ocp.parameters(w[ocp.x_index[0]], reference, self._d_prepare, self.command_flown)
        for _ in range(iterations):
            step = self.backend.solve(self.backend.linearize(w, self._d_prepare), w, p, lam_x, lam_a, warm=True)
            if not step.success or not np.all(np.isfinite(step.dw)):
                break
            w, lam_x, lam_a = w + step.dw, step.lam_x, step.lam_a
            if float(np.max(np.abs(step.dw))) < ocp.config.rti_step_tol:
                break
        return w, lam_x, lam_a

    def converge_next(self) -> None:
        self._converge_next = True

    def set_disturbance(self, disturbance) -> None:
        super().set_disturbance(disturbance)
        self._d = self.disturbance

    @property
    def warm(self) -> bool:
        return self._w is not None

    def diverged(self, w) -> str:
        """Why the iterate w is not a plan of the model ("" when it is one). Called once per
        accepted iterate: it counts the steps in a row whose first control is a free fall."""
        self._check.inputs[0][:] = w
        self._check.inputs[1][:] = self._d
        max_gap, max_angle, max_thrust = (float(v[0]) for v in self._check())
        if not (np.isfinite(max_gap) and np.isfinite(max_angle) and np.isfinite(max_thrust)):
            return "non-finite plan"
        if max_gap > DIVERGED_GAP:
            return f"shooting gap {max_gap:.3g} > {DIVERGED_GAP}"
        if max_angle > DIVERGED_ANGLE_RAD:
            return f"planned roll/pitch {np.degrees(max_angle):.0f} deg past the Euler singularity"
        self._stalled_steps = self._stalled_steps + 1 if max_thrust < STALLED_THRUST else 0
        if self._stalled_steps >= STALLED_STEPS:
            return f"every motor below {STALLED_THRUST} for {self._stalled_steps} steps (zero-thrust trap)"
        return self._chatter.update(np.asarray(w[self._u0_index]))

    def _run_deferred_rescue(self) -> None:
        """The rescue of the divergence the last feedback held its plan for (rescue.py)."""
        x0, reference_ned, why, disturbance = self._pending_rescue
        self._pending_rescue = None
        self._prepared = None
        if self.realtime:
            rescue.restart_cold(self, why)
            return
        self._rescue(x0, reference_ned, why, time.perf_counter(), 0.0, disturbance)

    def _rescue(self, x0, reference_ned, why: str, start: float, prepare_time_s: float,
                disturbance=None) -> MpcSolution:
        """The step re-solved to convergence from the hover rollout of x0 (a feasible guess), with
        the disturbance estimate of the step that diverged (default: the current one)."""
        self.rescues += 1
        self.last_divergence = why
        self._stalled_steps = 0
        self.rescuer.reset()
        self.rescuer.set_disturbance(self.disturbance if disturbance is None else disturbance)
        self.rescuer.set_command_flown(self.command_flown)
        solution = self.rescuer.solve(x0, reference_ned)
        if solution.success:
            self._w = self.ocp.pack(self.ocp.join(solution.x_plan, solution.motor_plan), solution.u_plan)
            self._lam_x = np.zeros(self.ocp.nw)
            self._lam_a = np.zeros(self.ocp.ng)
            self._failures_in_row = 0
        else:
            self.reset()
        solution.status = f"{RESCUE} ({why}): {solution.status}"
        solution.feedback_time_s = time.perf_counter() - start
        self.last_rescue_time_s = solution.feedback_time_s
        solution.solve_time_s = prepare_time_s + solution.feedback_time_s
        return solution

    def solve(self, x0_ned, reference_ned) -> MpcSolution:
        """The feedback: the prepared QP with the new x0 and reference, solved; the plan from x0.
        Unprepared (a cold start, or nobody called prepare), it prepares first."""
        try:
            return self._solve(x0_ned, reference_ned)
        finally:
            self._d_prepare = self._d  # this solve's estimate: the next preparation's

    def _solve(self, x0_ned, reference_ned) -> MpcSolution:
        ocp, cfg = self.ocp, self.ocp.config
        start = time.perf_counter()
        # The model's x0 (a copy: its yaw may be re-branched below): the measured 12-state and the
        # motor estimate (the motor model's; a rescue's x0 is a model state already).
        x0 = ocp.model_state(x0_ned, self.motor_state)
        if self._pending_rescue is not None:
            self._run_deferred_rescue()  # nobody prepared since the divergence: here, then
        iterations = cfg.rti_iterations
        if self._converge_next:
            # After a plan that did not go out (the node's real-time cold start): one real-time
            # iterate from that plan shifted by an interval the held platform never flew left
            # shooting gaps of 1-3 (real_flight in real time), a divergence; a few SQP iterations
            # close them. Few: this command starts the platform and the replay, and the target's
            # reference stays held until it arrives (30 iterations made it 50-70 ms old).
            iterations = max(iterations, CONVERGE_ITERATIONS)
            self._converge_next = False
        if self._w is None:
            # A cold start has no previous solution to stay close to: converge it (SQP) once, so
            # the real-time iterations that follow start from an optimum, not from hover.
            iterations = max(iterations, cfg.rti_cold_iterations)
            w, lam_x, lam_a = ocp.cold_guess(x0, self.disturbance), np.zeros(ocp.nw), np.zeros(ocp.ng)
            prepared, prepare_time_s = None, 0.0
        else:
            if self._prepared is None:
                self.prepare()  # inside this solve: its time is part of the feedback's
                prepare_time_s = 0.0
            else:
                prepare_time_s = self._prepare_time_s
            w, lam_x, lam_a, prepared = self._prepared
            # Odometry wraps yaw into [-pi, pi); the guess is continuous. Where the heading crosses
            # +-pi the fixed x_0 would sit 2 pi from the guess, and the Gauss-Newton step would try to
            # turn the quad once around in one interval (it flipped the quad 25 s into a real-time
            # real_flight run). The model and the wrapped cost are 2 pi-periodic in yaw: x0's yaw is
            # taken on the guess's branch, exactly the same problem.
            guess_yaw = float(w[YAW])  # the guess's x_0 (x_0 leads w)
            x0[YAW] = guess_yaw + np.arctan2(np.sin(x0[YAW] - guess_yaw), np.cos(x0[YAW] - guess_yaw))
        self._prepared = None  # used now: the next step needs a preparation of its own
        p = ocp.parameters(x0, reference_ned, self.disturbance, self.command_flown)
        self._last_reference = np.asarray(reference_ned, dtype=float)  # the preparation's prediction
        start_point = (w, lam_x, lam_a)
        qp_iterations, status, cost, accepted = 0, "", float("nan"), 0
        for i in range(iterations):
            linearized = prepared if i == 0 and prepared is not None else self.backend.linearize(w, self._d)
            step = self.backend.solve(linearized, w, p, lam_x, lam_a, warm=prepared is not None)
            status = step.status
            qp_iterations += step.iterations
            if not step.success:
                if accepted:
                    # An SQP (cold start) keeps the iterate of its last good QP: a valid plan.
                    status = f"{accepted} of {iterations} SQP iterations, then QP status {status}"
                break
            accepted += 1
            w = w + step.dw
            lam_x, lam_a = step.lam_x, step.lam_a
            cost = step.cost  # at the linearization point (acados reports the same)
            if iterations > 1 and float(np.max(np.abs(step.dw))) < cfg.rti_step_tol:
                break
        if accepted > 0:
            # Before the command goes out: a diverged iterate's first control is no command to
            # fly, and the check is one compiled function of the iterate (~10 us).
            why = self.diverged(w)
            if why:
                if self.rescue_mode == "inline":
                    return self._rescue(x0, reference_ned, why, start, prepare_time_s)
                return rescue.hold_and_defer(self, start_point[0], x0, reference_ned, why, start, prepare_time_s)
        w_np = np.array(w, dtype=float).ravel()  # a copy: the clip below must not touch the warm start
        success = accepted > 0 and bool(np.all(np.isfinite(w_np)))
        # Clip the tiny bound violations an interior-point QP leaves (1e-9 and such).
        w_np[ocp.u_index] = np.clip(w_np[ocp.u_index], U_MIN, U_MAX)
        x_plan, u_plan, motor_plan = ocp.unpack_plan(w_np)
        if success:
            self._w, self._lam_x, self._lam_a = w, lam_x, lam_a
            self._failures_in_row = 0
        elif self._w is not None and self._failures_in_row == 0:
            # One failed QP: keep the shifted previous solution (so the next shift stays aligned
            # with time) and retry from it; a second failure in a row starts cold.
            self._w, self._lam_x, self._lam_a = start_point
            self._failures_in_row = 1
        else:
            self.reset()
        feedback_time_s = time.perf_counter() - start
        return MpcSolution(
            u_plan=u_plan,
            x_plan=x_plan,
            solve_time_s=prepare_time_s + feedback_time_s,
            iterations=qp_iterations,
            status=status,
            cost=cost,
            success=success,
            feedback_time_s=feedback_time_s,
            motor_plan=motor_plan,
        )
