"""The offboard handshake as PX4 requires it, as a state machine. No ROS import, no I/O.

    waiting_heartbeat -> streaming -> requesting_offboard -> arming | waiting_arm -> engaged
                                                                         failsafe_mode -> holding
    (any engaged state) -> left_offboard   when the heartbeat shows PX4 left OFFBOARD by itself

- Setpoints are streamed from the start; OFFBOARD (MAV_CMD_DO_SET_MODE, custom main mode 6) is asked
  for only once they have streamed for `stream_before_offboard_s` (> 1 s: PX4 refuses sooner) and,
  if `require_mpc`, the MPC's commands are fresh.
- A request succeeds only when BOTH its COMMAND_ACK is ACCEPTED and a later HEARTBEAT shows the mode
  (custom_mode main 6) or the armed flag. A refused or unanswered request is retried every
  `command_retry_s`, at most `max_attempts` times, then the machine stops in `refused`.
- Arming is requested only when `allow_arm`; otherwise it waits for the pilot to arm.
- Mimicry engages only in `engaged`: OFFBOARD and armed, both confirmed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from q2p_msgs_py.params import ParamConfig, param_field

from . import px4_modes as modes
from .mavlink_io import mavlink

WAITING_HEARTBEAT = "waiting_heartbeat"
STREAMING = "streaming"
REQUESTING_OFFBOARD = "requesting_offboard"
ARMING = "arming"
WAITING_ARM = "waiting_arm"
ENGAGED = "engaged"
FAILSAFE_MODE = "failsafe_mode"
HOLDING = "holding"  # the failsafe mode is confirmed: PX4 flies, the bridge only watches
LEFT_OFFBOARD = "left_offboard"
REFUSED = "refused"
# An ACCEPTED request whose result no heartbeat shows within this long is sent again (PX4 sends
# HEARTBEAT at 1 Hz, so two of them fit).
CONFIRM_TIMEOUT_S = 2.5
STATES = (
    WAITING_HEARTBEAT, STREAMING, REQUESTING_OFFBOARD, ARMING, WAITING_ARM, ENGAGED,
    FAILSAFE_MODE, HOLDING, LEFT_OFFBOARD, REFUSED,
)


@dataclass(frozen=True)
class HandshakeConfig(ParamConfig):
    stream_before_offboard_s: float = param_field(1.5, "setpoints streamed before OFFBOARD is requested [s] (> 1 s)",
                                                  1.01, 60.0)
    allow_arm: bool = param_field(False, "the bridge may arm the vehicle (else it waits for the pilot)")
    require_mpc_for_offboard: bool = param_field(True, "request OFFBOARD only while MPC commands are fresh")
    command_retry_s: float = param_field(0.5, "a refused or unanswered command is sent again after [s]", 0.05, 10.0)
    max_command_attempts: int = param_field(10, "attempts before the handshake gives up (state `refused`)", 1, 1000)

    def __post_init__(self):
        if self.stream_before_offboard_s <= 1.0:
            raise ValueError("stream_before_offboard_s must exceed 1 s (PX4 refuses OFFBOARD sooner)")


@dataclass(frozen=True)
class CommandRequest:
    """A COMMAND_LONG to send: command id and params 1..7."""

    command: int
    params: tuple = (0.0,) * 7


def set_mode_request(main: int, sub: int = 0) -> CommandRequest:
    return CommandRequest(
        mavlink.MAV_CMD_DO_SET_MODE,
        (float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub), 0.0, 0.0, 0.0, 0.0),
    )


ARM_REQUEST = CommandRequest(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


@dataclass
class _Pending:
    request: CommandRequest
    sent_s: float
    attempts: int = 1
    acked_s: float | None = None  # when ACCEPTED arrived


@dataclass
class VehicleView:
    """What the last autopilot heartbeat said."""

    main_mode: int = 0
    sub_mode: int = 0
    armed: bool = False
    heartbeat_s: float | None = None


@dataclass
class HandshakeEvents:
    offboard_requests: int = 0
    stream_s_at_first_request: float | None = None
    arm_requests: int = 0
    mode_requests: int = 0
    rejections: int = 0
    log: list = field(default_factory=list)


class OffboardHandshake:
    def __init__(self, config: HandshakeConfig):
        self.config = config
        self.state = WAITING_HEARTBEAT
        self.vehicle = VehicleView()
        self.events = HandshakeEvents()
        self.stream_started_s: float | None = None
        self._pending: _Pending | None = None
        self._failsafe_target: tuple[int, int] | None = None

    # --- inputs ---------------------------------------------------------------------------------
    def setpoint_sent(self, now_s: float) -> None:
        if self.stream_started_s is None:
            self.stream_started_s = now_s

    def stream_age_s(self, now_s: float) -> float:
        return 0.0 if self.stream_started_s is None else now_s - self.stream_started_s

    def on_heartbeat(self, custom_mode: int, base_mode: int, now_s: float) -> None:
        main, sub = modes.decode_custom_mode(custom_mode)
        self.vehicle = VehicleView(main, sub, bool(base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), now_s)
        if self.state == WAITING_HEARTBEAT:
            self._to(STREAMING, now_s)
        elif self.state in (ENGAGED, ARMING, WAITING_ARM) and main != modes.MAIN_OFFBOARD:
            # PX4 left OFFBOARD on its own (RC override, its own failsafe): mimicry must stop.
            self._to(LEFT_OFFBOARD, now_s, f"autopilot now in {modes.mode_name(main, sub)}")

    def on_ack(self, command: int, result: int, now_s: float) -> None:
        pending = self._pending
        if pending is None or pending.request.command != command:
            return
        if result == mavlink.MAV_RESULT_ACCEPTED:
            pending.acked_s = now_s
        elif result != mavlink.MAV_RESULT_IN_PROGRESS:
            self.events.rejections += 1
            self.events.log.append((now_s, f"command {command} refused with result {result}"))
            pending.acked_s = None
            pending.sent_s = now_s  # retry after command_retry_s

    def request_failsafe_mode(self, mode: str, now_s: float) -> None:
        if self.state in (FAILSAFE_MODE, HOLDING):
            return
        self._failsafe_target = modes.FAILSAFE_MODES[mode]
        self._pending = None
        self._to(FAILSAFE_MODE, now_s, f"failsafe: requesting {mode}")

    # --- output ---------------------------------------------------------------------------------
    @property
    def engaged(self) -> bool:
        return self.state == ENGAGED

    def tick(self, now_s: float, mpc_fresh: bool) -> CommandRequest | None:
        """Advances the machine; returns a command to send now, if any."""
        v = self.vehicle
        in_offboard = v.main_mode == modes.MAIN_OFFBOARD
        if self.state == STREAMING:
            streamed = self.stream_age_s(now_s) >= self.config.stream_before_offboard_s
            if streamed and (mpc_fresh or not self.config.require_mpc_for_offboard):
                if self.events.stream_s_at_first_request is None:
                    self.events.stream_s_at_first_request = self.stream_age_s(now_s)
                self.events.offboard_requests += 1
                self._to(REQUESTING_OFFBOARD, now_s)
                return self._send(set_mode_request(modes.MAIN_OFFBOARD), now_s)
        elif self.state == REQUESTING_OFFBOARD:
            if self._confirmed(in_offboard):
                self._pending = None
                return self._after_offboard(now_s)
            return self._retry(now_s, counter="offboard_requests")
        elif self.state == ARMING:
            if self._confirmed(v.armed):
                self._pending = None
                self._to(ENGAGED, now_s)
                return None
            return self._retry(now_s, counter="arm_requests")
        elif self.state == WAITING_ARM:
            if v.armed and in_offboard:
                self._to(ENGAGED, now_s)
        elif self.state == ENGAGED:
            if not v.armed:
                self._to(LEFT_OFFBOARD, now_s, "autopilot disarmed")
        elif self.state == FAILSAFE_MODE:
            target = self._failsafe_target
            if self._pending is None:
                self.events.mode_requests += 1
                return self._send(set_mode_request(*target), now_s)
            if self._confirmed((v.main_mode, v.sub_mode if v.main_mode == modes.MAIN_AUTO else 0) == target):
                self._pending = None
                self._to(HOLDING, now_s)
                return None
            return self._retry(now_s, counter="mode_requests", give_up=False)
        return None

    # --- helpers --------------------------------------------------------------------------------
    def _after_offboard(self, now_s: float) -> CommandRequest | None:
        if self.vehicle.armed:
            self._to(ENGAGED, now_s)
            return None
        if self.config.allow_arm:
            self.events.arm_requests += 1
            self._to(ARMING, now_s)
            return self._send(ARM_REQUEST, now_s)
        self._to(WAITING_ARM, now_s, "OFFBOARD confirmed; arming is left to the pilot (allow_arm false)")
        return None

    def _confirmed(self, heartbeat_condition: bool) -> bool:
        """ACK accepted AND a heartbeat received after the ACK shows the result."""
        p = self._pending
        return (
            p is not None
            and p.acked_s is not None
            and heartbeat_condition
            and self.vehicle.heartbeat_s is not None
            and self.vehicle.heartbeat_s >= p.acked_s
        )

    def _send(self, request: CommandRequest, now_s: float) -> CommandRequest:
        self._pending = _Pending(request, now_s)
        return request

    def _retry(self, now_s: float, counter: str, give_up: bool = True) -> CommandRequest | None:
        p = self._pending
        if p is None:
            return None
        if p.acked_s is not None:
            if now_s - p.acked_s < CONFIRM_TIMEOUT_S:
                return None  # accepted: the next heartbeats will show it
            p.acked_s = None  # accepted but never shown: ask again
        elif now_s - p.sent_s < self.config.command_retry_s:
            return None
        if give_up and p.attempts >= self.config.max_command_attempts:
            self._to(REFUSED, now_s, f"no confirmation after {p.attempts} attempts")
            self._pending = None
            return None
        p.attempts += 1
        p.sent_s = now_s
        setattr(self.events, counter, getattr(self.events, counter) + 1)
        return p.request

    def _to(self, state: str, now_s: float, why: str = "") -> None:
        self.events.log.append((now_s, f"{self.state} -> {state}" + (f": {why}" if why else "")))
        self.state = state
