"""The platform's equations of motion, written once, evaluated by numpy/math or CasADi.

No ROS import. State: the paper's 12-state in NED/FRD,
    x = [north, east, down, u, v, w, roll, pitch, yaw, p, q, r]
(m, m/s body FRD, rad ZYX Euler, rad/s body FRD). Control: u = [u_0..u_3], thrust fractions in
[0, 1], motor i's thrust is u_i * max_thrust_per_motor_n, along body -z.

Geometry (PX4 quad X, contract.MOTOR_JOINTS): motor_0 front right CCW, motor_1 rear left CCW,
motor_2 front left CW, motor_3 rear right CW (seen from above). A CCW rotor's reaction torque on
the airframe is CW seen from above, which is +z in FRD (nose right): yaw torque = +k T for CCW
rotors and -k T for CW ones, as in PX4's mixer.

Model: thrust, gravity, linear drag on the air-relative body velocity (plus, when the vehicle has
one, a quadratic parasitic drag -c_i v_i |v_i| per body axis), linear rate damping, and the
rigid-body Newton-Euler equations in the body frame:
    m (dv/dt + w x v) = F_thrust + F_gravity + F_drag
    I dw/dt + w x (I w) = tau_thrust + tau_yaw - k_ang w
    d(pos)/dt = R(euler) v,  d(euler)/dt = E(euler) w   (singular at pitch = +-90 deg)
An optional additive disturbance (what an estimator says the model misses, q2p_mpc_node.disturbance)
enters as DISTURBANCE_SIZE accelerations: a world NED acceleration [m/s^2] (rotated into the body)
and a body FRD angular acceleration [rad/s^2].
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from q2p_msgs_py import frames

from .params import QuadParams

STATE_SIZE = frames.STATE_SIZE
CONTROL_SIZE = 4
# The additive disturbance: (a_n, a_e, a_d) [m/s^2] world NED, (alpha_p, alpha_q, alpha_r) [rad/s^2] body FRD.
DISTURBANCE_SIZE = 6
# Kinematic (position, Euler) and dynamic (velocity, rate) index groups of the 12-state.
KINEMATIC_INDICES = (frames.NORTH, frames.EAST, frames.DOWN, frames.ROLL, frames.PITCH, frames.YAW)
DYNAMIC_INDICES = (frames.VEL_U, frames.VEL_V, frames.VEL_W, frames.RATE_P, frames.RATE_Q, frames.RATE_R)
# Spin direction, +1 = CCW seen from above (reaction torque +z FRD), in contract motor order.
SPIN_CCW = 1.0
SPIN_CW = -1.0
_MOTOR_SPINS = (SPIN_CCW, SPIN_CCW, SPIN_CW, SPIN_CW)
# Unit-arm motor directions in body FRD (x forward, y right), contract motor order.
_MOTOR_DIRECTIONS_FRD = ((1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0))


def _stack_numpy(*items):
    return np.array(items, dtype=float)


def _stack_casadi(*items):
    import casadi

    return casadi.vertcat(*items)


# A backend is what the equations need from a math library: scalar sin/cos/tan and a way to stack
# scalars into a column. MATH is the fast one for one state at a time (python floats), NUMPY also
# evaluates a batch (each entry of x an array), CASADI builds a symbolic expression.
MATH_BACKEND = SimpleNamespace(sin=math.sin, cos=math.cos, tan=math.tan, fabs=abs, stack=_stack_numpy)
NUMPY_BACKEND = SimpleNamespace(sin=np.sin, cos=np.cos, tan=np.tan, fabs=np.abs, stack=lambda *a: np.stack(a))


def _casadi_backend():
    import casadi

    return SimpleNamespace(sin=casadi.sin, cos=casadi.cos, tan=casadi.tan, fabs=casadi.fabs, stack=_stack_casadi)


def motor_layout(params: QuadParams) -> tuple[np.ndarray, np.ndarray]:
    """(positions of the motors in body FRD (4, 2) [m], spin directions (4,) with +1 = CCW)."""
    half_diag = params.arm_length_m / math.sqrt(2.0)
    positions_frd = half_diag * np.array(_MOTOR_DIRECTIONS_FRD)
    return positions_frd, np.array(_MOTOR_SPINS)


def hover_command(params: QuadParams) -> np.ndarray:
    """The four equal thrust fractions that hold hover."""
    return np.full(CONTROL_SIZE, params.hover_fraction)


def wrench_matrix(params: QuadParams) -> np.ndarray:
    """A (4, 4) with [thrust_n, roll_nm, pitch_nm, yaw_nm] = A @ u (the quad X allocation)."""
    positions_frd, spins = motor_layout(params)
    t_max = params.max_thrust_per_motor_n
    return t_max * np.vstack(
        [np.ones(CONTROL_SIZE), -positions_frd[:, 1], positions_frd[:, 0], spins * params.yaw_moment_per_thrust_m]
    )


def motor_fractions_for_wrench(params: QuadParams, thrust_n: float, moments_nm) -> np.ndarray:
    """The u (4,) producing a total thrust and body FRD moments (unclipped: check [0, 1] yourself)."""
    return np.linalg.solve(wrench_matrix(params), np.array([thrust_n, *moments_nm], dtype=float))


def body_wrench(u, params: QuadParams):
    """(total thrust [N] along body -z, roll, pitch, yaw moments [N m] in FRD) of thrust fractions u.

    Works for floats, numpy arrays and CasADi symbols (only + and * on the entries of u).
    """
    positions_frd, spins = motor_layout(params)
    thrusts_n = [u[i] * params.max_thrust_per_motor_n for i in range(CONTROL_SIZE)]
    total_n = thrusts_n[0] + thrusts_n[1] + thrusts_n[2] + thrusts_n[3]
    # r x F with F = (0, 0, -T) at r = (x, y, 0): (-y T, x T, 0).
    roll_nm = sum(-float(positions_frd[i, 1]) * thrusts_n[i] for i in range(CONTROL_SIZE))
    pitch_nm = sum(float(positions_frd[i, 0]) * thrusts_n[i] for i in range(CONTROL_SIZE))
    yaw_nm = sum(
        float(spins[i]) * params.yaw_moment_per_thrust_m * thrusts_n[i] for i in range(CONTROL_SIZE)
    )
    return total_n, roll_nm, pitch_nm, yaw_nm


def state_derivative(x, u, params: QuadParams, backend=MATH_BACKEND, wind_ned=None, disturbance=None):
    """THE equations: dx/dt of the 12-state x under thrust fractions u (see the module doc).

    x and u are anything indexable by int whose entries the backend's functions accept (a list
    of floats, a numpy array, a CasADi SX/MX column). wind_ned is the (north, east, down) air
    velocity [m/s], indexable like x (floats or symbols); None means still air. disturbance
    (DISTURBANCE_SIZE, indexable like x) is added to the accelerations; None means none. Returns
    backend.stack(...) of the 12 derivatives.
    """
    sin, cos, tan = backend.sin, backend.cos, backend.tan
    _n, _e, _d, vx, vy, vz, roll, pitch, yaw, p, q, r = (x[i] for i in range(STATE_SIZE))
    m = params.mass_kg
    g = params.gravity_mps2
    ixx, iyy, izz = params.inertia_kg_m2
    kx, ky, kz = params.linear_drag_n_per_mps
    kp, kq, kr = params.angular_drag_nm_per_radps

    cr, sr = cos(roll), sin(roll)
    cp, sp = cos(pitch), sin(pitch)
    cy, sy = cos(yaw), sin(yaw)
    # R: body FRD -> world NED, ZYX Euler (rows = world axes).
    r00, r01, r02 = cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy
    r10, r11, r12 = cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy
    r20, r21, r22 = -sp, sr * cp, cr * cp

    # Air-relative body velocity: v - R^T wind.
    if wind_ned is None:
        ax_rel, ay_rel, az_rel = vx, vy, vz
    else:
        wn, we, wd = wind_ned[0], wind_ned[1], wind_ned[2]
        ax_rel = vx - (r00 * wn + r10 * we + r20 * wd)
        ay_rel = vy - (r01 * wn + r11 * we + r21 * wd)
        az_rel = vz - (r02 * wn + r12 * we + r22 * wd)

    thrust_n, roll_nm, pitch_nm, yaw_nm = body_wrench(u, params)

    # Forces per unit mass in body FRD; gravity is R^T (0, 0, g).
    fx = r20 * g - kx * ax_rel / m
    fy = r21 * g - ky * ay_rel / m
    fz = r22 * g + (-thrust_n - kz * az_rel) / m
    cx, cy_, cz = params.quadratic_drag_n_per_mps2
    if cx or cy_ or cz:  # a python-level test: the default model's expression is unchanged
        fabs = backend.fabs
        fx = fx - cx * ax_rel * fabs(ax_rel) / m
        fy = fy - cy_ * ay_rel * fabs(ay_rel) / m
        fz = fz - cz * az_rel * fabs(az_rel) / m
    if disturbance is not None:
        # A world acceleration in the body: R^T a.
        an, ae, ad = disturbance[0], disturbance[1], disturbance[2]
        fx = fx + r00 * an + r10 * ae + r20 * ad
        fy = fy + r01 * an + r11 * ae + r21 * ad
        fz = fz + r02 * an + r12 * ae + r22 * ad
    # dv/dt = F/m - w x v
    du = fx - (q * vz - r * vy)
    dv = fy - (r * vx - p * vz)
    dw = fz - (p * vy - q * vx)

    # I dw/dt = tau - w x (I w), diagonal I.
    dp = (roll_nm - kp * p - (q * izz * r - r * iyy * q)) / ixx
    dq = (pitch_nm - kq * q - (r * ixx * p - p * izz * r)) / iyy
    dr = (yaw_nm - kr * r - (p * iyy * q - q * ixx * p)) / izz
    if disturbance is not None:
        dp, dq, dr = dp + disturbance[3], dq + disturbance[4], dr + disturbance[5]

    dn = r00 * vx + r01 * vy + r02 * vz
    de = r10 * vx + r11 * vy + r12 * vz
    dd = r20 * vx + r21 * vy + r22 * vz

    # Euler rates from body rates (ZYX); 1/cos(pitch) is the singularity at +-90 deg.
    droll = p + (q * sr + r * cr) * tan(pitch)
    dpitch = q * cr - r * sr
    dyaw = (q * sr + r * cr) / cp

    return backend.stack(dn, de, dd, du, dv, dw, droll, dpitch, dyaw, dp, dq, dr)


def numeric_dynamics(x, u, params: QuadParams, wind_ned=None, disturbance=None) -> np.ndarray:
    """dx/dt (12,) of one state: the same equations on python floats (fastest for one state)."""
    x_list = np.asarray(x, dtype=float).tolist()
    u_list = np.asarray(u, dtype=float).tolist()
    wind_list = None if wind_ned is None else np.asarray(wind_ned, dtype=float).tolist()
    d_list = None if disturbance is None else np.asarray(disturbance, dtype=float).tolist()
    return state_derivative(x_list, u_list, params, MATH_BACKEND, wind_list, d_list)


def casadi_dynamics(params: QuadParams, with_wind: bool = False, with_disturbance: bool = False):
    """casadi.Function("quad_dynamics", [x (12), u (4)], [xdot (12)]), SX inside.

    with_wind=True adds an input wind_ned (3) for an MPC that estimates wind; with_disturbance=True
    an input disturbance (DISTURBANCE_SIZE) after it.
    """
    import casadi

    x = casadi.SX.sym("x", STATE_SIZE)
    u = casadi.SX.sym("u", CONTROL_SIZE)
    wind_ned = casadi.SX.sym("wind_ned", 3) if with_wind else None
    disturbance = casadi.SX.sym("disturbance", DISTURBANCE_SIZE) if with_disturbance else None
    xdot = state_derivative(x, u, params, _casadi_backend(), wind_ned, disturbance)
    inputs, names = [x, u], ["x", "u"]
    if wind_ned is not None:
        inputs.append(wind_ned)
        names.append("wind_ned")
    if disturbance is not None:
        inputs.append(disturbance)
        names.append("disturbance")
    return casadi.Function("quad_dynamics", inputs, [xdot], names, ["xdot"])


def casadi_step(params: QuadParams, dt_s: float, integrator: str = "rk4", substeps: int = 1):
    """casadi.Function("quad_step", [x (12), u (4)], [x_next (12)]): the discrete model over dt_s
    with u held (zero-order hold), `substeps` steps of the chosen integrator."""
    import casadi

    f = casadi_dynamics(params)
    step = INTEGRATORS[integrator]
    x = casadi.SX.sym("x", STATE_SIZE)
    u = casadi.SX.sym("u", CONTROL_SIZE)
    x_next = x
    for _ in range(int(substeps)):
        x_next = step(f, x_next, u, dt_s / substeps)
    return casadi.Function("quad_step", [x, u], [x_next], ["x", "u"], ["x_next"])


# --- integrators: generic in f(x, u) -> xdot, numpy arrays or CasADi SX/MX alike ---------------
def rk4_step(f, x, u, dt):
    """Classic 4th-order Runge-Kutta step, u held constant over dt (zero-order hold)."""
    k1 = f(x, u)
    k2 = f(x + (0.5 * dt) * k1, u)
    k3 = f(x + (0.5 * dt) * k2, u)
    k4 = f(x + dt * k3, u)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _select(x, indices):
    if isinstance(x, np.ndarray):
        return x[list(indices)]
    import casadi

    return casadi.vertcat(*(x[i] for i in indices))


def _assemble(kinematic, dynamic):
    """The 12-state from its kinematic (pos, euler) and dynamic (vel, rates) halves."""
    if isinstance(kinematic, np.ndarray) and isinstance(dynamic, np.ndarray):
        out = np.empty(STATE_SIZE, dtype=np.result_type(kinematic, dynamic))
        out[list(KINEMATIC_INDICES)] = kinematic
        out[list(DYNAMIC_INDICES)] = dynamic
        return out
    import casadi

    return casadi.vertcat(
        kinematic[0], kinematic[1], kinematic[2], dynamic[0], dynamic[1], dynamic[2],
        kinematic[3], kinematic[4], kinematic[5], dynamic[3], dynamic[4], dynamic[5],
    )


def euler2_step(f, x, u, dt):
    """The paper's "two-step forward Euler", read as semi-implicit (symplectic) Euler.

    Step 1: velocities and body rates advance with the accelerations at (x_k, u).
    Step 2: positions and Euler angles advance with the kinematics evaluated at the *updated*
    velocities and rates (and the old pose).
    Why this reading: it is the common two-stage explicit scheme of robotics simulators
    ("accelerations, then positions from the new velocities"), it costs two evaluations of f,
    and it is first order like forward Euler (checked in tests/test_quad_dynamics.py): its
    energy error is O(dt) and halves with dt. It is not the MPC's model integrator of choice
    (RK4 is); it exists to reproduce the paper's simulator.
    """
    xdot_k = f(x, u)
    dynamic_next = _select(x, DYNAMIC_INDICES) + dt * _select(xdot_k, DYNAMIC_INDICES)
    x_mid = _assemble(_select(x, KINEMATIC_INDICES), dynamic_next)
    xdot_mid = f(x_mid, u)
    kinematic_next = _select(x, KINEMATIC_INDICES) + dt * _select(xdot_mid, KINEMATIC_INDICES)
    return _assemble(kinematic_next, dynamic_next)


INTEGRATORS = {"rk4": rk4_step, "euler2": euler2_step}
