"""q2p_gym: the Gymnasium envs over the mimicry loop. Core backend (no ROS): registration, the
checker, seeded determinism, spaces, options, the action windows, termination vs truncation, bad
inputs. Ros backend: the same episode through the lock-step graph returns the same numbers."""

from __future__ import annotations

import os
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from q2p_gym.backend import EpisodeParams

import q2p_gym
from q2p_gym import actions, tasks

HEADING = "q2p/X8HeadingAltitude-v0"
WAYPOINTS = "q2p/X8Waypoints-v0"
TRIM = actions.from_controls([0.0, 0.07, 0.12, 0.0])  # near the 18 m/s trim (scenario_player's log)


# One env per task for the module: a loop's first reset builds its MPC (seconds); resets after it
# take milliseconds. Tests that change an option set it on the env and put it back.
@pytest.fixture(scope="module")
def heading_env():
    env = gymnasium.make(HEADING)
    yield env
    env.close()


@pytest.fixture(scope="module")
def waypoints_env(heading_env):
    env = gymnasium.make(WAYPOINTS, backend=heading_env.unwrapped.backend)  # the same loop, built once
    yield env
    env.close()


class _Options:
    """Sets attributes of the unwrapped env for a with-block."""

    def __init__(self, env, **values):
        self.env, self.values = env.unwrapped, values

    def __enter__(self):
        self.saved = {k: getattr(self.env, k) for k in self.values}
        for k, v in self.values.items():
            setattr(self.env, k, v)
        return self.env

    def __exit__(self, *exc):
        for k, v in self.saved.items():
            setattr(self.env, k, v)


def _checked(env):
    with warnings.catch_warnings():
        # Unbounded observations (positions, rates) are what they are: the checker's warning only.
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(env.unwrapped, skip_render_check=True)


def test_ids_are_registered_and_make_builds_them(heading_env):
    assert set(q2p_gym.ENV_IDS) == {HEADING, WAYPOINTS}
    env = heading_env.unwrapped
    assert env.backend_name == "core" and env.task.name == "heading_altitude"
    assert env.action_space.shape == (4,) and env.action_space.low.min() == -1 and env.action_space.high.max() == 1
    obs, info = heading_env.reset(seed=0)
    assert obs.shape == env.observation_space.shape == (len(tasks.OBS_COMMON) + 3,)
    assert env.observation_space.contains(obs)
    assert info["cost"] == 0.0 and "t_s" in info


def test_gymnasium_env_checker_passes(heading_env, waypoints_env):
    _checked(heading_env)
    _checked(waypoints_env)


def test_a_seed_gives_the_same_episode_and_another_seed_another(heading_env):
    def episode(seed):
        obs, _ = heading_env.reset(seed=seed)
        out = [obs]
        rng = np.random.default_rng(7)
        for _ in range(4):
            obs, reward, term, trunc, info = heading_env.step(TRIM + rng.uniform(-0.2, 0.2, 4))
            out += [obs, [reward, term, trunc, info["tracking_error_m"], info["cost"]]]
        return out

    a, b, c = episode(5), episode(5), episode(6)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    assert not np.array_equal(a[0], c[0])  # another spawn heading and targets


def test_reset_options_place_the_x8_and_set_the_targets(heading_env):
    obs, info = heading_env.reset(seed=1, options={
        "heading_deg": 90.0, "airspeed_mps": 20.0, "altitude_m": 150.0, "initial_position_enu_m": (10.0, -20.0, 0.0),
        "target_heading_rad": 0.0, "target_altitude_m": 170.0, "wind_enu_mps": (3.0, 0.0, 0.0),
    })
    names = heading_env.unwrapped.obs_names
    o = dict(zip(names, obs, strict=True))
    assert (o["east_m"], o["north_m"], o["up_m"]) == pytest.approx((10.0, -20.0, 150.0), abs=1e-6)
    assert o["heading_rad"] == pytest.approx(np.pi / 2, abs=1e-6)
    assert o["airspeed_mps"] == pytest.approx(20.0, abs=1e-3) and o["v_east_mps"] == pytest.approx(20.0, abs=0.05)
    assert o["heading_error_rad"] == pytest.approx(-np.pi / 2, abs=1e-6) and o["altitude_error_m"] == pytest.approx(20.0)
    assert info["episode"]["quad_sim"]["wind_enu_mps"] == [3.0, 0.0, 0.0]
    # The wind reached the quad's simulator (its cores are rebuilt by the loop's reset).
    assert np.allclose(heading_env.unwrapped.backend.loop.params["quad_sim"]["wind_enu_mps"], [3.0, 0.0, 0.0])


