"""The target model's shield (q2p_target_model/shield.py): what it lets the X8 fly, judged from the
quad's state, over random commands and states; its parameters refused by name. The env's side and
core == ros with the shield on: tests/test_gym_env.py."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_msgs_py.params import ParameterError
from q2p_target_model.shield import ShieldConfig
from q2p_target_model.sources import JsbsimTarget
from q2p_target_model.target import Target

from q2p_msgs_py import frames, wire

MS = 1_000_000
TICK_NS = 20 * MS
LOWER, UPPER = np.array([-1.0, -1.0, 0.0, -1.0]), np.array([1.0, 1.0, 1.0, 1.0])


def _target(**shield) -> Target:
    target = Target(JsbsimTarget(1 / 120, 18.0, 200.0), horizon_s=1.0, nodes=20,
                    shield=ShieldConfig(shield=True, **shield))
    target.engage(np.zeros(3), 0.0, None, engage_ns=0)
    return target


def _platform_near(x_target, rng, position_m: float, velocity_mps: float) -> np.ndarray:
    """A quad state near the X8's: its position and world velocity off by up to the given sizes."""
    x = np.zeros(12)
    x[frames.POS] = x_target[frames.POS] + rng.uniform(-position_m, position_m, 3)
    v_world = frames.velocity_world_from_state_ned(x_target) + rng.uniform(-velocity_mps, velocity_mps, 3)
    x[frames.VEL_BODY] = v_world  # level attitude: body = world
    return x


def test_no_command_whose_predicted_margin_is_below_the_bound_is_flown():
    """Random commands (uniform over the controls or near the trim, held for a few ticks, as a
    policy that explores sends them) from random quad states near the X8 (on it, and up to 0.1, 0.5
    and 2 m and m/s off): at every tick, the prediction the target publishes (what the MPC flies)
    has a margin at or above the bound, judged from that tick's quad state; else no candidate met
    it and the X8 flies the nearer of the policy's command and the recovery. The command the X8
    holds is the decision's; a command that passes is flown unchanged."""
    rng = np.random.default_rng(7)
    bound = ShieldConfig().shield_margin_min
    checked = changed = policy_passed = 0
    for off_m, off_mps in ((0.0, 0.0), (0.1, 0.1), (0.5, 0.5), (2.0, 2.0)):
        target = _target()
        shield = target.shield
        t_ns, policy = 0, None
        for _tick in range(60):
            if policy is None or rng.random() < 0.15:  # uniform, or near the trim
                trim = target.source.trim.controls
                policy = rng.uniform(LOWER, UPPER) if rng.random() < 0.5 else np.clip(
                    trim + rng.normal(0.0, 0.05, 4), LOWER, UPPER)
                offsets = np.array([0.0, 1.0])
            values = np.tile(policy, (2, 1))
            target.set_command(t_ns, offsets, values)
            x_platform = _platform_near(target.source.state_ned(), rng, off_m, off_mps)
            states = target.reference(t_ns, x_platform)
            d = shield.last
            m = shield.margin(states, x_platform)
            assert m.value == d.margin_applied
            if d.feasible:
                assert m.value >= bound, (m, d)
            else:  # nothing met it: the nearer of the policy's command and the recovery
                assert d.alpha in (0.0, 1.0) and not m.value >= bound
                assert m.value >= d.margin_policy or not np.isfinite(d.margin_policy)
            stamp_s, _offsets, held = target.applied_command()
            assert np.array_equal(held, d.values) and wire.s_to_ns(stamp_s) == t_ns
            if d.alpha == 0.0:
                assert np.array_equal(d.values, values)
                policy_passed += 1
            else:
                assert not np.array_equal(d.values, values)
                changed += 1
            checked += 1
            t_ns += TICK_NS
            target.advance(t_ns)
    c = shield.counters
    assert checked == 240 and changed > 20 and policy_passed > 20  # the cases reach both sides
    assert c.ticks == 60 and c.interventions + (c.ticks - c.interventions) == 60


