"""Can the platform mimic the target's trim at all? Checked by the launcher before anything starts
(no ROS): the aircraft trimmed where target_model will trim it, against the platform the MPC
models, with the numbers.

- level speed: the trim's airspeed (still air: its ground speed) against the platform's top level
  speed at the MPC's tilt bound (`mpc.max_tilt_rad`) and its motors' thrust
  (q2p_vehicle.steady.top_speed_mps);
- climb: the trim's climb rate (airspeed x sin flight path; 0 level) against the platform's top
  climb at that speed (top_climb_mps);
- and, as information, the aircraft's full-throttle climb at that airspeed
  (aircraft.full_throttle_climb_mps): a policy can command it; beyond the platform's it is a
  warning, not a refusal (the X8's Gryte throttle climbs 27 m/s).

A target beyond the first two is refused (ConfigError, exit 2) naming both speeds, unless the run
allows it (`q2p-launch --allow-beyond-envelope`). A target that has no trim there is refused naming
the airspeed. Only a JSBSim target with an mpc in the run is checked (a flight log:
`q2p-flightlog check`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import config as cfg


@dataclass
class TargetCheck:
    aircraft: str
    airspeed_mps: float
    altitude_m: float
    tilt_bound_rad: float
    top_speed_mps: float
    trim_climb_mps: float
    top_climb_mps: float  # at the trim's airspeed
    full_throttle_climb_mps: float
    refusals: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.refusals

    def as_dict(self) -> dict:
        return {k: (v if not isinstance(v, float) or math.isfinite(v) else str(v)) for k, v in self.__dict__.items()}


def check_target(target: dict, mpc: dict) -> TargetCheck:
    """target, mpc: the parameter values the two nodes get (the plan's). RuntimeError naming the
    airspeed when the aircraft has no trim there."""
    from q2p_mpc_node.config import MpcConfig
    from q2p_target_model.aircraft import full_throttle_climb_mps, load_aircraft
    from q2p_target_model.config import TargetConfig
    from q2p_target_model.geodesy import GeodeticOrigin
    from q2p_vehicle.params import QuadParams
    from q2p_vehicle.steady import top_climb_mps, top_speed_mps

    t = TargetConfig.from_values(target)
    name, airspeed, altitude = t.aircraft, t.initial_airspeed_mps, t.initial_altitude_m
    origin = GeodeticOrigin(t.map_origin_lat_deg, t.map_origin_lon_deg, altitude)
    aircraft = load_aircraft(name, t.dt_s, origin)
    trim = aircraft.trim(airspeed, altitude)
    params = QuadParams.from_values(mpc)
    tilt = MpcConfig.from_node_values(mpc).max_tilt_rad
    top_speed = top_speed_mps(params, tilt)
    trim_climb = airspeed * math.sin(trim.flight_path_rad)
    top_climb = top_climb_mps(params, tilt, airspeed) if airspeed <= top_speed else -math.inf
    full_climb = full_throttle_climb_mps(aircraft, trim)
    check = TargetCheck(name, airspeed, altitude, tilt, top_speed, trim_climb, top_climb, full_climb)
    platform = (f"the platform ({params.mass_kg:g} kg, thrust-to-weight {params.thrust_to_weight:.2f}, "
                f"tilt bound mpc.max_tilt_rad = {tilt:g} rad)")
    if airspeed > top_speed:
        check.refusals.append(
            f"{name} trimmed at {airspeed:g} m/s flies level at {airspeed:g} m/s, but {platform} reaches "
            f"{top_speed:.1f} m/s at most: it cannot mimic this target"
        )
    elif trim_climb > top_climb:
        check.refusals.append(
            f"{name}'s trim climbs at {trim_climb:.2f} m/s at {airspeed:g} m/s, but {platform} climbs at "
            f"{top_climb:.2f} m/s at most at that speed"
        )
    if check.ok and full_climb > top_climb:
        check.warnings.append(
            f"{name} climbs at {full_climb:.1f} m/s at full throttle at {airspeed:g} m/s, the platform at "
            f"{top_climb:.1f} m/s at most: a full-throttle climb is beyond it"
        )
    return check


_CHECKS: dict[str, TargetCheck] = {}


def check_plan_target(params: dict[str, dict], allow_beyond: bool) -> TargetCheck | None:
    """The check for a run's parameters (node -> values), ConfigError when it refuses and the run
    does not allow it; None when the run has no JSBSim target or no mpc."""
    target, mpc = params.get("target_model"), params.get("mpc")
    if target is None or mpc is None:
        return None
    from q2p_target_model.config import TargetConfig

    try:
        source = TargetConfig.from_values(target).source
    except ValueError as exc:
        raise cfg.ConfigError(f"target_model: {exc}") from None
    if source != "jsbsim":
        return None
    keys = ("aircraft", "initial_airspeed_mps", "initial_altitude_m", "map_origin_lat_deg", "map_origin_lon_deg", "rate_hz")
    vehicle = ("mass_kg", "max_thrust_per_motor_n", "gravity_mps2", "linear_drag_n_per_mps", "max_tilt_rad")
    key = repr([target.get(k) for k in keys] + [mpc.get(k) for k in vehicle])
    try:
        check = _CHECKS.get(key) or _CHECKS.setdefault(key, check_target(target, mpc))  # an env's episodes repeat it
    except (RuntimeError, ValueError) as exc:
        raise cfg.ConfigError(f"target_model: {exc} (target_model.initial_airspeed_mps, .initial_altitude_m)") from None
    if check.refusals and not allow_beyond:
        raise cfg.ConfigError("; ".join(check.refusals) + " (override: --allow-beyond-envelope)")
    return check
