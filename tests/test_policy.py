"""q2p_gym.policy: an exported policy's ONNX inference (onnxruntime, no torch) and its flight in the
loop equal to the env's (the policy_node's core). The ONNX models are exported here, tiny."""

from __future__ import annotations

import json

import numpy as np
import pytest
from policy_fixtures import tiny_layers, tiny_metadata, tiny_normaliser, write_tiny_policy

from q2p_gym import actions, onnx_export, policy, tasks


def test_onnx_inference_equals_the_mlp_it_exports(tmp_path):
    path = write_tiny_policy(tmp_path / "p.onnx", seed=3)
    pol = policy.OnnxPolicy(path)
    meta = tiny_metadata()
    n_obs = len(meta["obs_names"])
    assert pol.n_obs == n_obs and pol.action_shape == (4,) and pol.env == meta
    mean, var = tiny_normaliser(n_obs)
    rng = np.random.default_rng(1)
    obs = mean + np.sqrt(var) * rng.standard_normal((50, n_obs)) * 3.0  # some beyond the normaliser's clip
    got = np.vstack([pol.act(o) for o in obs])
    want = onnx_export.reference_forward(tiny_layers(n_obs, 3), mean, var, obs, squash="tanh")
    assert np.max(np.abs(got - want)) < 1e-5  # float32 inference
    assert np.all(np.abs(got) <= 1.0) and np.std(got) > 0.05  # squashed, and not a constant


def test_clip_squash_and_action_horizon(tmp_path):
    import onnx

    meta = tiny_metadata(action_horizon=3)
    n_obs = len(meta["obs_names"])
    layers = tiny_layers(n_obs, 0, n_act=12, scale=3.0)
    model = onnx_export.mlp_policy_onnx(layers, np.zeros(n_obs), np.ones(n_obs), squash="clip",
                                        metadata={policy.METADATA_KEY: json.dumps(meta)})
    onnx.save(model, str(tmp_path / "h.onnx"))
    pol = policy.OnnxPolicy(tmp_path / "h.onnx")
    obs = np.linspace(-2, 2, n_obs)
    a = pol.act(obs)
    assert a.shape == (3, 4)
    want = onnx_export.reference_forward(layers, np.zeros(n_obs), np.ones(n_obs), obs, squash="clip").reshape(3, 4)
    np.testing.assert_allclose(a, want, atol=1e-5)
    assert np.any(np.abs(a) == 1.0)  # the large weights hit the clip