def test_the_trim_is_flown_and_the_quad_stands_in_for_it(heading_env):
    heading_env.reset(seed=2, options={"heading_deg": 0.0, "airspeed_mps": 18.0, "target_heading_rad": 0.0,
                                       "target_altitude_m": 200.0, "altitude_m": 200.0})
    for _ in range(10):  # 1 s
        obs, reward, term, trunc, info = heading_env.step(TRIM)
    assert not term and not trunc
    assert info["t_s"] == pytest.approx(1.0)
    # Spawned level at the X8's velocity, the quad tilts into it first (the loop's trim test: 8 cm).
    assert info["tracking_error_m"] < 0.3 and info["cost"] == 0.0 and info["solve_success"]
    assert reward > 0.9  # on heading, within a few metres of the altitude
    assert info["platform_state_ned"].shape == (12,)


def test_action_windows_shift_with_the_ticks_of_a_step():
    u = actions.to_controls(np.array([[-1, -1, -1, -1], [1, 1, 1, 1], [0, 0, 0, 0]]))
    assert np.allclose(u, [[-1, -1, 0, -1], [1, 1, 1, 1], [0, 0, 0.5, 0]])
    assert np.allclose(actions.to_controls([5, -5, 3, 0]), [1, -1, 1, 0])  # clipped
    offsets = actions.action_offsets_s(1.0, 3)
    t, v = actions.window_at(u, offsets, 0.0, 1.0)
    assert np.allclose(t, [0, 1 / 3, 2 / 3, 1.0]) and np.allclose(v[:3], u) and np.allclose(v[3], u[2])
    t, v = actions.window_at(u, offsets, 0.4, 1.0)  # 0.4 s on: the second point in force
    assert np.allclose(t, [0, 2 / 3 - 0.4, 1.0]) and np.allclose(v, [u[1], u[2], u[2]])
    t, v = actions.window_at(u[:1], actions.action_offsets_s(1.0, 1), 0.06, 1.0)  # one action: held
    assert np.allclose(t, [0, 1.0]) and np.allclose(v, [u[0], u[0]])


def test_a_control_trajectory_action_is_flown(heading_env):
    env = gymnasium.make(HEADING, action_horizon=5, backend=heading_env.unwrapped.backend)
    assert env.action_space.shape == (5, 4)
    env.reset(seed=0, options={"heading_deg": 0.0, "airspeed_mps": 18.0})
    plan = np.tile(TRIM, (5, 1))
    plan[1:, 1] = TRIM[1] - 0.2  # nose up from 0.2 s on (the trajectory's second point)
    out = [env.step(plan.astype(np.float32)) for _ in range(3)]
    assert env.observation_space.contains(out[-1][0]) and out[-1][4]["tracking_error_m"] < 0.5
    # Held as one action (its first point): the X8 flies the same (each 0.1 s step flies the first
    # 0.2 s point), but the reference predicted the nose-up, so the quad was flown differently.
    held = gymnasium.make(HEADING, backend=heading_env.unwrapped.backend)
    held.reset(seed=0, options={"heading_deg": 0.0, "airspeed_mps": 18.0})
    flat = [held.step(plan[0].astype(np.float32)) for _ in range(3)]
    assert np.array_equal(out[-1][0], flat[-1][0])
    assert np.max(np.abs(out[-1][4]["platform_state_ned"] - flat[-1][4]["platform_state_ned"])) > 1e-3


