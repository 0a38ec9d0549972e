"""The PX4-like vehicle's flight controllers: mixer, rate loop, attitude loop, position hold.

No ROS import. Simplified after PX4's multicopter stack, enough to rehearse offboard against:
- rate loop: P + I on the body-rate error with gyroscopic feed-forward, torque = J (Kp e + Ki int e)
  + w x J w (PX4's MC_*RATE_P/I scaled by inertia: gains here are in 1/s, not actuator units);
- attitude loop: rate setpoint = -K_att * frames.attitude_error(R, R_d) (geometric, like PX4's MC_*_P);
- position hold: a PD on position and velocity to an acceleration, turned into a thrust vector and a
  desired attitude with the held yaw (PX4's POSCTL/AUTO.LOITER, minus the smooth trajectories);
- mixer: the inverse of the quad-X allocation (q2p_vehicle.dynamics.wrench_matrix), with PX4-style
  desaturation: collective thrust is given up before roll/pitch torque.
"""

from __future__ import annotations

import numpy as np
from q2p_vehicle.dynamics import wrench_matrix
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames

GRAVITY_DIRECTION_NED = np.array([0.0, 0.0, 1.0])


class Mixer:
    def __init__(self, params: QuadParams):
        self._inverse = np.linalg.inv(wrench_matrix(params))
        self._inverse_torque_only = self._inverse[:, 1:]

    def motors(self, thrust_n: float, torque_frd_nm: np.ndarray) -> np.ndarray:
        """Thrust fractions in [0, 1] for a collective thrust and body torques."""
        u = self._inverse @ np.concatenate([[thrust_n], torque_frd_nm])
        # Shift all motors together (changes only collective thrust) to fit [0, 1], as PX4 does.
        high, low = float(np.max(u)), float(np.min(u))
        if high - low <= 1.0:
            u = u - max(0.0, high - 1.0) + max(0.0, -low)
        else:
            # Not even torque alone fits: keep roll/pitch, scale the yaw share down first.
            yaw_part = self._inverse_torque_only[:, 2] * torque_frd_nm[2]
            u = u - yaw_part
            u = u - float(np.mean(u)) + 0.5
            span = float(np.max(u) - np.min(u))
            if span > 1.0:
                u = 0.5 + (u - 0.5) / span
        return np.clip(u, 0.0, 1.0)


class RateController:
    def __init__(
        self, params: QuadParams, gain_per_s: float, integral_per_s2: float = 0.0, integral_limit_radps: float = 0.5
    ):
        self._inertia = np.diag(params.inertia_kg_m2)
        self.gain_per_s = float(gain_per_s)
        self.integral_per_s2 = float(integral_per_s2)
        self.integral_limit = float(integral_limit_radps)
        self._integral = np.zeros(3)

    def reset(self) -> None:
        self._integral[:] = 0.0

    def torque(self, rate_sp_frd: np.ndarray, rate_frd: np.ndarray, dt_s: float) -> np.ndarray:
        error = np.asarray(rate_sp_frd, dtype=float) - rate_frd
        self._integral = np.clip(self._integral + error * dt_s, -self.integral_limit, self.integral_limit)
        alpha = self.gain_per_s * error + self.integral_per_s2 * self._integral
        return self._inertia @ alpha + np.cross(rate_frd, self._inertia @ rate_frd)


def attitude_rate_setpoint(
    rot: np.ndarray, rot_desired: np.ndarray, gain_per_s: float, max_rate_radps: float
) -> np.ndarray:
    """Body rates (FRD) that turn R (body->NED) towards R_d."""
    return np.clip(-gain_per_s * frames.attitude_error(rot, rot_desired), -max_rate_radps, max_rate_radps)


def attitude_from_thrust_direction(thrust_dir_ned: np.ndarray, yaw_rad: float) -> np.ndarray:
    """R_d whose body -z is `thrust_dir_ned` (unit, world NED) and whose heading is yaw."""
    z_body = -thrust_dir_ned / np.linalg.norm(thrust_dir_ned)
    x_course = np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0])
    y_body = np.cross(z_body, x_course)
    y_body /= np.linalg.norm(y_body)
    x_body = np.cross(y_body, z_body)
    return np.column_stack([x_body, y_body, z_body])


class PositionHold:
    """PD position/velocity loop -> (desired attitude, collective thrust along the current body -z)."""

    def __init__(
        self,
        params: QuadParams,
        pos_gain_per_s2: float = 1.0,
        vel_gain_per_s: float = 2.0,
        max_accel_mps2: float = 5.0,
        max_tilt_rad: float = np.radians(35.0),
    ):
        self._params = params
        self.pos_gain = pos_gain_per_s2
        self.vel_gain = vel_gain_per_s
        self.max_accel = max_accel_mps2
        self.max_tilt = max_tilt_rad

    def command(
        self,
        p_ned: np.ndarray,
        v_ned: np.ndarray,
        rot: np.ndarray,
        hold_p_ned: np.ndarray,
        hold_yaw_rad: float,
        descent_rate_mps: float = 0.0,
    ) -> tuple[np.ndarray, float]:
        v_ref = np.array([0.0, 0.0, descent_rate_mps])
        error = hold_p_ned - p_ned
        if descent_rate_mps:
            error[2] = 0.0  # land: follow a sink rate, not a height
        accel = self.pos_gain * error + self.vel_gain * (v_ref - v_ned)
        # Height first, as PX4 does: the vertical demand is limited on its own, the horizontal one
        # shares what is left, so braking from speed never costs altitude.
        accel[2] = np.clip(accel[2], -self.max_accel, self.max_accel)
        horizontal_norm = float(np.linalg.norm(accel[:2]))
        if horizontal_norm > self.max_accel:
            accel[:2] *= self.max_accel / horizontal_norm
        g = self._params.gravity_mps2
        force_dir = accel - g * GRAVITY_DIRECTION_NED  # specific force the thrust must give
        # Limit the tilt of the thrust direction from straight up.
        horizontal = force_dir[:2]
        max_horizontal = abs(force_dir[2]) * np.tan(self.max_tilt)
        h_norm = float(np.linalg.norm(horizontal))
        if h_norm > max_horizontal:
            force_dir[:2] = horizontal * max_horizontal / h_norm
        rot_desired = attitude_from_thrust_direction(force_dir, hold_yaw_rad)
        thrust_n = self._params.mass_kg * float(np.dot(-force_dir, rot[:, 2]))
        return rot_desired, max(0.0, thrust_n)
