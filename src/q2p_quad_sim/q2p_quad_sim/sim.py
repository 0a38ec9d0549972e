"""QuadSim: the platform simulator's state and step. No ROS import.

What the simulator has and the MPC's model does not (the paper, "Experiments"): a first-order motor
lag, seeded sensor noise on what is published, and a constant wind. The equations themselves are
dynamics.state_derivative, the same ones the MPC optimises.

To fly the MPC against a quad it does not know, each off by default: the lag on the
rotor speed instead of the thrust (MOTOR_MODELS: thrust ~ speed^2, so the lag is slower on the way
down than up), seeded Dryden-form gusts on top of the mean wind (gusts.py), and a plant whose
constants differ from the vehicle's (plant_params: mass, inertia, drag, thrust loss; quadratic drag
is a vehicle constant, set in quad_sim's own section to be unknown to the MPC).

Ground: with `ground_altitude_m` set (map frame, up; None = no ground), a step that takes the quad
below it is a crash: the state is frozen where it went through (the simulator stops
integrating), `crashed` is set with the time, and every later step returns that state. A lost
platform then ends as a crash verdict instead of a fall of hundreds of metres.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames
from q2p_vehicle import dynamics

from . import compiled_step
from .gusts import DrydenGusts

if TYPE_CHECKING:  # config.py builds on this module's constants
    from .config import QuadSimConfig

DEFAULT_MOTOR_LAG_S = 1.0 / 30.0  # the paper's T_lag
# What the motor lag filters: "thrust" (the paper's: the thrust fraction) or "rotor_speed" (the
# rotor speed fraction sqrt(u), the thrust its square: what a real ESC and propeller do).
MOTOR_MODELS = ("thrust", "rotor_speed")


def plant_params(
    vehicle: QuadParams,
    mass_scale: float = 1.0,
    inertia_scale: float = 1.0,
    drag_scale: float = 1.0,
    thrust_loss_fraction: float = 0.0,
) -> QuadParams:
    """The simulated quad's constants: the vehicle's (what the MPC believes) with its mass, inertia
    and linear drag scaled and its motors' thrust reduced by thrust_loss_fraction (a sagging
    battery). All at their defaults, the vehicle itself (the same object: bit-identical runs)."""
    for name, value, low, high in (
        ("plant_mass_scale", mass_scale, 0.1, 10.0), ("plant_inertia_scale", inertia_scale, 0.1, 10.0),
        ("plant_drag_scale", drag_scale, 0.0, 10.0), ("thrust_loss_fraction", thrust_loss_fraction, 0.0, 0.9),
    ):
        if not (np.isfinite(value) and low <= value <= high):
            raise ValueError(f"{name} must be in [{low}, {high}], got {value}")
    if (mass_scale, inertia_scale, drag_scale, thrust_loss_fraction) == (1.0, 1.0, 1.0, 0.0):
        return vehicle
    return dataclasses.replace(
        vehicle,
        mass_kg=vehicle.mass_kg * mass_scale,
        inertia_kg_m2=tuple(i * inertia_scale for i in vehicle.inertia_kg_m2),
        linear_drag_n_per_mps=tuple(k * drag_scale for k in vehicle.linear_drag_n_per_mps),
        max_thrust_per_motor_n=vehicle.max_thrust_per_motor_n * (1.0 - thrust_loss_fraction),
    )


def lag_coefficient(dt_s: float, lag_s: float) -> float:
    """a = dt / (dt + T_lag) of y_t = (1 - a) y_{t-1} + a u_t (the paper's filter)."""
    return dt_s / (dt_s + lag_s)


@dataclass(frozen=True)
class OdomNoise:
    """Standard deviations of the white Gaussian noise added to the published state (not the true
    one). Attitude noise is added to the Euler angles."""

    position_m: float = 0.0
    velocity_mps: float = 0.0
    attitude_rad: float = 0.0
    rate_radps: float = 0.0

    def __post_init__(self):
        for name in ("position_m", "velocity_mps", "attitude_rad", "rate_radps"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"noise {name} must be >= 0, got {getattr(self, name)}")

    @property
    def enabled(self) -> bool:
        return any(v > 0.0 for v in (self.position_m, self.velocity_mps, self.attitude_rad, self.rate_radps))

    def std_vector(self) -> np.ndarray:
        return np.repeat([self.position_m, self.velocity_mps, self.attitude_rad, self.rate_radps], 3)


class QuadSim:
    """The simulated platform: true 12-state (NED/FRD), motor outputs, integrator, lag, wind, noise.

    step(u, dt_s) holds the commanded thrust fractions u over dt_s, integrated in `substeps` equal
    steps; the motor lag (when on) filters u once per substep with that substep's a.
    """

    def __init__(
        self,
        params: QuadParams | None = None,
        integrator: str = "rk4",
        substeps: int = 1,
        motor_lag: bool = False,
        motor_lag_s: float = DEFAULT_MOTOR_LAG_S,
        wind_ned_mps: Sequence[float] = (0.0, 0.0, 0.0),
        noise: OdomNoise | None = None,
        seed: int = 0,
        x0_ned: Sequence[float] | None = None,
        ground_altitude_m: float | None = None,
        motor_model: str = "thrust",
        gusts: DrydenGusts | None = None,
    ):
        if integrator not in dynamics.INTEGRATORS:
            raise ValueError(f"integrator {integrator!r} is not one of {sorted(dynamics.INTEGRATORS)}")
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        if not motor_lag_s > 0.0:
            raise ValueError(f"motor_lag_s must be > 0, got {motor_lag_s}")
        self.params = params if params is not None else QuadParams()
        self.integrator = integrator
        self._step = compiled_step.step_for(self.params, integrator)
        self.substeps = int(substeps)
        self.motor_lag = bool(motor_lag)
        self.motor_lag_s = float(motor_lag_s)
        if motor_model not in MOTOR_MODELS:
            raise ValueError(f"motor_model {motor_model!r} is not one of {MOTOR_MODELS}")
        self.motor_model = motor_model
        self._rotor_lag = self.motor_lag and motor_model == "rotor_speed"
        self.gusts = gusts if gusts is not None and gusts.std_mps > 0.0 else None
        wind = np.asarray(wind_ned_mps, dtype=float)
        if wind.shape != (3,) or not np.all(np.isfinite(wind)):
            raise ValueError(f"wind_ned_mps must be 3 finite values, got {wind_ned_mps}")
        # None keeps the still-air fast path (no R^T wind terms).
        self.wind_ned_mps = wind if np.any(wind != 0.0) else None
        self.noise = noise if noise is not None else OdomNoise()
        self._rng = np.random.default_rng(seed)
        self._noise_std = self.noise.std_vector()
        self.ground_altitude_m = ground_altitude_m
        self.reset(x0_ned)

    def reset(self, x0_ned: Sequence[float] | None = None, motor_output: Sequence[float] | None = None):
        """Sets the state (default: at rest at the origin) and the motors' outputs (default: hover,
        so a spawn in flight starts without a lag transient)."""
        x = np.zeros(frames.STATE_SIZE) if x0_ned is None else np.array(x0_ned, dtype=float)
        if x.shape != (frames.STATE_SIZE,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x0_ned must be {frames.STATE_SIZE} finite values")
        self._x = x
        self._y = (
            dynamics.hover_command(self.params)
            if motor_output is None
            else np.array(motor_output, dtype=float)
        )
        self._rotor_speed = np.sqrt(np.clip(self._y, 0.0, None))  # the rotor-speed lag's state
        if self.gusts is not None:
            self.gusts.reset()
        self._wind_now = self.wind_ned_mps
        self.time_s = 0.0
        self.crashed = False
        self.crash_time_s: float | None = None

    @property
    def ground_altitude_m(self) -> float | None:
        return self._ground_altitude_m

    @ground_altitude_m.setter
    def ground_altitude_m(self, value: float | None) -> None:
        if value is not None and not np.isfinite(value):
            raise ValueError(f"ground_altitude_m must be finite or None, got {value}")
        self._ground_altitude_m = None if value is None else float(value)

    def below_ground(self, x_ned) -> bool:
        """Whether a state is under the ground (NED down = -altitude)."""
        return self._ground_altitude_m is not None and -float(x_ned[frames.DOWN]) < self._ground_altitude_m

    @property
    def state(self) -> np.ndarray:
        """The true 12-state NED/FRD (a copy)."""
        return self._x.copy()

    @property
    def motor_output(self) -> np.ndarray:
        """What the motors produce now: the lagged command (= the last command with the lag off)."""
        return self._y.copy()

    @property
    def wind_now_ned_mps(self) -> np.ndarray:
        """The air velocity the last substep flew in: mean wind plus gust (zeros in still air)."""
        return np.zeros(3) if self._wind_now is None else np.array(self._wind_now)

    def _advance_gust(self, x, h_s: float) -> None:
        mean = np.zeros(3) if self.wind_ned_mps is None else self.wind_ned_mps
        airspeed = float(np.linalg.norm(frames.velocity_world_from_state_ned(x) - mean))
        self._wind_now = mean + self.gusts.step(h_s, airspeed)

    def step(self, u: Sequence[float], dt_s: float) -> np.ndarray:
        """Advances by dt_s holding command u (4 thrust fractions, clipped to [0, 1]); returns the state.
        After a crash the state stays where the ground was hit (time still advances)."""
        if self.crashed:
            self.time_s += dt_s
            return self.state
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        h = dt_s / self.substeps
        a = lag_coefficient(h, self.motor_lag_s) if self.motor_lag else 1.0
        x = self._x
        for i in range(self.substeps):
            if self._rotor_lag:
                self._rotor_speed = (1.0 - a) * self._rotor_speed + a * np.sqrt(u)
                self._y = self._rotor_speed * self._rotor_speed
            else:
                self._y = (1.0 - a) * self._y + a * u
            if self.gusts is not None:
                self._advance_gust(x, h)
            x = self._step(x, self._y, self._wind_now, h)
            if self.below_ground(x):
                self.crashed = True
                self.crash_time_s = self.time_s + (i + 1) * h
                break
        if not np.all(np.isfinite(x)):
            raise FloatingPointError(f"state diverged at t = {self.time_s:.3f} s: {x}")
        self._x = x
        self.time_s += dt_s
        return self.state

    def measured_state(self) -> np.ndarray:
        """The state as published: the true state plus the seeded noise (if any); yaw wrapped."""
        x = self._x.copy()
        if self.noise.enabled:
            x += self._rng.normal(0.0, 1.0, frames.STATE_SIZE) * self._noise_std
        x[frames.YAW] = (x[frames.YAW] + np.pi) % (2.0 * np.pi) - np.pi
        return x


def level_state_from_world_velocity(
    position_ned_m: Sequence[float], yaw_rad: float, velocity_ned_mps: Sequence[float]
) -> np.ndarray:
    """A level (roll = pitch = 0), non-rotating 12-state at a position, heading and world velocity:
    the engagement spawn."""
    x = np.zeros(frames.STATE_SIZE)
    x[frames.POS] = position_ned_m
    x[frames.YAW] = yaw_rad
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    vn, ve, vd = (float(v) for v in velocity_ned_mps)
    # Body FRD velocity of a level body: R_z(yaw)^T v_ned.
    x[frames.VEL_BODY] = (c * vn + s * ve, -s * vn + c * ve, vd)
    return x


def integrate_plan(sim: QuadSim, command_at, t_from_ns: int, t_to_ns: int, dt_ns: int) -> int:
    """Integrates sim from t_from_ns to t_to_ns in steps of dt_ns (the last one shorter if needed),
    applying command_at(t_ns) (the zero-order hold of the plan) at the start of each step.
    Returns t_to_ns."""
    t_ns = int(t_from_ns)
    while t_ns < t_to_ns:
        h_ns = min(int(dt_ns), int(t_to_ns) - t_ns)
        sim.step(command_at(t_ns), h_ns * 1e-9)
        t_ns += h_ns
    return t_ns


# --- the quad_sim node's set-up and engagement (the node and the in-process loop) ---------------
def initial_state(cfg: QuadSimConfig) -> np.ndarray:
    """The spawn of initial_position_enu_m, initial_yaw_enu_rad, initial_velocity_enu_mps."""
    position_ned = frames.enu_to_ned_position(np.asarray(cfg.initial_position_enu_m, dtype=float))
    velocity_ned = frames.enu_to_ned_position(np.asarray(cfg.initial_velocity_enu_mps, dtype=float))
    yaw_ned = float(frames.wrap_angle_rad(0.5 * np.pi - cfg.initial_yaw_enu_rad))
    return level_state_from_world_velocity(position_ned, yaw_ned, velocity_ned)


def sim_from_config(cfg: QuadSimConfig) -> QuadSim:
    """The QuadSim of the quad_sim node's config, at its spawn."""
    noise = OdomNoise(cfg.noise_position_std_m, cfg.noise_velocity_std_mps, cfg.noise_attitude_std_rad,
                      cfg.noise_rate_std_radps)
    plant = plant_params(cfg.vehicle, cfg.plant_mass_scale, cfg.plant_inertia_scale, cfg.plant_drag_scale,
                         cfg.thrust_loss_fraction)
    gusts = DrydenGusts(cfg.gust_std_mps, cfg.gust_length_m, cfg.gust_seed) if cfg.gust_std_mps > 0.0 else None
    return QuadSim(
        plant,
        integrator=cfg.integrator,
        substeps=cfg.substeps,
        motor_lag=cfg.motor_lag,
        motor_lag_s=cfg.motor_lag_s,
        wind_ned_mps=cfg.wind_ned_mps,
        noise=noise,
        seed=cfg.noise_seed,
        x0_ned=initial_state(cfg),
        motor_model=cfg.motor_lag_model,
        gusts=gusts,
    )


def place_ground(sim: QuadSim, ground_below_spawn_m: float) -> None:
    """The ground ground_below_spawn_m under the sim's current state (its spawn or engagement), in
    the map frame; 0 or less: no ground."""
    below = float(ground_below_spawn_m)
    sim.ground_altitude_m = -float(sim.state[frames.DOWN]) - below if below > 0.0 else None


def engage_state_from_target(x_target_ned, offset_ned_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """engage_from_target: the platform at the target's position (plus offset_ned_m), heading and
    world velocity, level."""
    x = np.asarray(x_target_ned, dtype=float)
    position = x[frames.POS] + np.asarray(offset_ned_m, dtype=float)
    return level_state_from_world_velocity(position, x[frames.YAW], frames.velocity_world_from_state_ned(x))
