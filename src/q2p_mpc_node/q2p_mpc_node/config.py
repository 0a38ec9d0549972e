"""MpcConfig: every tunable of the t2p-MPC as plain data (no ROS, no CasADi).

The node declares one ROS parameter per field (same names), so a YAML block configures the core and
the node alike. Defaults are the paper's problem (T = 1 s, position-only state cost, thrust weight
0.5) with the unbiased thrust cost and the real-time-iteration solver.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

from q2p_msgs_py.frames import STATE_SIZE
from q2p_msgs_py.params import param_field

NODE_NAME = "mpc"  # the node's name: its section in a parameter file

CONTROL_SIZE = 4
# The paper's w_x: position error only.
PAPER_STATE_WEIGHTS = (1.0, 1.0, 1.0) + (0.0,) * 9

SOLVERS = ("rti", "ipopt", "slsqp")
# "hover": 0.5 * sum (T_i - T_hover)^2, no steady-state bias; "paper": the literal 0.5 * sum T_i^2.
THRUST_COSTS = ("hover", "paper")
# QP solvers of the casadi wheel that take the sparse multiple-shooting QP as it is.
QP_SOLVERS = ("hpipm", "qrqp", "osqp", "piqp", "daqp", "qpoases", "proxqp", "highs")
# "numpy_fd": the paper's method literally (numeric model in NumPy, finite-difference gradients);
# "casadi_exact": the same SLSQP with a compiled cost and its exact gradient (a stronger baseline).
SLSQP_BACKENDS = ("numpy_fd", "casadi_exact")
RTI_RESCUES = ("deferred", "inline")
# mpc_node's default control_rate_hz (the sim profile's 50 Hz: one command per 20 ms tick).
CONTROL_RATE_HZ = 50.0


@dataclass(frozen=True)
class MpcConfig:
    # Every field is also an mpc_node ROS parameter (param_field: its description, range, choices).
    horizon_s: float = param_field(1.0, "prediction horizon T [s]", 0.05, 10.0)
    nodes: int = param_field(
        20, "shooting intervals N over the horizon (command and plan have N and N+1 points)", 2, 200
    )
    # RK4 steps per shooting interval (T/N = 50 ms is well inside RK4's range)
    rk4_substeps: int = param_field(1, "RK4 steps per shooting interval", 1, 20)
    state_weights: tuple[float, ...] = param_field(
        PAPER_STATE_WEIGHTS, "w_x of the 12-state error, NED/FRD order [n e d u v w roll pitch yaw p q r]"
    )
    thrust_weight: float = param_field(0.5, "weight of the thrust cost", 0.0, 1e3)
    thrust_cost: str = param_field(
        "hover", "hover: 0.5*sum (T_i - T_hover)^2 (no bias); paper: 0.5*sum T_i^2", choices=THRUST_COSTS
    )
    # Soft bound on |roll| and |pitch|: the ZYX Euler model is singular at 90 deg of pitch, so the
    # plan is pushed back (quadratic penalty beyond the bound) instead of being hard-constrained,
    # which could make the QP infeasible from an upset start. 0.8 rad (46 deg) stays inside what a
    # thrust-to-weight-2 quad can hold level (60 deg); at 1.0-1.2 rad the position-only cost lets
    # the tail of a real-time-iteration plan chatter on the bound (measured in the climbing turn).
    max_tilt_rad: float = param_field(0.8, "soft bound on |roll| and |pitch| [rad]", 0.01, 1.57)
    tilt_weight: float = param_field(1000.0, "weight of the squared tilt beyond max_tilt_rad", 0.0, 1e6)
    # Regularization: rate_weight * |(p, q, r)|^2 per node. The paper's position-only cost leaves the
    # attitude nearly free (most of all in the tail of the horizon), and a solver that takes one
    # step per sample (RTI) then plans roll rates of 5 rad/s from a lateral offset, its QPs get
    # ill-conditioned and fail. Measured (RTI, 5 kinematic 5 m offsets of a climbing turn): 143
    # failed solves at 0.01, 80 at 0.03, none at 0.1; the X8 tracking RMSE moves from 0.051 to
    # 0.062 m (pitch disturbance). Every solver optimises the same cost.
    rate_weight: float = param_field(0.1, "weight of |body rates|^2 (regularizes the free tail attitude)", 0.0, 1e3)
    # At the envelope's edge the real-time iteration's first control jumped between the
    # motor bounds from one step to the next (bang-bang chatter). This weighs the change of the
    # first control from the command flown now (a parameter of the problem, stage 0 only: the
    # structure of the QP is unchanged). 0: the problem without it.
    command_change_weight: float = param_field(
        0.0, "weight of |u_0 - the command flown now|^2 (damps step-to-step jumps of the motors)", 0.0, 1e3
    )
    # The weight alone left the first control jumping across the motor range at the
    # envelope's edge (2-3.6 % of the steps in 5 cells). A bound on the first control's change
    # from the command flown now (a box on u_0, from a parameter of the problem: the QP's structure
    # is unchanged, and it is always feasible, the command flown being inside [0, 1]), taken over
    # the time to the next command: 25 /s is about what a rotor of 30-50 ms follows anyway.
    max_command_rate_per_s: float = param_field(
        0.0, "largest rate of change of a motor command, from the one flown now to the next [1/s] (0: none)",
        0.0, 1e4,
    )
    command_period_s: float = param_field(
        0.0, "time from one command to the next, for max_command_rate_per_s [s] (0: mpc_node's "
        "1/control_rate_hz; the shooting interval T/N where there is no node)", 0.0, 10.0,
    )
    # The reference governor (governor.py): past ENGAGE_ERROR_M of error the MPC gets a
    # reference the quad can fly, altitude first, converging onto the target's. Off: the target's
    # reference as it is at every step.
    reference_governor: bool = param_field(False, "shape the reference to the platform's limits when the error is large")
    # With the governor: past its leash the shown reference is an intercept of the target within the
    # quad's speed and acceleration (governor.py, "Recapture"); false: the plain leash, which
    # closes a large gap at only a few m/s.
    recapture: bool = param_field(True, "reference_governor: beyond the leash, an intercept of the target at the quad's speed")
    solver: str = param_field(
        "rti", "rti (real-time iteration), ipopt (converged), slsqp (the paper's method)", choices=SOLVERS
    )
    qp_solver: str = param_field("hpipm", "QP solver of the RTI", choices=QP_SOLVERS)
    # HPIPM through its own C API (qp_backend.HpipmBackend: workspace kept, no state boxes; its shim
    # built at setup); false: through CasADi's conic interface.
    qp_direct: bool = param_field(True, "hpipm: call HPIPM's C API directly; false: CasADi's conic interface")
    # Most RTI steps keep every bound: the bound-free Riccati step is then the QP's optimum, at the
    # cost of about one IPM iteration (csrc/q2p_hpipm.c); false: the IPM on every QP.
    qp_unconstrained_first: bool = param_field(
        True, "hpipm direct: try the bound-free step first, the IPM only when it leaves a bound"
    )
    # RTI: 1 = one QP per control step (real-time iteration); more = SQP (Gauss-Newton) to tolerance.
    rti_iterations: int = param_field(1, "Gauss-Newton SQP iterations per control step (1 = RTI)", 1, 1000)
    rti_cold_iterations: int = param_field(30, "SQP iterations on a cold start", 1, 1000)  # first solve, after a failure
    # Gauss-Newton iterations in the preparation, on the problem the next step is predicted to be
    # (the shifted plan's first state, the reference one interval on): the feedback's one QP then
    # starts near that problem's optimum, at no feedback latency (the preparation runs after the
    # command is out). 0 = the plain RTI.
    rti_prepare_iterations: int = param_field(
        0, "Gauss-Newton iterations in the preparation, on the predicted next problem (0: plain RTI)", 0, 100
    )
    # Levenberg-Marquardt term added to the Gauss-Newton Hessian. Measured on five 5 m offsets of a
    # climbing turn and one of a straight line: 1e-4 left the line's RTI at a spurious steady
    # error of 0.12 m, 1e-5 and 1e-8 had failed solves, 3e-5 neither.
    rti_damping: float = param_field(3e-5, "Levenberg-Marquardt term on the Gauss-Newton Hessian", 1e-12, 1e3)
    # Where the divergence rescue (rti.py, an IPOPT solve of 30-350 ms) runs: "deferred" (rescue.py)
    # sends the last accepted plan, shifted, as this step's command and runs the rescue after the
    # command is out, in the preparation of the next step; "inline" solves the step itself by the
    # rescue before its command goes out (over the control period in real time).
    rti_rescue: str = param_field("deferred", "deferred: hold the last plan, rescue after the command; inline", choices=RTI_RESCUES)
    rti_step_tol: float = param_field(1e-6, "SQP stops when max |dw| is below this", 1e-14, 1.0)
    ipopt_max_iter: int = param_field(200, "IPOPT iteration cap", 1, 10000)
    ipopt_max_time_s: float = param_field(5.0, "IPOPT wall-time cap [s]", 1e-3, 600.0)
    ipopt_tol: float = param_field(1e-8, "IPOPT tolerance", 1e-14, 1.0)
    slsqp_max_iter: int = param_field(100, "SLSQP iteration cap", 1, 10000)
    slsqp_ftol: float = param_field(1e-6, "SLSQP tolerance", 1e-14, 1.0)
    slsqp_backend: str = param_field("numpy_fd", "numpy_fd (as the paper) or casadi_exact", choices=SLSQP_BACKENDS)
    # Offset-free tracking: a Kalman filter estimates the force and moment the model
    # misses from the measured motion against the model's prediction (disturbance.py), and the OCP
    # predicts with the estimate (a parameter of the problem). Off: the problem is the paper's.
    estimate_disturbance: bool = param_field(
        False, "estimate a force and moment disturbance and predict with it (offset-free tracking)"
    )
    disturbance_force_rw_mps2: float = param_field(
        0.3, "estimator: random walk of the force disturbance, per sqrt(s) [m/s^2/sqrt(s)]", 1e-6, 1e3
    )
    # Moments: slow (0.1). Steady flight has none to find (inertia errors only act in transients);
    # at 1.0 the lag of 50 ms from the 5 m offset start made it chase transients (4 failed solves).
    disturbance_moment_rw_radps2: float = param_field(
        0.1, "estimator: random walk of the moment disturbance, per sqrt(s) [rad/s^2/sqrt(s)]", 1e-6, 1e4
    )
    disturbance_velocity_std_mps: float = param_field(
        0.01, "estimator: error of a one-step velocity prediction (odometry noise, model) [m/s]", 1e-6, 10.0
    )
    disturbance_rate_std_radps: float = param_field(
        0.01, "estimator: error of a one-step body-rate prediction [rad/s]", 1e-6, 10.0
    )
    disturbance_max_mps2: float = param_field(
        5.0, "estimator: bound on each force disturbance component [m/s^2]", 0.0, 100.0
    )
    disturbance_max_radps2: float = param_field(
        20.0, "estimator: bound on each moment disturbance component [rad/s^2]", 0.0, 1000.0
    )
    # First-order motor dynamics: > 0 adds the 4 achieved thrust fractions y to the
    # model's state, dy/dt = (u - y) / tau, u the commanded fraction; x0's y is the controller's
    # filter of the commands it sent (motor.py), not measured. 0: the 12-state problem as before.
    motor_time_constant_s: float = param_field(
        0.0, "first-order thrust lag of the MPC's model [s] (0: no motor model)", 0.0, 1.0
    )
    codegen: bool = param_field(True, "compile the problem with the system C compiler (cached); false: interpreted")
    cache_dir: str = param_field("", "cache of compiled problems ('' = $Q2P_CACHE_DIR or ~/.cache/q2p)")

    def __post_init__(self):
        weights = tuple(float(w) for w in self.state_weights)
        object.__setattr__(self, "state_weights", weights)
        if len(weights) != STATE_SIZE or not all(math.isfinite(w) and w >= 0.0 for w in weights):
            raise ValueError(f"state_weights needs {STATE_SIZE} finite entries >= 0, got {weights}")
        checks = {
            "horizon_s": self.horizon_s > 0.0,
            "nodes": int(self.nodes) >= 2,
            "rk4_substeps": int(self.rk4_substeps) >= 1,
            "thrust_weight": self.thrust_weight >= 0.0,
            "max_tilt_rad": 0.0 < self.max_tilt_rad < 0.5 * math.pi,
            "tilt_weight": self.tilt_weight >= 0.0,
            "rate_weight": self.rate_weight >= 0.0,
            "command_change_weight": math.isfinite(self.command_change_weight) and self.command_change_weight >= 0.0,
            "max_command_rate_per_s": math.isfinite(self.max_command_rate_per_s) and self.max_command_rate_per_s >= 0.0,
            "command_period_s": math.isfinite(self.command_period_s) and self.command_period_s >= 0.0,
            "rti_iterations": int(self.rti_iterations) >= 1,
            "rti_cold_iterations": int(self.rti_cold_iterations) >= 1,
            "rti_prepare_iterations": int(self.rti_prepare_iterations) >= 0,
            "rti_damping": self.rti_damping > 0.0,
            "rti_step_tol": self.rti_step_tol > 0.0,
            "ipopt_max_iter": int(self.ipopt_max_iter) >= 1,
            "ipopt_max_time_s": self.ipopt_max_time_s > 0.0,
            "ipopt_tol": self.ipopt_tol > 0.0,
            "slsqp_max_iter": int(self.slsqp_max_iter) >= 1,
            "slsqp_ftol": self.slsqp_ftol > 0.0,
            "motor_time_constant_s": math.isfinite(self.motor_time_constant_s) and self.motor_time_constant_s >= 0.0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r} is out of range")
        choices = {
            "thrust_cost": THRUST_COSTS,
            "solver": SOLVERS,
            "qp_solver": QP_SOLVERS,
            "slsqp_backend": SLSQP_BACKENDS,
            "rti_rescue": RTI_RESCUES,
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} = {getattr(self, name)!r} is not one of {list(allowed)}")

    @property
    def max_command_step(self) -> float | None:
        """The largest change of a motor command from one command to the next (a fraction of full
        thrust: max_command_rate_per_s over command_period_s, or T/N where that is 0); None: none."""
        if self.max_command_rate_per_s <= 0.0:
            return None
        step = self.max_command_rate_per_s * (self.command_period_s or self.dt_s)
        return step if step < 1.0 else None

    def with_control_period(self, period_s: float) -> MpcConfig:
        """This config with command_period_s the controller's period (1/control_rate_hz), unless
        it was set: what mpc_node and the in-process loop solve."""
        if self.command_period_s > 0.0:
            return self
        return dataclasses.replace(self, command_period_s=float(period_s))

    @property
    def dt_s(self) -> float:
        """Node spacing T/N: the reference, the plan and the command share it."""
        return self.horizon_s / self.nodes

    @classmethod
    def from_mapping(cls, values: Mapping) -> MpcConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown MpcConfig keys {unknown} (known: {', '.join(sorted(known))})")
        return cls(**dict(values))

    @classmethod
    def from_node_values(cls, values: Mapping) -> MpcConfig:
        """What mpc_node solves from its parameter values (every MpcConfig field, and its
        control_rate_hz: the period of command_period_s 0); the in-process loop and the benches
        build the profile's MPC so too."""
        known = {f.name for f in dataclasses.fields(cls)}
        config = cls.from_mapping({k: v for k, v in values.items() if k in known})
        return config.with_control_period(1.0 / float(values.get("control_rate_hz", CONTROL_RATE_HZ)))

    def to_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out
