"""Recapture from far behind (governor.py, "Recapture"), without ROS: past the leash the MPC is
shown an intercept of the target within the quad's speed and thrust, so a quad 50 m behind a
20 m/s line comes back sooner than on the plain leash, without overshooting the target, and
the shown reference never asks more than the quad's top speed; on the target (inside the leash)
the governor gives the MPC the target's reference as it is.

The closed loop is the sim profile's MPC (config/sim.yaml, interpreted CasADi) at one solve per
shooting interval, each run stopped at its first step within 1 m of the target (or a cap).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from q2p_bringup.config import load_profile
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.governor import (
    LEASH_M,
    RecaptureBounds,
    ReferenceGovernor,
    intercept_offsets,
    recapture_bounds,
)
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim, level_state_from_world_velocity
from q2p_vehicle.params import QuadParams
from q2p_vehicle.steady import top_speed_mps

from q2p_mpc_node import references
from q2p_msgs_py import frames

REPO = Path(__file__).resolve().parents[1]
PARAMS = QuadParams()
SPEED_MPS = 20.0
GAP_M = 50.0
WITHIN_M = 1.0
CAP_S = 20.0  # the plain leash closes 50 m in well under this
AFTER_S = 2.0  # flown on past the first step within 1 m, to see an overshoot
MAX_OVERSHOOT_M = 3.0


def _sim_config(**extra) -> MpcConfig:
    section = load_profile("sim").params_for("mpc")  # its own section and the wildcard's, as rcl merges them
    known = set(MpcConfig.__dataclass_fields__)
    return MpcConfig.from_mapping({**{k: v for k, v in section.items() if k in known}, "codegen": False, **extra})


def _line():
    return references.straight_line(SPEED_MPS, 200.0, duration_s=CAP_S + AFTER_S + 2.0, dt_s=0.05)


def _chase(recapture: bool, after_s: float = 0.0):
    """(time of the first step within 1 m or None, states, shown references) of the quad starting
    GAP_M behind the line at its velocity, flown after_s past that step."""
    config = _sim_config(recapture=recapture)
    controller = SafeController(make_solver(config, PARAMS))
    reference = _line()
    x0 = reference.at(0.0)
    sim = QuadSim(PARAMS, x0_ned=level_state_from_world_velocity(
        x0[:3] - np.array([GAP_M, 0.0, 0.0]), 0.0, frames.velocity_world_from_state_ned(x0)))
    dt_s, nodes = config.dt_s, config.nodes
    states, shown, reached_s, t_s = [sim.state], [], None, 0.0
    while t_s < CAP_S and (reached_s is None or t_s < reached_s + after_s):
        horizon = controller.governor.shaped(states[-1], reference.horizon(t_s, nodes, dt_s), 0)
        shown.append(horizon)
        u = controller.step(states[-1], horizon, t_s).u_plan[0]
        controller.prepare()
        states.append(sim.step(u, dt_s))
        t_s += dt_s
        if reached_s is None and np.linalg.norm(states[-1][:3] - reference.at(t_s)[:3]) < WITHIN_M:
            reached_s = t_s
    times = dt_s * np.arange(len(states))
    return reached_s, np.array(states), reference.at(times), np.array(shown)


@pytest.fixture(scope="module")
def chases():
    return {"on": _chase(True, after_s=AFTER_S), "off": _chase(False)}


def test_recapture_comes_back_sooner_than_the_leash(chases):
    on_s, off_s = chases["on"][0], chases["off"][0]
    assert on_s is not None, "the recapture never came within 1 m"
    assert off_s is None or on_s < off_s


def test_recapture_does_not_overshoot_the_target(chases):
    _, states, target, _ = chases["on"]
    past_m = states[:, frames.NORTH] - target[:, frames.NORTH]  # the target flies north
    assert past_m.max() < MAX_OVERSHOOT_M
    assert np.abs(states[:, frames.DOWN] - target[:, frames.DOWN]).max() < MAX_OVERSHOOT_M


def test_the_shown_reference_never_asks_more_than_the_top_speed(chases):
    _, _, _, shown = chases["on"]
    v_world = frames.velocity_world_from_state_ned(shown)
    assert np.hypot(v_world[..., 0], v_world[..., 1]).max() <= top_speed_mps(PARAMS, _sim_config().max_tilt_rad)
    # Positions and velocities consistent: each step of position the trapezoid of its velocities.
    dt_s = _sim_config().dt_s
    np.testing.assert_allclose(np.diff(shown[..., :2], axis=1),
                               0.5 * dt_s * (v_world[:, 1:, :2] + v_world[:, :-1, :2]), atol=1e-9)


def test_on_the_target_the_governor_passes_the_reference_bit_for_bit():
    config = _sim_config()
    assert config.reference_governor and config.recapture
    governor = ReferenceGovernor(PARAMS, config)
    reference = _line()
    for behind_m in (0.0, 0.5 * LEASH_M, 0.99 * LEASH_M):
        ref = reference.horizon(3.0, config.nodes, config.dt_s)
        x0 = ref[0].copy()
        x0[frames.NORTH] -= behind_m
        out = governor.shaped(x0, ref, 0)
        assert out is ref and not governor.engaged
        np.testing.assert_array_equal(out, reference.horizon(3.0, config.nodes, config.dt_s))


def test_beyond_the_leash_the_shown_reference_starts_on_the_quad():
    config = _sim_config()
    governor = ReferenceGovernor(PARAMS, config)
    ref = _line().horizon(3.0, config.nodes, config.dt_s)
    x0 = level_state_from_world_velocity(ref[0, :3] - np.array([30.0, 0.0, 0.0]), 0.0, np.zeros(3))
    out = governor.shaped(x0, ref, 0)
    assert governor.engaged
    np.testing.assert_allclose(out[0, :3], x0[:3])  # on the quad, at its velocity (rest)
    np.testing.assert_allclose(frames.velocity_world_from_state_ned(out[0]), np.zeros(3), atol=1e-12)
    np.testing.assert_array_equal(out[:, frames.DOWN], ref[:, frames.DOWN])  # level: altitude as it is
    np.testing.assert_array_equal(out[:, frames.EULER], ref[:, frames.EULER])
    # Off: the plain leash, the target's shape LEASH_M ahead.
    plain = ReferenceGovernor(PARAMS, _sim_config(recapture=False)).shaped(x0, ref, 0)
    assert np.hypot(*(plain[0, :2] - x0[:2])) == pytest.approx(LEASH_M)
    np.testing.assert_array_equal(plain[:, 3:], ref[:, 3:])


def test_the_intercept_lands_on_the_target_at_rest_relative_to_it_within_its_bounds():
    bounds = recapture_bounds(PARAMS, _sim_config().max_tilt_rad)
    assert 0.0 < bounds.speed_max_mps < top_speed_mps(PARAMS, _sim_config().max_tilt_rad)
    dt_s, steps = 0.05, 400
    v_target = np.tile([SPEED_MPS, 0.0], (steps, 1))
    e, w = intercept_offsets(np.array([-GAP_M, 0.0]), np.zeros(2), v_target, dt_s, bounds)
    assert e[:, 0].max() < 0.2  # the discrete braking lands within centimetres (measured 9 cm past)
    assert np.hypot(*e[-1]) < 1e-3 and np.hypot(*w[-1]) < 1e-3
    speed = np.hypot(*(v_target + w).T)
    assert speed.max() <= bounds.speed_max_mps + 1e-9
    thrust = np.diff(w, axis=0) / dt_s + bounds.drag_per_s * (v_target + w)[:-1]
    assert np.hypot(*thrust.T).max() <= bounds.accel_max_mps2 + 1e-9


def test_a_zero_bound_intercept_holds_the_relative_velocity():
    e, w = intercept_offsets(np.array([-10.0, 0.0]), np.array([1.0, 0.0]), np.zeros((5, 2)), 0.1,
                             RecaptureBounds(speed_max_mps=100.0, accel_max_mps2=0.0, drag_per_s=0.0))
    np.testing.assert_array_equal(w, np.tile([1.0, 0.0], (5, 1)))
    np.testing.assert_allclose(e[:, 0], -10.0 + 0.1 * np.arange(5))


def test_inside_a_figure_the_plain_leash_stays():
    """A target whose own path needs more than RECAPTURE_TARGET_SHARE of the horizontal thrust (the
    40 m/s velocity reversal's half circle, 31 m/s^2): the governor shows the plain leash."""
    reversal = references.velocity_reversal()
    on, off = ReferenceGovernor(PARAMS, _sim_config()), ReferenceGovernor(PARAMS, _sim_config(recapture=False))
    ref = reversal.horizon(3.5, _sim_config().nodes, on.dt_s)
    x0 = level_state_from_world_velocity(ref[0, :3] - np.array([20.0, 0.0, 0.0]), 0.0, np.zeros(3))
    np.testing.assert_array_equal(on.shaped(x0, ref, 0), off.shaped(x0, ref, 0))
    assert on.engaged and not on.recapturing


def test_a_small_gap_at_the_targets_speed_is_the_leash_s_until_it_closes():
    """10 m behind at the target's speed: the plain leash (it closes as fast, without the intercept's
    braking); from rest, or 50 m behind: the intercept. The choice holds while the gap is open."""
    config = _sim_config()
    governor = ReferenceGovernor(PARAMS, config)
    reference = np.zeros((config.nodes + 1, 12))
    reference[:, frames.NORTH] = SPEED_MPS * config.dt_s * np.arange(config.nodes + 1)
    reference[:, frames.DOWN] = -200.0
    reference[:, frames.VEL_BODY.start] = SPEED_MPS

    def quad(behind_m, speed_mps):
        return level_state_from_world_velocity((-behind_m, 0.0, -200.0), 0.0, (speed_mps, 0.0, 0.0))

    for behind_m, speed_mps, recaptures in ((10.0, SPEED_MPS, False), (10.0, 0.0, True), (50.0, SPEED_MPS, True)):
        governor.reset()
        governor.shaped(quad(behind_m, speed_mps), reference, 0)
        assert governor.engaged and governor.recapturing is recaptures, (behind_m, speed_mps)
    governor.reset()
    governor.shaped(quad(10.0, SPEED_MPS), reference, 0)
    governor.shaped(quad(8.0, SPEED_MPS + 8.0), reference, 0)  # closing fast, still beyond the leash
    assert governor.engaged and not governor.recapturing
    governor.shaped(quad(0.5, SPEED_MPS), reference, 0)  # back on it: the next gap is decided afresh
    governor.shaped(quad(10.0, 0.0), reference, 0)
    assert governor.recapturing
