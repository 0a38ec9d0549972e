"""Speed of the bridge's parts, printed (no assertions): python -m q2p_bench.mavlink_bridge

- parser: MAVLink bytes decoded per second (the ALFA flight's mix is not needed: PX4's telemetry)
- bridge tick: one setpoint computed and encoded
- PX4-like vehicle: one 4 ms physics + rate-loop step
- closed loop: simulated seconds per wall second of bridge + vehicle (hover stand-in MPC)
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from q2p_mavlink_bridge.bridge import BridgeConfig
from q2p_mavlink_bridge.closed_loop import ClosedLoop, hover_mpc
from q2p_mavlink_bridge.mavlink_io import Encoder, FrameParser
from q2p_mavlink_bridge.offboard import HandshakeConfig
from q2p_mavlink_bridge.px4_like import Px4LikeConfig, Px4LikeVehicle
from q2p_vehicle.params import QuadParams


def _per_call_us(fn, n: int) -> float:
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n * 1e6


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args(argv)
    quad = QuadParams()
    vehicle = Px4LikeVehicle(Px4LikeConfig(start_armed=True), quad)
    encoder = Encoder(1, 1)
    frames = b"".join(encoder.encode(m) for t in range(200) for m in vehicle.advance(t * 0.02))
    parser = FrameParser()
    start = time.perf_counter()
    for _ in range(20):
        parser.feed(frames)
    elapsed = time.perf_counter() - start
    print(f"parser: {parser.stats.frames / elapsed:,.0f} frames/s ({20 * len(frames) / elapsed / 1e6:.1f} MB/s)")

    step = {"t": 0.0}

    def vehicle_step():
        step["t"] += 0.004
        vehicle.advance(step["t"])

    print(f"PX4-like vehicle: {_per_call_us(vehicle_step, 2000):.0f} us per 4 ms step (telemetry included)")

    loop = ClosedLoop(BridgeConfig(handshake=HandshakeConfig(allow_arm=True)), quad=quad)
    loop.run(4.0, mpc=hover_mpc(quad))
    bridge = loop.bridge
    tick = {"t": loop.t_s}

    def bridge_tick():
        tick["t"] += 0.02
        for m in bridge.tick(tick["t"], int(tick["t"] * 1e9)):
            encoder.encode(m)

    bridge.set_motor_command(int(loop.t_s * 1e9), np.arange(20) * 0.05, np.full((20, 4), 0.5), loop.t_s)
    print(f"bridge tick: {_per_call_us(bridge_tick, 2000):.0f} us per setpoint (encode included)")

    start = time.perf_counter()
    loop = ClosedLoop(BridgeConfig(handshake=HandshakeConfig(allow_arm=True)), quad=quad)
    loop.run(10.0, mpc=hover_mpc(quad))
    print(f"closed loop (bridge + vehicle + bytes): {10.0 / (time.perf_counter() - start):.1f}x real time")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
