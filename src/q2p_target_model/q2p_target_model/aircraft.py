"""Any JSBSim aircraft as the target (no ROS): by name, `x8` (ours, the default), one of JSBSim's
own package aircraft (`J3Cub`, `c172p`, `paraglider`, ...) or a user's aircraft directory
(`/path/to/MyPlane`, holding `MyPlane.xml`, its engines under `Engines/` or JSBSim's `engine/`).

    aircraft = load_aircraft("J3Cub", dt_s, origin)    # an X8 for "x8": the same object as X8.load
    trim = aircraft.trim(30.0, 200.0)                  # RuntimeError naming the airspeed: no trim
    aircraft.set_state_ned(trim.state_ned(...), trim.controls); aircraft.step(u); aircraft.predict(...)

The interface is the X8's (x8.py): the same 12-state, the same normalized controls
u = [ail, elev, tla, rud] in [[-1, 1], [-1, 1], [0, 1], [-1, 1]], the same predictor on a second
instance. The control mapping of another aircraft is JSBSim's own normalized commands:
u -> fcs/aileron-cmd-norm, fcs/elevator-cmd-norm, fcs/throttle-cmd-norm (every engine),
fcs/rudder-cmd-norm. Their signs are JSBSim's convention, the X8's too: positive elevator =
trailing edge down = nose down, positive aileron = right wing down (tests/test_aircraft.py checks
both on the J3 Cub); +-1 is each aircraft's own full deflection (the X8: +-30 deg), as its flight
control system file scales it. The pitch/roll/yaw trim commands are kept at 0: the trim is in the
controls, as on the X8, so a policy's command is the whole deflection.

What differs from the X8:
- Trim is JSBSim's own trimmer (`simulation/do_simple_trim`: full trim, level or at a flight path
  angle; a steady turn with `bank_rad`), which brings the engines to their steady state; its
  result is checked at the controls the policy will hold (the residual acceleration).
- The predictor's copy of the live state: the rigid body and the commands are exact, as on the X8,
  but an engine's propeller speed is not a settable JSBSim property. The copy starts the engines
  (`propulsion/set-running`) and spins them up to their steady state at the copied flight
  condition (the rigid body frozen: JSBSim's integrators set to none, SPINUP_STEPS of SPINUP_DT_S),
  then restores the state. Measured on the J3 Cub at 25 m/s, trimmed, under a 0.5 up-elevator
  step: 1 s ahead the prediction is 9e-6 m and 3e-5 deg from what the live aircraft flies
  (tests/test_aircraft.py; with JSBSim's own start-up propeller speed instead: 0.40 m and 2.1 deg). The X8's throttle is an actuator state
  of its own and its copy is exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import jsbsim
import numpy as np

from q2p_msgs_py import frames

from .geodesy import GeodeticOrigin
from .jsbsim_fdm import CONTROL_LOWER, CONTROL_UPPER, FT_PER_M, FullState, X8Fdm, actuator_steady_state
from .x8 import DEFAULT_DT_S, KG_M3_PER_SLUG_FT3, X8, X8Trim

X8_NAME = "x8"
# The rigid body frozen while a copied engine spins up (FGPropagate's integrator "none").
_INTEGRATORS = (
    "simulation/integrator/rate/rotational", "simulation/integrator/rate/translational",
    "simulation/integrator/position/rotational", "simulation/integrator/position/translational",
)
SPINUP_DT_S = 0.2
SPINUP_STEPS = 50  # 10 s of engine time: a propeller's speed settles to 1e-5 of itself (J3 Cub)
TRIM_RESIDUAL_MAX = 1e-2  # m/s^2 or rad/s^2 left at the trim controls: more is no trim
_TRIM_CMDS = ("fcs/roll-trim-cmd-norm", "fcs/pitch-trim-cmd-norm", "fcs/yaw-trim-cmd-norm")


@dataclass(frozen=True)
class AircraftSpec:
    """Where JSBSim finds an aircraft: model name, its aircraft directory's parent, engines, systems."""

    name: str
    model: str
    aircraft_path: Path  # holds <model>/<model>.xml
    root: Path  # a JSBSim root (its engine/ and systems/ are the fallback)

    @property
    def is_x8(self) -> bool:
        return self.name == X8_NAME


def jsbsim_package_root() -> Path:
    return Path(jsbsim.get_default_root_dir())


def package_aircraft() -> list[str]:
    """The aircraft JSBSim's Python package ships (each a directory <name>/<name>.xml)."""
    base = jsbsim_package_root() / "aircraft"
    return sorted(d.name for d in base.iterdir() if (d / f"{d.name}.xml").is_file())


