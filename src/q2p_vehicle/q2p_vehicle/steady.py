"""The platform's steady straight flight (no ROS): the tilt and collective thrust that hold a
horizontal speed and a climb rate, from THE dynamics (dynamics.state_derivative), and the top
level speed and climb within a tilt bound and the motors' thrust. What the start-time envelope
check (q2p_target_model.mimicry_check) compares an aircraft's trim with.

Steady: body rates 0, roll 0, heading along the track, velocity constant; the unknowns are the
pitch and the collective thrust (four equal motors), solved so that the linear accelerations
vanish (scipy's root). Tilt = |pitch| (nose down to fly forward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, root

from .dynamics import CONTROL_SIZE, state_derivative
from .params import QuadParams


@dataclass(frozen=True)
class SteadyFlight:
    speed_mps: float  # horizontal
    climb_mps: float  # up positive
    tilt_rad: float
    thrust_n: float  # collective
    thrust_fraction: float  # of 4 * max_thrust_per_motor_n


def steady_flight(params: QuadParams, speed_mps: float, climb_mps: float = 0.0) -> SteadyFlight:
    """Pitch and collective thrust of steady flight at a horizontal speed and climb rate (the
    thrust may exceed the motors': compare thrust_fraction with 1)."""
    t_max = CONTROL_SIZE * params.max_thrust_per_motor_n

    def velocity_body(pitch):
        # world NED velocity (speed, 0, -climb) seen from the body pitched by `pitch`, yaw 0.
        c, s = math.cos(pitch), math.sin(pitch)
        vn, vd = speed_mps, -climb_mps
        return c * vn - s * vd, 0.0, s * vn + c * vd

    def residual(z):
        pitch, fraction = z
        u_b, v_b, w_b = velocity_body(pitch)
        x = [0.0, 0.0, 0.0, u_b, v_b, w_b, 0.0, pitch, 0.0, 0.0, 0.0, 0.0]
        dx = np.asarray(state_derivative(x, [fraction] * CONTROL_SIZE, params), dtype=float).ravel()
        return [dx[3], dx[5]]  # body u-dot and w-dot (v-dot is 0 by symmetry)

    guess = [-math.atan2(params.linear_drag_n_per_mps[0] * speed_mps, params.weight_n), params.hover_fraction]
    sol = root(residual, guess, method="hybr", options={"xtol": 1e-12})
    if not np.all(np.abs(residual(sol.x)) < 1e-8):
        raise RuntimeError(f"no steady flight of the platform at {speed_mps} m/s, climb {climb_mps} m/s")
    pitch, fraction = (float(v) for v in sol.x)
    return SteadyFlight(float(speed_mps), float(climb_mps), abs(pitch), fraction * t_max, fraction)


def top_speed_mps(params: QuadParams, tilt_bound_rad: float, climb_mps: float = 0.0) -> float:
    """The highest horizontal speed of steady flight (at climb_mps) within the tilt bound and the
    motors' thrust (brentq on the speed: both grow with it)."""

    def slack(v):
        s = steady_flight(params, v, climb_mps)
        return min(tilt_bound_rad - s.tilt_rad, 1.0 - s.thrust_fraction)

    if slack(0.0) < 0.0:
        return 0.0
    hi = 1.0
    while slack(hi) > 0.0:
        hi *= 2.0
        if hi > 1e3:
            return math.inf
    return float(brentq(slack, hi / 2.0 if hi > 1.0 else 0.0, hi, xtol=1e-6))


def top_climb_mps(params: QuadParams, tilt_bound_rad: float, speed_mps: float) -> float:
    """The highest climb rate of steady flight at a horizontal speed within the tilt bound and
    the motors' thrust (-inf: not even level flight there)."""

    def slack(climb):
        s = steady_flight(params, speed_mps, climb)
        return min(tilt_bound_rad - s.tilt_rad, 1.0 - s.thrust_fraction)

    if slack(0.0) < 0.0:
        return -math.inf
    hi = 1.0
    while slack(hi) > 0.0:
        hi *= 2.0
        if hi > 1e3:
            return math.inf
    return float(brentq(slack, hi / 2.0 if hi > 1.0 else 0.0, hi, xtol=1e-6))
