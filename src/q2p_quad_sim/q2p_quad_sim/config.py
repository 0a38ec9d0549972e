"""The simulator's typed config: every parameter quad_sim_node declares, written once (the vehicle
its own part, QuadParams, declared under the same names by every node that models the vehicle).

The node and the in-process loop build their QuadSim from it (sim.sim_from_config).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from q2p_msgs_py.params import ParamConfig, config_field, param_field
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import convert, frames

from .plan import DEFAULT_CLIP_TOLERANCE
from .sim import DEFAULT_MOTOR_LAG_S, MOTOR_MODELS


def _vector3(cfg, name: str) -> np.ndarray:
    v = np.asarray(getattr(cfg, name), dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"parameter {name!r} needs 3 finite values, got {getattr(cfg, name)!r}")
    return v


@dataclass(frozen=True)
class QuadSimConfig(ParamConfig):
    integrator: str = param_field("rk4", "integration scheme", choices=("rk4", "euler2"))
    sim_dt_s: float = param_field(0.005, "integration step [s]; tick_period_s must be a multiple of it", 1e-4, 0.1)
    substeps: int = param_field(1, "integrator substeps per sim_dt_s step", 1, 100)
    motor_lag: bool = param_field(False, "first-order motor lag y = (1-a) y + a u, a = dt/(dt+T_lag) (not in the MPC "
                                  "model)")
    motor_lag_s: float = param_field(DEFAULT_MOTOR_LAG_S, "T_lag of the motor lag [s]", 1e-4, 5.0)
    motor_lag_model: str = param_field("thrust", "what the motor lag filters: the thrust fraction (the paper's) or the "
                                       "rotor speed (thrust ~ speed^2)", choices=MOTOR_MODELS)
    # The plant against the MPC's model (the vehicle block is what the MPC believes): off at 1 / 0.
    plant_mass_scale: float = param_field(1.0, "simulated mass / the vehicle's mass_kg", 0.1, 10.0)
    plant_inertia_scale: float = param_field(1.0, "simulated inertia / the vehicle's inertia_kg_m2", 0.1, 10.0)
    plant_drag_scale: float = param_field(1.0, "simulated linear drag / the vehicle's linear_drag_n_per_mps", 0.0, 10.0)
    thrust_loss_fraction: float = param_field(0.0, "share of every motor's max_thrust_per_motor_n the plant lacks "
                                              "(battery)", 0.0, 0.9)
    gust_std_mps: float = param_field(0.0, "Dryden-form gusts on the wind, std per NED axis (0: none) [m/s]", 0.0, 30.0)
    gust_length_m: float = param_field(200.0, "the gusts' turbulence length scale L (tau = L / airspeed) [m]",
                                       1.0, 5000.0)
    gust_seed: int = param_field(0, "seed of the gusts", 0, 2**31 - 1)
    noise_position_std_m: float = param_field(0.0, "std of the noise on the published position [m]", 0.0, 100.0)
    noise_velocity_std_mps: float = param_field(0.0, "std of the noise on the published body velocity [m/s]", 0.0, 100.0)
    noise_attitude_std_rad: float = param_field(0.0, "std of the noise on the published Euler angles [rad]", 0.0, 3.0)
    noise_rate_std_radps: float = param_field(0.0, "std of the noise on the published body rates [rad/s]", 0.0, 100.0)
    noise_seed: int = param_field(0, "seed of the odometry noise", 0, 2**31 - 1)
    wind_enu_mps: tuple = param_field((0.0, 0.0, 0.0), "constant wind (air velocity) in map ENU: east, north, up [m/s]")
    initial_position_enu_m: tuple = param_field((0.0, 0.0, 0.0), "spawn position in map ENU [m]")
    initial_yaw_enu_rad: float = param_field(0.0, "spawn heading, ENU yaw (0 = facing east, CCW positive) [rad]",
                                             -7.0, 7.0)
    initial_velocity_enu_mps: tuple = param_field((0.0, 0.0, 0.0), "spawn velocity in map ENU (level attitude) [m/s]")
    engage_from_target: bool = param_field(False, "spawn at the target's first /q2p/target/odom: same position, "
                                           "heading, world velocity, level")
    engage_offset_enu_m: tuple = param_field((0.0, 0.0, 0.0), "engage_from_target: spawn this far off the target, "
                                             "map ENU [m]")
    ground_below_spawn_m: float = param_field(150.0, "ground this far below the spawn/engagement altitude; the quad "
                                              "under it is a crash (0: no ground) [m]", 0.0, 1e5)
    lockstep: bool = param_field(False, "own /clock and step only when the tick's motor command arrived "
                                 "(docs/lockstep.md)")
    lockstep_timeout_s: float = param_field(1.0, "bounded wait for a tick's motor command (wall) [s]", 0.001, 600.0)
    startup_timeout_s: float = param_field(60.0, "wall time allowed for the first command / target odometry [s]",
                                           0.1, 3600.0)
    lockstep_start_subscriptions: tuple = param_field(
        (0, 0), "lock-step: the first tick waits until /clock and /q2p/platform/odom have at least this many matched "
        "subscriptions (the launcher's count, its recorder's among them; 0: no wait)")
    lockstep_start_held: bool = param_field(
        False, "lock-step: the first tick also waits until this is set false at run time (the launcher does, once its "
        "recorder is matched with this node's publishers: a subscriber matched later misses it)")
    lockstep_stop_at_s: float = param_field(
        0.0, "lock-step: the last tick, sim time [s]: nothing steps after its command (0: run on; the launcher sets the "
        "run's duration, so every node's last status is of the run)", 0.0, 1e9)
    tick_period_s: float = param_field(0.02, "lock-step tick = the MPC control period [s]", 0.001, 1.0)
    odom_rate_hz: float = param_field(50.0, "odometry rate in real time [Hz]", 1.0, 1000.0)
    command_clip_tolerance: float = param_field(DEFAULT_CLIP_TOLERANCE, "motor values outside [0,1] by at most this "
                                                "are clipped (counted); further out rejects the command", 0.0, 1.0)
    vehicle: QuadParams = config_field(QuadParams)

    def __post_init__(self):
        if convert.s_to_ns(self.tick_period_s) % convert.s_to_ns(self.sim_dt_s):
            raise ValueError(f"parameter 'tick_period_s' = {self.tick_period_s} is not a multiple of sim_dt_s = {self.sim_dt_s}")
        counts = [int(v) for v in self.lockstep_start_subscriptions]
        if len(counts) != 2 or min(counts) < 0:
            raise ValueError(f"parameter 'lockstep_start_subscriptions' needs 2 counts >= 0, got {counts}")
        for name in ("wind_enu_mps", "initial_position_enu_m", "initial_velocity_enu_mps", "engage_offset_enu_m"):
            _vector3(self, name)

    @property
    def wind_ned_mps(self) -> np.ndarray:
        return frames.enu_to_ned_position(np.asarray(self.wind_enu_mps, dtype=float))

    @property
    def engage_offset_ned_m(self) -> np.ndarray:
        """engage_offset_enu_m in NED (the offset start: 0 = on the target)."""
        return frames.enu_to_ned_position(np.asarray(self.engage_offset_enu_m, dtype=float))