def resolve_aircraft(name: str) -> AircraftSpec:
    """`x8`, a JSBSim package aircraft by name, or a directory <dir>/<model>/<model>.xml given as
    <dir>/<model>; ValueError naming what was looked for otherwise."""
    name = str(name).strip()
    root = jsbsim_package_root()
    if name == X8_NAME:
        return AircraftSpec(X8_NAME, X8_NAME, Path(), root)
    given = Path(name).expanduser()
    if "/" in name or given.is_dir():
        directory = given.resolve()
        if not (directory / f"{directory.name}.xml").is_file():
            raise ValueError(f"aircraft directory {directory} holds no {directory.name}.xml")
        return AircraftSpec(name, directory.name, directory.parent, root)
    if (root / "aircraft" / name / f"{name}.xml").is_file():
        return AircraftSpec(name, name, root / "aircraft", root)
    raise ValueError(
        f"no aircraft {name!r}: not 'x8', not a directory, not one of JSBSim's ({', '.join(package_aircraft())})"
    )


class AircraftFdm(X8Fdm):
    """One JSBSim instance of another aircraft (X8Fdm's state access, JSBSim's normalized commands)."""

    def __init__(self, spec: AircraftSpec, dt_s: float = DEFAULT_DT_S, origin: GeodeticOrigin | None = None):
        self.spec = spec
        super().__init__(dt_s, origin)

    def _load_model(self):
        spec = self.spec
        fdm = jsbsim.FGFDMExec(str(spec.root))
        fdm.set_debug_level(0)
        ok = fdm.load_model_with_paths(
            spec.model, str(spec.aircraft_path), str(spec.root / "engine"), str(spec.root / "systems")
        )
        if not ok:
            raise RuntimeError(f"JSBSim could not load aircraft {spec.name!r} from {spec.aircraft_path}")
        fdm.disable_output()  # some package aircraft (c172x) write CSV output into the package
        self._n_engines = fdm.get_propulsion().get_num_engines()
        return fdm

    def _cmd_props(self) -> tuple[str, ...]:
        return ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm", "fcs/throttle-cmd-norm", "fcs/rudder-cmd-norm")

    def _pos_props(self) -> tuple[str, ...]:
        return ()  # nothing to carry: the surfaces follow the commands, the engines are spun up

    def set_controls(self, controls) -> None:
        ail, elev, tla, rud = (float(v) for v in controls)
        self._cmd[0].set_double_value(ail)
        self._cmd[1].set_double_value(elev)
        self._cmd[3].set_double_value(rud)
        for i in range(self._n_engines):
            self.fdm[f"fcs/throttle-cmd-norm[{i}]"] = tla

    def set_full_state(self, state: FullState) -> None:
        """The rigid body and the commands exactly (X8Fdm's reset and run_ic), the engines started
        and spun up to their steady state there (module docstring)."""
        super().set_full_state(FullState(state.x_ned, np.zeros(0), state.controls))
        f = self.fdm
        for prop in _TRIM_CMDS:
            f[prop] = 0.0
        if self._n_engines:
            f["propulsion/set-running"] = -1
            saved = [f[k] for k in _INTEGRATORS]
            for k in _INTEGRATORS:
                f[k] = 0
            f.set_dt(SPINUP_DT_S)
            for _ in range(SPINUP_STEPS):
                f.run()
            for k, v in zip(_INTEGRATORS, saved, strict=True):
                f[k] = v
            f.set_dt(self.dt_s)
            if not f.run_ic():  # the same rigid state again, and its derivatives with the engines' thrust
                raise RuntimeError("JSBSim run_ic failed")


