"""What the target_model node computes, tick by tick, without ROS: one home for the node and the
in-process loop (q2p_bringup.mimicry_loop).

    target = Target.from_config(cfg)        # cfg: the node's TargetConfig (config.py)
    target.engage(position_ned, yaw, speed, engage_ns)  # or engage_at_spawn(engage_ns)
    target.advance(t_ns) -> [(stamp_ns, x_ned), ...]    # every step up to t_k: the odometry
    target.set_command(stamp_ns, offsets_s, values)     # the policy's command (validated)
    target.reference(t_ns) -> states (N+1, 12)          # at target.offsets_s after t_k
    target.reengage_if_lost(t_ns, x_platform)           # before the reference (reengage.py)
    target.reference(t_ns, x_platform)                  # with the shield: judged from the platform (shield.py)

Node time t_ns (sim time in lock-step) maps to target time (seconds since engagement) through
engage_ns; an odometry is stamped engage_ns + the step's time rounded to ns. engage_ns None: engaged
but not started (a real-time replay held at its time 0 until the controller's first command).
"""

from __future__ import annotations

import numpy as np
from q2p_msgs_py.status import FaultCounts, TargetStatus

from q2p_msgs_py import frames, wire

from .aircraft import resolve_aircraft
from .config import TargetConfig
from .flight_log import FlightLogTrajectory, load_flight_log
from .reengage import ReengageMonitor
from .shield import Shield, ShieldConfig
from .sources import FlightLogTarget, JsbsimTarget

MIN_ENGAGE_SPEED_MPS = 10.0  # below this the platform's speed is no X8 airspeed: use the configured one
MAX_REENGAGE_CLIMB_RAD = 0.3  # a re-engaged X8 climbs (or descends) with the platform up to this


def make_source(cfg: TargetConfig) -> JsbsimTarget | FlightLogTarget:
    """The source the config describes; ValueError naming the parameter when it describes none."""
    if cfg.source == "jsbsim":
        try:
            resolve_aircraft(cfg.aircraft)
        except ValueError as exc:
            raise ValueError(f"parameter 'aircraft': {exc}") from exc
        return JsbsimTarget(
            cfg.dt_s, cfg.initial_airspeed_mps, cfg.initial_altitude_m, cfg.command_timeout_s,
            cfg.map_origin_lat_deg, cfg.map_origin_lon_deg, aircraft=cfg.aircraft, predictor_reuse=cfg.predictor_reuse,
        )
    if not cfg.flight_log_path:
        raise ValueError("parameter 'flight_log_path' is required with source 'flight_log'")
    try:
        log = load_flight_log(cfg.flight_log_path, cfg.flight_log_format)
        end = None if cfg.flight_log_end_s < 0 else cfg.flight_log_end_s
        trajectory = FlightLogTrajectory(log, cfg.flight_log_start_s, end, cfg.flight_log_attitude, fit=cfg.flight_log_fit,
                                         time_scale=cfg.flight_log_time_scale)
    except (OSError, ValueError) as exc:
        raise ValueError(f"parameter 'flight_log_path' = {cfg.flight_log_path!r}: {exc}") from exc
    return FlightLogTarget(trajectory, cfg.dt_s)


def reference_offsets_s(horizon_s: float, nodes: int) -> np.ndarray:
    """The reference's N+1 offsets 0, T/N, ..., T."""
    n = int(nodes)
    return np.arange(n + 1) * (horizon_s / n)


def engagement_from_platform(x_platform_ned) -> tuple[np.ndarray, float, float | None]:
    """(position, yaw, speed or None) of an X8 spawned at the platform's state: the heading and speed
    of its horizontal motion when fast enough to be an X8 airspeed, else its yaw and the configured
    airspeed (None)."""
    x = np.asarray(x_platform_ned, dtype=float)
    v_ned = frames.velocity_world_from_state_ned(x)
    speed = float(np.hypot(v_ned[0], v_ned[1]))
    moving = speed >= MIN_ENGAGE_SPEED_MPS
    yaw = float(np.arctan2(v_ned[1], v_ned[0])) if moving else float(x[frames.YAW])
    return x[frames.POS], yaw, (speed if moving else None)


