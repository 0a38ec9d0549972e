"""What a multirotor can fly: the input feasibility of a trajectory, from its world velocities (no ROS).

After Mueller, Hehn, D'Andrea, "A computationally efficient motion primitive for quadrocopter
trajectory generation" (IEEE T-RO 2015): over a window of s samples, the accelerations
a_k = (v_{k+s} - v_k) / (s dt), the mass-normalised thrust they need f_k = a_k - g + D(v_k) / m
(g = (0, 0, g) NED, D the vehicle's drag at the window's mean velocity, `Drag`), and the jerk
j_k = (a_{k+s} - a_k) / (s dt), which bounds the body rates needed: |omega_xy| <= |j| / |f|. Drag
matters at the X8's speeds: 0.4 N/(m/s) is 9 N at 23 m/s, a quarter of a 2 kg quad's full thrust.
One home for the arithmetic: the MPC's mimicry margin judges the reference
with it (q2p_mpc_node.margin), the target model's shield judges a command before the X8 flies it
(q2p_target_model.shield), the latter from the quad's own state (`closing_velocities`), and a
flight log is judged sample by sample before it is replayed (`requirement_series`, with the
downward acceleration against g: `descent_term`; q2p_bringup.log_envelope).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_SPECIFIC_THRUST = 1e-3  # m/s^2: below it the rate bound |j| / |f| is unbounded
BODY_RATE_MAX_RADPS = math.radians(220.0)  # PX4 MC_ROLLRATE_MAX / MC_PITCHRATE_MAX defaults
# A peak of acceleration shorter than this moves the position little (the pitch disturbance's X8
# needs 1.5x the quad's thrust for 0.1 s and is tracked within 0.14 m).
WINDOW_S = 0.5


@dataclass(frozen=True)
class Drag:
    """The vehicle's air drag as the dynamics model it (q2p_vehicle.dynamics: body FRD, linear and
    quadratic per axis), for the thrust a velocity needs. The body's z axis is taken along the
    thrust (the body is where the thrust points it), x and y as one in-plane coefficient (their mean:
    equal on a symmetric quad); no wind (the air is the ground frame)."""

    linear_n_per_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quadratic_n_per_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def of_params(cls, params) -> Drag:
        """params: a QuadParams (or anything with its two drag fields)."""
        return cls(tuple(map(float, params.linear_drag_n_per_mps)), tuple(map(float, params.quadratic_drag_n_per_mps2)))

    def force_n(self, v_world: np.ndarray, thrust_dir: np.ndarray) -> np.ndarray:
        """The drag (n, 3) [N] at velocities (n, 3), the body's z axis along thrust_dir (n, 3, unit)."""
        lin, quad = self.linear_n_per_mps, self.quadratic_n_per_mps2
        along = np.sum(v_world * thrust_dir, axis=1, keepdims=True) * thrust_dir
        across = v_world - along
        force = 0.5 * (lin[0] + lin[1]) * across + lin[2] * along
        if any(quad):
            force += 0.5 * (quad[0] + quad[1]) * np.linalg.norm(across, axis=1, keepdims=True) * across
            force += quad[2] * np.linalg.norm(along, axis=1, keepdims=True) * along
        return force


NO_DRAG = Drag()


@dataclass(frozen=True)
class Limits:
    """The platform's limits a trajectory is judged against (SI units)."""

    mass_kg: float
    gravity_mps2: float
    max_collective_thrust_n: float  # 4 * max_thrust_per_motor_n
    tilt_bound_rad: float  # acos(m g / max collective thrust): the tilt at which full thrust still holds altitude
    body_rate_max_radps: float
    window_s: float  # the acceleration window: a peak shorter than this moves the position little
    drag: Drag = NO_DRAG

    @classmethod
    def of_vehicle(cls, mass_kg: float, max_thrust_per_motor_n: float, gravity_mps2: float,
                   body_rate_max_radps: float = BODY_RATE_MAX_RADPS, window_s: float = WINDOW_S,
                   drag: Drag = NO_DRAG) -> Limits:
        collective = 4.0 * max_thrust_per_motor_n
        hover = mass_kg * gravity_mps2 / collective
        return cls(mass_kg, gravity_mps2, collective, math.acos(min(hover, 1.0)), body_rate_max_radps, window_s, drag)

    @classmethod
    def of_params(cls, params, **overrides) -> Limits:
        """The limits of a vehicle's QuadParams (mass, thrust, gravity, drag)."""
        return cls.of_vehicle(params.mass_kg, params.max_thrust_per_motor_n, params.gravity_mps2,
                              drag=Drag.of_params(params), **overrides)


@dataclass(frozen=True)
class RequirementSeries:
    """What a trajectory sampled every dt_s needs, window by window (`requirement_series`). Times
    are from its first sample: an acceleration at the middle of its window, a body rate at the
    middle of its two accelerations."""

    accel_time_s: np.ndarray  # (m,)
    accel_ned_mps2: np.ndarray  # (m, 3)
    thrust_n: np.ndarray  # (m,) collective thrust
    tilt_rad: np.ndarray  # (m,) of the thrust from the vertical
    rate_time_s: np.ndarray  # (m - s,)
    body_rate_radps: np.ndarray  # (m - s,) Mueller's bound |j| / |f|
    window_samples: int  # s: the accelerations' window is s dt