class Aircraft(X8):
    """Another JSBSim aircraft behind the X8's interface (x8.X8: live instance, predictor, trim)."""

    def __init__(self, spec: AircraftSpec, dt_s: float = DEFAULT_DT_S, origin: GeodeticOrigin | None = None):
        self.spec = spec
        self.name = spec.name
        self.dt_s = float(dt_s)
        self.origin = origin or GeodeticOrigin()
        self._live = AircraftFdm(spec, dt_s, self.origin)
        self._scratch = AircraftFdm(spec, dt_s, self.origin)
        self._new_fdm = lambda: AircraftFdm(spec, dt_s, self.origin)
        self.steps = 0
        self.epoch = 0

    def set_state_ned(self, x_ned, controls=None, actuators=None) -> None:
        controls = self._live.controls() if controls is None else np.asarray(controls, dtype=float)
        self.set_full_state(FullState(np.asarray(x_ned, dtype=float), np.zeros(0), controls))

    def trim(self, airspeed_mps: float, altitude_m: float, bank_rad: float = 0.0,
             flight_path_rad: float = 0.0) -> X8Trim:
        """JSBSim's trim at airspeed and altitude (above sea level), level or at a flight path angle,
        a steady turn with a bank. RuntimeError naming the airspeed when it finds none, or none
        within the controls' bounds."""
        f = self._scratch.fdm
        what = (f"no {self.name} trim at {airspeed_mps:g} m/s, {altitude_m:g} m, bank {math.degrees(bank_rad):g} deg, "
                f"flight path {math.degrees(flight_path_rad):g} deg")
        down_m = -(float(altitude_m) - self.origin.alt_m)
        f["ic/lat-geod-deg"], f["ic/long-gc-deg"] = self.origin.lat_deg, self.origin.lon_deg
        f["ic/h-sl-ft"] = float(altitude_m) * FT_PER_M
        f["ic/psi-true-rad"], f["ic/phi-rad"] = 0.0, float(bank_rad)
        f["ic/vt-fps"] = float(airspeed_mps) * FT_PER_M
        f["ic/gamma-rad"] = float(flight_path_rad)
        for prop in ("ic/p-rad_sec", "ic/q-rad_sec", "ic/r-rad_sec"):
            f[prop] = 0.0
        f.reset_to_initial_conditions(0)
        f["propulsion/set-running"] = -1
        if not f.run_ic():
            raise RuntimeError(f"{what}: JSBSim run_ic failed")
        try:
            f.do_trim(5 if bank_rad else 1)  # tTurn, tFull
        except Exception as exc:  # jsbsim.TrimFailureError (its own type per build)
            raise RuntimeError(f"{what}: JSBSim's trim failed ({exc})") from None
        x = self._scratch.x_ned()
        ail = f["fcs/aileron-cmd-norm"] + f["fcs/roll-trim-cmd-norm"]
        elev = f["fcs/elevator-cmd-norm"] + f["fcs/pitch-trim-cmd-norm"]
        rud = f["fcs/rudder-cmd-norm"] + f["fcs/yaw-trim-cmd-norm"]
        controls = np.array([ail, elev, f["fcs/throttle-cmd-norm"], rud])
        if np.any(controls < CONTROL_LOWER) or np.any(controls > CONTROL_UPPER):
            raise RuntimeError(f"{what}: its controls {np.round(controls, 4).tolist()} are outside the bounds")
        # The trim as the policy holds it: the trim commands moved into the controls, checked.
        state = FullState(np.array([0.0, 0.0, down_m, *x[3:]]), np.zeros(0), controls)
        self._scratch.set_full_state(state)
        acc = self._scratch.accelerations()
        err = float(np.max(np.abs(acc)))
        if not math.isfinite(err) or err > TRIM_RESIDUAL_MAX:
            raise RuntimeError(f"{what}: {err:.3g} of acceleration left at its controls")
        alpha, beta = f["aero/alpha-rad"], f["aero/beta-rad"]
        rho = f["atmosphere/rho-slugs_ft3"] * KG_M3_PER_SLUG_FT3
        return X8Trim(
            controls=controls,
            pitch_rad=float(x[frames.PITCH]),
            roll_rad=float(x[frames.ROLL]),
            u_mps=float(x[frames.VEL_U]),
            v_mps=float(x[frames.VEL_V]),
            w_mps=float(x[frames.VEL_W]),
            alpha_rad=float(alpha),
            beta_rad=float(beta),
            elevator_rad=float(f["fcs/elevator-pos-rad"]),
            aileron_rad=float(f["fcs/left-aileron-pos-rad"]),
            throttle=float(controls[2]),
            airspeed_mps=float(airspeed_mps),
            altitude_m=float(altitude_m),
            down_m=down_m,
            flight_path_rad=float(flight_path_rad),
            turn_rate_radps=float(f["velocities/psidot-rad_sec"]),
            rates_frd_radps=np.array(x[frames.RATES_BODY]),
            density_kgm3=float(rho),
            residual=err,
        )


def full_throttle_climb_mps(aircraft: X8, trim: X8Trim) -> float:
    """The steady climb rate [m/s] at the trim's airspeed with the throttle at 1: the excess
    specific power V a / g of the trim state at full throttle (a: the acceleration along the
    velocity), on the aircraft's private instance (the live one is not touched)."""
    controls = trim.controls.copy()
    controls[2] = CONTROL_UPPER[2]
    actuators = np.zeros(0) if isinstance(aircraft, Aircraft) else actuator_steady_state(controls)
    fdm = aircraft._scratch
    fdm.set_full_state(FullState(trim.state_ned(), actuators, controls))
    udot, _, wdot = fdm.accelerations()[:3]
    a_along = udot * math.cos(trim.alpha_rad) + wdot * math.sin(trim.alpha_rad)
    return float(trim.airspeed_mps * a_along / frames.G_MPS2)


def load_aircraft(name: str = X8_NAME, dt_s: float = DEFAULT_DT_S, origin: GeodeticOrigin | None = None,
                  actuator: dict | None = None) -> X8:
    """The aircraft by name (resolve_aircraft): the X8 exactly as X8.load, another as Aircraft."""
    spec = resolve_aircraft(name)
    if spec.is_x8:
        return X8.load(dt_s, origin, actuator)
    if actuator:
        raise ValueError(f"actuator overrides are the X8's (fcs/x8/*), not {spec.name}'s")
    return Aircraft(spec, dt_s, origin)