class Target:
    def __init__(self, source, horizon_s: float, nodes: int, reengage_error_m: float = 10.0, reengage_after_s: float = 0.0,
                 shield: ShieldConfig | None = None, config: TargetConfig | None = None):
        self.source = source
        self.config = config  # the spawn's (engage_at_spawn), when built from_config
        self.offsets_s = reference_offsets_s(horizon_s, nodes)
        # Only a flown aircraft can be shielded: a replay ignores commands.
        self.shield = Shield(shield, self.offsets_s) if shield is not None and shield.shield and hasattr(source, "hold_values") else None
        self.engage_ns: int | None = None  # node time (ns) of target time 0
        # A replay is a schedule fixed in advance: only a flown aircraft can be re-engaged.
        self.reengage = ReengageMonitor(reengage_error_m, reengage_after_s if hasattr(source, "reengage") else 0.0)

    @classmethod
    def from_config(cls, cfg: TargetConfig) -> Target:
        return cls(make_source(cfg), cfg.horizon_s, cfg.reference_nodes, cfg.reengage_error_m, cfg.reengage_after_s,
                   cfg.shield_config, cfg)

    @property
    def needs_platform(self) -> bool:
        """Whether each tick's reference waits for the platform's odometry of that tick (to re-engage
        at it, or to judge the policy's command from it)."""
        return self.reengage.enabled or self.shield is not None

    def reengage_if_lost(self, t_ns: int, x_platform_ned) -> np.ndarray | None:
        """Re-engages the aircraft at the platform when reengage.py says it is due at t_ns (the
        aircraft stepped to t_ns, x_platform_ned the platform's odometry of t_ns); its new state,
        or None. No trim at the platform (RuntimeError): the aircraft flies on, due again after
        reengage_after_s more."""
        x_platform = np.asarray(x_platform_ned, dtype=float)
        if not self.reengage.due(t_ns, self.source.state_ned()[frames.POS], x_platform[frames.POS]):
            return None
        position, yaw, speed = engagement_from_platform(x_platform)
        v_ned = frames.velocity_world_from_state_ned(x_platform)
        climb = 0.0 if speed is None else float(np.clip(np.arctan2(-v_ned[2], speed), -MAX_REENGAGE_CLIMB_RAD, MAX_REENGAGE_CLIMB_RAD))
        for flight_path in dict.fromkeys((climb, 0.0)):  # the platform's climb, else level
            try:
                return self.source.reengage(position, yaw, speed, flight_path)
            except RuntimeError:
                pass
        return None

    @property
    def engaged(self) -> bool:
        return self.source.engaged

    def engage(self, position_ned, yaw_rad, speed_mps, engage_ns: int = 0) -> np.ndarray:
        """Spawns the target (RuntimeError when the X8 has no trim there); returns its state. Target
        time 0 is node time engage_ns (a real-time node sets engage_ns to its clock after this)."""
        x = self.source.engage(position_ned, yaw_rad, speed_mps)
        self.engage_ns = int(engage_ns)
        return x

    def engage_at_spawn(self, engage_ns: int = 0) -> np.ndarray:
        """Spawns where the config's initial_position_enu_m and initial_heading_deg say (a flight
        log: turned to its own heading, at its logged position with flight_log_keep_position)."""
        cfg = self.config
        if cfg is None:
            raise ValueError("engage_at_spawn needs the target built from its config (Target.from_config)")
        position = np.asarray(cfg.initial_position_enu_m, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"parameter 'initial_position_enu_m' needs 3 finite values, got {cfg.initial_position_enu_m!r}")
        if self.source.name == "flight_log":
            if cfg.flight_log_keep_position:
                return self.engage(None, None, None, engage_ns)
            return self.engage(frames.enu_to_ned_position(position), None, None, engage_ns)
        return self.engage(frames.enu_to_ned_position(position), np.radians(cfg.initial_heading_deg), None, engage_ns)

    def target_time_s(self, t_ns: int) -> float:
        if self.engage_ns is None:  # held at the start
            return 0.0
        return (t_ns - self.engage_ns) * 1e-9

    def set_command(self, stamp_ns: int, offsets_s, values) -> int:
        """Holds a policy command stamped stamp_ns (node time); returns how many values were clipped."""
        return self.source.set_command(self.target_time_s(stamp_ns), offsets_s, values)

    def advance(self, t_ns: int) -> list[tuple[int, np.ndarray]]:
        """Steps to the last step time <= t_ns: [(odometry stamp_ns, x_ned), ...]."""
        return [
            (self.engage_ns + wire.s_to_ns(t_step_s), x)
            for t_step_s, x in self.source.advance_to(self.target_time_s(t_ns))
        ]

    def reference(self, t_ns: int, x_platform_ned=None) -> np.ndarray:
        """The predicted states (N+1, 12) at t_ns + offsets_s. With the shield, of the command it
        lets the X8 fly, judged from the platform's odometry of t_ns (None: none held)."""
        if self.shield is not None:
            return self.shield.reference(self.source, self.target_time_s(t_ns), x_platform_ned)
        return self.source.reference(self.target_time_s(t_ns), self.offsets_s)

    def status(self, counts: FaultCounts | None = None) -> TargetStatus:
        """The typed part of the target model's status (the node's status topic and the in-process
        loop's alike): its re-engagements and its shield's counts; `counts` the node's own."""
        return TargetStatus(
            reengagements=self.reengage.count, last_reengage_s=self.reengage.last_s(self.engage_ns),
            shield=None if self.shield is None else self.shield.counters.counts(), counts=counts or FaultCounts(),
        )

    def shield_diagnostics(self) -> dict:
        """The shield's status keys beyond its counts (for people); {} without a shield."""
        return {} if self.shield is None else self.shield.counters.diagnostics()

    def applied_command(self) -> tuple[float, np.ndarray, np.ndarray] | None:
        """(stamp_s, offsets_s, values) of the command the X8 flies now (the shield's, else the
        policy's as clipped); None before the first."""
        command = getattr(self.source, "command", None)
        if command is None:
            return None
        return command.stamp_s, command.offsets_s, command.values