def test_out_of_the_box_is_terminated_and_every_waypoint_reached_is_success(waypoints_env):
    env = waypoints_env
    # 140 m east of the centre, flying east at 18 m/s: out of the 150 m box in about 0.6 s.
    env.reset(seed=0, options={"initial_position_enu_m": (140.0, 0.0, 50.0), "heading_deg": 90.0,
                               "waypoints_enu_m": [[-100.0, 0.0, 50.0]]})
    for _ in range(10):
        obs, reward, term, trunc, info = env.step(TRIM)
        if term:
            break
    assert term and not trunc and not info["success"] and info["t_s"] == pytest.approx(0.6)
    assert info["cost"] >= 1.0  # outside the geofence before outside the box
    # A waypoint 10 m ahead: reached at the first step, the task's end.
    env.reset(seed=0, options={"heading_deg": 0.0, "waypoints_enu_m": [[0.0, 10.0, 50.0]]})
    obs, reward, term, trunc, info = env.step(TRIM)
    assert term and not trunc and info["success"] and reward > 10.0


def test_the_time_limit_and_lost_mimicry_truncate(heading_env):
    env = heading_env
    with _Options(env, episode_s=0.3):
        env.reset(seed=0)
        out = [env.step(TRIM) for _ in range(3)]
        assert [o[2:4] for o in out] == [(False, False), (False, False), (False, True)]
        assert out[-1][4]["truncated_by"] == "time"
    # A tolerance no quad meets (0.1 mm): mimicry is lost from the start, truncated past 0.2 s.
    with _Options(env, tracking_tolerance_m=1e-4, mimicry_lost_timeout_s=0.2):
        env.reset(seed=0)
        out = [env.step(TRIM) for _ in range(3)]
        assert [o[3] for o in out] == [False, False, True] and not any(o[2] for o in out)
        assert out[-1][4]["truncated_by"] == "mimicry_lost" and out[0][4]["cost"] >= 1.0


def test_bad_inputs_are_refused_naming_them(heading_env):
    with pytest.raises(ValueError, match="task 'loop'"):
        gymnasium.make(HEADING, task="loop")
    with pytest.raises(ValueError, match="backend 'gazebo'"):
        gymnasium.make(HEADING, backend="gazebo")
    with pytest.raises(ValueError, match="action_horizon"):
        gymnasium.make(HEADING, action_horizon=0)
    with pytest.raises(ValueError, match="episode_s"):
        gymnasium.make(HEADING, episode_s=-1.0)
    with _Options(heading_env, action_period_s=0.05), pytest.raises(ValueError, match="whole number of ticks"):
        heading_env.reset(seed=0)  # 2.5 ticks of 20 ms
    with pytest.raises(ValueError, match="airspeed_mps.*above its maximum 300"):  # the target model's declared range
        heading_env.reset(seed=0, options={"airspeed_mps": 400.0})
    with pytest.raises(RuntimeError, match="no X8 trim at 60.0 m/s"):  # in the range, beyond the aircraft
        heading_env.reset(seed=0, options={"airspeed_mps": 60.0})
    with pytest.raises(ValueError, match="wind_enu_mps"):
        EpisodeParams((0.0, 0.0, 200.0), 0.0, 18.0, (1.0, float("nan"), 0.0))
    heading_env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        heading_env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    fresh = gymnasium.make(HEADING).unwrapped
    with pytest.raises(RuntimeError, match="before reset"):
        fresh.step(TRIM)


# --- the ros backend: the same environment -------------------------------------------------------
def _episode(env, seed: int, actions_seq):
    obs, _ = env.reset(seed=seed)
    out = [("obs", obs)]
    for a in actions_seq:
        obs, reward, term, trunc, info = env.step(a)
        out.append(("step", obs, reward, term, trunc,
                    {k: v for k, v in info.items() if k not in ("episode",)}))
        if term or trunc:
            break
    return out