def test_bad_policies_are_refused(tmp_path):
    import onnx

    with pytest.raises(policy.PolicyError, match="no such file"):
        policy.OnnxPolicy(tmp_path / "missing.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(policy.PolicyError, match="not a loadable ONNX model"):
        policy.OnnxPolicy(tmp_path / "junk.onnx")
    n_obs = len(tiny_metadata()["obs_names"])
    bare = onnx_export.mlp_policy_onnx(tiny_layers(n_obs), np.zeros(n_obs), np.ones(n_obs))
    onnx.save(bare, str(tmp_path / "bare.onnx"))
    with pytest.raises(policy.PolicyError, match="metadata"):
        policy.OnnxPolicy(tmp_path / "bare.onnx")
    # Metadata naming more observations than the graph takes.
    wrong = tiny_metadata(obs_names=tiny_metadata()["obs_names"] + ["extra"])
    model = onnx_export.mlp_policy_onnx(tiny_layers(n_obs), np.zeros(n_obs), np.ones(n_obs),
                                        metadata={policy.METADATA_KEY: json.dumps(wrong)})
    onnx.save(model, str(tmp_path / "wrong.onnx"))
    with pytest.raises(policy.PolicyError, match="input shape"):
        policy.OnnxPolicy(tmp_path / "wrong.onnx")
    pol = policy.OnnxPolicy(write_tiny_policy(tmp_path / "ok.onnx"))
    with pytest.raises(policy.PolicyError, match="finite"):
        pol.act(np.full(n_obs, np.nan))
    with pytest.raises(policy.PolicyError, match="takes 18"):
        pol.act(np.zeros(n_obs - 1))
    # Another task's observation under this task's name.
    renamed = tiny_metadata(obs_names=list(tasks.OBS_COMMON) + ["a", "b", "c"])
    model = onnx_export.mlp_policy_onnx(tiny_layers(n_obs), np.zeros(n_obs), np.ones(n_obs),
                                        metadata={policy.METADATA_KEY: json.dumps(renamed)})
    onnx.save(model, str(tmp_path / "renamed.onnx"))
    with pytest.raises(policy.PolicyError, match="trained on the observation"):
        policy.PolicyPilot.from_policy(policy.OnnxPolicy(tmp_path / "renamed.onnx"), {}, 0.02)
    with pytest.raises(policy.PolicyError, match="whole number of ticks"):
        policy.PolicyPilot.from_policy(pol, {"heading_rad": 0.0, "altitude_m": 200.0}, 0.03)


def test_export_rejects_bad_layers():
    with pytest.raises(ValueError, match="layer 0"):
        onnx_export.mlp_policy_onnx([(np.zeros((3, 2)), np.zeros(2), "identity")], np.zeros(4), np.ones(4))
    with pytest.raises(ValueError, match="activation"):
        onnx_export.mlp_policy_onnx([(np.zeros((4, 2)), np.zeros(2), "gelu")], np.zeros(4), np.ones(4))


@pytest.fixture(scope="module")
def core_env():
    import gymnasium

    import q2p_gym  # noqa: F401

    env = gymnasium.make("q2p/X8HeadingAltitude-v0", episode_s=30.0)
    yield env
    env.close()


def test_pilot_in_the_loop_flies_as_the_env(core_env, tmp_path):
    """The policy_node's computation (PolicyPilot, asked at every tick with the X8's odometry of the
    tick, through the scenario player's PolicyPlayer) flies the env's flight: the same loop, the same
    seed, the env stepping the same policy: identical X8 states, decisions and rewards."""
    from q2p_msgs_py import wire
    from q2p_target_model import scenarios

    pol = policy.OnnxPolicy(write_tiny_policy(tmp_path / "p.onnx", seed=5))
    env = core_env.unwrapped
    n_steps = 8
    obs, _ = env.reset(seed=11)
    env_obs, env_rewards, env_x = [obs], [], []
    for _ in range(n_steps):
        obs, reward, _term, _trunc, _info = env.step(pol.act(obs).astype(np.float32))
        env_obs.append(obs)
        env_rewards.append(reward)
        env_x.append(env.x8_state_ned)

    env.reset(seed=11)  # the same episode again, now flown tick by tick by the pilot
    loop, backend = env.backend.loop, env.backend
    pilot = policy.PolicyPilot.from_policy(pol, dict(env.episode.targets), backend.tick_s)
    player = scenarios.PolicyPlayer(pilot, backend.horizon_s)
    xs = []
    for _k in range(n_steps * env.ticks_per_step + 1):
        steps = loop.target.advance(loop.t_ns)  # the X8's odometry of the tick first, as in the graph
        if steps:
            loop.target_state = wire.states_on_wire(steps[-1][1])
        xs.append(loop.target_state.copy())
        command = player.command(loop.t_ns, loop.target_state)
        loop.tick(command)
    decisions = pilot.decisions
    assert len(decisions) == n_steps + 1
    for i, d in enumerate(decisions):
        np.testing.assert_array_equal(d.obs, env_obs[i])
        if i:
            assert d.reward == env_rewards[i - 1]
            np.testing.assert_array_equal(xs[i * env.ticks_per_step], env_x[i - 1])
    assert pilot.task_return() == pytest.approx(sum(env_rewards), abs=0, rel=1e-15)


def test_pilot_holds_the_action_for_the_period():
    """Decisions at ticks 0, n, 2n; each tick in between gets the action's window seen from it."""
    calls = []

    def act(obs):
        calls.append(obs.copy())
        return np.full(4, 0.1 * len(calls))

    task = tasks.HeadingAltitude()
    ep = tasks.Episode(tasks.Spawn((0, 0, 200), 0, 18), {"heading_rad": 1.0, "altitude_m": 210.0})
    pilot = policy.PolicyPilot(act, task, ep, episode_s=10.0, action_period_s=0.1, tick_s=0.02)
    x = np.zeros(12)
    x[2], x[6] = -200.0, 18.0  # 200 m up, 18 m/s forward
    for k in range(11):
        offsets, values = pilot.window(k * 0.02, 1.0, x)
        j = k % 5
        want = actions.window_at(actions.to_controls(np.full((1, 4), 0.1 * (k // 5 + 1))),
                                 np.zeros(1), j * 0.02, 1.0)
        np.testing.assert_array_equal(offsets, want[0])
        np.testing.assert_array_equal(values, want[1])
    assert len(calls) == 3
    assert calls[1][-1] == pytest.approx(1.0 - 0.1 / 10.0)  # time left
    assert calls[0][15] == pytest.approx(1.0) and calls[0][16] == pytest.approx(10.0)  # heading, altitude errors
    with pytest.raises(policy.PolicyError, match="odometry"):
        policy.PolicyPilot(act, task, ep, 10.0, 0.1, 0.02).window(0.0, 1.0, None)


def test_launch_plan_puts_the_policy_node_in_the_players_slot(tmp_path):
    from pathlib import Path

    from q2p_bringup import config as cfg
    from q2p_bringup import launch

    path = write_tiny_policy(tmp_path / "p.onnx")
    base = launch.plan_run(launch.RunOptions(profile="sim", out_dir=tmp_path / "a"), env={})
    plan = launch.plan_run(launch.RunOptions(profile="sim", out_dir=tmp_path / "b", policy=path), env={})
    before = {p.node_name: p for p in base.processes}
    after = {p.node_name: p for p in plan.processes}
    assert after.keys() == before.keys()
    slot = after["scenario_player"]
    assert slot.executable == "policy_node"
    assert f"scenario_player:policy_path:={path.resolve()}" in slot.args
    assert "scenario_player:tick_period_s:=0.02" in slot.args  # the quad_sim's tick
    # The player's files and rules (the runs' directories differ, the files' names do not), and the
    # overrides that turn the target's shield on (a policy explores).
    names = [f.name for f in before["scenario_player"].params_files]
    assert [f.name for f in slot.params_files] == [*names[:-1], "overrides.yaml", names[-1]]
    assert plan.params["target_model"]["shield"] and not base.params["target_model"].get("shield", False)
    assert all(after[n].executable == before[n].executable for n in after if n != "scenario_player")
    with pytest.raises(cfg.ConfigError, match="no such file"):
        launch.plan_run(launch.RunOptions(profile="sim", out_dir=tmp_path / "c", policy=tmp_path / "none.onnx"), env={})
    assert launch.build_parser().parse_args(["--policy", "x.onnx"]).policy == Path("x.onnx")
    # --set is checked against the policy node's parameters (an int converted to its double).
    targets = {"scenario_player": {"target_heading_deg": 60, "target_altitude_m": 215}}
    plan = launch.plan_run(launch.RunOptions(profile="sim", out_dir=tmp_path / "d", policy=path, overrides=targets), env={})
    assert plan.params["scenario_player"]["target_heading_deg"] == 60.0
    assert isinstance(plan.params["scenario_player"]["target_heading_deg"], float)
    # The targets are the scenario player's too (its autopilot's); policy_path is the policy node's alone.
    assert launch.plan_run(launch.RunOptions(profile="sim", out_dir=tmp_path / "e", overrides=targets),
                           env={}).params["scenario_player"]["target_heading_deg"] == 60.0
    with pytest.raises(cfg.ConfigError, match="policy_path"):
        launch.plan_run(launch.RunOptions(profile="sim", out_dir=tmp_path / "f",
                                          overrides={"scenario_player": {"policy_path": str(path)}}), env={})
