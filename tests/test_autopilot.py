"""The X8 autopilot: its laws' signs, saturations and wrap-around on the X8 core; the baseline policy
flying both gym tasks on the core env (seeded episodes); the scenario the player and the in-process
loop fly."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from q2p_bringup.mimicry_loop import MimicryLoop, node_params
from q2p_gym.baselines import AutopilotPolicy, state_ned_from_observation
from q2p_target_model.autopilot import (
    AIL,
    ELEV,
    TLA,
    AutopilotScenario,
    KeepIn,
    WaypointGuidance,
    X8Autopilot,
    escape_turn_clearance_m,
    heading_to_waypoint_rad,
)
from q2p_target_model.x8 import X8

import q2p_gym  # noqa: F401
from q2p_gym import actions, tasks
from q2p_msgs_py import contract, frames
from q2p_target_model import scenarios


@pytest.fixture(scope="module")
def x8():
    return X8.load()


@pytest.fixture(scope="module")
def autopilot(x8):
    return X8Autopilot.from_x8(x8, 18.0, 200.0)


def _level_state(ap, yaw_rad=0.0, up_m=200.0):
    return ap.level.state_ned((0.0, 0.0, -up_m), yaw_rad)


def _fly(ap, x, heading_rad, altitude_m, n=5, dt_s=0.1):
    ap.reset()
    for _ in range(n):
        u = ap.controls(x, heading_rad, altitude_m, dt_s)
    return u


def test_a_heading_error_to_the_right_banks_right(autopilot):
    ap = autopilot
    assert ap.bank_command_rad(0.5) > 0.0 > ap.bank_command_rad(-0.5)
    x = _level_state(ap, yaw_rad=0.0)
    u = _fly(ap, x, heading_rad=0.5, altitude_m=200.0)
    assert u[AIL] > ap.level.controls[AIL] + 0.05  # positive aileron: right wing down
    assert ap.bank_cmd_rad > 0.0
    u = _fly(ap, x, heading_rad=-0.5, altitude_m=200.0)
    assert u[AIL] < ap.level.controls[AIL] - 0.05
    # On the target: wings level, trim elevator.
    u = _fly(ap, x, heading_rad=0.0, altitude_m=200.0)
    assert u[AIL] == pytest.approx(ap.level.controls[AIL], abs=1e-9)
    assert u[ELEV] == pytest.approx(ap.level.controls[ELEV], abs=0.01)


def test_above_the_target_altitude_pitches_down_and_below_pitches_up(autopilot):
    ap = autopilot
    x = _level_state(ap, up_m=200.0)
    assert ap.climb_command_mps(-20.0) < 0.0 < ap.climb_command_mps(20.0)
    assert ap.pitch_command_rad(x, ap.climb_command_mps(-20.0)) < ap.level.pitch_rad
    u = _fly(ap, x, heading_rad=0.0, altitude_m=180.0)
    assert u[ELEV] > ap.level.controls[ELEV] + 0.01  # positive elevator: nose down
    assert u[TLA] < ap.level.controls[TLA]  # a descent needs less power
    u = _fly(ap, x, heading_rad=0.0, altitude_m=220.0)
    assert u[ELEV] < ap.level.controls[ELEV] - 0.01
    assert u[TLA] > ap.level.controls[TLA]


def test_commands_saturate_and_controls_stay_in_the_contract_bounds(autopilot):
    ap, c = autopilot, autopilot.config
    assert ap.bank_command_rad(2.0) == pytest.approx(c.bank_max_rad)
    assert ap.bank_command_rad(-2.0) == pytest.approx(-c.bank_max_rad)
    assert ap.climb_command_mps(1e4) == pytest.approx(c.climb_max_mps)
    assert ap.climb_command_mps(-1e4) == pytest.approx(-c.climb_max_mps)
    x = _level_state(ap)
    x[frames.ROLL], x[frames.PITCH], x[frames.RATE_P], x[frames.RATE_Q] = -1.2, 0.6, -3.0, 2.0
    ap.reset()
    for _ in range(200):  # long enough to wind any unbounded integrator up
        u = ap.controls(x, heading_rad=2.0, altitude_m=5000.0, dt_s=0.1)
        assert np.all(u >= np.asarray(contract.X8_CONTROL_LOWER)) and np.all(u <= np.asarray(contract.X8_CONTROL_UPPER))
    assert abs(ap.pitch_integral_rad) <= c.pitch_integral_max_rad
    assert abs(ap.throttle_integral) <= c.throttle_integral_max
    # The commands are slewed: one step moves the bank command by at most its rate.
    ap.reset()
    level = _level_state(ap)
    ap.controls(level, heading_rad=2.0, altitude_m=200.0, dt_s=0.1)
    assert ap.bank_cmd_rad == pytest.approx(c.bank_rate_max_radps * 0.1)


def test_heading_error_wraps_around_180_deg(autopilot):
    ap = autopilot
    # Flying 179 deg (compass), the target -179 deg is 2 deg to the right, not 358 deg to the left.
    k = ap.config.bank_per_heading_rad_per_rad
    assert ap.bank_command_rad(np.radians(-179.0) - np.radians(179.0)) == pytest.approx(k * np.radians(2.0))
    assert ap.bank_command_rad(np.radians(179.0) - np.radians(-179.0)) == pytest.approx(-k * np.radians(2.0))
    u = _fly(ap, _level_state(ap, yaw_rad=np.radians(179.0)), np.radians(-179.0), 200.0)
    assert u[AIL] > 0.0


def test_waypoint_heading_and_switching(autopilot):
    ap = autopilot
    x = _level_state(ap, yaw_rad=0.0)  # at the origin, heading north
    r = ap.turn_radius_m
    assert heading_to_waypoint_rad(x, (100.0, 100.0, 50.0), r, 15.0) == pytest.approx(np.pi / 4)
    # Abeam inside the full turn's circle: a pursuit would orbit it; straight on instead.
    assert heading_to_waypoint_rad(x, (0.5 * r, 0.0, 50.0), r, 15.0) == pytest.approx(0.0)
    guidance = WaypointGuidance(np.array([[10.0, 5.0, 60.0], [0.0, -200.0, 40.0]]), 15.0, r)
    heading, altitude = guidance.targets(x)  # within 15 m of the first: on to the second
    assert guidance.index == 1 and altitude == 40.0 and abs(abs(heading) - np.pi) < 1e-9


def _keep_in(ap):
    c = ap.config
    return KeepIn(np.array([-150.0, -150.0, 20.0]), np.array([150.0, 150.0, 100.0]), c.bank_max_rad, c.bank_rate_max_radps,
                  c.keep_in_radius_turns * ap.turn_radius_m, ap.airspeed_mps, c.keep_in_margin_m)


def test_the_escape_turn_counts_the_roll_in_and_a_bank_the_wrong_way(autopilot):
    ap, c = autopilot, autopilot.config
    lower, upper = (-150.0, -150.0, 20.0), (150.0, 150.0, 100.0)
    args = (lower, upper, c.bank_max_rad, c.bank_rate_max_radps, ap.turn_radius_m, ap.airspeed_mps)
    x = _level_state(ap, yaw_rad=np.pi / 2)  # heading east, 90 m from the east side (the nearest)
    x[frames.EAST] = 60.0
    # Wings level: both circles alike, the roll-in carries the circle's centre ahead (east) of abeam.
    right, left = escape_turn_clearance_m(x, 1, *args), escape_turn_clearance_m(x, -1, *args)
    assert right == pytest.approx(left, abs=1e-6)
    assert right < 150.0 - 60.0 - ap.turn_radius_m - 10.0  # less room than a circle abeam leaves
    assert escape_turn_clearance_m(x, 1, *args, roll_lag_s=0.5) < right - 5.0  # a late roll loses more
    # Banked left already: the left turn keeps the room a right one loses rolling through.
    x[frames.ROLL] = -c.bank_max_rad
    assert escape_turn_clearance_m(x, -1, *args) > escape_turn_clearance_m(x, 1, *args) + 10.0


def test_keep_in_turns_toward_the_side_with_more_room_only_near_the_side(autopilot):
    ap = autopilot
    keep_in = _keep_in(ap)
    x = _level_state(ap, yaw_rad=np.pi / 2)  # at the centre, heading east: room for any turn
    assert keep_in.heading_rad(x, 1.0) == 1.0 and keep_in.turn == 0
    # Heading east 90 m from the east side and 60 m from the north one: the guidance wants a left
    # turn (toward the north side) but the right one has more room: full bank right.
    x[frames.EAST], x[frames.NORTH] = 60.0, 90.0
    assert abs(keep_in.heading_rad(x, np.radians(60.0))) == pytest.approx(np.pi) and keep_in.turn == 1
    # Near the south side, mirrored: left, whatever the guidance wants.
    keep_in.reset()
    x[frames.NORTH] = -90.0
    assert keep_in.heading_rad(x, np.radians(120.0)) == pytest.approx(0.0) and keep_in.turn == -1
    # Facing back into the box: the guidance again.
    x[frames.YAW] = -np.pi / 2
    assert keep_in.heading_rad(x, 0.3) == 0.3 and keep_in.turn == 0


def test_the_policy_rebuilds_the_state_from_the_observation(autopilot):
    x = _level_state(autopilot, yaw_rad=1.0)
    x[frames.NORTH], x[frames.EAST], x[frames.ROLL], x[frames.RATE_Q] = 12.0, -30.0, 0.2, 0.05
    np.testing.assert_allclose(state_ned_from_observation(tasks.common_observation(x)), x, atol=1e-12)


def _episodes(env, seeds, act):
    """(returns, last infos) of seeded episodes; act(policy, obs) -> action."""
    returns, infos = [], []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        if hasattr(act, "reset"):
            act.reset()
        ret = 0.0
        while True:
            obs, r, term, trunc, info = env.step(act(obs))
            ret += r
            if term or trunc:
                break
        returns.append(ret)
        infos.append(info)
    return np.array(returns), infos


SEEDS = (0, 1, 2)


def _autopilot_and_trim(env_id: str):
    """(autopilot returns, its episodes' last infos) over SEEDS, and the trim's return on the first
    (the comparison over many seeds is make eval's)."""
    env = gymnasium.make(env_id)
    try:
        policy = AutopilotPolicy(env)
        returns, infos = _episodes(env, SEEDS, policy)
        trim = actions.from_controls(policy.autopilot.level.controls).astype(np.float32)
        trim_returns, _ = _episodes(env, SEEDS[:1], lambda obs: trim)
    finally:
        env.close()
    return returns, infos, trim_returns


def test_autopilot_holds_heading_and_altitude_better_than_the_trim():
    returns, infos, trim_returns = _autopilot_and_trim("q2p/X8HeadingAltitude-v0")
    for info in infos:
        assert info["truncated_by"] == "time"  # not "mimicry_lost", not out of the task's box
        assert abs(np.degrees(info["heading_error_rad"])) <= 10.0
        assert abs(info["altitude_error_m"]) <= 5.0
    assert returns[0] > trim_returns[0]  # the same seed


def test_autopilot_flies_the_waypoints_task():
    returns, infos, trim_returns = _autopilot_and_trim("q2p/X8Waypoints-v0")
    assert all(info["truncated_by"] != "mimicry_lost" for info in infos)
    assert sum(info["waypoints_reached"] for info in infos) >= 6  # of the 9 of SEEDS' episodes
    assert any(info["success"] for info in infos)
    assert returns[0] > trim_returns[0]  # the same seed


def test_build_policy_builds_the_autopilot_and_the_loop_turns_toward_the_target():
    params = node_params("sim", "autopilot", {"scenario_player": {"target_heading_deg": 90.0, "target_altitude_m": 205.0}})
    policy, trim = scenarios.build_policy(params["scenario_player"], X8.load())
    assert isinstance(policy, AutopilotScenario) and policy.needs_state
    assert policy.heading_rad == pytest.approx(np.pi / 2) and policy.guidance is None
    np.testing.assert_array_equal(policy.autopilot.level.controls, trim.controls)

    wp = node_params("sim", "autopilot_waypoints")["scenario_player"]
    policy_wp, _ = scenarios.build_policy(wp, X8.load())
    assert policy_wp.guidance is not None and len(policy_wp.guidance.waypoints_enu_m) == 3
    with pytest.raises(ValueError, match="waypoints_enu_m"):
        scenarios.build_policy({**wp, "waypoints_enu_m": [1.0, 2.0]}, X8.load())

    loop = MimicryLoop(params)
    run = loop.run(6.0)
    yaw = run.target_ned[:, frames.YAW]
    spawn_heading_rad = yaw[0]
    assert abs(frames.wrap_angle_rad(np.pi / 2 - yaw[-1])) < 0.5 * abs(frames.wrap_angle_rad(np.pi / 2 - spawn_heading_rad))
    assert run.target_ned[:, frames.ROLL].max() > np.radians(10.0)  # a right turn (spawn heading 0, target 90 deg)
    assert run.report()["max_position_error_m"] < 1.0  # the quad follows it