def requirement_series(v_world, dt_s: float, mass_kg: float, gravity_mps2: float, window_s: float,
                       drag: Drag = NO_DRAG) -> RequirementSeries:
    """The requirements of world velocities (n, 3) sampled every dt_s, accelerations taken over
    window_s (fewer samples: over half of them), the thrust against gravity and drag."""
    v = np.asarray(v_world, dtype=float)
    s = int(max(1, min(round(window_s / dt_s), (len(v) - 1) // 2)))
    a = (v[s:] - v[:-s]) / (s * dt_s)
    f = a - np.array([0.0, 0.0, gravity_mps2])  # thrust / m, NED: hover is (0, 0, -g)
    if drag != NO_DRAG:
        # m a = T + m g - D(v): the thrust also pushes the air away; D is taken with the body's z
        # along the thrust without drag (one fixed-point step: drag turns it by a few degrees).
        f_norm = np.maximum(np.linalg.norm(f, axis=1, keepdims=True), MIN_SPECIFIC_THRUST)
        f = f + drag.force_n(0.5 * (v[s:] + v[:-s]), f / f_norm) / mass_kg
    f_norm = np.linalg.norm(f, axis=1)
    # Angle of the thrust from the vertical (up is -z): a thrust pointing down needs > 90 deg.
    tilt = np.arccos(np.clip(-f[:, 2] / np.maximum(f_norm, MIN_SPECIFIC_THRUST), -1.0, 1.0))
    accel_time = (np.arange(len(a)) + 0.5 * s) * dt_s
    if len(a) > s:
        jerk = np.linalg.norm(a[s:] - a[:-s], axis=1) / (s * dt_s)
        f_low = np.maximum(np.minimum(f_norm[s:], f_norm[:-s]), MIN_SPECIFIC_THRUST)
        rate = jerk / f_low
    else:
        rate = np.zeros(0)
    return RequirementSeries(accel_time, a, mass_kg * f_norm, tilt, accel_time[: len(rate)] + 0.5 * s * dt_s, rate, s)


def requirements(v_world, dt_s: float, mass_kg: float, gravity_mps2: float, window_s: float,
                 drag: Drag = NO_DRAG) -> tuple[float, float, float]:
    """(collective thrust [N], tilt [rad], body rate [rad/s]) that world velocities (n, 3) sampled
    every dt_s need at most, accelerations taken over window_s."""
    series = requirement_series(v_world, dt_s, mass_kg, gravity_mps2, window_s, drag)
    rate = float(series.body_rate_radps.max()) if len(series.body_rate_radps) else 0.0
    return float(series.thrust_n.max()), float(series.tilt_rad.max()), rate


def descent_term(accel_down_mps2, gravity_mps2: float):
    """1 - a_down / g: 0 where the trajectory accelerates down at g, below 0 past it (a rotor's
    thrust cannot point down: nothing but gravity pulls a quad down). Elementwise."""
    return 1.0 - np.asarray(accel_down_mps2, dtype=float) / gravity_mps2


def terms(thrust_n: float, tilt_rad: float, rate_radps: float, limits) -> dict[str, float]:
    """The requirements normalised: 1 far from the limit, 0 at it, below 0 past it. `limits`: a
    Limits, or anything with its max_collective_thrust_n, tilt_bound_rad, body_rate_max_radps."""
    return {
        "thrust": 1.0 - thrust_n / limits.max_collective_thrust_n,
        "tilt": 1.0 - tilt_rad / limits.tilt_bound_rad,
        "body_rate": 1.0 - rate_radps / limits.body_rate_max_radps,
    }


def closing_velocities(times_s, p_world, v_world, p_platform, v_platform, closing_time_s: float) -> np.ndarray:
    """The world velocities (n, 3) of a path that starts at the platform's position and velocity and
    joins the trajectory (p_world, v_world at times_s from now) by closing_time_s: the trajectory
    plus the platform's offset e(t) = (e_p + e_v t) s(t / T_c), s(tau) = 1 - 3 tau^2 + 2 tau^3 up to
    tau = 1 (the cubic that leaves the platform's state smoothly and lands on the trajectory with
    its velocity). Flyable from the platform's state now: what this path needs."""
    t = np.asarray(times_s, dtype=float)
    e_p = np.asarray(p_platform, dtype=float) - np.asarray(p_world, dtype=float)[0]
    e_v = np.asarray(v_platform, dtype=float) - np.asarray(v_world, dtype=float)[0]
    tau = np.minimum(t / closing_time_s, 1.0)
    s = 1.0 - 3.0 * tau**2 + 2.0 * tau**3
    ds_dt = np.where(t < closing_time_s, (-6.0 * tau + 6.0 * tau**2) / closing_time_s, 0.0)
    offset = e_p[None, :] + t[:, None] * e_v[None, :]
    return np.asarray(v_world, dtype=float) + e_v[None, :] * s[:, None] + offset * ds_dt[:, None]