def test_a_quad_far_behind_is_judged_unable_and_the_trim_passes_from_on_the_aircraft():
    """Physics of the judgement: the trim flown with the quad on the aircraft is far from the
    limits; the same 25 m behind the aircraft (closing it in the closing time needs g's the quad has
    not) is beyond them, whatever the command."""
    target = _target()
    trim = np.tile(target.source.trim.controls, (2, 1))
    target.set_command(0, np.array([0.0, 1.0]), trim)
    x_on = target.source.state_ned().copy()
    target.reference(0, x_on)
    assert target.shield.last.alpha == 0.0 and target.shield.last.margin_applied > 0.4  # 0.47: the cruise's drag
    x_behind = x_on.copy()
    x_behind[frames.POS] -= [25.0, 0.0, 0.0]
    states = target.reference(0, x_behind)
    m = target.shield.margin(states, x_behind)
    assert target.shield.last.margin_policy < 0.0 and m.value < 0.0 and not target.shield.last.feasible


def test_without_the_shield_the_command_is_flown_as_sent():
    target = Target(JsbsimTarget(1 / 120, 18.0, 200.0), horizon_s=1.0, nodes=20, shield=ShieldConfig(shield=False))
    assert target.shield is None and not target.needs_platform


@pytest.mark.parametrize(("name", "value", "match"), [
    ("shield_margin_min", 1.5, "above its maximum"),
    ("shield_margin_min", float("nan"), "not a number"),
    ("shield_closing_time_s", 0.0, "below its minimum"),
    ("shield_search_steps", 50, "above its maximum"),
    ("max_thrust_per_motor_n", -1.0, "below its minimum"),
])
def test_a_bad_shield_parameter_is_refused_by_name(name, value, match):
    with pytest.raises(ParameterError, match=rf"'{name}' = .*{match}"):
        ShieldConfig.from_values({"shield": True, name: value})


def test_the_launcher_refuses_a_bad_shield_value_and_turns_the_shield_on_for_a_policy(tmp_path):
    from q2p_bringup import config as cfg
    from q2p_bringup import launch

    def plan(**kwargs):
        return launch.plan_run(launch.RunOptions(profile="sim", scenario="roll_disturbance",
                                                 out_dir=tmp_path / f"r{len(list(tmp_path.iterdir()))}", **kwargs), env={})

    with pytest.raises((cfg.ConfigError, ValueError), match="shield_margin_min"):
        plan(overrides={"target_model": {"shield_margin_min": 2.0}})
    assert plan().params["target_model"].get("shield", False) is False  # the paper's pulses: off
    policy = tmp_path / "policy.onnx"
    policy.write_bytes(b"")
    assert plan(policy=policy).params["target_model"]["shield"] is True
    assert plan(policy=policy, overrides={"target_model": {"shield": False}}).params["target_model"]["shield"] is False
    # The shield judges by the quad the MPC flies: a vehicle override reaches it (config.RULES).
    weak = plan(overrides={"/**": {"max_thrust_per_motor_n": 7.0}}).params
    assert weak["target_model"]["max_thrust_per_motor_n"] == weak["mpc"]["max_thrust_per_motor_n"] == 7.0
    with pytest.raises(cfg.ConfigError, match="target_model.max_thrust_per_motor_n"):
        plan(overrides={"mpc": {"max_thrust_per_motor_n": 7.0}})


def _zero_action_episode(seed: int) -> dict:
    """The heading task's episode of seed with the zero action (surfaces centred, half throttle):
    its last info and the largest tracking error."""
    import gymnasium

    import q2p_gym  # noqa: F401  (registers the ids)

    env = gymnasium.make("q2p/X8HeadingAltitude-v0")
    try:
        env.reset(seed=seed)
        worst_m = 0.0
        while True:
            _, _, term, trunc, info = env.step(np.zeros(4, dtype=np.float32))
            worst_m = max(worst_m, info["tracking_error_m"])
            if term or trunc:
                return {**info, "worst_tracking_error_m": worst_m}
    finally:
        env.close()


def test_the_zero_actions_loop_is_kept_by_the_quad_with_its_drag_judged(monkeypatch):
    """Held-out seed 1001 with the zero action: the X8 loops and pulls out of the dive at 23 m/s,
    where the quad's drag takes 9 of its 39 N. Judged without drag the shield passed the pull-out
    and the quad fell behind until the mimicry was lost; with drag the episode ends by time."""
    from q2p_vehicle import feasibility

    kept = _zero_action_episode(1001)
    assert kept["truncated_by"] == "time" and kept["worst_tracking_error_m"] < 1.0, kept
    monkeypatch.setattr(feasibility.Drag, "of_params", classmethod(lambda cls, params: feasibility.NO_DRAG))
    lost = _zero_action_episode(1001)
    assert lost["truncated_by"] == "mimicry_lost", lost  # the test can fail: drag is what does it
