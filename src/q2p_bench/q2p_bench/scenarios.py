"""The MPC benchmarks' references: the X8 (JSBSim, q2p_target_model) flown once per scenario and
recorded; the reference at a control step is that recording over [t, t + T] at the node spacing.
The scripted policy follows its published sequence, so slicing one flight equals predicting at each
step. Flying 20 s of X8 takes ~0.1 s, so there is no cache."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from q2p_mpc_node.references import SampledTrajectory
from q2p_quad_sim.sim import level_state_from_world_velocity

from q2p_msgs_py import frames

AIRSPEED_MPS = 18.0
# The X8 is flown this much longer than the closed loop, so the last horizons see a real
# trajectory and not the recording's held last sample.
REFERENCE_MARGIN_S = 2.0
ALTITUDE_M = 200.0


@dataclass
class Scenario:
    name: str
    reference: SampledTrajectory
    x0_ned: np.ndarray  # the platform at engagement
    duration_s: float
    window_start_s: float  # where the (slow) SLSQP window starts: the interesting part


def fly_x8(x8, policy, duration_s: float) -> SampledTrajectory:
    """The X8 flown from its current state under `policy` (a control schedule), recorded."""
    steps = int(round(duration_s / x8.dt_s))
    states = [x8.state_ned()]
    for k in range(steps):
        t = k * x8.dt_s
        u = policy.value_at(t, states[-1]) if getattr(policy, "needs_state", False) else policy.value_at(t)
        states.append(x8.step(u))
    return SampledTrajectory(np.arange(steps + 1) * x8.dt_s, np.array(states))


def engagement_state(x_target_ned: np.ndarray, offset_ned_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The platform spawned at the target's position (plus an offset), heading and world velocity,
    level (docs/architecture.md, "State, frames, units": the mimicry frame)."""
    v_ned = frames.velocity_world_from_state_ned(x_target_ned)
    return level_state_from_world_velocity(np.asarray(x_target_ned[:3]) + offset_ned_m, x_target_ned[8], v_ned)


def x8_scenarios(duration_s: float = 20.0) -> list[Scenario]:
    from q2p_target_model.x8 import X8

    from q2p_target_model import scenarios

    x8 = X8.load()
    level = x8.trim(AIRSPEED_MPS, ALTITUDE_M)
    out = []

    x8.set_state_ned(level.state_ned(), level.controls)
    flown_s = duration_s + REFERENCE_MARGIN_S
    pitch = fly_x8(x8, scenarios.pitch_disturbance(level, at_s=5.0), flown_s)
    out.append(Scenario("pitch_disturbance", pitch, engagement_state(pitch.at(0.0)), duration_s, 5.0))

    turn_trim = x8.trim(AIRSPEED_MPS, ALTITUDE_M, bank_rad=math.radians(20.0), flight_path_rad=math.radians(3.0))
    policy = scenarios.ClimbingTurnPolicy(turn_trim, level, start_s=2.0, duration_s=flown_s)
    x8.set_state_ned(level.state_ned(), level.controls)
    turn = fly_x8(x8, policy, flown_s)
    out.append(Scenario("climbing_turn", turn, engagement_state(turn.at(0.0)), duration_s, 2.0))

    # 5 m off at engagement (3 m to the side, 4 m below) on the pitch-disturbance flight.
    offset = engagement_state(pitch.at(0.0), offset_ned_m=(0.0, 3.0, 4.0))
    out.append(Scenario("offset_5m", pitch, offset, duration_s, 0.0))
    return out
