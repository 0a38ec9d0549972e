"""The in-process mimicry loop (q2p_bringup.mimicry_loop): it holds a trim X8 alone, and it is the
loop the lock-step ROS graph flies, tick by tick."""

from __future__ import annotations

import numpy as np
import pytest

from q2p_bringup import bag, launch, metrics, report
from q2p_bringup import mimicry_loop as ml

TICK_NS = 20_000_000


def test_parameters_are_the_launchers_merge_with_the_lockstep_flags():
    params = ml.node_params("sim", "pitch_disturbance", {"quad_sim": {"motor_lag": True}})
    assert params["scenario_player"]["scenario"] == "pitch_disturbance"  # the scenario's file
    assert params["mpc"]["state_weights"][0] == 10.0  # sim.yaml
    assert params["mpc"]["mass_kg"] == 2.0 and params["quad_sim"]["max_thrust_per_motor_n"] == 9.81  # profile
    assert params["quad_sim"]["motor_lag"] is True  # the override
    assert params["quad_sim"]["lockstep"] is True and params["target_model"]["lockstep_wait_for_policy"] is True
    assert params["target_model"]["command_timeout_s"] == 0.5  # a declared default nothing sets


def test_a_trim_x8_is_held_within_a_few_cm():
    loop = ml.MimicryLoop.from_config("sim", "pitch_disturbance", {"scenario_player": {"scenario": "trim_hold"}})
    run = loop.run(3.0)
    report = run.report(scenario="trim_hold")
    assert report["control_steps"] == 151
    # Spawned level at the X8's velocity, the quad first tilts into the 18 m/s wind of its motion
    # (measured: 8.4 cm at 0.5 s); then it holds the X8 to millimetres (measured: 1.3 mm at 3 s).
    assert report["max_position_error_m"] < 0.1, report["max_position_error_m"]
    data = run.run_data()
    err_t, err = metrics.tracking_error(data.platform, data.target)
    steady = np.linalg.norm(err[err_t >= 2 * 10**9], axis=1)
    assert steady.max() < 0.01, steady.max()
    assert report["saturation_fraction"] == 0.0
    assert all(t.success and not t.fallback for t in run.ticks)
    # Engaged from the target: the platform starts at the X8's position, flying its velocity.
    assert np.allclose(run.platform_ned[0, 0:3], run.target_ned[0, 0:3], atol=1e-9)
    # The X8 flies north at 18 m/s: 3 s later the quad is 54 m further, with it.
    assert run.platform_ned[-1, 0] - run.platform_ned[0, 0] == pytest.approx(54.0, abs=0.5)
    speed = run.speed()
    assert set(speed["cpu_ms_per_tick"]) == set(ml.PHASES)


def test_a_run_is_reproducible_and_reset_restarts_it():
    loop = ml.MimicryLoop.from_config("sim", "pitch_disturbance", {"scenario_player": {"disturbance_time_s": 0.2}})
    first = loop.run(0.6)
    second = loop.run(0.6)  # run() resets: the same cores, fresh state
    assert np.array_equal(first.platform_ned, second.platform_ned)
    assert np.array_equal(first.motor_plans, second.motor_plans)
    assert not np.allclose(first.motor_commands[-1], first.motor_commands[0])  # the pulse was flown


def test_a_policy_callable_takes_the_players_place():
    seen = []

    def nose_up(t_s, horizon_s, x_ned):
        seen.append((t_s, x_ned))
        return np.array([0.0, horizon_s]), np.array([[0.0, -0.3, 0.5, 0.0]] * 2)

    loop = ml.MimicryLoop.from_config("sim", "pitch_disturbance", policy=nose_up)
    run = loop.run(0.5)
    assert [round(t, 9) for t, _ in seen] == [round(0.02 * k, 9) for k in range(26)]
    # The policy sees the target's odometry at t_k: the last JSBSim step at or before it.
    assert np.array_equal(seen[0][1], run.target_ned[0])
    assert np.array_equal(seen[-1][1], run.target_ned[-1])
    assert run.target_t_ns[-1] == 500_000_000  # 60 steps of 1/120 s
    assert np.array_equal(run.ticks[-1].policy_values[0], [0.0, -0.3, 0.5, 0.0])


