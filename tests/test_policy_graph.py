"""`q2p-launch --policy PATH.onnx`: the exported policy flown by policy_node in the
scenario player's slot, through the lock-step graph, is the core env's episode: the same decisions
give the same task return (the policy node's status, `policy_task_return` in the report)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from policy_fixtures import tiny_layers, tiny_metadata, tiny_normaliser

from q2p_bringup import launch, metrics, report
from q2p_gym import actions, onnx_export, policy

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DURATION_S = 3.0
TARGET_HEADING_DEG = 40.0
TARGET_ALTITUDE_M = 210.0


def _gentle_policy(path):
    """A tiny MLP as a residual on the X8's level trim (as scripts/train_policy.py exports one):
    it manoeuvres, and the quad follows it."""
    import onnx

    meta = tiny_metadata()
    n_obs = len(meta["obs_names"])
    mean, var = tiny_normaliser(n_obs)
    from q2p_target_model.x8 import X8

    trim = actions.from_controls(X8.load().trim(18.0, 200.0).controls)
    model = onnx_export.mlp_policy_onnx(
        tiny_layers(n_obs, 7), mean, var, squash="tanh", action_offset=trim, action_scale=np.full(4, 0.2),
        metadata={policy.METADATA_KEY: json.dumps(meta)},
    )
    onnx.save(model, str(path))
    return path


def test_the_graph_flies_the_policy_as_the_core_env_does(tmp_path):
    import gymnasium

    import q2p_gym  # noqa: F401

    path = _gentle_policy(tmp_path / "policy.onnx")
    res = launch.run(launch.RunOptions(
        mode="lockstep", out_dir=tmp_path / "graph", duration_s=DURATION_S, policy=path, plots=False, quiet=True,
        overrides={"scenario_player": {"target_heading_deg": TARGET_HEADING_DEG, "target_altitude_m": TARGET_ALTITUDE_M}},
    ))
    assert res.exit_code == 0, res.failure
    # The report's last policy status within the run: the clock stops at the run's 3 s
    # (quad_sim's lockstep_stop_at_s), so the node's final status is stamped inside the cut and
    # holds every decision, whatever the graph's speed (a periodic one, sent every 0.5 s of wall,
    # had held 14 of them in a fast run before the clock stopped there).
    decisions = int(res.report["policy_decisions"])
    assert decisions >= int(round(DURATION_S / 0.1))
    graph_return = float(res.report["policy_task_return"])

    # The same episode on the core backend: the graph's spawn (the sim profile's X8 at 18 m/s,
    # heading north, 200 m up), no wind, the same targets; mimicry never cut short.
    env = gymnasium.make("q2p/X8HeadingAltitude-v0", episode_s=30.0, mimicry_lost_timeout_s=1000.0)
    pol = policy.OnnxPolicy(path)
    obs, _ = env.reset(seed=0, options={
        "heading_deg": 0.0, "airspeed_mps": 18.0, "initial_position_enu_m": (0.0, 0.0, 200.0),
        "wind_enu_mps": (0.0, 0.0, 0.0),
        "target_heading_rad": float(np.radians(TARGET_HEADING_DEG)), "target_altitude_m": TARGET_ALTITUDE_M,
    })
    core_return = 0.0
    for _ in range(decisions - 1):  # a decision's reward is scored at the next one
        obs, reward, terminated, truncated, _info = env.step(pol.act(obs).astype(np.float32))
        core_return += reward
        assert not (terminated or truncated)
    env.close()
    assert graph_return == pytest.approx(core_return, rel=0, abs=1e-9)
    assert res.report["max_position_error_m"] < 1.0  # the quad flew it


def test_in_real_time_the_policy_starts_when_the_platform_flies(tmp_path):
    """Real time (policy_node's doc): no command while the platform's odometry is held, so the
    policy's episode starts where the platform is flown, not seconds before it in a turn."""
    from q2p_bringup.bag import read_bag

    from q2p_msgs_py import contract, convert

    path = _gentle_policy(tmp_path / "policy.onnx")
    res = launch.run(launch.RunOptions(
        mode="realtime", out_dir=tmp_path / "rt", duration_s=4.0, policy=path, plots=False, quiet=True,
        overrides={"scenario_player": {"target_heading_deg": TARGET_HEADING_DEG, "target_altitude_m": TARGET_ALTITUDE_M}},
    ))
    assert res.exit_code == 0, res.failure
    bag = read_bag(res.out_dir / "bag", [contract.POLICY_COMMAND.name, contract.PLATFORM_ODOM.name])
    flown = [convert.stamp_to_ns(m.msg.header.stamp) for m in bag[contract.PLATFORM_ODOM.name]
             if m.msg.child_frame_id != contract.PLATFORM_HELD_FRAME]
    held = [convert.stamp_to_ns(m.msg.header.stamp) for m in bag[contract.PLATFORM_ODOM.name]
            if m.msg.child_frame_id == contract.PLATFORM_HELD_FRAME]
    commands = [convert.stamp_to_ns(m.msg.header.stamp) for m in bag[contract.POLICY_COMMAND.name]]
    # The policy's log names the first flown odometry it saw. The recorder matches quad_sim's stream
    # only once quad_sim is up, so under load it can miss the held odometry and the first flown
    # messages (0.18 s of them once): the bag's stamps bound the policy's, they do not replace them.
    log = (res.out_dir / "logs" / "scenario_player.log").read_text()
    started = re.search(r"the policy's episode starts \(platform odometry stamp_ns=(\d+)\)", log)
    assert started, log[-2000:]
    first_flown_ns = int(started.group(1))
    assert flown and commands
    assert min(commands) >= first_flown_ns  # no command while the platform was held
    assert all(t < first_flown_ns for t in held) and min(flown) >= first_flown_ns
    assert int(res.report["policy_decisions"]) > 0
    # The quad flew it: the error from its first flown odometry on. Before it the platform is carried
    # with the X8 (held), and on a starved machine the carry lagged the X8 by 0.34 s once in CI
    # (a 5 ms excursion of 6.1 m at 0.33 s, in the report's whole-run figure; the MPC had no miss).
    run = report.load_run(res.out_dir / "bag")
    flying = run.platform.t_ns >= min(flown)
    _t, error = metrics.tracking_error(metrics.Track(run.platform.t_ns[flying], run.platform.x_ned[flying]), run.target)
    assert len(error) and float(np.max(np.linalg.norm(error, axis=1))) < 1.0
