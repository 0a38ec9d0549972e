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

STATE_SIZE = 12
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


@dataclass(frozen=True)
class MpcConfig:
    horizon_s: float = 1.0
    nodes: int = 20
    rk4_substeps: int = 1  # RK4 steps per shooting interval (T/N = 50 ms is well inside RK4's range)
    state_weights: tuple[float, ...] = PAPER_STATE_WEIGHTS
    thrust_weight: float = 0.5
    thrust_cost: str = "hover"
    # Soft bound on |roll| and |pitch|: the ZYX Euler model is singular at 90 deg of pitch, so the
    # plan is pushed back (quadratic penalty beyond the bound) instead of being hard-constrained,
    # which could make the QP infeasible from an upset start. 0.8 rad (46 deg) stays inside what a
    # thrust-to-weight-2 quad can hold level (60 deg); at 1.0-1.2 rad the position-only cost lets
    # the tail of a real-time-iteration plan chatter on the bound (measured in the climbing turn).
    max_tilt_rad: float = 0.8
    tilt_weight: float = 1000.0
    # Regularization: rate_weight * |(p, q, r)|^2 per node. The paper's position-only cost leaves the
    # attitude nearly free (most of all in the tail of the horizon), and a solver that takes one
    # step per sample (RTI) then plans roll rates of 5 rad/s from a lateral offset, its QPs get
    # ill-conditioned and fail. Measured (RTI, 5 kinematic 5 m offsets of a climbing turn): 143
    # failed solves at 0.01, 80 at 0.03, none at 0.1; the X8 tracking RMSE moves from 0.051 to
    # 0.062 m (pitch disturbance). Every solver optimises the same cost.
    rate_weight: float = 0.1
    solver: str = "rti"
    qp_solver: str = "hpipm"
    # RTI: 1 = one QP per control step (real-time iteration); more = SQP (Gauss-Newton) to tolerance.
    rti_iterations: int = 1
    rti_cold_iterations: int = 30  # SQP iterations on a cold start (first solve, after a failure)
    # Levenberg-Marquardt term added to the Gauss-Newton Hessian. Measured on five 5 m offsets of a
    # climbing turn and one of a straight line: 1e-4 left the line's RTI at a spurious steady
    # error of 0.12 m, 1e-5 and 1e-8 had failed solves, 3e-5 neither.
    rti_damping: float = 3e-5
    rti_step_tol: float = 1e-6  # stop iterating when max |dw| falls below it
    ipopt_max_iter: int = 200
    ipopt_max_time_s: float = 5.0
    ipopt_tol: float = 1e-8
    slsqp_max_iter: int = 100
    slsqp_ftol: float = 1e-6
    slsqp_backend: str = "numpy_fd"
    codegen: bool = True  # compile the problem's functions with the system C compiler, cached
    cache_dir: str = ""  # "" -> $Q2P_CACHE_DIR or ~/.cache/q2p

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
            "rti_iterations": int(self.rti_iterations) >= 1,
            "rti_cold_iterations": int(self.rti_cold_iterations) >= 1,
            "rti_damping": self.rti_damping > 0.0,
            "rti_step_tol": self.rti_step_tol > 0.0,
            "ipopt_max_iter": int(self.ipopt_max_iter) >= 1,
            "ipopt_max_time_s": self.ipopt_max_time_s > 0.0,
            "ipopt_tol": self.ipopt_tol > 0.0,
            "slsqp_max_iter": int(self.slsqp_max_iter) >= 1,
            "slsqp_ftol": self.slsqp_ftol > 0.0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r} is out of range")
        choices = {
            "thrust_cost": THRUST_COSTS,
            "solver": SOLVERS,
            "qp_solver": QP_SOLVERS,
            "slsqp_backend": SLSQP_BACKENDS,
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} = {getattr(self, name)!r} is not one of {list(allowed)}")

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

    def to_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out