def test_the_simulator_parameters_reach_the_platform_core():
    """Motor lag (the paper's T_lag) in the platform only: the same run flies differently."""
    plain = ml.MimicryLoop.from_config("sim", "pitch_disturbance", {"scenario_player": {"disturbance_time_s": 0.1}})
    lagged = ml.MimicryLoop.from_config("sim", "pitch_disturbance", {
        "scenario_player": {"disturbance_time_s": 0.1}, "quad_sim": {"motor_lag": True, "motor_lag_s": 1 / 30},
    })
    assert lagged.platform.sim.motor_lag and not plain.platform.sim.motor_lag and lagged.platform.sim.motor_lag_s == 1 / 30
    a, b = plain.run(0.5), lagged.run(0.5)
    assert np.array_equal(a.platform_ned[0], b.platform_ned[0])  # the same spawn
    assert np.max(np.abs(a.platform_ned[-1, 0:3] - b.platform_ned[-1, 0:3])) > 1e-4


def test_the_target_can_engage_at_the_platform():
    """engage_from_platform (the field's engagement): the X8 spawns at the quad's state."""
    loop = ml.MimicryLoop.from_config("sim", "pitch_disturbance", {
        "quad_sim": {"engage_from_target": False, "initial_position_enu_m": [5.0, 7.0, 120.0],
                     "initial_velocity_enu_mps": [18.0, 0.0, 0.0], "initial_yaw_enu_rad": 0.0},
        "target_model": {"engage_from_platform": True},
    })
    run = loop.run(0.2)
    assert np.allclose(run.target_ned[0, 0:3], [7.0, 5.0, -120.0], atol=1e-6)  # NED of ENU (5, 7, 120)
    assert run.target_ned[0, 8] == pytest.approx(np.pi / 2, abs=1e-6)  # flying east, as the quad
    with pytest.raises(ValueError, match="each waits for the other"):
        ml.MimicryLoop.from_config("sim", "pitch_disturbance", {"target_model": {"engage_from_platform": True}})


def test_the_tick_state_of_a_feedback_policy_is_the_last_step_at_or_before_the_tick():
    from q2p_target_model.scenarios import state_is_current

    step_ns = [round(n * 1e9 / 120) for n in range(13)]  # the target's odometry stamps at 120 Hz
    assert state_is_current(100_000_000, step_ns[12], 120.0)
    assert not state_is_current(100_000_000, step_ns[11], 120.0)  # 8333333 ns old: the step before
    assert state_is_current(80_000_000, step_ns[9], 120.0) and not state_is_current(80_000_000, step_ns[8], 120.0)
    assert not state_is_current(20_000_000, None, 120.0)


# --- the same loop as the graph's ------------------------------------------------------------
GRAPH_DURATION_S = 4.0
GRAPH_OVERRIDES = {"scenario_player": {"disturbance_time_s": 1.0}}  # the pulse inside the 4 s


def _by_stamp(stamps, values, until_ns):
    """The first message of each stamp up to until_ns (re-sent ticks are copies)."""
    t, v = metrics.unique_by_stamp(np.asarray(stamps, dtype=np.int64), np.asarray(values))
    keep = t <= until_ns
    return t[keep], v[keep]


def _graph_and_loop(tmp_path, scenario, duration_s, overrides):
    """The same run through the lock-step graph (its bag, as read by the report) and the loop."""
    from q2p_msgs_py import contract, convert

    res = launch.run(launch.RunOptions(
        scenario=scenario, mode="lockstep", out_dir=tmp_path / "graph", duration_s=duration_s,
        overrides=overrides, plots=False, quiet=True,
    ))
    assert res.exit_code == 0, res.failure
    # A lock-step wait that timed out is another run, whatever the code: the comparison needs none.
    misses = {n: k for n, k in res.report["deadline_misses_per_node"].items() if n != "mpc"}
    assert set(misses.values()) <= {0}, misses

    until = int(round(duration_s * 1e9))
    msgs = bag.read_bag(res.out_dir / "bag", [
        contract.PLATFORM_ODOM.name, contract.MOTOR_COMMAND.name, contract.TARGET_ODOM.name,
        contract.TARGET_REFERENCE.name,
    ])
    odom = [convert.state_ned_from_odometry(m.msg) for m in msgs[contract.PLATFORM_ODOM.name]]
    cmds = [convert.joint_trajectory_to_controls(m.msg, contract.MOTOR_JOINTS) for m in msgs[contract.MOTOR_COMMAND.name]]
    tgt = [convert.state_ned_from_odometry(m.msg) for m in msgs[contract.TARGET_ODOM.name]]
    refs = [convert.multidof_trajectory_to_states(m.msg) for m in msgs[contract.TARGET_REFERENCE.name]]
    graph = {
        "platform state": _by_stamp([s for _, s in odom], [x for x, _ in odom], until),
        "motor command": _by_stamp([c[0] for c in cmds], [c[2] for c in cmds], until),
        "target odometry": _by_stamp([s for _, s in tgt], [x for x, _ in tgt], until),
        "reference": _by_stamp([r[0] for r in refs], [r[2] for r in refs], until),
    }
    run = ml.MimicryLoop.from_config("sim", scenario, overrides).run(duration_s)
    loop = {
        "platform state": (run.t_ns, run.platform_ned),
        "motor command": (run.t_ns, run.motor_plans),
        "target odometry": (run.target_t_ns, run.target_ned),
        "reference": (run.t_ns, run.reference_ned),
    }
    ticks = np.arange(0, until + 1, TICK_NS)
    for name in ("platform state", "motor command", "reference"):
        assert np.array_equal(graph[name][0], ticks), name
    for name in graph:
        assert np.array_equal(graph[name][0], loop[name][0]), name
    diffs = {name: float(np.max(np.abs(graph[name][1] - loop[name][1]))) for name in graph}
    print(f"{scenario}: graph vs loop, largest difference:", diffs)
    return res, run, diffs


