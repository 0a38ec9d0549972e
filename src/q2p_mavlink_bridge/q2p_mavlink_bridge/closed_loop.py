"""Bridge core + PX4-like vehicle in one process on a simulated clock, every message through real
MAVLink 2 bytes (encoder -> bytes -> parser). No ROS, no sockets, deterministic: the tests and the
benchmark use it to check the handshake, the failsafe and the flight itself.

`mpc` is any callable (now_s, x_ned or None) -> one of
    (motor fractions (4,), plan body rates FRD (3,))   held over the horizon, or
    (times_s (N,), motor fractions (N, 4), plan states NED (N, 12))   a real MPC's plan, or
    None   (the MPC is stalled);
the rig turns it into the motor command / plan the bridge takes.
`carry` (optional, t_s -> (p_ned, v_ned, yaw)) carries the vehicle until it is released (px4_like).
`link_filter` may rewrite the bytes going either way (to inject garbage or drop the link).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from q2p_msgs_py.wire import NS_PER_S
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames

from .bridge import BridgeConfig, BridgeCore
from .mavlink_io import Encoder, FrameParser
from .px4_like import Px4LikeConfig, Px4LikeVehicle


@dataclass
class Trace:
    t_s: list = field(default_factory=list)
    state: list = field(default_factory=list)
    x_true_ned: list = field(default_factory=list)
    mode: list = field(default_factory=list)
    armed: list = field(default_factory=list)
    to_vehicle: list = field(default_factory=list)  # (t_s, message) the bridge sent


class ClosedLoop:
    def __init__(
        self,
        bridge_config: BridgeConfig,
        vehicle_config: Px4LikeConfig | None = None,
        quad: QuadParams | None = None,
        setpoint_rate_hz: float = 50.0,
        mpc_rate_hz: float = 50.0,
        horizon_points: int = 10,
        mpc_latency_s: float = 0.0,
        state_age_s: float = 0.0,
        stamp_at_state_time: bool = False,
    ):
        self.quad = quad or QuadParams()
        self.bridge = BridgeCore(bridge_config)
        self.vehicle = Px4LikeVehicle(vehicle_config or Px4LikeConfig(), self.quad)
        self._bridge_encoder = Encoder(bridge_config.system_id, bridge_config.component_id)
        vc = self.vehicle.config
        self._vehicle_encoder = Encoder(vc.system_id, vc.component_id)
        self.bridge_parser = FrameParser()
        self.vehicle_parser = FrameParser()
        self.setpoint_period_s = 1.0 / setpoint_rate_hz
        self.mpc_period_s = 1.0 / mpc_rate_hz
        self.horizon_points = horizon_points
        # A real MPC answers late: its command reaches the bridge this long after the state it was
        # solved from, stamped with that state's time (what mpc_node does in real time).
        self.mpc_latency_s = mpc_latency_s
        self._in_flight: list = []
        # The state a real MPC solves from is its newest odometry, older than the solve: it gets the
        # newest state at least `state_age_s` old. `stamp_at_state_time`: the MPC solves for that
        # state's time (reference read there) and stamps its output with it; otherwise it solves
        # for now and stamps now (the stamping mpc_node gave up).
        self.state_age_s = state_age_s
        self.stamp_at_state_time = stamp_at_state_time
        self._states: list = []
        self.trace = Trace()
        self.rejections = 0
        self.t_s = 0.0

    def _to_bridge(self, data: bytes, link_filter) -> None:
        if link_filter is not None:
            data = link_filter("to_bridge", data, self.t_s)
        for msg in self.bridge_parser.feed(data):
            try:
                self.bridge.on_message(msg, self.t_s, int(round(self.t_s * NS_PER_S)))
            except ValueError:  # MessageRejected: counted, the last good state stays
                self.rejections += 1

    def _to_vehicle(self, msgs: list, link_filter) -> None:
        data = b"".join(self._bridge_encoder.encode(m) for m in msgs)
        for m in msgs:
            self.trace.to_vehicle.append((self.t_s, m))
        if link_filter is not None:
            data = link_filter("to_vehicle", data, self.t_s)
        replies = []
        for msg in self.vehicle_parser.feed(data):
            replies += self.vehicle.handle(msg, self.t_s)
        if replies:
            self._to_bridge(b"".join(self._vehicle_encoder.encode(m) for m in replies), link_filter)

    def run(
        self, duration_s: float, mpc: Callable | None = None, link_filter=None, dt_s: float = 0.002, carry=None
    ) -> Trace:
        end_s = self.t_s + duration_s
        next_setpoint_s = self.t_s
        next_mpc_s = self.t_s
        next_heartbeat_s = self.t_s
        while self.t_s < end_s - 1e-9:
            self.t_s = round(self.t_s + dt_s, 9)
            if carry is not None and not self.vehicle.released:
                self.vehicle.carry(*carry(self.t_s))
            out = self.vehicle.advance(self.t_s)
            if out:
                self._to_bridge(b"".join(self._vehicle_encoder.encode(m) for m in out), link_filter)
            if mpc is not None and self.t_s >= next_mpc_s:
                next_mpc_s += self.mpc_period_s
                self._feed_mpc(mpc)
            while self._in_flight and self._in_flight[0][0] <= self.t_s + 1e-9:
                _, stamp_ns, times, values, plan_times, states = self._in_flight.pop(0)
                self.bridge.set_motor_command(stamp_ns, times, values, self.t_s)
                self.bridge.set_plan(stamp_ns, plan_times, states, self.t_s)
            if self.t_s >= next_heartbeat_s:
                next_heartbeat_s += 1.0
                self._to_vehicle([self.bridge.heartbeat()], link_filter)
            if self.t_s >= next_setpoint_s:
                next_setpoint_s += self.setpoint_period_s
                self._to_vehicle(self.bridge.tick(self.t_s, int(round(self.t_s * NS_PER_S))), link_filter)
                self._record()
        return self.trace

    def _feed_mpc(self, mpc: Callable) -> None:
        if self.bridge.last_state_ned is not None:
            self._states.append((self.t_s, self.bridge.last_state_ned.copy()))
            self._states = self._states[-200:]
        old = [s for s in self._states if s[0] <= self.t_s - self.state_age_s + 1e-9]
        t_state, x = old[-1] if old else (self.t_s, self.bridge.last_state_ned)
        t_solve = t_state if self.stamp_at_state_time else self.t_s
        result = mpc(t_solve, x)
        if result is None:
            return
        stamp_ns = int(round(t_solve * NS_PER_S))
        if len(result) == 3:
            times, values, states = result
            plan_times = np.arange(len(states)) * (times[1] - times[0])
        else:
            motors, rates_frd = result
            times = plan_times = np.arange(self.horizon_points) * self.mpc_period_s
            values = np.tile(np.asarray(motors, dtype=float), (self.horizon_points, 1))
            states = np.zeros((self.horizon_points, frames.STATE_SIZE))
            states[:, frames.RATES_BODY] = rates_frd
        self._in_flight.append((self.t_s + self.mpc_latency_s, stamp_ns, times, values, plan_times, states))

    def _record(self) -> None:
        t = self.trace
        t.t_s.append(self.t_s)
        t.state.append(self.bridge.handshake.state)
        t.x_true_ned.append(self.vehicle.x_ned.copy())
        t.mode.append(self.vehicle.mode_name)
        t.armed.append(self.vehicle.armed)


def hover_mpc(quad: QuadParams, hold_down_m: float | None = None, gain_per_s: float = 2.0):
    """A stand-in for the MPC that holds hover: hover thrust with a PD on height, rates that level
    the vehicle. Enough to check that the bridge passes commands through; the real MPC does more."""
    state = {"down_m": hold_down_m}

    def mpc(now_s: float, x_ned):
        if x_ned is None:
            return np.full(4, quad.hover_fraction), np.zeros(3)
        if state["down_m"] is None:
            state["down_m"] = float(x_ned[frames.DOWN])
        rot_z_down = np.cos(x_ned[frames.ROLL]) * np.cos(x_ned[frames.PITCH])
        v_down = float(
            -np.sin(x_ned[frames.PITCH]) * x_ned[frames.VEL_U] + np.sin(x_ned[frames.ROLL]) * np.cos(x_ned[frames.PITCH]) * x_ned[frames.VEL_V] + rot_z_down * x_ned[frames.VEL_W]
        )
        accel_down = 1.5 * (x_ned[frames.DOWN] - state["down_m"]) + 2.0 * v_down  # push back up when low
        fraction = quad.hover_fraction * (1.0 + accel_down / quad.gravity_mps2) / max(rot_z_down, 0.5)
        rates = -gain_per_s * np.array([x_ned[frames.ROLL], x_ned[frames.PITCH], 0.0])
        return np.full(4, float(np.clip(fraction, 0.0, 1.0))), rates

    return mpc