def _assert_same_episode(a, b):
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert np.array_equal(ra[1], rb[1])
        if ra[0] == "step":
            assert ra[2:5] == rb[2:5]
            assert ra[5].keys() == rb[5].keys()
            for key in ra[5]:
                va, vb = np.asarray(ra[5][key]), np.asarray(rb[5][key])
                same = np.array_equal(va, vb, equal_nan=va.dtype.kind == "f")
                assert same, (key, ra[5][key], rb[5][key])


@pytest.mark.ros
def test_core_and_ros_backends_return_the_same_episode(ros_env, heading_env):
    """Whole episodes (1 s, 10 steps) of random actions, seeded, the shield on: bit-identical
    observations, rewards, flags and infos (the loop equals the graph: tests/test_mimicry_loop.py);
    the second and third episodes after resets that keep the graph's processes (each lifecycle node
    deactivated, given the new parameters and activated: another spawn, another wind), the third one's seed the
    first's, so an episode after resets equals the one from fresh processes."""
    rng = np.random.default_rng(12)
    # About the trim, and uniform over the action space (the shield, on in the envs, changes most of them).
    seqs = [[np.clip(TRIM + rng.uniform(-0.4, 0.4, 4), -1, 1).astype(np.float32) for _ in range(12)],
            [rng.uniform(-1, 1, 4).astype(np.float32) for _ in range(12)]]
    runs = ((3, seqs[0]), (8, seqs[1]), (3, seqs[0]))
    kwargs = {"episode_s": 1.0, "wind_max_mps": 3.0}
    ros = gymnasium.make(HEADING, backend="ros", **kwargs)
    try:
        a = [_episode(ros, seed, seq) for seed, seq in runs]
        backend = ros.unwrapped.backend
        assert backend.restarts == 1  # the first reset started the graph, no other
        from q2p_gym.ros_backend import GraphError

        with pytest.raises(GraphError, match="mpc refused the episode's parameters"):
            backend.node.set_parameters("mpc", {"control_rate_hz": -1.0}, 10.0)  # below the declared range
        with pytest.raises(GraphError, match="target_model refused to activate"):
            backend.node.change_state("target_model", "activate", 10.0)  # its episode runs already
    finally:
        ros.close()
    with _Options(heading_env, **kwargs):  # the module's core env (its MPC built once)
        b = [_episode(heading_env, seed, seq) for seed, seq in runs]
    for ea, eb in zip(a, b, strict=True):
        assert len(ea) == 11 and ea[-1][4]  # truncated by time
        _assert_same_episode(ea, eb)
    assert not np.array_equal(a[0][0][1], a[1][0][1])  # another spawn
    shielded = [step[5]["shield_active"] for step in a[1][1:]]
    assert sum(shielded) >= 5, shielded  # the graph's shield changed the actions, as the loop's


# Out of make test's 10 minutes (Q2P_GYM_SLOW=1 runs them): minutes of graph starts, or two more
# MPC builds in the vector env's workers.
SLOW = pytest.mark.skipif(os.environ.get("Q2P_GYM_SLOW") != "1", reason="minutes: Q2P_GYM_SLOW=1 runs it")


@pytest.mark.slow
@SLOW
def test_an_async_vector_env_runs_copies_each_equal_to_a_lone_env(heading_env):
    envs = gymnasium.vector.AsyncVectorEnv([lambda: gymnasium.make(HEADING) for _ in range(2)])
    try:
        obs, _ = envs.reset(seed=0)  # copy i seeded 0 + i
        for _ in range(3):
            obs, reward, term, trunc, info = envs.step(np.tile(TRIM, (2, 1)).astype(np.float32))
    finally:
        envs.close()
    for i in range(2):
        lone, _ = heading_env.reset(seed=i)
        for _ in range(3):
            lone, r, *_ = heading_env.step(TRIM.astype(np.float32))  # the vector env's float32 actions
        assert np.array_equal(lone, obs[i]) and r == reward[i]


