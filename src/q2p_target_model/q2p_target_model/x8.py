"""The X8 core (no ROS): the JSBSim Skywalker X8 as a 12-state system with normalized controls.

    x = [north_m, east_m, down_m, u, v, w (body FRD m/s), roll, pitch, yaw (ZYX rad), p, q, r (FRD rad/s)]
    u = [ail, elev, tla, rud], bounds [[-1, 1], [-1, 1], [0, 1], [-1, 1]]; +-1 is +-30 deg of
        equivalent aileron/elevator (positive elevator = trailing edge down = nose down; positive
        aileron = right wing down), tla is Gryte's throttle, the rudder is accepted and does nothing.

Position is local NED relative to a geodetic origin (default lat 0, lon 0, sea level), so
down_m = -altitude above sea level when the origin is at sea level. The actuators (first-order lag
0.05 s + 3.49 rad/s rate limit on the surfaces, 0.2 s lag on the throttle; see x8.xml) are part of the
state: `full_state()` / `set_full_state()` carry them.

Prediction (Algorithm 1, lines 1-3 of the paper) runs on a second JSBSim instance that is set to the
live aircraft's full state, so the live aircraft is never touched. That is also cheaper than saving,
running and restoring the live instance (`python -m q2p_bench.target_model` prints the figures):
both need one exact state set (run_ic), but save/restore needs it on the live instance *and* loses the
live integrator's derivative history.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from q2p_msgs_py import frames

from .geodesy import GeodeticOrigin
from .jsbsim_fdm import (
    CONTROL_LOWER,
    CONTROL_UPPER,
    N_CONTROLS,
    SURFACE_LIMIT_RAD,
    FullState,
    X8Fdm,
    actuator_steady_state,
)
from .zoh import zoh_values

DEFAULT_DT_S = 1.0 / 120.0
KG_M3_PER_SLUG_FT3 = 515.378818


@dataclass(frozen=True)
class X8Trim:
    """A steady flight condition of the X8 (level: bank 0 and flight path 0)."""

    controls: np.ndarray  # (4,) normalized [ail, elev, tla, rud]
    pitch_rad: float
    roll_rad: float
    u_mps: float
    v_mps: float
    w_mps: float
    alpha_rad: float
    beta_rad: float
    elevator_rad: float
    aileron_rad: float
    throttle: float
    airspeed_mps: float
    altitude_m: float  # above sea level
    down_m: float  # the same altitude as the NED down of the X8 that trimmed (origin not at sea level)
    flight_path_rad: float
    turn_rate_radps: float  # yaw rate of the steady turn, positive clockwise seen from above
    rates_frd_radps: np.ndarray  # (3,) body p, q, r of the steady condition
    density_kgm3: float
    residual: float  # largest |acceleration| left, m/s^2 or rad/s^2

    def state_ned(self, position_ned_m=(0.0, 0.0, None), yaw_rad: float = 0.0) -> np.ndarray:
        """The 12-state of this condition at a position (down defaults to the trim altitude) and heading."""
        north, east, down = position_ned_m
        down = self.down_m if down is None else down
        return np.array(
            [north, east, down, self.u_mps, self.v_mps, self.w_mps, self.roll_rad, self.pitch_rad, yaw_rad,
             *self.rates_frd_radps]
        )

    def full_state(self, position_ned_m=(0.0, 0.0, None), yaw_rad: float = 0.0) -> FullState:
        return FullState(
            self.state_ned(position_ned_m, yaw_rad), actuator_steady_state(self.controls), self.controls.copy()
        )


@dataclass(frozen=True)
class StepGrid:
    """Where offsets times_s from now fall on the integration steps of dt_s: the step below and
    above each, its fractional step, and the steps a prediction must record."""

    lower: np.ndarray
    upper: np.ndarray
    steps_f: np.ndarray
    needed: tuple[int, ...]

    @classmethod
    def of(cls, times_s, dt_s: float) -> StepGrid:
        steps_f = np.asarray(times_s, dtype=float) / dt_s
        lower = np.floor(steps_f + 1e-9).astype(int)
        upper = np.maximum(np.ceil(steps_f - 1e-9).astype(int), lower)
        return cls(lower, upper, steps_f, tuple(sorted(set(lower.tolist()) | set(upper.tolist()))))

    @property
    def n_steps(self) -> int:
        return self.needed[-1]

    def interpolate(self, recorded: dict) -> np.ndarray:
        """States (m, 12) at the offsets from the states recorded at the needed steps (step -> x)."""
        # All offsets at once (a reference is 21 of them, at 50 Hz): elementwise, the same
        # operations as one offset at a time, so the same bits.
        a = np.array([recorded[k] for k in self.lower.tolist()])
        b = np.array([recorded[k] for k in self.upper.tolist()])
        b[:, frames.EULER] = a[:, frames.EULER] + frames.wrap_angle_rad(b[:, frames.EULER] - a[:, frames.EULER])
        states = a + (self.steps_f - self.lower)[:, None] * (b - a)
        states[:, frames.EULER] = frames.wrap_angle_rad(states[:, frames.EULER])
        on_step = self.lower == self.upper
        states[on_step] = a[on_step]  # exactly the recorded state (no wrap of its angles)
        return states


def schedule_controls(schedule, t0_s: float, n_steps: int, dt_s: float) -> np.ndarray:
    """The controls (n_steps, 4) a schedule gives the steps from t0_s on: an object with
    `value_at(t_abs_s)` (optionally `values_at(times_abs_s)`, the same over an array), or a tuple
    (times_s, values (n, 4)) of offsets from t0_s (zero-order hold)."""
    step_starts = np.arange(n_steps) * dt_s
    if isinstance(schedule, tuple):
        offsets, values = schedule
        return zoh_values(np.asarray(offsets, float), np.asarray(values, float), step_starts)
    if hasattr(schedule, "values_at"):  # vectorised over the steps: the same values
        return np.asarray(schedule.values_at(t0_s + step_starts), float).reshape(n_steps, N_CONTROLS)
    return np.array([schedule.value_at(t0_s + t) for t in step_starts]).reshape(n_steps, N_CONTROLS)


class X8:
    """The live X8 plus a private second instance for trim and prediction."""

    def __init__(self, dt_s: float = DEFAULT_DT_S, origin: GeodeticOrigin | None = None, actuator=None):
        self.dt_s = float(dt_s)
        self.origin = origin or GeodeticOrigin()
        self._live = X8Fdm(dt_s, self.origin, actuator)
        self._scratch = X8Fdm(dt_s, self.origin, actuator)
        self._new_fdm = lambda: X8Fdm(dt_s, self.origin, actuator)
        self.steps = 0  # live steps taken since the last set_state
        self.epoch = 0  # set_state calls: a step count is of one epoch

    @classmethod
    def load(cls, dt_s: float = DEFAULT_DT_S, origin: GeodeticOrigin | None = None, actuator=None) -> X8:
        """Loads the packaged X8. `actuator` overrides fcs/x8/* properties, e.g. {"surface-tau-s": 0.02}."""
        return cls(dt_s, origin, actuator)

    # --- live aircraft ------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self.steps * self.dt_s

    @property
    def fdm(self) -> X8Fdm:
        """The live JSBSim instance (read properties from it; do not step it directly)."""
        return self._live

    def set_state_ned(self, x_ned, controls=None, actuators=None) -> None:
        """Sets the 12-state. `controls` (default: keep the current ones) become the held command;
        the actuators start at their steady state for those controls unless given."""
        controls = self._live.controls() if controls is None else np.asarray(controls, dtype=float)
        actuators = actuator_steady_state(controls) if actuators is None else np.asarray(actuators, float)
        self.set_full_state(FullState(np.asarray(x_ned, dtype=float), actuators, controls))

    def set_full_state(self, state: FullState) -> None:
        self._live.set_full_state(state)
        self.steps = 0
        self.epoch += 1

    def move_to(self, x_ned, controls) -> None:
        """Puts the live aircraft in another state mid-flight, its clock running on (a re-engagement:
        the held commands keep their times); the actuators at their steady state for `controls`."""
        controls = np.asarray(controls, dtype=float)
        self._live.set_full_state(FullState(np.asarray(x_ned, dtype=float), actuator_steady_state(controls), controls))
        self.epoch += 1  # a carried prediction of the old state is void (lookahead.py)

    def new_instance(self):
        """Another JSBSim instance of this aircraft (the same model, step and map origin)."""
        return self._new_fdm()

    def state_ned(self) -> np.ndarray:
        return self._live.x_ned()

    def full_state(self) -> FullState:
        return self._live.full_state()

    def step(self, controls, n_steps: int = 1) -> np.ndarray:
        """Holds `controls` (clipped to the bounds by the model) for n_steps of dt; returns the state."""
        self._live.set_controls(np.asarray(controls, dtype=float))
        self._live.run(n_steps)
        self.steps += int(n_steps)
        return self._live.x_ned()

    # --- prediction ---------------------------------------------------------------------------
    def predict(self, schedule, horizon_s: float, out_dt_s: float, start: FullState | None = None):
        """Rolls the X8 forward from its current full state (or `start`) over horizon_s under a
        zero-order-hold control schedule, without touching the live aircraft.

        schedule: an object with `value_at(t_abs_s)` (absolute time; now = self.time_s; optionally
        `values_at(times_abs_s)`, the same over an array), or a tuple
        (times_s, values (n, 4)) of offsets from now. Returns (times_s offsets (m,), states (m, 12))
        at 0, out_dt, ..., horizon (m = round(horizon/out_dt) + 1)."""
        n_out = int(round(horizon_s / out_dt_s)) + 1
        times_out = np.arange(n_out) * out_dt_s
        return times_out, self.predict_at(schedule, times_out, start)

    def predict_at(self, schedule, times_s, start: FullState | None = None) -> np.ndarray:
        """States (m, 12) at the offsets times_s (m,) >= 0 from now (see `predict`). Offsets that fall
        between integration steps are interpolated linearly (Euler angles along the short way)."""
        grid = StepGrid.of(times_s, self.dt_s)
        u_steps = schedule_controls(schedule, self.time_s, grid.n_steps, self.dt_s)
        fdm = self._scratch
        fdm.set_full_state(self._live.full_state() if start is None else start)
        recorded = {0: fdm.x_ned()}
        wanted = set(grid.needed)
        # The commands change every few steps (zero-order hold): setting JSBSim's four command
        # properties again with the same values does nothing, so only changes are set.
        changed = np.ones(grid.n_steps, dtype=bool)
        changed[1:] = np.any(u_steps[1:] != u_steps[:-1], axis=1)
        for k in range(grid.n_steps):
            if changed[k]:
                fdm.set_controls(u_steps[k])
            fdm.run(1)
            if k + 1 in wanted:
                recorded[k + 1] = fdm.x_ned()
        return grid.interpolate(recorded)

    # --- trim --------------------------------------------------------------------------------
    def trim(
        self,
        airspeed_mps: float,
        altitude_m: float,
        bank_rad: float = 0.0,
        flight_path_rad: float = 0.0,
    ) -> X8Trim:
        """Steady flight at airspeed and altitude (above sea level), with a bank angle and a flight
        path angle (climb positive): level flight by default, a steady (climbing) turn otherwise.

        Solves for alpha, beta, pitch, elevator, aileron, throttle and turn rate so that the body
        accelerations udot, vdot, wdot, pdot, qdot, rdot (evaluated by JSBSim itself, run_ic on the
        private instance) vanish and the velocity climbs at the flight path angle. Raises
        RuntimeError when no trim within the control bounds exists. The trim's state_ned() puts
        down at -(altitude - origin altitude), i.e. at that altitude in this X8's frame."""
        fdm = self._scratch
        phi = float(bank_rad)
        down_m = -(float(altitude_m) - self.origin.alt_m)

        def state_of(z):
            alpha, beta, theta, elev, ail, thr, omega = z
            u, v, w = frames.body_velocity_from_air_data(airspeed_mps, alpha, beta)
            # Steady turn: the body rates of a constant yaw rate omega at fixed bank and pitch.
            pqr = omega * np.array([-np.sin(theta), np.sin(phi) * np.cos(theta), np.cos(phi) * np.cos(theta)])
            x = np.array([0.0, 0.0, down_m, u, v, w, phi, theta, 0.0, *pqr])
            act = np.array([ail, elev, thr, 0.0])
            controls = np.array([ail / SURFACE_LIMIT_RAD, elev / SURFACE_LIMIT_RAD, thr, 0.0])
            return x, act, controls

        def residual(z):
            x, act, controls = state_of(z)
            fdm.set_full_state(FullState(x, act, controls))
            v_down = frames.velocity_world_from_state_ned(x)[2]
            return np.concatenate([fdm.accelerations(), [(v_down + airspeed_mps * np.sin(flight_path_rad))]])

        z0 = np.array([0.03, 0.0, 0.03 + flight_path_rad, 0.04, 0.0, 0.15, frames.G_MPS2 * np.tan(phi) / airspeed_mps])
        sol = root(residual, z0, method="hybr", options={"xtol": 1e-12})
        res = residual(sol.x)
        err = float(np.max(np.abs(res)))
        alpha, beta, theta, elev, ail, thr, omega = sol.x
        controls = np.array([ail / SURFACE_LIMIT_RAD, elev / SURFACE_LIMIT_RAD, thr, 0.0])
        # Judged by the residual, not by the solver's flag: MINPACK's hybr can stop at a residual
        # of 1e-13 and still say it is "not making good progress" (no step left to meet xtol).
        if err > 1e-6 or np.any(controls < CONTROL_LOWER) or np.any(controls > CONTROL_UPPER):
            raise RuntimeError(
                f"no X8 trim at {airspeed_mps} m/s, {altitude_m} m, bank {bank_rad} rad, "
                f"flight path {flight_path_rad} rad (residual {err:.3g}, controls {controls})"
            )
        x, _, _ = state_of(sol.x)
        rho = fdm.get_property("atmosphere/rho-slugs_ft3") * KG_M3_PER_SLUG_FT3
        return X8Trim(
            controls=controls,
            pitch_rad=float(theta),
            roll_rad=phi,
            u_mps=float(x[frames.VEL_U]),
            v_mps=float(x[frames.VEL_V]),
            w_mps=float(x[frames.VEL_W]),
            alpha_rad=float(alpha),
            beta_rad=float(beta),
            elevator_rad=float(elev),
            aileron_rad=float(ail),
            throttle=float(thr),
            airspeed_mps=float(airspeed_mps),
            altitude_m=float(altitude_m),
            down_m=down_m,
            flight_path_rad=float(flight_path_rad),
            turn_rate_radps=float(omega),
            rates_frd_radps=x[frames.RATES_BODY].copy(),
            density_kgm3=float(rho),
            residual=err,
        )
