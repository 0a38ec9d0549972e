"""The rehearsal loop without ROS and on a simulated clock: the t2p-MPC core flies the PX4-like
vehicle through the bridge core (rates + thrust over MAVLink bytes), the vehicle carried with the
reference until the bridge has engaged, as in the rehearsal profile."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_mavlink_bridge.bridge import BridgeConfig
from q2p_mavlink_bridge.closed_loop import ClosedLoop
from q2p_mavlink_bridge.failsafe import FailsafeConfig
from q2p_mavlink_bridge.offboard import HandshakeConfig
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames

mpc_solvers = pytest.importorskip("q2p_mpc_node.solvers")
from q2p_mpc_node.config import MpcConfig  # noqa: E402
from q2p_mpc_node.guard import SafeController  # noqa: E402
from q2p_mpc_node.references import climbing_turn, straight_line  # noqa: E402


def fly(reference, duration_s=10.0, **rig):
    quad = QuadParams()
    config = MpcConfig()
    controller = SafeController(mpc_solvers.make_solver(config, quad))
    loop = ClosedLoop(
        BridgeConfig(handshake=HandshakeConfig(allow_arm=True), failsafe=FailsafeConfig(geofence_half_width_m=500.0)),
        quad=quad,
        **rig,
    )

    def carry(t_s):
        x = reference.at(t_s)
        return x[:3], frames.velocity_world_from_state_ned(x), x[8]

    def mpc(t_s, x_ned):
        if x_ned is None:
            return None
        solution = controller.step(x_ned, reference.horizon(t_s, config.nodes, config.dt_s))
        return np.arange(config.nodes) * config.dt_s, solution.u_plan, solution.x_plan

    trace = loop.run(duration_s, mpc=mpc, carry=carry)
    t = np.array(trace.t_s)
    engaged_s = next(ts for ts, s in zip(trace.t_s, trace.state, strict=True) if s == "engaged")
    error_m = np.linalg.norm(np.array(trace.x_true_ned)[:, :3] - reference.at(t)[:, :3], axis=1)
    return loop, engaged_s, error_m[t >= engaged_s]


@pytest.mark.parametrize("name", ["straight_line", "climbing_turn"])
def test_mpc_through_the_bridge_tracks_the_reference(name):
    reference = straight_line(duration_s=30.0) if name == "straight_line" else climbing_turn(duration_s=30.0)
    loop, engaged_s, error_m = fly(reference)
    print(f"{name}: engaged at {engaged_s:.2f} s, max position error {error_m.max():.3f} m, "
          f"rms {np.sqrt(np.mean(error_m ** 2)):.3f} m over {error_m.size} setpoint ticks")
    assert engaged_s < 4.0
    assert error_m.size > 250  # > 5 s of mimicry
    assert error_m.max() < 1.0
    assert loop.bridge.handshake.engaged and loop.bridge.decision.action == "mimic"
    assert loop.vehicle.mode_name == "OFFBOARD"


def test_slow_late_mpc_needs_plans_stamped_at_their_state_time():
    """A 12 Hz MPC whose state is 40 ms old and whose answer takes 40 ms more (what a loaded
    machine gives), flown through the bridge: with its output stamped at the time of the state it
    solved from (reference read there too), as mpc_node does in real time, it tracks; stamped at
    the solve time, the error is several times larger (docs: bridge.py, "Plan timing")."""
    reference = climbing_turn(duration_s=30.0)
    late = {"mpc_rate_hz": 12.0, "mpc_latency_s": 0.04, "state_age_s": 0.04}
    _, _, stamped = fly(reference, duration_s=8.0, stamp_at_state_time=True, **late)
    _, _, unstamped = fly(reference, duration_s=8.0, stamp_at_state_time=False, **late)
    print(f"12 Hz MPC, 40 ms old state, 40 ms late: max error {stamped.max():.2f} m stamped at the "
          f"state's time, {unstamped.max():.2f} m stamped at the solve time")
    assert stamped.max() < 0.6
    assert unstamped.max() > 2.5 * stamped.max()
