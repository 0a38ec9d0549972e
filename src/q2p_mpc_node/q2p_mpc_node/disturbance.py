"""The disturbance estimator of offset-free tracking: what the model misses, from the
measured motion against the model's prediction. No ROS import.

The model (q2p_vehicle.dynamics, the MPC's own) is augmented with an additive disturbance d (6):
a world NED acceleration [m/s^2] and a body FRD angular acceleration [rad/s^2], held constant (a
random walk). Between two solves the controller knows what it commanded (the plan it returned,
applied by the platform as a zero-order hold by time), so from the previous measured state the
model predicts the new one under d; the new measured velocities and body rates against that
prediction are the innovation of a Kalman filter on d:
    prediction   x^-_k = F(x_{k-1}, u, d_{k-1}, h),    H = d(v, omega)^-_k / d d  (CasADi, exact)
    innovation   y = (v, omega)_k - (v, omega)^-_k
    d_k = d_{k-1} + K y,  K = P^- H^T (H P^- H^T + R)^-1,  P^- = P + Q h,  P = (I - K H) P^-
Q: random-walk intensities (disturbance_force_rw_mps2, disturbance_moment_rw_radps2, per sqrt(s));
R: the one-step prediction error of velocity and rate (disturbance_velocity_std_mps, ..._rate_...),
odometry noise and model error alike. With the defaults (h = 20 ms) the estimate settles in about
half a second. Deterministic: no random numbers; the same measurements give the same estimate.

Everything a model with the wrong constants does wrong in steady flight is such a constant
acceleration: a wrong mass (thrust and drag per kg), weak motors, drag, wind (its drag), a centre
of gravity off the thrust axis (a moment). It is not a model of motor lag (a transient: it shows
as a short-lived estimate) nor of noise (R keeps the estimate from following it). With the MPC's
motor model on (motor_time_constant_s > 0) the prediction is the augmented model's, from the
controller's motor estimate at the previous measurement (motor.py): the lag the MPC models is no
disturbance to find.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from q2p_vehicle.dynamics import DISTURBANCE_SIZE, casadi_dynamics, rk4_step

from q2p_msgs_py import frames
from q2p_vehicle import compiled

from .commands import CommandHistory

# The measured states the innovation compares: body velocity and body rates.
DYNAMIC = (frames.VEL_U, frames.VEL_V, frames.VEL_W, frames.RATE_P, frames.RATE_Q, frames.RATE_R)
# A gap between two solves longer than this (a pause, a reset) is no prediction: the filter
# restarts its prediction from the new measurement and keeps its estimate.
MAX_PREDICTION_S = 0.5
_PREDICTION_SUBSTEP_S = 0.01  # RK4 steps of at most this inside one prediction


def _prediction_function(params, motor_time_constant_s: float = 0.0) -> ca.Function:
    """(x, u, d, h) -> (x after h under u and d, d(v, omega)/dd): two RK4 steps of the MPC's model
    (x: the 12-state, and the 4 motor states with the motor model)."""
    f = casadi_dynamics(params, with_disturbance=True)
    size = frames.STATE_SIZE
    if motor_time_constant_s > 0.0:
        from .ocp import with_motors

        f = with_motors(f, motor_time_constant_s, DISTURBANCE_SIZE)
        size += 4
    x = ca.SX.sym("x", size)
    u = ca.SX.sym("u", 4)
    d = ca.SX.sym("d", DISTURBANCE_SIZE)
    h = ca.SX.sym("h")
    x_next = x
    substeps = 2
    for _ in range(substeps):
        x_next = rk4_step(lambda x_, u_: f(x_, u_, d), x_next, u, h / substeps)
    dyn_next = x_next[list(DYNAMIC)]
    predict = ca.Function(
        "t2p_disturbance_predict", [x, u, d, h], [x_next, ca.densify(ca.jacobian(dyn_next, d))],
        ["x", "u", "d", "h"], ["x_next", "H"],
    )
    return predict


class DisturbanceEstimator(CommandHistory):
    """update(t_s, x_meas) -> d (6,); commanded(t_s, u_plan) after each solve (what went out)."""

    def __init__(self, params, config, predict: ca.Function | None = None):
        """predict: _prediction_function(params), when the caller has it built (from_ocp)."""
        self.config = config
        self.dt_s = config.dt_s  # the command plan's point spacing
        self._hover = params.hover_fraction
        self._tau_s = float(getattr(config, "motor_time_constant_s", 0.0))
        predict = _prediction_function(params, self._tau_s) if predict is None else predict
        # Compiled, on NumPy buffers (compiled.DirectCall): called from Python, CasADi's argument
        # conversion made the estimator 10 % of the lock-step MPC node's time.
        self._predict = compiled.DirectCall(predict, config)
        q = np.array([config.disturbance_force_rw_mps2] * 3 + [config.disturbance_moment_rw_radps2] * 3)
        self._q_per_s = np.diag(q**2)
        r = np.array([config.disturbance_velocity_std_mps] * 3 + [config.disturbance_rate_std_radps] * 3)
        self._r = np.diag(r**2)
        self._bound = np.array([config.disturbance_max_mps2] * 3 + [config.disturbance_max_radps2] * 3)
        # The prior: no disturbance, known to within a tenth of g and of the bound on the moments.
        self._p0 = np.diag(np.array([1.0] * 3 + [4.0] * 3) ** 2)
        self.reset()

    @classmethod
    def from_ocp(cls, ocp) -> DisturbanceEstimator:
        """On the MPC's problem: its prediction function built once per problem (Ocp.memo)."""
        build = lambda: _prediction_function(ocp.params, ocp.motor_time_constant_s)  # noqa: E731
        return cls(ocp.params, ocp.config, ocp.memo("disturbance_predict", build, persist=True))

    def reset(self) -> None:
        self.estimate = np.zeros(DISTURBANCE_SIZE)
        self.covariance = self._p0.copy()
        self._t_s: float | None = None
        self._x: np.ndarray | None = None
        self._motors: np.ndarray | None = None  # the motor estimate at _t_s (motor model)
        self.reset_commands()
        self.innovation = np.zeros(len(DYNAMIC))
        self.updates = 0

    @property
    def last_time_s(self) -> float | None:
        return self._t_s

    def predict(self, t_s: float):
        """(x^-, H) at t_s from the last measurement under the last plan and the estimate."""
        jac = np.zeros((len(DYNAMIC), DISTURBANCE_SIZE))
        call = self._predict
        x_in, u_in, d_in, h_in = call.inputs
        x_next, h_jac = call.outputs
        if self._tau_s > 0.0:
            x_in[: frames.STATE_SIZE], x_in[frames.STATE_SIZE :] = self._x, self._motors
        else:
            x_in[:] = self._x
        d_in[:] = self.estimate
        for u, h in self._segments(self._t_s, t_s):
            n = max(1, int(np.ceil(h / _PREDICTION_SUBSTEP_S - 1e-9)))
            u_in[:] = u
            h_in[0] = h / n
            for _ in range(n):
                call()
                # The pieces' direct sensitivities add up; what d does through the state within one
                # prediction (20 ms) is second order and left out.
                jac += h_jac.reshape(jac.shape, order="F")
                x_in[:] = x_next
        return x_in[: frames.STATE_SIZE].copy(), jac

    def update(self, t_s: float, x_meas_ned, motor_state=None) -> np.ndarray:
        """The estimate after the measurement x_meas_ned (12,) at t_s; motor_state: the motor
        estimate at t_s (with the motor model: where the next prediction starts; None: hover)."""
        x_meas = np.asarray(x_meas_ned, dtype=float).ravel()
        if not np.all(np.isfinite(x_meas)):
            return self.estimate.copy()
        dt = None if self._t_s is None else t_s - self._t_s
        if dt is not None and self._plan is not None and 0.0 < dt <= MAX_PREDICTION_S:
            x_pred, jac = self.predict(t_s)
            y = x_meas[list(DYNAMIC)] - x_pred[list(DYNAMIC)]
            p_minus = self.covariance + self._q_per_s * dt
            s = jac @ p_minus @ jac.T + self._r
            gain = np.linalg.solve(s, jac @ p_minus).T
            d = self.estimate + gain @ y
            if np.all(np.isfinite(d)):
                self.estimate = np.clip(d, -self._bound, self._bound)
                self.covariance = (np.eye(DISTURBANCE_SIZE) - gain @ jac) @ p_minus
                self.innovation = y
                self.updates += 1
        self._t_s, self._x = float(t_s), x_meas
        if self._tau_s > 0.0:
            hover = np.full(4, float(self._hover))
            self._motors = hover if motor_state is None else np.asarray(motor_state, dtype=float).reshape(4)
        return self.estimate.copy()
