"""The optimal control problem of the t2p-MPC, described once; the solvers only consume it.

Multiple shooting over N intervals of dt = T/N with RK4 on the platform dynamics of q2p_vehicle
(NED/FRD 12-state, u = 4 motor thrust fractions). With motor_time_constant_s > 0 the model state
is the 12-state followed by the 4 achieved thrust fractions y (dy/dt = (u - y) / tau, the platform
flying y), u the commanded fractions: nx = nx_ref + nm, nx_ref = 12 the state of the reference,
the cost and the plan that goes out, nm = 4 (0 without the motor model: the problem as before).
Decision vector w interleaves the stages the way
a structure-exploiting QP solver (HPIPM) expects: w = [x_0, u_0, x_1, u_1, ..., x_{N-1}, u_{N-1}, x_N].
Parameter vector p = [x0 (nx), reference x_ref_0..x_ref_N ((N+1)*12, row-major), the command flown
now (nc: 4 with command_change_weight > 0 or a max_command_step, else 0), d (nd)], d the
estimated disturbance the model predicts with (q2p_mpc_node.disturbance; nd = 6 with
estimate_disturbance, else 0: the block is empty and the problem the paper's), held over the horizon.

The cost is a sum of squares ||r(w, p)||^2 (so Gauss-Newton is exact up to curvature of r):
  - state:  sqrt(w_x) * (x_k - x_ref_k), k = 1..N (x_0 is fixed), angle errors wrapped;
  - thrust: sqrt(w_T) * (u_k - u_ref), u_ref = T_hover ("hover") or 0 (the paper's literal cost);
  - rates:  sqrt(w_rate) * (p, q, r)_k: a small regularization of the free tail attitude;
  - tilt:   sqrt(w_tilt) * deadzone(roll_k, pitch_k; max_tilt): the soft Euler-singularity bound.
Constraints: the shooting gaps F(x_k, u_k) - x_{k+1} = 0, x_0 = x0 (as bounds), 0 <= u <= 1, and
|u_0 - the command flown now| <= max_command_step (as bounds; config.max_command_step: the
command rate bound over the time to the next command).
"""

from __future__ import annotations

import functools
import json

import casadi as ca
import numpy as np

import q2p_msgs_py
import q2p_vehicle
from q2p_msgs_py import frames
from q2p_vehicle import compiled

from .config import CONTROL_SIZE, STATE_SIZE, MpcConfig

ANGLE_INDICES = (frames.ROLL, frames.PITCH, frames.YAW)
ROLL, PITCH = frames.ROLL, frames.PITCH
U_MIN, U_MAX = 0.0, 1.0


def _load_platform(params, dynamics, with_disturbance: bool):
    """The platform model: casadi_dynamics from q2p_vehicle unless one is injected (tests of the
    solver plumbing), and the generic RK4 step."""
    from q2p_vehicle.dynamics import rk4_step

    if dynamics is None:
        from q2p_vehicle.dynamics import casadi_dynamics

        dynamics = casadi_dynamics(params, with_disturbance=with_disturbance)
    return dynamics, rk4_step


def with_motors(dynamics: ca.Function, tau_s: float, nd: int) -> ca.Function:
    """The platform dynamics with a first-order lag on each motor: state [x (12), y (4)], the
    platform flies the achieved fractions y, and dy/dt = (u - y) / tau (the sim's thrust lag)."""
    x = ca.SX.sym("x", STATE_SIZE + CONTROL_SIZE)
    u = ca.SX.sym("u", CONTROL_SIZE)
    d = [ca.SX.sym("d", nd)] if nd else []
    y = x[STATE_SIZE:]
    xdot = ca.vertcat(dynamics(x[:STATE_SIZE], y, *d), (u - y) / tau_s)
    return ca.Function("quad_motor_dynamics", [x, u, *d], [xdot])


def _wrap(angle):
    return ca.atan2(ca.sin(angle), ca.cos(angle))