@pytest.mark.ros
@pytest.mark.slow
@SLOW
def test_gymnasium_env_checker_passes_on_the_ros_backend(ros_env):
    env = gymnasium.make(HEADING, backend="ros")
    try:
        _checked(env)
    finally:
        env.close()


@pytest.mark.ros
@pytest.mark.slow
@SLOW
def test_the_rehearsal_backend_flies_on_the_wall_clock(ros_env):
    """Real time against the PX4-like vehicle: not reproducible, so this checks the flight, not
    numbers (a loaded machine may fail it: the wall-clock graph then misses its deadlines)."""
    env = gymnasium.make(HEADING, backend="rehearsal", episode_s=2.0, task_kwargs={"spawn_up_m": 100.0})
    try:
        obs, _ = env.reset(seed=0)
        names = env.unwrapped.obs_names
        north0 = obs[names.index("north_m")]
        out = [env.step(TRIM) for _ in range(20)]
    finally:
        env.close()
    obs, _, term, trunc, info = out[-1]
    assert trunc and not term and info["truncated_by"] == "time"
    # The X8 spawned at the vehicle, flying north at 18 m/s: 2 s on it is ~36 m further, the quad with it.
    assert obs[names.index("north_m")] - north0 == pytest.approx(36.0, abs=6.0)
    assert max(o[4]["tracking_error_m"] for o in out) < 2.0


@pytest.mark.ros
@pytest.mark.slow
@SLOW
def test_two_ros_copies_at_once_each_equal_a_lone_run(ros_env, heading_env):
    """An AsyncVectorEnv of two ros envs: two graphs at once, each in its own ROS_DOMAIN_ID (the
    workers start processes: daemon=False). Each copy equals the lone core run of its seed (core =
    ros, above): no cross-talk."""
    n_steps, kwargs = 5, {"episode_s": 0.5}
    rng = np.random.default_rng(4)
    seq = [np.clip(TRIM + rng.uniform(-0.3, 0.3, (2, 4)), -1, 1).astype(np.float32) for _ in range(n_steps)]
    envs = gymnasium.vector.AsyncVectorEnv([lambda: gymnasium.make(HEADING, backend="ros", **kwargs)] * 2,
                                           daemon=False)
    try:
        obs, _ = envs.reset(seed=20)
        for a in seq:
            obs, reward, *_ = envs.step(a)  # the last truncates (time); NEXT_STEP autoreset: its obs is the final one
    finally:
        envs.close()
    with _Options(heading_env, **kwargs):
        for i in range(2):
            heading_env.reset(seed=20 + i)
            for a in seq:
                lone, r, *_ = heading_env.step(a[i])
            assert np.array_equal(lone, obs[i]) and r == reward[i]


def test_the_target_never_reengages_in_an_env_unless_asked():
    """A truncated episode, not an X8 moved to the quad (q2p_target_model/reengage.py): off in
    every backend by default, on when the env's overrides say so."""
    from q2p_gym.env import make_backend

    assert make_backend("core", None, None).overrides["target_model"]["reengage_after_s"] == 0.0
    on = make_backend("core", None, {"target_model": {"reengage_after_s": 2.0}})
    assert on.overrides["target_model"]["reengage_after_s"] == 2.0


def test_held_closeness_is_one_on_target_and_falls_past_the_held_tolerances():
    on = tasks.held_closeness(0.0, 0.0)
    at = tasks.held_closeness(np.radians(tasks.HELD_HEADING_DEG), -tasks.HELD_ALTITUDE_M)
    beyond = tasks.held_closeness(np.radians(3 * tasks.HELD_HEADING_DEG), 3 * tasks.HELD_ALTITUDE_M)
    assert on == 1.0 and at == pytest.approx(np.exp(-1.0)) and beyond < 1e-3
    # Each error its half: the heading held and the altitude far off is half the bonus.
    assert tasks.held_closeness(0.0, 50.0) == pytest.approx(0.5)