@pytest.mark.ros
@pytest.mark.slow
def test_the_loop_is_the_lockstep_graph_tick_by_tick(tmp_path):
    res, run, diffs = _graph_and_loop(tmp_path, "pitch_disturbance", GRAPH_DURATION_S, GRAPH_OVERRIDES)
    # Bit-identical: the same cores, called with the same values in the same order.
    assert all(d == 0.0 for d in diffs.values()), diffs
    # The pulse was flown (the comparison is not of two hovers).
    assert res.report["max_position_error_m"] > 0.01
    # And the metrics are the report's, computed the same way from the same numbers.
    loop_report = run.report()
    for key in ("position_mse_m2", "max_position_error_m", "altitude_departure_m", "saturation_fraction",
                "saturation_intervals_s", "control_steps", "samples", "margin_min", "margin_alarms"):
        assert loop_report[key] == res.report[key], key
    # The mimicry margin in the graph's bag (the mpc status) is the loop's, tick by tick.
    graph_run = report.load_run(res.out_dir / "bag", until_ns=int(round(GRAPH_DURATION_S * 1e9)))
    t_graph, m_graph = metrics.status_series(graph_run.statuses["mpc"], graph_run.status_stamps_ns["mpc"], "mimicry_margin")
    assert np.array_equal(t_graph, run.t_ns)
    assert np.array_equal(m_graph, [t.status["mimicry_margin"] for t in run.ticks])


@pytest.mark.ros
@pytest.mark.slow
def test_a_state_feedback_policy_sees_the_same_target_state_in_the_graph(tmp_path):
    """The climbing turn's aileron feedback reads the target's odometry of the tick: the last
    JSBSim step at or before t_k (at 0.1 s ticks a step falls exactly on the tick)."""
    _res, _run, diffs = _graph_and_loop(tmp_path, "climbing_turn", 1.0, {})
    assert all(d == 0.0 for d in diffs.values()), diffs


@pytest.mark.ros
@pytest.mark.slow
def test_the_offset_start_with_a_50_ms_rotor_lag_is_recovered_the_same_in_the_graph(tmp_path):
    """5 m off the X8 at engagement, a 50 ms rotor-speed lag the MPC does not model, the
    sim profile's MPC (disturbance estimate on): no failed solve, recovered, and the estimator
    and everything else tick by tick the loop's."""
    overrides = {"quad_sim": {"engage_offset_enu_m": [3.0, 0.0, -4.0], "motor_lag": True, "motor_lag_s": 0.05,
                              "motor_lag_model": "rotor_speed"}}
    res, run, diffs = _graph_and_loop(tmp_path, "pitch_disturbance", 3.0, overrides)
    assert all(d == 0.0 for d in diffs.values()), diffs
    assert ml.node_params("sim", "pitch_disturbance", overrides)["mpc"]["estimate_disturbance"] is True
    assert [t.fallback for t in run.ticks] == [""] * len(run.ticks)
    assert res.report["max_position_error_m"] == pytest.approx(5.0, abs=0.05)  # the offset was flown
    err = np.linalg.norm(run.platform_ned[-1, :3] - run.reference_ned[-1, 0, :3])
    assert err < 0.3, err
