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
the airspeed.

A flight-log target (`source: flight_log`) is judged as `q2p-flightlog check` judges it
(q2p_bringup.log_envelope: speed, climb, descent, thrust, tilt, body rate over the replayed window
at `flight_log_time_scale`, against the vehicle the MPC models): beyond anywhere, it is refused the
same way, naming the first moment beyond (log time, criterion) and the time scale that would be
within. Only a run with an mpc is checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from . import config as cfg


class _Verdict:
    """What a start check says: refused (refusals) or not, and its fields for the plan and the report."""

    @property
    def ok(self) -> bool:
        return not self.refusals

    def as_dict(self) -> dict:
        return {k: (v if not isinstance(v, float) or math.isfinite(v) else str(v)) for k, v in self.__dict__.items()}


def _platform(params, tilt_rad: float) -> str:
    """The platform as a refusal names it."""
    return (f"the platform ({params.mass_kg:g} kg, thrust-to-weight {params.thrust_to_weight:.2f}, "
            f"tilt bound mpc.max_tilt_rad = {tilt_rad:g} rad)")


@dataclass
class TargetCheck(_Verdict):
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
    platform = _platform(params, tilt)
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


@dataclass
class FlightLogCheck(_Verdict):
    """A flight-log target judged against the platform (log_envelope.judge_log): the as_dict the
    plan and the report carry."""

    flight_log_path: str
    time_scale: float
    tilt_bound_rad: float
    airborne_s: tuple[float, float] | None
    beyond_share: dict[str, float]  # criterion -> share of the airborne time beyond
    first_beyond: str | None  # "12.30 s (thrust: ...)"
    within_time_scale: float | None  # the smallest of log_envelope.TIME_SCALES within
    judged: bool = True  # False: the log could not be read or holds too little (a warning says which)
    refusals: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    source: str = "flight_log"


def check_flight_log_target(target: dict, mpc: dict) -> FlightLogCheck:
    """target, mpc: the plan's parameter values. A log that cannot be read here is not judged (a
    warning): the plan does not need the data, the target_model node refuses it at its start."""
    from q2p_mpc_node.config import MpcConfig
    from q2p_target_model.config import TargetConfig
    from q2p_target_model.flight_log import load_flight_log
    from q2p_vehicle.params import QuadParams

    from . import log_envelope

    t = TargetConfig.from_values(target)
    params = QuadParams.from_values(mpc)
    tilt = MpcConfig.from_node_values(mpc).max_tilt_rad
    try:
        log = load_flight_log(t.flight_log_path, t.flight_log_format)
    except (OSError, ValueError) as exc:
        return FlightLogCheck(t.flight_log_path, t.flight_log_time_scale, tilt, None, {}, None, None, False,
                              warnings=[f"the flight log is not judged: parameter 'flight_log_path' = "
                                        f"{t.flight_log_path!r}: {exc}"])
    window = (t.flight_log_start_s, None if t.flight_log_end_s < 0 else t.flight_log_end_s)
    judged = log_envelope.judge_log(log, params, tilt, t.flight_log_time_scale, *window)
    if judged is None:
        return FlightLogCheck(t.flight_log_path, t.flight_log_time_scale, tilt, None, {}, None, None, False,
                              warnings=[f"the flight log {t.flight_log_path} has fewer than 2 samples in the "
                                        "replayed window: not judged"])
    first = judged.first_beyond()
    within = log_envelope.within_scale(log, params, tilt, *window)
    check = FlightLogCheck(t.flight_log_path, judged.time_scale, tilt, judged.airborne_s,
                           {k: c.beyond_share for k, c in judged.criteria.items()},
                           None if first is None else log_envelope.describe(*first, judged), within)
    if first is not None:
        shares = ", ".join(f"{k} {100.0 * c.beyond_share:.1f} %" for k, c in judged.criteria.items() if not c.ok)
        platform = _platform(params, tilt)
        check.refusals.append(
            f"the flight log {t.flight_log_path} replayed at time scale {judged.time_scale:g} is beyond {platform} "
            f"first at {check.first_beyond}; beyond: {shares} of the airborne time; within at time scale "
            f"{log_envelope.scale_text(within)} (target_model.flight_log_time_scale; q2p-flightlog check)"
        )
    return check


_CHECKS: dict[str, TargetCheck | FlightLogCheck] = {}


def check_plan_target(params: dict[str, dict], allow_beyond: bool) -> TargetCheck | FlightLogCheck | None:
    """The check for a run's parameters (node -> values), ConfigError when it refuses and the run
    does not allow it; None when the run has no target or no mpc."""
    target, mpc = params.get("target_model"), params.get("mpc")
    if target is None or mpc is None:
        return None
    from q2p_target_model.config import TargetConfig

    try:
        source = TargetConfig.from_values(target).source
    except ValueError as exc:
        raise cfg.ConfigError(f"target_model: {exc}") from None
    vehicle = ("mass_kg", "max_thrust_per_motor_n", "gravity_mps2", "linear_drag_n_per_mps", "max_tilt_rad")
    if source == "flight_log":
        keys = ("flight_log_path", "flight_log_format", "flight_log_start_s", "flight_log_end_s", "flight_log_time_scale")
        key = repr(["flight_log", _file_stamp(target.get("flight_log_path"))] + [target.get(k) for k in keys]
                   + [mpc.get(k) for k in vehicle])
        try:
            check = _CHECKS.get(key) or _CHECKS.setdefault(key, check_flight_log_target(target, mpc))
        except ValueError as exc:
            raise cfg.ConfigError(f"target_model: {exc}") from None
    else:
        check = _jsbsim_check(target, mpc, vehicle)
    if check.refusals and not allow_beyond:
        raise cfg.ConfigError("; ".join(check.refusals) + " (override: --allow-beyond-envelope)")
    return check


def _file_stamp(path) -> tuple | None:
    """What says a log file changed (a rewritten log is judged again)."""
    try:
        st = Path(str(path)).stat()
    except (OSError, ValueError):
        return None
    return st.st_mtime_ns, st.st_size


def _jsbsim_check(target: dict, mpc: dict, vehicle: tuple[str, ...]) -> TargetCheck:
    keys = ("aircraft", "initial_airspeed_mps", "initial_altitude_m", "map_origin_lat_deg", "map_origin_lon_deg", "rate_hz")
    key = repr([target.get(k) for k in keys] + [mpc.get(k) for k in vehicle])
    try:
        return _CHECKS.get(key) or _CHECKS.setdefault(key, check_target(target, mpc))  # an env's episodes repeat it
    except (RuntimeError, ValueError) as exc:
        raise cfg.ConfigError(f"target_model: {exc} (target_model.initial_airspeed_mps, .initial_altitude_m)") from None
