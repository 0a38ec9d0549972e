"""The target model's typed config: every parameter target_model_node declares, written once.

The node, the in-process loop and the gym backends build their Target from it
(Target.from_config); the launcher checks `--set` and the gym checks its episode options against
its declared ranges (TargetConfig.param).
"""

from __future__ import annotations

from dataclasses import dataclass

from q2p_msgs_py.params import ParamConfig, config_field, param_field

from .shield import ShieldConfig

SOURCES = ("jsbsim", "flight_log")
FLIGHT_LOG_FORMATS = ("q2p_csv", "alfa", "ulog", "dataflash", "tlog")


@dataclass(frozen=True)
class TargetConfig(ParamConfig):
    source: str = param_field("jsbsim", "target source: a JSBSim aircraft (`aircraft`) or a recorded flight",
                              choices=SOURCES)
    aircraft: str = param_field("x8", "the JSBSim aircraft: x8 (ours), one of JSBSim's package aircraft (J3Cub, "
                                "c172p, ...) or an aircraft directory DIR/NAME holding NAME.xml (q2p_target_model.aircraft)")
    flight_log_path: str = param_field("", "q2p CSV file, or the ALFA sequence directory")
    flight_log_format: str = param_field("q2p_csv", "format of flight_log_path (ulog: PX4, dataflash: ArduPilot .bin, "
                                         "tlog: a ground station's MAVLink log; a broken one is refused: repair it "
                                         "with q2p-flightlog convert --repair)",
                                         choices=FLIGHT_LOG_FORMATS)
    flight_log_start_s: float = param_field(0.0, "log time replayed at engagement [s]", 0.0, 1e6)
    flight_log_end_s: float = param_field(-1.0, "last log time replayed, -1 = end of the log [s] (ALFA powered part: "
                                          "116)", -1.0, 1e6)
    flight_log_time_scale: float = param_field(1.0, "replay the log slower (or faster): 1 = as recorded, 2 = half "
                                               "speed (times x scale, velocities / scale, accelerations / scale^2; "
                                               "q2p-flightlog check names the smallest within the platform)",
                                               0.1, 100.0)
    flight_log_attitude: str = param_field("data", "attitude of the replay: logged, or from the velocity",
                                           choices=("data", "velocity"))
    flight_log_fit: str = param_field("smooth", "flight-log reference: least-squares fit of positions and velocities, "
                                      "or the interpolating Hermite spline", choices=("smooth", "hermite"))
    rate_hz: float = param_field(120.0, "target step and odometry rate [Hz] (JSBSim dt = 1/rate)", 1.0, 1000.0)
    horizon_s: float = param_field(1.0, "prediction horizon T [s]", 0.01, 30.0)
    reference_nodes: int = param_field(20, "N: the reference has N+1 states at spacing T/N", 1, 1000)
    control_rate_hz: float = param_field(50.0, "reference rate in real time [Hz] (lock-step: every /clock tick)",
                                         0.1, 1000.0)
    # Any JSBSim aircraft's: whether it trims there is the aircraft's to say (RuntimeError at engagement).
    initial_airspeed_mps: float = param_field(18.0, "the aircraft's trim airspeed at engagement [m/s]", 1.0, 300.0)
    initial_altitude_m: float = param_field(200.0, "altitude above sea level of the spawn (atmosphere, trim) [m]",
                                            0.0, 10000.0)
    initial_heading_deg: float = param_field(0.0, "spawn heading, compass (0 north, 90 east) [deg]", -360.0, 360.0)
    initial_position_enu_m: tuple = param_field((0.0, 0.0, 200.0), "spawn position in map ENU [m] (flight log: where "
                                                "its start goes)")
    flight_log_keep_position: bool = param_field(False, "flight log only: replay at the logged positions, ignore "
                                                 "initial_position_enu_m")
    engage_from_platform: bool = param_field(False, "spawn at the first /q2p/platform/odom: position, heading, velocity")
    predictor_reuse: bool = param_field(True, "carry the reference's prediction on between ticks while the commands "
                                        "agree (false: a fresh JSBSim prediction per reference)")
    reengage_error_m: float = param_field(10.0, "re-engage the aircraft at the platform when farther than this "
                                          "(reengage.py) [m]", 0.1, 1e5)
    reengage_after_s: float = param_field(0.0, "... for this long without a break; 0: never (a replay is never "
                                          "re-engaged) [s]", 0.0, 3600.0)
    command_timeout_s: float = param_field(0.5, "a policy command older than this: fly the trim controls [s]",
                                           0.0, 3600.0)
    lockstep_wait_for_policy: bool = param_field(True, "lock-step: wait for the tick's policy command before the "
                                                 "reference")
    lockstep_timeout_s: float = param_field(1.0, "lock-step: bounded wait for the policy command (wall) [s]",
                                            0.0, 600.0)
    map_origin_lat_deg: float = param_field(0.0, "geodetic latitude where JSBSim flies the map origin [deg]",
                                            -89.0, 89.0)
    map_origin_lon_deg: float = param_field(0.0, "geodetic longitude of the map origin [deg]", -180.0, 180.0)
    shield_config: ShieldConfig = config_field(ShieldConfig)

    @property
    def dt_s(self) -> float:
        return 1.0 / self.rate_hz