def _deadzone(value, bound):
    return ca.fmax(value - bound, 0.0) + ca.fmin(value + bound, 0.0)


@functools.cache
def _sources_digest() -> str:
    """The code that builds a problem: this package, the vehicle model, the frames."""
    import q2p_mpc_node

    return compiled.source_digest(q2p_mpc_node, q2p_vehicle, q2p_msgs_py)


def problem_key(config: MpcConfig, params) -> str:
    """What names one problem: its config, its vehicle, the casadi version and the code that builds it."""
    return " ".join((json.dumps(config.to_dict(), sort_keys=True, default=str), repr(params), ca.__version__,
                     _sources_digest()))


class Ocp:
    """Symbolic pieces and index maps of one problem (one config + one vehicle)."""

    def __init__(self, config: MpcConfig, params, dynamics: ca.Function | None = None):
        self.config = config
        self.params = params
        self._memo: dict = {}
        # None with an injected dynamics: nothing built on it is kept on disk (memo's persist).
        self.problem_key = problem_key(config, params) if dynamics is None else None
        self.nu, self.N = CONTROL_SIZE, int(config.nodes)
        self.motor_time_constant_s = float(config.motor_time_constant_s)
        # The model state: the 12-state of the reference and the plan, then nm motor states.
        self.nx_ref = STATE_SIZE
        self.nm = CONTROL_SIZE if self.motor_time_constant_s > 0.0 else 0
        self.nx = self.nx_ref + self.nm
        self.dt_s = config.dt_s
        from q2p_vehicle.dynamics import DISTURBANCE_SIZE

        self.nd = DISTURBANCE_SIZE if config.estimate_disturbance else 0
        self.platform_dynamics, rk4_step = _load_platform(params, dynamics, self.nd > 0)
        self.dynamics = self.platform_dynamics
        if self.nm:
            self.dynamics = with_motors(self.platform_dynamics, self.motor_time_constant_s, self.nd)
        self.u_hover = float(params.hover_fraction)
        self.u_ref = self.u_hover if config.thrust_cost == "hover" else 0.0

        nx, nu, N = self.nx, self.nu, self.N
        nr = self.nx_ref
        stride = nx + nu
        # The command flown now, when its change is weighed (config.command_change_weight) or
        # bounded (config.max_command_step).
        self.max_command_step = config.max_command_step
        self.nc = nu if config.command_change_weight > 0.0 or self.bounds_first_change else 0
        self.nw = (N + 1) * nx + N * nu
        self.np = nx + (N + 1) * nr + self.nc + self.nd
        self.ng = N * nx
        self.x_index = np.array([[k * stride + i for i in range(nx)] for k in range(N + 1)])
        self.u_index = np.array([[k * stride + nx + i for i in range(nu)] for k in range(N)])

        # One shooting interval: rk4_substeps RK4 steps under a zero-order-hold control (and the
        # disturbance held: d is empty without the estimator).
        x, u, d = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("d", self.nd)
        h = self.dt_s / config.rk4_substeps
        f = self.dynamics if self.nd == 0 else (lambda x_, u_: self.dynamics(x_, u_, d))
        x_next = x
        for _ in range(config.rk4_substeps):
            x_next = rk4_step(f, x_next, u, h)
        self.interval = ca.Function("rk4_interval", [x, u, d], [x_next], ["x", "u", "d"], ["x_next"])

        w, p = ca.SX.sym("w", self.nw), ca.SX.sym("p", self.np)
        xs = [w[self.x_index[k]] for k in range(N + 1)]
        us = [w[self.u_index[k]] for k in range(N)]
        x0 = p[:nx]
        refs = [p[nx + k * nr : nx + (k + 1) * nr] for k in range(N + 1)]
        u_now = p[nx + (N + 1) * nr : nx + (N + 1) * nr + self.nc]
        self.u_now_sym = u_now
        # The disturbance block, the last of p (an SX slice of p is itself a valid function input).
        self.d_sym = p[self.np - self.nd :]
        residual = self._residual(xs, us, refs, u_now)
        gaps = ca.vertcat(*[self.interval(xs[k], us[k], self.d_sym) - xs[k + 1] for k in range(N)])
        self.w_sym, self.p_sym = w, p
        self.residual_sym, self.gaps_sym = residual, gaps
        # The residual in two parts, for a real-time iteration split into preparation and feedback:
        # the tracking part (the only one that sees the reference and the command flown now) and
        # the rest (of w alone). tracking_sym = sqrt(w_x) (x_k - x_ref_k), angles wrapped, and
        # sqrt(w_c) (u_0 - u_now); its Jacobian in w is the constant selection tracking_jacobian
        # (d wrap(e) / de = 1).
        self.tracking_sym = self._tracking_residual(xs, us, refs, u_now)
        self.own_residual_sym = self._own_residual(xs, us)
        self.tracking_jacobian = ca.jacobian(self._tracking_residual(xs, us, None, None), w)
        self.cost_sym = ca.sumsqr(residual)
        self.x0_sym = x0

        # Single shooting (the paper's formulation): states are a function of the controls.
        u_flat = ca.SX.sym("u_flat", N * nu)
        us_ss = [u_flat[k * nu : (k + 1) * nu] for k in range(N)]
        xs_ss = [x0]
        for k in range(N):
            xs_ss.append(self.interval(xs_ss[-1], us_ss[k], self.d_sym))
        cost_ss = ca.sumsqr(self._residual(xs_ss, us_ss, refs, u_now))
        self.rollout = ca.Function(
            "rollout", [x0, u_flat, self.d_sym], [ca.horzcat(*xs_ss).T], ["x0", "u", "d"], ["x"]
        )
        self.single_shooting_cost = ca.Function(
            "ss_cost", [u_flat, p], [cost_ss, ca.gradient(cost_ss, u_flat)], ["u", "p"], ["cost", "grad"]
        )
        self.cost_fn = ca.Function("cost", [w, p], [self.cost_sym], ["w", "p"], ["cost"])

    # --- the cost, once ---------------------------------------------------------------------

    def memo(self, key, build, persist: bool = False):
        """What build() makes of this problem alone (a solver's CasADi functions), built once:
        solvers on one Ocp share it. Building them costs seconds (an RTI solver 4-5 s); the
        functions are pure, so sharing them changes no number. persist: functions and
        sparsities only, also kept on disk for the next process (compiled.built_once) when the
        problem is the vehicle model's (an injected dynamics has no key)."""
        if key not in self._memo:
            if persist and self.problem_key is not None:
                self._memo[key] = compiled.built_once(f"{self.problem_key} {key!r}", build, self.config.cache_dir)
            else:
                self._memo[key] = build()
        return self._memo[key]
    def _residual(self, xs, us, refs, u_now):
        return ca.vertcat(self._tracking_residual(xs, us, refs, u_now), self._own_residual(xs, us))

    def _tracking_residual(self, xs, us, refs, u_now):
        """sqrt(w_x) (x_k - x_ref_k), k = 1..N, angle errors wrapped, then sqrt(w_c) (u_0 - u_now)
        with the command change weighed; refs None: sqrt(w_x) x_k and sqrt(w_c) u_0 (the same
        Jacobian in w: wrap(e) has slope 1)."""
        parts = []
        weights = np.asarray(self.config.state_weights)
        active = [i for i in range(self.nx_ref) if weights[i] > 0.0]
        sqrt_w = np.sqrt(weights)
        for k in range(1, self.N + 1):
            if refs is None:
                parts.extend(sqrt_w[i] * xs[k][i] for i in active)
                continue
            err = xs[k][: self.nx_ref] - refs[k]
            for i in active:
                e = _wrap(err[i]) if i in ANGLE_INDICES else err[i]
                parts.append(sqrt_w[i] * e)
        if self.config.command_change_weight > 0.0:
            change = us[0] if refs is None else us[0] - u_now
            parts.append(np.sqrt(self.config.command_change_weight) * change)
        return ca.vertcat(*parts)

    def _own_residual(self, xs, us):
        """The cost terms of w alone: thrust, rates, tilt."""
        cfg = self.config
        parts = []
        if cfg.thrust_weight > 0.0:
            for k in range(self.N):
                parts.append(np.sqrt(cfg.thrust_weight) * (us[k] - self.u_ref))
        if cfg.rate_weight > 0.0:
            for k in range(1, self.N + 1):
                parts.append(np.sqrt(cfg.rate_weight) * xs[k][frames.RATES_BODY])
        if cfg.tilt_weight > 0.0:
            for k in range(1, self.N + 1):
                for i in (ROLL, PITCH):
                    parts.append(np.sqrt(cfg.tilt_weight) * _deadzone(xs[k][i], cfg.max_tilt_rad))
        return ca.vertcat(*parts)

    # --- numeric helpers ------------------------------------------------------------------------
    def disturbance(self, disturbance=None) -> np.ndarray:
        """The (nd,) disturbance block of p: the given estimate, zeros when there is none."""
        if self.nd == 0 or disturbance is None:
            return np.zeros(self.nd)
        d = np.asarray(disturbance, dtype=float).reshape(self.nd)
        if not np.all(np.isfinite(d)):
            raise ValueError("the disturbance estimate is not finite")
        return d

    def parameters(self, x0_ned: np.ndarray, reference_ned: np.ndarray, disturbance=None,
                   command_now=None) -> np.ndarray:
        """p (the one place it is laid out): [x0 (model state, nx), reference rows, the command
        flown now (nc: with the command change weighed; None: hover), disturbance]."""
        x0 = np.asarray(x0_ned, dtype=float).reshape(self.nx)
        ref = np.asarray(reference_ned, dtype=float)
        if ref.shape != (self.N + 1, self.nx_ref):
            raise ValueError(f"reference must be ({self.N + 1}, {self.nx_ref}), got {ref.shape}")
        return np.concatenate([x0, ref.ravel(), self.command_now(command_now), self.disturbance(disturbance)])

    def command_now(self, command=None) -> np.ndarray:
        """The (nc,) command block of p: the command flown now, hover when there is none."""
        if self.nc == 0:
            return np.zeros(0)
        u = np.full(self.nc, self.u_hover) if command is None else np.asarray(command, dtype=float).reshape(self.nc)
        if not np.all(np.isfinite(u)):
            raise ValueError("the command flown now is not finite")
        return u

    def hover_motors(self) -> np.ndarray:
        """(nm,) motor states at hover thrust (the seed of the motor estimate)."""
        return np.full(self.nm, self.u_hover)

    def model_state(self, x0_ned, motor_state=None) -> np.ndarray:
        """The model's x0 (nx,): a measured 12-state with the motor states appended (the given
        estimate, hover without one), or an x0 that is already a model state (a rescue's)."""
        x0 = np.asarray(x0_ned, dtype=float).ravel()
        if x0.size == self.nx:
            return x0.copy()
        if x0.size != self.nx_ref:
            raise ValueError(f"x0 must have {self.nx_ref} or {self.nx} entries, got {x0.size}")
        y = self.hover_motors() if motor_state is None else np.asarray(motor_state, dtype=float).reshape(self.nm)
        return np.concatenate([x0, y])

    def split(self, x_model: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(N+1, nx) model states -> the (N+1, 12) plan and the (N+1, nm) motor states (None
        without the motor model)."""
        x_model = np.asarray(x_model)
        return x_model[:, : self.nx_ref], (x_model[:, self.nx_ref :] if self.nm else None)

    def join(self, x_plan: np.ndarray, motor_plan: np.ndarray | None) -> np.ndarray:
        """split's inverse."""
        return np.asarray(x_plan) if not self.nm else np.hstack([x_plan, motor_plan])

    def pack(self, x_plan: np.ndarray, u_plan: np.ndarray) -> np.ndarray:
        w = np.empty(self.nw)
        w[self.x_index] = x_plan
        w[self.u_index] = u_plan
        return w

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = np.asarray(w, dtype=float).ravel()
        return w[self.x_index], w[self.u_index]

    def unpack_plan(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(x_plan (N+1, 12), u_plan (N, 4), motor_plan (N+1, nm) or None) of a solution w."""
        x_model, u_plan = self.unpack(w)
        x_plan, motor_plan = self.split(x_model)
        return x_plan, u_plan, motor_plan

    def hover_controls(self) -> np.ndarray:
        return np.full((self.N, self.nu), self.u_hover)

    def simulate(self, x0_ned: np.ndarray, u_plan: np.ndarray, disturbance=None) -> np.ndarray:
        """(N+1, nx) states of the model under u_plan from the model state x0."""
        d = self.disturbance(disturbance)
        return np.asarray(self.rollout(x0_ned, np.asarray(u_plan, dtype=float).ravel(), d))

    def cold_guess(self, x0_ned: np.ndarray, disturbance=None) -> np.ndarray:
        """w from hover thrust rolled out from x0: gap-free, so the first QP only has to steer."""
        u = self.hover_controls()
        return self.pack(self.simulate(x0_ned, u, disturbance), u)

    def shift(self, w: np.ndarray, disturbance=None) -> np.ndarray:
        """The previous solution moved one interval ahead (the last control held, the last state
        extended by the model) as the warm start of the next control step."""
        x_plan, u_plan = self.unpack(w)
        u_new = np.vstack([u_plan[1:], u_plan[-1:]])
        x_last = np.asarray(self.interval(x_plan[-1], u_plan[-1], self.disturbance(disturbance))).ravel()
        x_new = np.vstack([x_plan[1:], x_last])
        return self.pack(x_new, u_new)

    def shift_stagewise(self, values: np.ndarray, stage_size: int) -> np.ndarray:
        """Shifts a per-stage vector (e.g. gap multipliers, N blocks of stage_size) by one block."""
        v = np.asarray(values, dtype=float).reshape(-1, stage_size)
        return np.vstack([v[1:], v[-1:]]).ravel()

    @property
    def bounds_first_change(self) -> bool:
        """Whether u_0 is bounded to within max_command_step of the command flown now."""
        return self.max_command_step is not None

    def first_control_bounds(self, command_now, fmax=np.maximum, fmin=np.minimum):
        """(lower, upper) of u_0: the motor range, within max_command_step of command_now (the
        command block of p, numbers or its CasADi symbol with fmax=ca.fmax, fmin=ca.fmin)."""
        if not self.bounds_first_change:
            return U_MIN, U_MAX
        step = self.max_command_step
        return fmax(command_now - step, U_MIN), fmin(command_now + step, U_MAX)

    def bounds(self, x0_ned: np.ndarray, command_now=None) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on w: x_0 fixed to x0, controls in [0, 1] (u_0 within max_command_step of the
        command flown now, None: hover), other states free."""
        lbw = np.full(self.nw, -np.inf)
        ubw = np.full(self.nw, np.inf)
        lbw[self.x_index[0]] = ubw[self.x_index[0]] = np.asarray(x0_ned, dtype=float)
        lbw[self.u_index] = U_MIN
        ubw[self.u_index] = U_MAX
        lbw[self.u_index[0]], ubw[self.u_index[0]] = self.first_control_bounds(self.command_now(command_now))
        return lbw, ubw

    def position_rmse_m(self, x_plan: np.ndarray, reference_ned: np.ndarray) -> float:
        err = np.asarray(x_plan)[:, :3] - np.asarray(reference_ned)[:, :3]
        return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
